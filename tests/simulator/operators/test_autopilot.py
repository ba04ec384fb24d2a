"""The autopilot sprays a wall like a skilled operator; its sloppy settings spray measurably worse.

The robot, the autopilot and the concrete engine run in a small fixed-step loop here (the
session's loop, reduced to what these checks need), on a small tunnel.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import spearmanr

from simulator import metrics
from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.model import SpraySettings
from simulator.concrete.stats import thickness_stats
from simulator.controls.state import ControlState
from simulator.environment.mesh import Environment
from simulator.environment.procedural import horseshoe_tunnel
from simulator.operators.autopilot import Autopilot, AutopilotParams
from simulator.robot.robot import Robot

DT = 1 / 60
# far enough in for the carrier to stand back from it inside the 20 m tunnel (the boom works
# with its slew pivot some 8 m back from the wall it sprays), and clear of the face
REGION = "left_wall&chainage:14.5-15.7"
TARGET_M = 0.03
PUMP_M3H = 12.0
START = (0.0, 0.5, 0.0)  # the carrier starts near the tunnel mouth and drives in
GOOD_DISTANCE_M = (1.0, 2.0)  # nozzle distance band and angle limit of good technique [EFNARC]
GOOD_ANGLE_DEG = 15.0


@pytest.fixture(scope="module")
def tunnel() -> Environment:
    return Environment.from_surface(horseshoe_tunnel(length=20.0, spacing=0.15, seed=2))


def _spray(env: Environment, params: AutopilotParams, time_limit_s: float = 400.0) -> dict:
    """Run robot + autopilot + concrete until the autopilot ends (or the time limit)."""
    env.reset_concrete()
    robot = Robot("potenza", env, base_pose=START)
    engine = ConcreteEngine(env, rays=128, seed=0)
    settings = SpraySettings(pump_m3h=PUMP_M3H)
    autopilot = Autopilot(robot, env, REGION, TARGET_M, PUMP_M3H, params, dt=DT)
    mask = env.region_mask(REGION)
    reached = np.full(env.n_vertices, np.nan)
    good = spraying = 0
    controls = []
    pumps = []  # the pump's rate at each step that sprayed
    steps = 0
    held = set()
    while steps * DT < time_limit_s and not autopilot.done:
        state = autopilot.poll()
        controls.append(state)
        # the pump buttons act on a press, one detent (1 m³/h) each, as in the session
        pressed = set(state.buttons) - held
        held = set(state.buttons)
        for button, step in (("pump_up", 1.0), ("pump_down", -1.0)):
            if button in pressed:
                low, high = robot.spec.pump_range_m3h
                settings = SpraySettings(pump_m3h=min(high, max(low, settings.pump_m3h + step)))
        robot.step(state, DT)
        nozzle, jet = robot.nozzle_pose()
        split = engine.step(nozzle, jet, settings, DT, state.button("spray"), TARGET_M, mask)
        steps += 1
        if split.sprayed_m3 > 0:
            spraying += 1
            pumps.append(settings.pump_m3h)
            distance, angle = split.mean_distance_m, split.mean_angle_deg
            good += (GOOD_DISTANCE_M[0] <= distance <= GOOD_DISTANCE_M[1]) and angle <= GOOD_ANGLE_DEG
        if steps % 30 == 0:
            new = mask & np.isnan(reached) & (env.thickness >= TARGET_M / 2)
            reached[new] = steps * DT
    totals = engine.totals
    done = mask & ~np.isnan(reached)
    bottom_up = spearmanr(env.rest_vertices[done, 2], reached[done]).statistic if done.sum() > 10 else 0.0
    stats = thickness_stats(env, mask, TARGET_M)
    result = {
        "time_s": steps * DT,
        "ended": autopilot.done,
        "adhesion": totals.adhered_m3 / totals.sprayed_m3,
        "coverage": stats[metrics.COVERAGE_RATIO.name],
        "mean_mm": stats[metrics.THICKNESS_MEAN_MM.name],
        "cv": stats[metrics.THICKNESS_CV.name],
        "distance_error_m": abs(totals.mean_distance_m - 1.5),
        "angle_deg": totals.mean_angle_deg,
        "good_pose": good / max(spraying, 1),
        "bottom_up": float(bottom_up),
        "collisions": robot.collisions,
        "controls": controls,
        "pumps": pumps,
        "pump_at_end": settings.pump_m3h,
    }
    robot.close()
    return result


@pytest.mark.slow
def test_autopilot_covers_a_wall_to_target_and_sloppy_settings_do_worse(tunnel):
    env = tunnel.copy()
    skilled = _spray(env, AutopilotParams())
    assert skilled["ended"] and skilled["controls"][-1].button("end")
    assert skilled["adhesion"] >= 0.85
    assert skilled["coverage"] >= 0.9
    # the layer lands near the target: a skilled operator does not pile concrete on
    assert TARGET_M * 1e3 <= skilled["mean_mm"] <= 1.45 * TARGET_M * 1e3
    # and evenly: the jet's spot moves along the rock at the pace set (0.14 before the tracker
    # fed the target's motion and turn forward, 0.09 since)
    assert skilled["cv"] < 0.12
    assert skilled["good_pose"] >= 0.9 and skilled["distance_error_m"] < 0.1 and skilled["angle_deg"] < 10
    assert skilled["bottom_up"] > 0.5  # from the wall foot upwards
    assert skilled["collisions"] == 0
    # the touch-ups spray with the pump turned down (to 4 m³/h, the pump's least, from 12), and
    # it is set back before the end
    assert set(skilled["pumps"]) == {PUMP_M3H, 4.0}
    assert skilled["pump_at_end"] == PUMP_M3H

    # the same time at the wall, with a beginner's technique
    sloppy = _spray(env, AutopilotParams.sloppy(), time_limit_s=skilled["time_s"])
    # a beginner keeps about 81 % on the rock (16 % rebound, 3 % fall-out) against a skilled
    # operator's 90 % [Edvirt]; 2.2 m lies on the model's 1-2 m plateau's shoulder
    assert sloppy["adhesion"] < skilled["adhesion"] - 0.05
    # what it does keep lands unevenly and top-down, so far less of the wall reaches the target
    assert sloppy["coverage"] < skilled["coverage"] - 0.2
    assert sloppy["good_pose"] < 0.5 and sloppy["distance_error_m"] > 0.4 and sloppy["angle_deg"] > 15
    assert sloppy["bottom_up"] < 0  # from the crown down


def test_the_sweep_allows_for_the_rebound_the_model_predicts_where_the_pass_is(tunnel):
    robot = Robot("potenza", tunnel, base_pose=START)
    try:
        skilled = Autopilot(robot, tunnel, REGION, TARGET_M, PUMP_M3H, AutopilotParams(), dt=DT)
        sloppy = Autopilot(robot, tunnel, REGION, TARGET_M, PUMP_M3H, AutopilotParams.sloppy(), dt=DT)
        wall, facing_down, on_a_layer = (skilled._expected_adhesion(normal_z, layer)
                                         for normal_z, layer in ((0.0, 0.0), (-0.5, 0.0), (0.0, 0.03)))
    finally:
        robot.close()
    # a bare wall at the optimum is what the technique's figure says; the upper wall, facing
    # down, rebounds more (so the sweep is slower there), a layer less (so it is faster)
    assert wall == pytest.approx(AutopilotParams().expected_adhesion)
    assert facing_down < wall - 0.01 and on_a_layer > wall
    # a beginner does not think of it
    assert sloppy._expected_adhesion(-0.5, 0.0) == sloppy._expected_adhesion(0.0, 0.0)


def test_autopilot_controls_replay_to_the_same_concrete(tunnel):
    live = tunnel.copy()
    run = _spray(live, AutopilotParams(), time_limit_s=45.0)  # it drives in, then sprays
    records = [state.encode() for state in run["controls"]]
    assert any(ControlState.decode(r).button("spray") for r in records)

    replayed = tunnel.copy()
    replayed.reset_concrete()
    robot = Robot("potenza", replayed, base_pose=START)
    engine = ConcreteEngine(replayed, rays=128, seed=0)
    settings = SpraySettings(pump_m3h=PUMP_M3H)
    mask = replayed.region_mask(REGION)
    for record in records:
        state = ControlState.decode(record)
        robot.step(state, DT)
        nozzle, jet = robot.nozzle_pose()
        engine.step(nozzle, jet, settings, DT, state.button("spray"), TARGET_M, mask)
    assert np.array_equal(replayed.thickness, live.thickness)
    robot.close()


def test_passes_rise_from_the_wall_foot_and_long_regions_get_several_set_ups(tunnel):
    env = tunnel.copy()
    robot = Robot("potenza", env, base_pose=START)
    pilot = Autopilot(robot, env, "left_wall", TARGET_M, PUMP_M3H)
    # set-ups along the wall, each inside the tunnel; the stretch by the portal, which the boom
    # reaches only from outside, is said to be out of reach
    assert len(pilot._stations) >= 2
    # each set-up sprays its own stretch of the wall, one after the other along the tunnel
    spans = [(env.chainage[np.concatenate(s.parts)].min(), env.chainage[np.concatenate(s.parts)].max())
             for s in pilot._stations]
    assert all(a[1] <= b[0] + 1e-6 for a, b in zip(spans, spans[1:], strict=False))
    assert spans[-1][1] - spans[0][0] > 5.0
    assert len(pilot.unreachable) == 1 and pilot.unreachable[0].startswith("left_wall: ")
    assert "at chainage 0.0-" in pilot.unreachable[0]
    # from the deepest set-up, which reaches the whole wall: the wall foot first, up to the top
    pilot._station = len(pilot._stations) - 1
    pilot._start_round()
    heights = [np.mean([p.chart.surface(env, u, p.w)[0][2] for u in (p.u_from, p.u_to)]) for p in pilot._passes]
    assert heights == sorted(heights) and heights[-1] - heights[0] > 3.0
    down = Autopilot(robot, env, "left_wall", TARGET_M, PUMP_M3H, AutopilotParams(top_down=True))
    down._station = len(down._stations) - 1
    down._start_round()
    assert down._passes[0].chart.surface(env, down._passes[0].u_from, down._passes[0].w)[0][2] > 3.5
    with pytest.raises(ValueError, match="selects no surface"):
        Autopilot(robot, env, "left_wall&chainage:40-50", TARGET_M)
    robot.close()
