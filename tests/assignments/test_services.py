"""Attempts and grading: versions freeze the scenario, finishing grades with the version's rules,
bad uploads change nothing, overrides are audited, and the database refuses what makes no sense."""

from __future__ import annotations

import pytest
from django.core.exceptions import ValidationError
from django.db import IntegrityError, transaction

from assignments import services
from assignments.models import Attempt, AttemptStatus, GradeOverride, Result
from simulator import metrics
from simulator.scenario import validate_scenario
from tests.lms.factories import GOOD_STATS, POOR_STATS, finished_attempt, png_bytes

pytestmark = pytest.mark.django_db


def test_a_version_freezes_the_scenario_an_attempt_ran(world):
    made = world.a.assignment
    old = world.a.attempt.version
    assert validate_scenario(old.scenario).rules.requirements[0].value == 0.7
    assert services.assignment_version_freeze(assignment=made) == old  # unchanged: same version
    made.requirements.filter(metric=metrics.ADHESION_RATIO.name).update(value=0.9)
    new = services.assignment_version_freeze(assignment=made)
    assert new.number == old.number + 1 and new.digest != old.digest
    world.a.attempt.refresh_from_db()
    assert world.a.attempt.version == old
    assert world.a.attempt.version.to_scenario().rules.requirements[0].value == 0.7
    attempt = services.attempt_launch(student=world.a.student, assignment=made)
    assert attempt.version == new and attempt.status == AttemptStatus.LAUNCHED


def test_finishing_grades_with_the_versions_rules(world):
    attempt = services.attempt_launch(student=world.a.student, assignment=world.a.assignment, seed=3)
    services.attempt_start(attempt=attempt)
    result = services.attempt_finish(attempt=attempt, stats=POOR_STATS, thickness_map_png=png_bytes())
    assert not result.passed and result.score == 0.0 and not result.final_passed
    assert [o["state"] for o in result.outcomes] == ["failed", "failed"]
    assert "sprayed_m3 >= 2 reached" in result.reason
    assert result.thickness_map.read().startswith(b"\x89PNG")
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.FINISHED and attempt.finished_at is not None
    with pytest.raises(ValidationError, match="cannot finish again"):
        services.attempt_finish(attempt=attempt, stats=GOOD_STATS)


def test_an_attempt_stopped_early_is_graded_as_final(world):
    attempt = services.attempt_launch(student=world.a.student, assignment=world.a.assignment)
    stats = {**GOOD_STATS, metrics.SPRAYED_M3.name: 0.5}  # no ending condition reached
    result = services.attempt_finish(attempt=attempt, stats=stats, stopped="ended by the operator")
    assert result.passed and result.reason == "ended by the operator"


@pytest.mark.parametrize(("stats", "series", "png", "message"), [
    ({"nonsense_metric": 1.0}, None, None, "Unknown statistic"),
    ({metrics.ADHESION_RATIO.name: float("nan")}, None, None, "finite number"),
    ({metrics.ADHESION_RATIO.name: "high"}, None, None, "finite number"),
    ([1, 2], None, None, "must be an object"),
    (GOOD_STATS, {"adhesion_ratio": [1.0]}, None, "'time_s' list"),
    (GOOD_STATS, {"time_s": [0.0, 1.0], "adhesion_ratio": [1.0]}, None, "must be 2 finite numbers"),
    (GOOD_STATS, None, b"GIF89a....", "must be a PNG"),
])
def test_a_malformed_upload_changes_nothing(world, stats, series, png, message):
    attempt = services.attempt_launch(student=world.a.student, assignment=world.a.assignment)
    with pytest.raises(ValidationError, match=message):
        services.attempt_finish(attempt=attempt, stats=stats, series=series, thickness_map_png=png)
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.LAUNCHED and not Result.objects.filter(attempt=attempt).exists()


def test_an_unpublished_assignment_cannot_be_launched(world):
    services.assignment_unpublish(assignment=world.a.assignment)
    with pytest.raises(ValidationError, match="not published"):
        services.attempt_launch(student=world.a.student, assignment=world.a.assignment)


def test_a_launch_on_another_companys_station_is_refused(world):
    with pytest.raises(ValidationError, match="another organisation"):
        services.attempt_launch(student=world.a.student, assignment=world.a.assignment, station=world.b.station)


def test_an_override_keeps_who_when_why_and_what_it_replaced(world):
    result = finished_attempt(world.a.student, world.a.assignment, POOR_STATS).result
    with pytest.raises(ValidationError, match="reason"):
        services.result_override(result=result, by=world.a.instructor, passed=True, reason="   ")
    first = services.result_override(result=result, by=world.a.instructor, passed=True, score=80,
                                     reason="nozzle camera froze")
    second = services.result_override(result=result, by=world.superuser, passed=False, reason="on review, no")
    result.refresh_from_db()
    assert (result.passed, result.score) == (False, 0.0)             # the automatic grade stays
    assert (result.final_passed, result.final_score) == (False, 80.0)
    assert (first.previous_passed, first.previous_score, first.passed, first.score) == (False, 0.0, True, 80.0)
    assert (second.previous_passed, second.previous_score, second.by) == (True, 80.0, world.superuser)
    assert list(result.overrides.all()) == [second, first]
    assert first.at <= second.at


def test_the_database_refuses_what_makes_no_sense(world):
    result = world.a.attempt.result
    cases = [
        lambda: GradeOverride.objects.create(result=result, by=world.a.instructor, reason="", passed=True,
                                             score=1, previous_passed=False, previous_score=0),
        lambda: Result.objects.filter(pk=result.pk).update(final_score=101),
        lambda: Attempt.objects.filter(pk=world.a.attempt.pk).update(status="exploded"),
        lambda: world.a.assignment.requirements.create(metric=metrics.ADHESION_RATIO.name, op="~", value=1),
        lambda: world.a.assignment.requirements.create(metric=metrics.ADHESION_RATIO.name, op=">=", value=1, weight=0),
        lambda: type(world.a.assignment).objects.filter(pk=world.a.assignment.pk).update(target_thickness_mm=0),
        lambda: type(world.a.assignment).objects.filter(pk=world.a.assignment.pk).update(good_distance_max_m=0.5),
        lambda: world.a.attempt.version.__class__.objects.create(
            assignment=world.a.assignment, number=world.a.attempt.version.number, scenario={}, digest="x"),
    ]
    for case in cases:
        with pytest.raises(IntegrityError), transaction.atomic():
            case()


def test_duplicate_copies_scenario_and_rules_unpublished(world):
    copy = services.assignment_duplicate(assignment=world.a.assignment, organisation=world.a.organisation,
                                         by=world.a.instructor)
    assert copy.title == "Wall A (copy)" and not copy.published and copy.created_by == world.a.instructor
    original = validate_scenario(world.a.attempt.version.scenario)
    services.assignment_publish(assignment=copy)
    duplicate = copy.versions.get().to_scenario()
    assert duplicate.rules == original.rules and duplicate.environment == original.environment
