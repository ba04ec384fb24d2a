"""The built-in course installs complete (14+ assignments, a 20-question quiz at 75 %), again
without changes, and the demo data builds on it with logins that work."""

from __future__ import annotations

import io

import pytest
from django.contrib.auth import get_user_model
from django.core.management import call_command
from django.urls import reverse

from assignments.builtin_course import ASSIGNMENTS, COURSE_TITLE
from assignments.models import AssignmentVersion
from lms.courses.models import Course, Option
from lms.courses.services import builtin_course_install
from lms.demo.management.commands.demo_data import PEOPLE
from simulator.scenario import validate_scenario

pytestmark = pytest.mark.django_db


def test_the_course_installs_complete_and_idempotently():
    course = builtin_course_install()
    assert course.title == COURSE_TITLE and course.published and course.organisation is None
    items = list(course.items.select_related("assignment"))
    assert len(items) >= 14 and len(items) == len(ASSIGNMENTS)
    for item in items:
        assert item.assignment.published and item.required
        assert validate_scenario(item.assignment.versions.get().scenario).rules.requirements
    assert course.quiz.questions.count() == 20 and course.quiz_score_needed == 75
    for question in course.quiz.questions.all():
        assert question.options.count() == 4 and question.options.filter(correct=True).count() == 1
    places = {o.position for o in Option.objects.filter(question__quiz=course.quiz, correct=True)}
    assert len(places) >= 3  # the right answer is not always in the same place

    versions = AssignmentVersion.objects.count()
    questions = set(course.quiz.questions.values_list("pk", flat=True))
    again = builtin_course_install()
    assert again.pk == course.pk and Course.objects.count() == 1
    assert AssignmentVersion.objects.count() == versions
    assert set(again.quiz.questions.values_list("pk", flat=True)) == questions


def test_demo_data_creates_the_company_people_station_and_course(client):
    out = io.StringIO()
    call_command("demo_data", stdout=out)
    call_command("demo_data", stdout=io.StringIO())
    text = out.getvalue()
    for login, password, *_ in PEOPLE:
        assert f"{login} / {password}" in text
    assert "admin / soe-demo-admin" in text and "key (new on every run): soe_" in text
    User = get_user_model()
    assert User.objects.count() == len(PEOPLE) + 1
    student = User.objects.get(username="student1")
    course = Course.objects.get(title=COURSE_TITLE)
    assert course.enrollments.count() == 3

    login, password = PEOPLE[2][:2]
    assert client.login(username=login, password=password)
    page = client.get(reverse("home")).content.decode()
    assert COURSE_TITLE in page and "Next:" in page
    page = client.get(reverse("courses:detail", args=[course.pk])).content.decode()
    assert page.index("Start-up and shutdown") < page.index("Washing the rock") < page.index("Final test")
    assert student.enrollments.count() == 1

    client.logout()
    assert client.login(username="instructor", password="soe-demo-instructor")
    page = client.get(reverse("courses:roster", args=[course.pk])).content.decode()
    assert "Ana Silva" in page and "Chen Li" in page
