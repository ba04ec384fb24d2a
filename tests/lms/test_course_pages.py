"""The course pages as company admins see them: a company admin's course list shows the courses
their people take, with counts."""

from __future__ import annotations

import re

import pytest
from django.urls import reverse

from lms.courses.services import enrollment_create
from tests.lms.factories import assignment, course, finished_attempt

pytestmark = pytest.mark.django_db


def test_a_company_admins_course_list_shows_their_peoples_courses_with_counts(client, world):
    client.force_login(world.a.admin)
    page = client.get(reverse("courses:list")).content.decode()
    assert "not enrolled in any course" not in page
    assert "Courses my people take" in page and "Course A" in page and "Course B" not in page
    row = re.search(r"<tr><td>Course A</td><td>(\d+)</td><td>(\d+)</td>", page)
    assert row and row.groups() == ("1", "0")
    assert reverse("courses:roster", args=[world.a.course.pk]) in page

    shared = assignment("Shared wall", None)
    catalogue = course("Shared course", None, [shared])
    for student in (world.a.student, world.b.student):
        enrollment_create(course=catalogue, student=student)
    finished_attempt(world.a.student, shared)
    page = client.get(reverse("courses:list")).content.decode()
    row = re.search(r"<tr><td>Shared course</td><td>(\d+)</td><td>(\d+)</td>", page)
    assert row and row.groups() == ("1", "1")  # their one student, complete; never the other company's


def test_a_company_admin_whose_people_take_nothing_is_told_so(client, world):
    world.a.student.enrollments.all().delete()
    client.force_login(world.a.admin)
    page = client.get(reverse("courses:list")).content.decode()
    assert "None of your organisation's people is enrolled in a course yet" in page
    assert "You are not enrolled" not in page
