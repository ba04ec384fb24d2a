"""The operators of the course's drills, in real sessions on a small tunnel: the start-up and
shutdown sequence around another operator, washing with another operator's passes, and the
balloon pilot; each with its careless variant doing what a beginner does."""

from __future__ import annotations

import numpy as np
import pytest

from simulator import metrics
from simulator.controls.state import ControlState
from simulator.operators.drills import BalloonPilot
from simulator.operators.procedure import SequencedOperator
from simulator.operators.washing import WaterOperator
from simulator.procedures import AIR_ON_BAR
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on, small_tunnel

WORKING = {"air_pressure_bar": 7.0, "accelerator_pct": 5.0, "pump_m3h": 20.0}


class SprayAhead:
    """An operator that holds the spray on, the boom still."""

    def reset(self, session) -> None:
        """Nothing to plan: it sprays where the boom points."""

    def controls(self, session) -> ControlState:
        return ControlState(buttons={"spray"})


def run(session, operator, steps: int) -> None:
    """Reset ``operator`` on ``session`` and let it drive for up to ``steps`` steps (the
    session is left as they leave it: ended only if it ended itself)."""
    operator.reset(session)
    for _ in range(steps):
        if session.ended:
            return
        session.step(operator.controls(session))


def machine_session(**fields) -> Session:
    env = small_tunnel()
    return Session(scenario_on(env, concrete={"air_pressure_bar": 0.5, "accelerator_pct": 0.0, "pump_m3h": 10.0},
                               time_limit_s=60, step_hz=30, **fields), 0, environment=env)


def test_the_sequence_starts_in_order_sprays_and_shuts_down_in_reverse():
    session = machine_session()
    operator = SequencedOperator(SprayAhead(), WORKING, until_sprayed_m3=0.01)
    run(session, operator, 1800)
    stats = session.stats()
    assert session.ended and operator.phase == "done"
    assert stats[metrics.SEQUENCE_ERRORS.name] == 0 and stats[metrics.PROCEDURE_CYCLES.name] == 1
    assert stats[metrics.SPRAYED_M3.name] >= 0.01
    assert stats[metrics.PUMP_MEAN_M3H.name] == pytest.approx(WORKING["pump_m3h"])
    assert stats[metrics.ACCELERATOR_MEAN_PCT.name] == pytest.approx(WORKING["accelerator_pct"])
    assert session.settings.accelerator_pct == 0 and session.settings.air_pressure_bar < AIR_ON_BAR


def test_the_careless_sequence_sprays_as_found_and_stops_the_air_first():
    session = machine_session()
    run(session, SequencedOperator(SprayAhead(), WORKING, until_sprayed_m3=0.01, careless=True), 1800)
    stats = session.stats()
    assert stats[metrics.SEQUENCE_ERRORS.name] >= 2 and stats[metrics.PROCEDURE_CYCLES.name] == 0
    assert stats[metrics.PUMP_MEAN_M3H.name] == pytest.approx(10.0)


def test_washing_turns_the_spray_into_water():
    env = small_tunnel()
    scenario = scenario_on(env, time_limit_s=5, step_hz=30)
    washer = Session(scenario, 0, environment=env)
    run(washer, WaterOperator(SprayAhead()), 150)
    assert washer.stats()[metrics.SPRAYED_M3.name] == 0.0
    assert washer.washing.washed.any()
    careless = Session(scenario, 0, environment=env)
    run(careless, WaterOperator(SprayAhead(), careless=True), 150)
    assert careless.stats()[metrics.SPRAYED_M3.name] > 0 and not careless.washing.washed.any()


def test_the_balloon_pilot_pops_the_targets_and_the_careless_one_stops_short():
    env = small_tunnel()
    probe = Session(scenario_on(env), 0, environment=env)
    home, _ = probe.robot.nozzle_pose(oscillation=False)
    targets = [{"position": (home + offset).tolist()} for offset in
               (np.array([-0.8, 0.0, 0.4]), np.array([0.0, 0.5, 1.0]), np.array([0.8, 0.0, 0.4]))]
    scenario = scenario_on(env, targets=targets, time_limit_s=60, step_hz=30,
                           ending_conditions=[{"metric": "balloons_hit", "op": ">=", "value": 3}])
    skilled = Session(scenario, 0, environment=env)
    run(skilled, BalloonPilot(), 1800)
    assert skilled.targets_popped.all() and skilled.stats()[metrics.COLLISIONS.name] == 0
    careless = Session(scenario, 0, environment=env)
    pilot = BalloonPilot(careless=True)
    run(careless, pilot, 1800)
    assert pilot.done and not careless.targets_popped.any()
