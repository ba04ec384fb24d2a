"""The operator registry and protocol: every operator made by name drives a session through
``reset`` and ``controls``; a bad name or script is a clear error; ``drive`` says why it stopped."""

from __future__ import annotations

import json

import pytest

from simulator import operators
from simulator.controls.state import ControlState
from simulator.operators import Operator, OperatorError
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on, small_tunnel


class Still:
    """Holds every control at rest."""

    def reset(self, session) -> None:
        """Nothing to plan."""

    def controls(self, session) -> ControlState:
        return ControlState()


def _session(**fields) -> Session:
    env = small_tunnel()
    return Session(scenario_on(env, step_hz=30, **fields), 0, environment=env)


def _script(tmp_path, steps) -> str:
    path = tmp_path / "script.json"
    path.write_text(json.dumps({"steps": steps}))
    return str(path)


@pytest.mark.parametrize("name", sorted(operators.REGISTRY))
def test_every_registered_operator_is_made_by_name_and_follows_the_protocol(name, tmp_path):
    options = {"script": {"path": _script(tmp_path, [{"for_s": 1, "buttons": ["spray"]}])},
               "washing": {"inner": Still()},
               "procedure": {"inner": Still(), "working": {"pump_m3h": 12.0}}}.get(name, {})
    operator = operators.create(name, **options)
    assert isinstance(operator, Operator)
    session = _session()
    operator.reset(session)
    controls = operator.controls(session)
    assert controls is None or isinstance(controls, ControlState)


def test_a_spec_names_an_operator_a_command_line_may_use(tmp_path):
    assert isinstance(operators.from_spec("autopilot"), Operator)
    assert isinstance(operators.from_spec(f"script:{_script(tmp_path, [{'for_s': 1}])}"), Operator)
    for spec in ("pilot", "washing", "balloons", "script", "autopilot:extra", ""):
        with pytest.raises(OperatorError, match="unknown operator"):
            operators.from_spec(spec)
    with pytest.raises(OperatorError, match="the operators are"):
        operators.create("pilot")


@pytest.mark.parametrize("steps, message", [
    ([{"for_s": 1, "axes": {"boom_swing": 0.5}}], "boom_swing"),
    ([{"for_s": 0}], "for_s: must be a positive number"),
    ([{"for_s": 1, "wait": True}], "expected an object with for_s, axes, buttons"),
    ([], "at least one step"),
])
def test_a_bad_script_names_what_is_wrong(tmp_path, steps, message):
    with pytest.raises(OperatorError, match=message):
        operators.create("script", path=_script(tmp_path, steps))


def test_a_script_holds_each_step_for_its_time_then_the_session_stops(tmp_path):
    operator = operators.create("script", path=_script(tmp_path, [
        {"for_s": 0.5, "axes": {"boom_lift": 0.4}}, {"for_s": 1.0, "buttons": ["spray"]}]))
    session = _session()
    seen = []
    evaluation = operators.drive(session, operator, each_step=lambda result: seen.append(result.step))
    assert session.steps == 45 and seen == list(range(1, 46))  # 0.5 s + 1 s at 30 Hz
    assert evaluation.reason == operators.OPERATOR_FINISHED and session.ended
    assert session.stats()["spray_time_s"] == pytest.approx(1.0)


def test_drive_stops_a_session_at_its_step_limit_with_the_reason_given():
    session = _session()
    evaluation = operators.drive(session, Still(), max_steps=10, limit_reason="enough")
    assert session.steps == 10 and session.ended and evaluation.reason == "enough"

