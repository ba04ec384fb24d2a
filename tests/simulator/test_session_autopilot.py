"""The rules of "adhesion ratio >= 0.85, coverage >= 0.9 at 50 mm, end at 2 m³": the autopilot
passes them, the sloppy operator fails them."""

import pytest

from simulator import metrics, operators
from simulator.scenario import load_scenario
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on, small_tunnel


def _adhesion_and_coverage():
    """The shipped scenario's rules, on a 1 m stretch of the small tunnel's left wall (so a
    test run stays short) and with a five-minute limit."""
    shipped = load_scenario("adhesion_coverage").to_dict()
    assert [(r["metric"], r["op"], r["value"]) for r in shipped["requirements"]] == [
        ("adhesion_ratio", ">=", 0.85), ("coverage_ratio", ">=", 0.9)]
    assert shipped["target_thickness_mm"] == 50
    assert [(c["metric"], c["op"], c["value"]) for c in shipped["ending_conditions"]] == [
        ("sprayed_m3", ">=", 2)]
    fields = {key: shipped[key] for key in ("concrete", "target_thickness_mm", "requirements",
                                            "ending_conditions")}
    return scenario_on(small_tunnel(), assessed_region="left_wall&chainage:15-16", time_limit_s=300,
                       **fields)


def _run(sloppy: bool) -> Session:
    session = Session(_adhesion_and_coverage(), seed=0, environment=small_tunnel())
    operators.drive(session, operators.create("sloppy" if sloppy else "autopilot"))
    return session


@pytest.mark.slow
def test_the_autopilot_passes():
    session = _run(sloppy=False)
    evaluation = session.evaluation
    assert evaluation.passed and evaluation.score == 100
    assert "ended by the operator" in evaluation.reason  # it finished the wall and pressed end
    stats = session.stats()
    assert stats[metrics.ADHESION_RATIO.name] >= 0.85
    assert stats[metrics.COVERAGE_RATIO.name] >= 0.9
    assert stats[metrics.GOOD_POSE_RATIO.name] > 0.8
    assert stats[metrics.BOTTOM_UP_SCORE.name] > 0.5
    assert stats[metrics.COLLISIONS.name] == 0


@pytest.mark.slow
def test_the_sloppy_operator_fails():
    session = _run(sloppy=True)
    evaluation = session.evaluation
    assert evaluation.ended and not evaluation.passed
    adhesion = evaluation.requirements[0]
    assert adhesion.requirement.metric == metrics.ADHESION_RATIO.name
    assert adhesion.state.value == "failed" and adhesion.value < 0.85
    stats = session.stats()
    assert stats[metrics.GOOD_POSE_RATIO.name] < 0.5  # too far and off perpendicular
    assert stats[metrics.BOTTOM_UP_SCORE.name] < 0  # it sprayed from the top down
