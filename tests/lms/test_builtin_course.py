"""The built-in course installs complete (14+ assignments; a quiz whose final test draws 15 of 20
questions at 75 % and whose practice test draws 10 of 14 others, every question with a topic),
again without changes; its quiz works as a student takes it; and the demo data builds on it with
logins that work."""

from __future__ import annotations

import io

import pytest
from django.contrib.auth import get_user_model
from django.core.management import call_command
from django.urls import reverse

from assignments.builtin_course import ASSIGNMENTS, COURSE_TITLE
from assignments.models import AssignmentVersion
from lms.courses.models import Course, Option, QuestionPool, QuizAttempt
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
    quiz = course.quiz
    assert quiz.questions.filter(pool=QuestionPool.FINAL).count() == 20 and course.quiz_score_needed == 75
    assert quiz.questions.filter(pool=QuestionPool.PRACTICE).count() == 14
    assert (quiz.final_question_count, quiz.practice_question_count) == (15, 10)
    assert (course.quiz_max_tries, course.quiz_cooldown_hours) == (3, 24)
    for question in quiz.questions.all():
        assert question.options.count() == 4 and question.options.filter(correct=True).count() == 1
        assert question.topic and question.topic != "General"
    final_topics = set(quiz.questions.filter(pool=QuestionPool.FINAL).values_list("topic", flat=True))
    assert len(final_topics) >= 6
    assert set(quiz.questions.filter(pool=QuestionPool.PRACTICE).values_list("topic", flat=True)) == final_topics
    assert not (set(quiz.questions.filter(pool=QuestionPool.FINAL).values_list("text", flat=True))
                & set(quiz.questions.filter(pool=QuestionPool.PRACTICE).values_list("text", flat=True)))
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
    assert "3 of 3 tries left" in page and "Practise" in page
    assert student.enrollments.count() == 1

    # The student takes the built-in final test: 15 questions, every topic asked, all right.
    url = reverse("courses:quiz", args=[course.pk])
    assert client.post(url, {"action": "start"}).status_code == 302
    attempt = QuizAttempt.objects.get(student=student)
    questions = course.quiz.questions.in_bulk([entry["question"] for entry in attempt.paper])
    assert len(attempt.paper) == 15 and all(q.pool == QuestionPool.FINAL for q in questions.values())
    assert {q.topic for q in questions.values()} == set(
        course.quiz.questions.filter(pool=QuestionPool.FINAL).values_list("topic", flat=True))
    right = {f"question_{entry['question']}": Option.objects.get(question_id=entry["question"], correct=True).pk
             for entry in attempt.paper}
    page = client.post(url, {"action": "submit", "paper": attempt.pk, **right}, follow=True).content.decode()
    assert "Your last score: 100 %" in page and "passed" in page
    assert course.quiz.questions.count() == 34  # installing again later keeps the bank
    call_command("demo_data", stdout=io.StringIO())
    assert QuizAttempt.objects.get(student=student).passed

    client.logout()
    assert client.login(username="instructor", password="soe-demo-instructor")
    page = client.get(reverse("courses:roster", args=[course.pk])).content.decode()
    assert "Ana Silva" in page and "Chen Li" in page
