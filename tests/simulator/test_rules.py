"""Rule evaluation: requirement states, early failure, ending conditions, score."""

import pytest

from simulator import metrics
from simulator.rules import (
    EndingCondition,
    Requirement,
    RequirementState,
    RuleError,
    Rules,
    evaluate,
)

MET, NOT_YET, FAILED = RequirementState.MET, RequirementState.NOT_YET, RequirementState.FAILED
ADHESION = metrics.ADHESION_RATIO.name
COVERAGE = metrics.COVERAGE_RATIO.name
COLLISIONS = metrics.COLLISIONS.name
TIME = metrics.TIME_S.name
SPRAYED = metrics.SPRAYED_M3.name
BALLOONS = metrics.BALLOONS_HIT.name
THICK_MAX = metrics.THICKNESS_MAX_MM.name


# (requirement, stats, state while running, state once ended)
STATE_TABLE = [
    # a ratio can move either way: below the bar is "not yet" until the end
    (Requirement(ADHESION, ">=", 0.7), {ADHESION: 0.72}, MET, MET),
    (Requirement(ADHESION, ">=", 0.7), {ADHESION: 0.65}, NOT_YET, FAILED),
    (Requirement(ADHESION, "<=", 0.7), {ADHESION: 0.75}, NOT_YET, FAILED),
    # a count only grows: past an upper bound it has failed for good
    (Requirement(COLLISIONS, "<=", 0), {COLLISIONS: 0}, MET, MET),
    (Requirement(COLLISIONS, "<=", 0), {COLLISIONS: 1}, FAILED, FAILED),
    (Requirement(COLLISIONS, "<", 3), {COLLISIONS: 3}, FAILED, FAILED),
    (Requirement(BALLOONS, "==", 5), {BALLOONS: 4}, NOT_YET, FAILED),
    (Requirement(BALLOONS, "==", 5), {BALLOONS: 6}, FAILED, FAILED),
    (Requirement(BALLOONS, ">=", 5), {BALLOONS: 2}, NOT_YET, FAILED),
    (Requirement(TIME, "<=", 300), {TIME: 300.5}, FAILED, FAILED),
    # the thickest spot can come down when a patch falls off: never failed early
    (Requirement(THICK_MAX, "<=", 150), {THICK_MAX: 160}, NOT_YET, FAILED),
    # a per-region requirement reads the qualified key, not the bare one
    (Requirement(COVERAGE, ">=", 0.9, region="crown"), {COVERAGE: 0.95, f"{COVERAGE}@crown": 0.5},
     NOT_YET, FAILED),
    (Requirement(COVERAGE, ">=", 0.9, region="crown"), {COVERAGE: 0.5, f"{COVERAGE}@crown": 0.95},
     MET, MET),
    # a metric not computed yet is "not yet", and failed at the end
    (Requirement(ADHESION, ">=", 0.7), {}, NOT_YET, FAILED),
]


@pytest.mark.parametrize(("requirement", "stats", "running", "final"), STATE_TABLE)
def test_requirement_state(requirement, stats, running, final):
    assert requirement.state(stats.get(requirement.key), ended=False) is running
    assert requirement.state(stats.get(requirement.key), ended=True) is final


# (ending conditions, stats, stopped, terminated, truncated)
ENDING_TABLE = [
    # nothing reached, nothing broken: the attempt goes on
    ((EndingCondition(SPRAYED, ">=", 2.0),), {SPRAYED: 1.0, COLLISIONS: 0}, None, False, False),
    # an ending condition reached truncates
    ((EndingCondition(SPRAYED, ">=", 2.0),), {SPRAYED: 2.0, COLLISIONS: 0}, None, False, True),
    ((EndingCondition(TIME, ">=", 600),), {TIME: 600.0, SPRAYED: 0.1, COLLISIONS: 0}, None, False, True),
    # a requirement failing for good terminates, even with no ending condition reached
    ((EndingCondition(SPRAYED, ">=", 2.0),), {SPRAYED: 0.5, COLLISIONS: 1}, None, True, False),
    # both at once: kept apart, both true
    ((EndingCondition(SPRAYED, ">=", 2.0),), {SPRAYED: 2.5, COLLISIONS: 2}, None, True, True),
    # stopped from outside is truncated
    ((), {SPRAYED: 0.5, COLLISIONS: 0}, "ended by the operator", False, True),
]


@pytest.mark.parametrize(("conditions", "stats", "stopped", "terminated", "truncated"), ENDING_TABLE)
def test_terminated_and_truncated_kept_apart(conditions, stats, stopped, terminated, truncated):
    evaluation = evaluate(stats, [Requirement(COLLISIONS, "<=", 0)], conditions, stopped=stopped)
    assert evaluation.terminated is terminated
    assert evaluation.truncated is truncated
    assert evaluation.ended is (terminated or truncated)
    assert bool(evaluation.reason) is evaluation.ended


