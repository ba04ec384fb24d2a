"""Builders shared by the certification tests: a student who completes a course."""

from __future__ import annotations

from lms.courses.models import Option, QuestionPool
from lms.courses.services import quiz_attempt_start, quiz_attempt_submit
from tests.lms.factories import Company


def quiz_submit(course, student, *, right: int | None = None) -> None:
    """A final-test try of ``course``'s quiz by ``student``: every answer right, or ``right`` of them."""
    attempt = quiz_attempt_start(course=course, student=student, kind=QuestionPool.FINAL)
    count = len(attempt.paper) if right is None else right
    answers = {entry["question"]: Option.objects.get(question_id=entry["question"], correct=index < count).pk
               for index, entry in enumerate(attempt.paper)}
    quiz_attempt_submit(attempt=attempt, student=student, answers=answers)


def complete(company: Company) -> None:
    """Make ``company``'s student complete its course: the world gives them a verified pass of
    its one assignment; this passes the quiz's final test."""
    quiz_submit(company.course, company.student)
