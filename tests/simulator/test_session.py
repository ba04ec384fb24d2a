"""The session: fixed steps, determinism, events, rules evaluated live, statistics."""

import math

import numpy as np
import pytest

from simulator import metrics
from simulator.controls.state import ControlState
from simulator.rules import RequirementState
from simulator.scenario import ScenarioError
from simulator.session import (
    COLLISION,
    DEVICE_LOST,
    ENDED,
    FIELD_REFRESH_S,
    REQUIREMENT_FAILED,
    REQUIREMENT_MET,
    SETTING_CHANGED,
    TARGET_POPPED,
    Session,
    SessionError,
)
from tests.simulator.session_helpers import scenario_on, small_tunnel

SPRAY_SWEEP = ControlState({"boom_slew": 0.15, "boom_lift": 0.02}, ["spray"])
IDLE = ControlState()


def _run(session: Session, controls: ControlState, steps: int) -> list:
    events = []
    for _ in range(steps):
        if session.ended:
            break
        events.extend(session.step(controls).events)
    return events


def test_a_session_is_a_pure_function_of_scenario_seed_and_controls():
    env = small_tunnel()
    scenario = scenario_on(env, target_thickness_mm=20)
    first, second, other_seed = (Session(scenario, seed, environment=env) for seed in (4, 4, 5))
    for session in (first, second, other_seed):
        _run(session, SPRAY_SWEEP, 120)
    assert first.snapshot() == second.snapshot()
    assert np.array_equal(first.env.thickness, second.env.thickness)
    assert first.snapshot()[metrics.ADHERED_M3.name] != other_seed.snapshot()[metrics.ADHERED_M3.name]
    # the session works on its own copy of the environment
    assert env.thickness.max() == 0.0


def test_fixed_step_and_running_totals():
    env = small_tunnel()
    session = Session(scenario_on(env, concrete={"pump_m3h": 18}), environment=env)
    assert session.dt == pytest.approx(1 / 60)
    _run(session, SPRAY_SWEEP, 90)
    _run(session, IDLE, 30)
    stats = session.stats()
    assert stats[metrics.TIME_S.name] == pytest.approx(2.0)
    assert stats[metrics.SPRAY_TIME_S.name] == pytest.approx(1.5)
    assert stats[metrics.SPRAYED_M3.name] == pytest.approx(18 / 3600 * 1.5)
    balance = stats[metrics.ADHERED_M3.name] + stats[metrics.REBOUND_M3.name] + stats[metrics.FALLOUT_M3.name]
    assert balance == pytest.approx(stats[metrics.SPRAYED_M3.name], rel=1e-9)
    assert stats[metrics.ADHESION_RATIO.name] == pytest.approx(
        stats[metrics.ADHERED_M3.name] / stats[metrics.SPRAYED_M3.name])
    assert 0.5 < stats[metrics.MEAN_DISTANCE_M.name] < 3.0
    assert stats[metrics.PATH_LENGTH_M.name] > 0.1
    assert len(session.path) == session.steps + 1
    assert session.path_spraying.sum() == 90


def test_snapshot_holds_every_metric_overall_and_per_region():
    env = small_tunnel()
    session = Session(scenario_on(env, assessed_region="left_wall+crown"), environment=env)
    _run(session, SPRAY_SWEEP, 60)
    snapshot = session.snapshot()
    assert set(metrics.names()) <= set(snapshot)
    for region in env.region_names:
        for metric in metrics.METRICS:
            if metric.per_region:
                assert metrics.qualified(metric.name, region) in snapshot
    assert all(math.isfinite(value) for value in snapshot.values())
    for key, value in snapshot.items():
        metric, _ = metrics.split_qualified(key)
        if metric.minimum is not None:
            assert value >= metric.minimum - 1e-12, key
        if metric.maximum is not None:
            assert value <= metric.maximum + 1e-12, key
    per_region = sum(snapshot[metrics.qualified(metrics.ADHERED_M3.name, r)] for r in env.region_names)
    assert per_region == pytest.approx(snapshot[metrics.ADHERED_M3.name], rel=1e-9)


def test_a_collision_fails_a_no_collision_requirement_for_good():
    env = small_tunnel()
    scenario = scenario_on(env, requirements=[{"metric": "collisions", "op": "<=", "value": 0},
                                              {"metric": "adhesion_ratio", "op": ">=", "value": 0.5}])
    session = Session(scenario, environment=env)
    events = _run(session, ControlState({"boom_lift": 1.0, "boom_telescope": 1.0}), 60 * 60)
    kinds = [e.kind for e in events]
    assert session.ended
    assert COLLISION in kinds and REQUIREMENT_FAILED in kinds and kinds[-1] == ENDED
    evaluation = session.evaluation
    assert evaluation.terminated and not evaluation.truncated
    assert "collisions <= 0" in evaluation.reason
    assert not evaluation.passed
    assert session.stats()[metrics.COLLISIONS.name] == 1
    with pytest.raises(SessionError):
        session.step(IDLE)