def test_early_failure_ends_the_attempt_and_says_why():
    rules = Rules(
        (Requirement(ADHESION, ">=", 0.7), Requirement(COLLISIONS, "<=", 0)),
        (EndingCondition(SPRAYED, ">=", 2.0),),
    )
    evaluation = rules.evaluate({ADHESION: 0.8, COLLISIONS: 1, SPRAYED: 0.3})
    assert evaluation.terminated and not evaluation.truncated
    assert "collisions <= 0" in evaluation.reason
    assert [r.state for r in evaluation.requirements] == [MET, FAILED]
    assert not evaluation.passed
    assert evaluation.score == pytest.approx(50.0)


def test_unmet_requirements_fail_when_an_ending_condition_is_reached():
    rules = Rules(
        (Requirement(ADHESION, ">=", 0.7), Requirement(COVERAGE, ">=", 0.9)),
        (EndingCondition(SPRAYED, ">=", 2.0),),
    )
    running = rules.evaluate({ADHESION: 0.75, COVERAGE: 0.5, SPRAYED: 1.9})
    assert not running.ended
    assert [r.state for r in running.requirements] == [MET, NOT_YET]
    final = rules.evaluate({ADHESION: 0.75, COVERAGE: 0.5, SPRAYED: 2.0})
    assert final.truncated and not final.terminated
    assert [r.state for r in final.requirements] == [MET, FAILED]
    assert "sprayed_m3 >= 2 reached" in final.reason


# (requirements with weights, stats, score)
SCORE_TABLE = [
    (((ADHESION, 0.7, 1), (COVERAGE, 0.9, 1)), {ADHESION: 0.8, COVERAGE: 0.95}, 100.0),
    (((ADHESION, 0.7, 1), (COVERAGE, 0.9, 1)), {ADHESION: 0.8, COVERAGE: 0.5}, 50.0),
    (((ADHESION, 0.7, 1), (COVERAGE, 0.9, 3)), {ADHESION: 0.8, COVERAGE: 0.5}, 25.0),
    (((ADHESION, 0.7, 1), (COVERAGE, 0.9, 3)), {ADHESION: 0.5, COVERAGE: 0.95}, 75.0),
    (((ADHESION, 0.7, 2),), {ADHESION: 0.1}, 0.0),
]


@pytest.mark.parametrize(("spec", "stats", "score"), SCORE_TABLE)
def test_score_is_the_weighted_share_met(spec, stats, score):
    requirements = [Requirement(name, ">=", value, weight=weight) for name, value, weight in spec]
    evaluation = evaluate(stats, requirements, stopped="ended by the operator")
    assert evaluation.score == pytest.approx(score)
    assert evaluation.passed is (score == 100.0)


# (keyword arguments, the field the error names)
BAD_RULES = [
    ({"metric": "adhesion", "op": ">=", "value": 0.7}, "metric"),
    ({"metric": ADHESION, "op": "=>", "value": 0.7}, "op"),
    ({"metric": ADHESION, "op": ">=", "value": 1.5}, "value"),
    ({"metric": ADHESION, "op": ">=", "value": "0.7"}, "value"),
    ({"metric": COLLISIONS, "op": "<=", "value": 0.5}, "value"),
    ({"metric": COLLISIONS, "op": "<", "value": 0}, "value"),
    ({"metric": ADHESION, "op": ">=", "value": 0.7, "region": "crown"}, "region"),
    ({"metric": ADHESION, "op": ">=", "value": 0.7, "weight": 0}, "weight"),
    ({"metric": ADHESION, "op": ">=", "value": 0.7, "colour": "red"}, "colour"),
    ({"op": ">=", "value": 0.7}, "metric"),
]


@pytest.mark.parametrize(("doc", "field"), BAD_RULES)
def test_bad_requirement_names_the_field(doc, field):
    with pytest.raises(RuleError) as caught:
        Requirement.from_dict(doc)
    assert caught.value.field == field


def test_round_trip_through_dicts():
    requirement = Requirement(COVERAGE, ">=", 0.9, region="left_wall", weight=2)
    assert Requirement.from_dict(requirement.to_dict()) == requirement
    condition = EndingCondition(SPRAYED, ">=", 2.0)
    assert EndingCondition.from_dict(condition.to_dict()) == condition
    assert Rules((requirement,), (condition,)).keys() == (f"{COVERAGE}@left_wall", SPRAYED)
