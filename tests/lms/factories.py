"""Builders of LMS test data: organisations, people in roles, courses, assignments, attempts.

Everything goes through the services, as the admin and the pages do. :func:`two_companies`
builds the world the permission tests run in: two companies with the same shape, so that every
page can be asked for the other company's objects.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any

from django.contrib.auth import get_user_model
from PIL import Image

from assignments import services as assignment_services
from assignments.models import Assignment, Attempt
from lms.accounts.models import Organisation, Role
from lms.accounts.services import organisation_create, user_create
from lms.courses.models import Course, CourseAssignment, Option, Question, Quiz
from lms.courses.services import enrollment_create
from lms.stations.models import Station
from lms.stations.services import station_presence_set, station_register
from simulator import metrics

PASSWORD = "test-password-1"


def person(username: str, organisation: Organisation, role: Role, **extra: Any):
    return user_create(username=username, organisation=organisation, role=role, password=PASSWORD, **extra)


def assignment(title: str, organisation: Organisation | None, *, publish: bool = True, **fields: Any) -> Assignment:
    """An assignment on the drift: adhesion >= 0.7 and coverage >= 0.9, ending at 2 m³."""
    made = Assignment.objects.create(title=title, organisation=organisation,
                                     goal=f"Spray the wall to 50 mm ({title}).", **fields)
    made.requirements.create(position=1, metric=metrics.ADHESION_RATIO.name, op=">=", value=0.7)
    made.requirements.create(position=2, metric=metrics.COVERAGE_RATIO.name, op=">=", value=0.9)
    made.ending_conditions.create(position=1, metric=metrics.SPRAYED_M3.name, op=">=", value=2.0)
    if publish:
        assignment_services.assignment_publish(assignment=made)
    return made


def quiz(title: str, organisation: Organisation | None, questions: int = 4, pass_mark: int = 75) -> Quiz:
    """A quiz whose correct option is always the first one."""
    made = Quiz.objects.create(title=title, organisation=organisation, pass_mark_pct=pass_mark)
    for number in range(1, questions + 1):
        question = Question.objects.create(quiz=made, position=number, text=f"{title}: question {number}?")
        Option.objects.create(question=question, position=1, text="right", correct=True)
        Option.objects.create(question=question, position=2, text="wrong")
    return made


def course(title: str, organisation: Organisation | None, assignments: list[Assignment],
           quiz_: Quiz | None = None, passes: int = 1) -> Course:
    made = Course.objects.create(title=title, organisation=organisation, quiz=quiz_, published=True,
                                 description=f"{title} description")
    for position, item in enumerate(assignments, 1):
        CourseAssignment.objects.create(course=made, assignment=item, position=position, passes_required=passes)
    return made


def png_bytes(colour: tuple[int, int, int] = (0, 160, 60)) -> bytes:
    buffer = io.BytesIO()
    Image.new("RGB", (8, 4), colour).save(buffer, format="PNG")
    return buffer.getvalue()


GOOD_STATS = {
    metrics.TIME_S.name: 120.0, metrics.SPRAYED_M3.name: 2.0, metrics.ADHESION_RATIO.name: 0.86,
    metrics.COVERAGE_RATIO.name: 0.95, metrics.THICKNESS_MEAN_MM.name: 55.0,
}
POOR_STATS = {**GOOD_STATS, metrics.ADHESION_RATIO.name: 0.55, metrics.COVERAGE_RATIO.name: 0.6}


def finished_attempt(student, assignment_: Assignment, stats: dict[str, float] = GOOD_STATS, *,
                     verified: bool = True, station: Station | None = None) -> Attempt:
    """An attempt launched, finished with ``stats`` (and a thickness map) and verified."""
    attempt = assignment_services.attempt_launch(student=student, assignment=assignment_, station=station, seed=1)
    series = {metrics.TIME_S.name: [0.0, 60.0, 120.0],
              metrics.ADHESION_RATIO.name: [0.0, 0.8, stats[metrics.ADHESION_RATIO.name]]}
    assignment_services.attempt_finish(attempt=attempt, stats=stats, series=series, thickness_map_png=png_bytes())
    if verified:
        assignment_services.attempt_verification_record(attempt=attempt, verified=True)
    attempt.refresh_from_db()
    return attempt


@dataclass
class Company:
    organisation: Organisation
    student: Any
    instructor: Any
    admin: Any
    station: Station
    assignment: Assignment
    quiz: Quiz
    course: Course
    attempt: Attempt


@dataclass
class World:
    a: Company
    b: Company
    superuser: Any
    plain_staff: Any


def company(letter: str) -> Company:
    organisation = organisation_create(name=f"Company {letter.upper()}")
    student = person(f"student_{letter}", organisation, Role.STUDENT, first_name="Stu", last_name=f"Dent{letter.upper()}")
    instructor = person(f"instructor_{letter}", organisation, Role.INSTRUCTOR)
    admin = person(f"admin_{letter}", organisation, Role.COMPANY_ADMIN)
    station, _ = station_register(name=f"Station {letter.upper()}", organisation=organisation)
    station_presence_set(station=station, online=True)  # as if its station program were connected
    made = assignment(f"Wall {letter.upper()}", organisation)
    quiz_ = quiz(f"Theory {letter.upper()}", organisation)
    course_ = course(f"Course {letter.upper()}", organisation, [made], quiz_)
    enrollment_create(course=course_, student=student)
    attempt = finished_attempt(student, made, station=station)
    return Company(organisation, student, instructor, admin, station, made, quiz_, course_, attempt)


def two_companies() -> World:
    User = get_user_model()
    superuser = User.objects.create_superuser("root", "root@example.com", PASSWORD)
    plain_staff = User.objects.create_user("clerk", password=PASSWORD, is_staff=True)
    return World(a=company("a"), b=company("b"), superuser=superuser, plain_staff=plain_staff)
