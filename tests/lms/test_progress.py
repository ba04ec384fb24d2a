"""Course progress: required assignments need their count of counted (verified or overridden)
passes, the quiz's final test needs the course's score; optional assignments never block
completion."""

from __future__ import annotations

import pytest

from assignments import services
from lms.courses.models import CourseAssignment, Option, QuestionPool
from lms.courses.selectors import course_progress
from lms.courses.services import enrollment_create, quiz_attempt_start, quiz_attempt_submit
from tests.lms.factories import POOR_STATS, assignment, course, finished_attempt, quiz

pytestmark = pytest.mark.django_db


@pytest.fixture
def setup(world):
    organisation = world.a.organisation
    first, second, extra = (assignment(title, organisation) for title in ("First", "Second", "Extra"))
    quiz_ = quiz("Basics", organisation, questions=4, pass_mark=75)
    made = course("Progress course", organisation, [first, second, extra], quiz_, passes=2)
    made.quiz_cooldown_hours = 0  # the tries here follow each other at once
    made.save()
    enrollment_create(course=made, student=world.a.student)
    CourseAssignment.objects.filter(course=made, assignment=extra).update(required=False)
    CourseAssignment.objects.filter(course=made, assignment=second).update(passes_required=1)
    return made, first, second, extra, quiz_, world.a.student


def submit(course_, student, right: int) -> None:
    """A final-test try of ``course_`` with ``right`` questions answered right."""
    attempt = quiz_attempt_start(course=course_, student=student, kind=QuestionPool.FINAL)
    chosen = {entry["question"]: Option.objects.get(question_id=entry["question"], correct=index < right).pk
              for index, entry in enumerate(attempt.paper)}
    quiz_attempt_submit(attempt=attempt, student=student, answers=chosen)


def test_nothing_done(setup):
    made, first, *_ , student = setup
    progress = course_progress(made, student)
    assert (progress.steps_done, progress.steps_total, progress.percent, progress.complete) == (0, 3, 0, False)
    assert progress.next_item.item.assignment == first


def test_progress_step_by_step_to_completion(setup):
    made, first, second, extra, quiz_, student = setup
    finished_attempt(student, first)
    progress = course_progress(made, student)
    assert progress.items[0].passes == 1 and not progress.items[0].done  # needs two passes
    finished_attempt(student, first)
    finished_attempt(student, second)
    progress = course_progress(made, student)
    assert [p.done for p in progress.items] == [True, True, False]
    assert (progress.steps_done, progress.percent, progress.complete) == (2, 66, False)
    submit(made, student, right=2)  # 50 %: not enough
    assert not course_progress(made, student).quiz_passed
    submit(made, student, right=3)  # 75 %: the pass mark
    progress = course_progress(made, student)
    assert progress.quiz_passed and progress.quiz_best_pct == 75.0
    assert progress.complete and progress.percent == 100 and progress.next_item is None


def test_failed_unverified_and_rejected_attempts_do_not_count(setup):
    made, first, second, extra, quiz_, student = setup
    finished_attempt(student, second, POOR_STATS)                  # verified but failed
    finished_attempt(student, second, verified=False)              # passed, awaiting verification
    rejected = finished_attempt(student, second, verified=False)
    services.attempt_verification_record(attempt=rejected, verified=False, note="replay disagrees")
    progress = course_progress(made, student)
    assert progress.items[1].passes == 0 and progress.items[1].attempts == 3
    assert progress.items[1].best_score == 100.0


def test_an_override_counts_and_can_take_a_pass_away(setup, world):
    made, first, second, extra, quiz_, student = setup
    failed = finished_attempt(student, second, POOR_STATS)
    services.result_override(result=failed.result, by=world.a.instructor, passed=True,
                             reason="sensor fault on the station; technique was good")
    assert course_progress(made, student).items[1].done
    passed = finished_attempt(student, first)
    finished_attempt(student, first)
    services.result_override(result=passed.result, by=world.a.instructor, passed=False, score=0,
                             reason="student let a colleague drive")
    assert course_progress(made, student).items[0].passes == 1


def test_the_course_can_demand_more_than_the_quiz_pass_mark(setup):
    made, first, second, extra, quiz_, student = setup
    made.quiz_min_score_pct = 100
    made.save()
    submit(made, student, right=3)
    assert not course_progress(made, student).quiz_passed
    submit(made, student, right=4)
    assert course_progress(made, student).quiz_passed


def test_a_course_of_optional_items_without_a_quiz_is_complete_at_once(world):
    made = course("Optional", world.a.organisation, [assignment("Opt", world.a.organisation)])
    made.items.update(required=False)
    progress = course_progress(made, world.a.student)
    assert progress.complete and progress.percent == 100 and progress.steps_total == 0


def test_the_roster_shows_each_students_progress(client, world, setup):
    made, first, second, extra, quiz_, student = setup
    finished_attempt(student, first)
    client.force_login(world.a.instructor)
    from django.urls import reverse

    page = client.get(reverse("courses:roster", args=[made.pk])).content.decode()
    assert "Stu DentA" in page and "1/2" in page and "0/1" in page


def test_an_unpublished_assignment_is_listed_but_not_linked(client, world):
    from django.urls import reverse

    from assignments.services import assignment_unpublish

    assignment_unpublish(assignment=world.a.assignment)
    client.force_login(world.a.student)
    page = client.get(reverse("courses:detail", args=[world.a.course.pk])).content.decode()
    assert "Wall A" in page and "(not available yet)" in page
    assert reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk]) not in page
