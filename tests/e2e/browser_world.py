"""The world of the browser test, built in the live server's own database.

Run as ``python -m tests.e2e.browser_world OUT STORE`` with the server's settings in the
environment: migrates, saves a short tunnel into the environment store STORE, writes the
station's key into OUT/station.key and prints the world as one JSON line. One company with a
student, an instructor, a company admin and a station; a course of one assignment (a few seconds
at the wall, one requirement) and a one-question theory quiz, so that one verified pass after the
quiz completes it.
"""

from __future__ import annotations

import json
import secrets
import sys
from pathlib import Path

# How long the attempt runs at the station (s): long enough for several live frames, short
# enough for a quick test. The autopilot travels the 0.5 m the requirement asks well within it.
TIME_LIMIT_S = 15.0
PATH_LENGTH_NEEDED_M = 0.5


def build(out: Path, store: Path) -> dict:
    import django

    django.setup()
    from django.core.management import call_command

    call_command("migrate", verbosity=0)

    from assignments.models import Assignment
    from assignments.services import assignment_publish
    from lms.accounts.models import Role
    from lms.accounts.services import organisation_create, user_create
    from lms.courses.models import Course, CourseAssignment, Option, Question, QuestionPool, Quiz
    from lms.courses.services import enrollment_create
    from lms.stations.services import station_register
    from simulator import metrics
    from simulator.environment.mesh import Environment
    from simulator.environment.procedural import horseshoe_tunnel

    env = Environment.from_surface(horseshoe_tunnel(length=20.0, spacing=0.15, seed=3))
    store.mkdir(parents=True, exist_ok=True)
    env.save(store / f"{env.content_hash}.npz")

    company = organisation_create(name="Nordtunnel AB")
    people, users = {}, {}
    for key, username, role, first, last in (
            ("student", "sara", Role.STUDENT, "Sara", "Lind"),
            ("instructor", "ingrid", Role.INSTRUCTOR, "Ingrid", "Berg"),
            ("company_admin", "karl", Role.COMPANY_ADMIN, "Karl", "Ek")):
        password = "e2e-" + secrets.token_urlsafe(12)
        users[key] = user_create(username=username, organisation=company, role=role, password=password,
                                 first_name=first, last_name=last)
        people[key] = {"username": username, "password": password, "name": f"{first} {last}"}

    station, key = station_register(name="Bay 1", organisation=company)
    (out / "station.key").write_text(key + "\n")

    assignment = Assignment.objects.create(
        title="Short wall", organisation=company, goal="Spray the wall for a few seconds.",
        environment=env.content_hash, time_limit_s=TIME_LIMIT_S)
    assignment.requirements.create(position=1, metric=metrics.PATH_LENGTH_M.name, op=">=",
                                   value=PATH_LENGTH_NEEDED_M)
    assignment_publish(assignment=assignment)

    quiz = Quiz.objects.create(title="Nozzle basics", organisation=company, pass_mark_pct=100)
    question = Question.objects.create(quiz=quiz, position=1, pool=QuestionPool.FINAL, topic="Distance",
                                       text="How far from the rock should the nozzle be?")
    Option.objects.create(question=question, position=1, text="Four to five metres")
    Option.objects.create(question=question, position=2, text="One to two metres", correct=True)

    course = Course.objects.create(title="Wall basics", organisation=company, quiz=quiz, published=True)
    CourseAssignment.objects.create(course=course, assignment=assignment, position=1, passes_required=1)
    enrollment_create(course=course, student=users["student"])
    return {"people": people, "station": {"id": station.pk, "name": station.name},
            "course": {"id": course.pk, "title": course.title},
            "assignment": {"id": assignment.pk, "title": assignment.title, "requirement_id":
                           assignment.requirements.get().pk},
            "quiz": {"right_answer": "One to two metres"}, "organisation": company.name}


if __name__ == "__main__":
    print(json.dumps(build(Path(sys.argv[1]), Path(sys.argv[2]))))