def test_an_ending_condition_truncates_on_the_step_it_is_reached():
    env = small_tunnel()
    scenario = scenario_on(env, ending_conditions=[{"metric": "sprayed_m3", "op": ">=", "value": 0.01}],
                           requirements=[{"metric": "spray_time_s", "op": ">=", "value": 1.0},
                                         {"metric": "adhesion_ratio", "op": ">=", "value": 0.99}])
    session = Session(scenario, environment=env)
    states = []
    while not session.ended:
        states.append([r.state for r in session.step(SPRAY_SWEEP).evaluation.requirements])
    assert states[30] == [RequirementState.NOT_YET, RequirementState.NOT_YET]
    assert states[-2] == [RequirementState.MET, RequirementState.NOT_YET]
    evaluation = session.evaluation
    assert evaluation.truncated and not evaluation.terminated
    per_step = session.settings.pump_m3h / 3600 * session.dt
    assert 0.01 <= session.stats()[metrics.SPRAYED_M3.name] < 0.01 + per_step
    assert [r.state for r in evaluation.requirements] == [RequirementState.MET, RequirementState.FAILED]
    assert not evaluation.passed and evaluation.score == 50


def test_a_rule_on_the_field_follows_it_at_each_refresh_and_one_on_a_total_at_each_step():
    env = small_tunnel()
    scenario = scenario_on(env, assessed_region="left_wall", target_thickness_mm=20,
                           requirements=[{"metric": "coverage_ratio", "op": ">=", "value": 0.9},
                                         {"metric": "coverage_ratio", "op": ">=", "value": 0.5,
                                          "region": "left_wall"},
                                         {"metric": "time_s", "op": ">=", "value": 1.5}])
    session = Session(scenario, environment=env)
    refresh = round(FIELD_REFRESH_S / session.dt)
    _run(session, IDLE, refresh + 5)
    wall = session.env.region_mask("left_wall")
    session.env.set_thickness(np.where(wall, 0.03, 0.0))
    met = {}
    for _ in range(3 * refresh):
        for event in session.step(IDLE).events:
            met.setdefault(event.data["key"], session.steps)
    # the field is summarised on the next refresh; the time on the very step it is reached
    assert met == {"coverage_ratio": 2 * refresh, "coverage_ratio@left_wall": 2 * refresh,
                   "time_s": round(1.5 / session.dt)}
    session.env.set_thickness(0.0)
    _run(session, IDLE, refresh - session.steps % refresh - 1)
    assert [r.state for r in session.evaluation.requirements][:2] == [RequirementState.MET] * 2
    session.step(IDLE)
    assert [r.state for r in session.evaluation.requirements] == [RequirementState.NOT_YET,
                                                                  RequirementState.NOT_YET, RequirementState.MET]


def test_a_rule_on_bottom_up_alone_or_on_the_water_is_summarised_too():
    """The summary is kept while neither the concrete nor the water moved; a rule reading only
    bottom_up_score, or only washed_ratio, still sees every change at the next refresh."""
    env = small_tunnel()
    scenario = scenario_on(env, assessed_region="left_wall", target_thickness_mm=20,
                           requirements=[{"metric": "bottom_up_score", "op": ">=", "value": 0.5}])
    session = Session(scenario, environment=env)
    wall = session.env.region_mask("left_wall")
    height = session.env.rest_vertices[:, 2]
    layer = np.zeros(env.n_vertices)
    for edge in np.quantile(height[wall], [0.25, 0.5, 0.75, 1.0]):
        layer[wall & (height <= edge)] = 0.03
        session.env.set_thickness(layer)
        _run(session, IDLE, 60)
    result = session.evaluation.requirements[0]
    assert result.state is RequirementState.MET
    assert result.value == session.stats()[metrics.BOTTOM_UP_SCORE.name] > 0.8

    scenario = scenario_on(env, assessed_region="left_wall",
                           requirements=[{"metric": "washed_ratio", "op": ">=", "value": 0.001}])
    session = Session(scenario, environment=env)
    refresh = round(FIELD_REFRESH_S / session.dt)
    _run(session, IDLE, refresh + 1)
    assert session.evaluation.requirements[0].value == 0.0
    spot = np.flatnonzero(session.env.region_mask("left_wall"))[0]
    normal = session.env.rest_normals[spot]
    assert session.washing.step(session.env.rest_vertices[spot] + 1.5 * normal, -normal, water=True) > 0
    _run(session, IDLE, refresh)
    result = session.evaluation.requirements[0]
    assert result.value == session.stats()[metrics.WASHED_RATIO.name] > 0.001
    assert result.state is RequirementState.MET


