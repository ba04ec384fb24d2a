"""Grade overrides: only on an attempt that finished with its station's statistics, with a reason,
never making a rejected attempt a pass, and listed where instructors look."""

from __future__ import annotations

import pytest
from django.core.exceptions import ValidationError
from django.urls import reverse

from assignments import services
from assignments.forms import GradeOverrideForm
from assignments.models import AttemptStatus, GradeOverride, Result
from assignments.selectors import counted_results
from lms.courses.selectors import course_progress
from tests.lms.factories import POOR_STATS, finished_attempt

pytestmark = pytest.mark.django_db


def _rejected(world):
    attempt = finished_attempt(world.a.student, world.a.assignment, POOR_STATS, verified=False)
    services.attempt_verification_record(attempt=attempt, verified=False, note="replay diverged at 41 s")
    attempt.refresh_from_db()
    return attempt


def test_a_rejected_attempt_is_never_made_a_pass(client, world):
    attempt = _rejected(world)
    with pytest.raises(ValidationError, match="rejected"):
        services.result_override(result=attempt.result, by=world.a.instructor, passed=True, reason="looked fine")
    client.force_login(world.a.instructor)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert "This attempt could not be verified and does not count" in page and 'value="1"' not in page
    assert "A rejected attempt cannot be made a pass." in page
    response = client.post(reverse("assignments:attempt_override", args=[attempt.pk]),
                           {"passed": "1", "reason": "looked fine"}, follow=True)
    assert "The grade was not changed" in response.content.decode()
    attempt.result.refresh_from_db()
    assert not attempt.result.final_passed and not GradeOverride.objects.filter(result=attempt.result).exists()
    assert course_progress(world.a.course, world.a.student).items[0].passes == 1   # only the verified one

    # Lowering its score, not passed, is allowed, and it still does not count.
    services.result_override(result=attempt.result, by=world.a.instructor, passed=False, score=0,
                             reason="replay diverged; recorded as zero")
    assert not counted_results().filter(pk=attempt.result.pk).exists()


def test_an_override_counts_only_once_the_attempt_is_verified_and_never_when_rejected(world):
    attempt = finished_attempt(world.a.student, world.a.assignment, POOR_STATS, verified=False)
    services.result_override(result=attempt.result, by=world.a.instructor, passed=True, reason="seen it live")
    assert not counted_results().filter(pk=attempt.result.pk).exists()  # awaiting the replay check
    services.attempt_verification_record(attempt=attempt, verified=True)
    assert counted_results().filter(pk=attempt.result.pk, final_passed=True).exists()
    other = finished_attempt(world.a.student, world.a.assignment, POOR_STATS, verified=False)
    services.result_override(result=other.result, by=world.a.instructor, passed=True, reason="seen it live")
    services.attempt_verification_record(attempt=other, verified=False, note="replay diverged")
    assert not counted_results().filter(pk=other.result.pk).exists()


@pytest.mark.parametrize("status", [AttemptStatus.LAUNCHED, AttemptStatus.RUNNING, AttemptStatus.CANCELLED])
def test_an_override_needs_a_finished_attempt(world, status):
    """A result row on an attempt that never finished (written by hand, not by a station) cannot
    be graded into a pass."""
    attempt = services.attempt_launch(student=world.a.student, assignment=world.a.assignment)
    attempt.status = status
    attempt.save(update_fields=["status"])
    result = Result.objects.create(attempt=attempt, stats={"adhesion_ratio": 0.9}, score=0, passed=False,
                                   final_score=0, final_passed=False)
    with pytest.raises(ValidationError, match="only a finished attempt's grade can be changed"):
        services.result_override(result=result, by=world.a.instructor, passed=True, reason="trust me")
    result.refresh_from_db()
    assert not result.final_passed and not result.overrides.exists()
    assert course_progress(world.a.course, world.a.student).items[0].passes == 1


def test_an_override_needs_the_stations_statistics(client, world):
    attempt = finished_attempt(world.a.student, world.a.assignment, POOR_STATS, verified=False)
    Result.objects.filter(pk=attempt.result.pk).update(stats={})
    attempt.result.refresh_from_db()
    with pytest.raises(ValidationError, match="no statistics from its station"):
        services.result_override(result=attempt.result, by=world.a.instructor, passed=True, reason="ok")
    form = GradeOverrideForm({"passed": "1", "reason": "ok"}, result=attempt.result)
    assert not form.is_valid() and "no statistics from its station" in str(form.errors)
    client.force_login(world.a.instructor)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert "Change the grade" not in page


def test_the_override_form_gives_the_services_reasons(world):
    attempt = _rejected(world)
    form = GradeOverrideForm({"passed": "1", "reason": "fine"}, result=attempt.result)
    assert not form.is_valid() and "passed" in form.errors
    form = GradeOverrideForm({"passed": "0", "reason": "  "}, result=attempt.result)
    assert not form.is_valid() and form.errors["reason"] == ["This field is required."]
    assert GradeOverrideForm({"passed": "0", "reason": "zero"}, result=attempt.result).is_valid()


def test_grade_changes_are_listed_for_the_instructor(client, world):
    attempt = finished_attempt(world.a.student, world.a.assignment, POOR_STATS, verified=False)
    services.result_override(result=attempt.result, by=world.a.instructor, passed=True, score=80,
                             reason="nozzle camera froze")
    other = finished_attempt(world.b.student, world.b.assignment, POOR_STATS, verified=False)
    services.result_override(result=other.result, by=world.b.instructor, passed=True, reason="company B's reason")

    client.force_login(world.a.instructor)
    page = client.get(reverse("assignments:results")).content.decode()
    assert "Grade changes" in page and "“nozzle camera froze”" in page
    assert "instructor_a" in page and "0, not passed" in page and "80, passed" in page
    assert "(changed by an instructor)" in page
    assert "company B" not in page and "Stu DentB" not in page

    report = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert "not passed (0) → passed (80). Reason: “nozzle camera froze”" in report and "instructor_a" in report