def test_time_limit_and_the_end_button_truncate():
    env = small_tunnel()
    session = Session(scenario_on(env, time_limit_s=1.0), environment=env)
    _run(session, IDLE, 1000)
    assert session.steps == 60 and session.evaluation.truncated

    session = Session(scenario_on(env), environment=env)
    _run(session, IDLE, 5)
    session.step(ControlState(buttons=["end"]))
    assert session.ended and session.evaluation.truncated
    assert "ended by the operator" in session.evaluation.reason


def test_stop_from_outside_is_final():
    env = small_tunnel()
    session = Session(scenario_on(env, requirements=[{"metric": "sprayed_m3", "op": ">=", "value": 1}]),
                      environment=env)
    _run(session, SPRAY_SWEEP, 10)
    evaluation = session.stop("ended by the instructor")
    assert evaluation.truncated and evaluation.requirements[0].state is RequirementState.FAILED
    assert session.ended and evaluation.score == 0


def test_setting_buttons_step_within_the_robot_range():
    env = small_tunnel()
    session = Session(scenario_on(env, concrete={"pump_m3h": 28}), environment=env)
    low, high = session.robot.spec.setting_range("pump_m3h")
    events = []
    for _ in range(5):  # press and release, five times
        events += session.step(ControlState(buttons=["pump_up"])).events
        events += session.step(IDLE).events
    assert session.settings.pump_m3h == min(high, 33.0)
    assert sum(e.kind == SETTING_CHANGED for e in events) == min(high, 33.0) - 28
    held = _run(session, ControlState(buttons=["accelerator_down"]), 30)
    assert sum(e.kind == SETTING_CHANGED for e in held) == 1  # holding is one press


def test_a_lost_device_stops_the_spray_and_says_so():
    env = small_tunnel()
    session = Session(scenario_on(env), environment=env)
    _run(session, SPRAY_SWEEP, 30)
    sprayed = session.stats()[metrics.SPRAYED_M3.name]
    events = _run(session, ControlState.lost(), 30)
    assert [e.kind for e in events] == [DEVICE_LOST]
    assert session.stats()[metrics.SPRAYED_M3.name] == sprayed


def test_touching_a_target_with_the_nozzle_pops_it():
    env = small_tunnel()
    probe = Session(scenario_on(env), environment=env)
    start = probe.robot.nozzle_pose()[0]
    targets = [{"position": (start + [0.0, 0.0, 0.1]).tolist(), "radius_m": 0.2},
               {"position": (start + [0.0, 0.0, 5.0]).tolist(), "radius_m": 0.2}]
    scenario = scenario_on(env, targets=targets,
                           requirements=[{"metric": "balloons_hit", "op": ">=", "value": 1}])
    session = Session(scenario, environment=env)
    events = session.step(IDLE).events
    assert [e.kind for e in events] == [TARGET_POPPED, REQUIREMENT_MET]
    assert session.targets_popped.tolist() == [True, False]
    assert session.stats()[metrics.BALLOONS_HIT.name] == 1
    assert not _run(session, IDLE, 10)  # popped once only


# (scenario fields, the field the error names)
BAD_FOR_THIS_ENVIRONMENT = [
    ({"assessed_region": "roof"}, "assessed_region"),
    ({"assessed_region": "left_wall&chainage:50-60"}, "assessed_region"),
    ({"requirements": [{"metric": "coverage_ratio", "op": ">=", "value": 0.9, "region": "roof"}]},
     "requirements[0].region"),
    ({"robot": "nonesuch"}, "robot"),
    ({"environment": "ab" * 32}, "environment"),
]


@pytest.mark.parametrize(("fields", "field_path"), BAD_FOR_THIS_ENVIRONMENT)
def test_scenario_errors_found_on_the_environment_name_the_field(fields, field_path):
    env = small_tunnel()
    with pytest.raises(ScenarioError) as caught:
        Session(scenario_on(env, **fields), environment=env)
    assert caught.value.field_path == field_path


@pytest.mark.parametrize(("order", "sign"), [("bottom_up", 1.0), ("top_down", -1.0)])
def test_bottom_up_score_follows_the_order_the_wall_reached_target(order, sign):
    env = small_tunnel()
    session = Session(scenario_on(env, assessed_region="left_wall", target_thickness_mm=20), environment=env)
    wall = session.env.region_mask("left_wall")
    height = session.env.rest_vertices[:, 2]
    bands = np.quantile(height[wall], [0.25, 0.5, 0.75, 1.0])
    if order == "top_down":
        bands = bands[::-1]
    layer = np.zeros(env.n_vertices)
    for edge in bands:
        band = wall & ((height <= edge) if order == "bottom_up" else (height >= edge))
        layer[band] = 0.03
        session.env.set_thickness(layer)
        _run(session, IDLE, 60)
    score = session.stats()[metrics.BOTTOM_UP_SCORE.name]
    assert score * sign > 0.8
