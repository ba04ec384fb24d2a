"""The course pages as instructors and company admins see them: an instructor previews a course,
an assignment and the quiz as a student sees them, marked as a preview, with nothing to start or
submit; a company admin's course list shows the courses their people take, with counts."""

from __future__ import annotations

import re

import pytest
from django.urls import reverse

from assignments.models import Attempt
from assignments.services import assignment_unpublish
from lms.courses.models import QuizAttempt
from lms.courses.services import enrollment_create
from tests.lms.factories import assignment, course, finished_attempt, quiz

pytestmark = pytest.mark.django_db

PREVIEW = "<strong>Preview</strong>"


def test_an_instructor_previews_a_course_and_its_assignment_as_a_student_sees_them(client, world):
    client.force_login(world.a.instructor)
    page = client.get(reverse("courses:detail", args=[world.a.course.pk])).content.decode()
    assert PREVIEW in page and "Nothing can be started or submitted" in page
    assert "Course A" in page and "Wall A" in page and "Theory quiz" in page
    assignment_url = reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk])
    assert assignment_url in page

    page = client.get(assignment_url).content.decode()
    assert PREVIEW in page and "Goal" in page and "To pass" in page
    assert "Start on this station</button>" not in page and "<form" not in page.split("<main", 1)[1].replace(
        '<form method="post" action="/logout/"', "")
    assert "A preview cannot start an attempt" in page
    launch = reverse("courses:launch", args=[world.a.course.pk, world.a.assignment.pk])
    assert client.post(launch, {"station": world.a.station.pk}).status_code == 404
    assert Attempt.objects.filter(student=world.a.instructor).count() == 0


def test_an_instructor_previews_the_quiz_without_being_able_to_start_or_submit_it(client, world):
    client.force_login(world.a.instructor)
    url = reverse("courses:quiz", args=[world.a.course.pk])
    page = client.get(url).content.decode()
    main = page.split("<main", 1)[1]
    assert PREVIEW in page and "A paper as a student gets it" in page
    assert len(re.findall(r"Theory A: question \d\?", page)) == 4
    assert main.count('type="radio"') == 8 and main.count("disabled") >= 8
    assert 'name="action"' not in main and "Submit answers" not in main and "Start the final test</button>" not in main
    for data in ({"action": "start"}, {"action": "submit"}):
        assert client.post(url, data).status_code == 403
    assert not QuizAttempt.objects.exists()


def test_a_preview_of_another_organisations_course_is_404_and_the_catalogue_is_open_to_all(client, world):
    client.force_login(world.b.instructor)
    assert client.get(reverse("courses:detail", args=[world.a.course.pk])).status_code == 404
    assert client.get(reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk])).status_code == 404
    shared = assignment("Shared wall", None)
    catalogue = course("Shared course", None, [shared], quiz("Shared theory", None))
    for instructor in (world.a.instructor, world.b.instructor):
        client.force_login(instructor)
        assert PREVIEW in client.get(reverse("courses:detail", args=[catalogue.pk])).content.decode()
        assert PREVIEW in client.get(reverse("courses:quiz", args=[catalogue.pk])).content.decode()
    for outsider in (world.a.admin, world.b.student):
        client.force_login(outsider)
        assert client.get(reverse("courses:detail", args=[catalogue.pk])).status_code == 404


def test_an_unpublished_course_and_assignment_can_be_previewed_and_say_so(client, world):
    world.a.course.published = False
    world.a.course.save()
    assignment_unpublish(assignment=world.a.assignment)
    client.force_login(world.a.instructor)
    page = client.get(reverse("courses:detail", args=[world.a.course.pk])).content.decode()
    assert PREVIEW in page and "once the course is published (it is not yet)" in page
    page = client.get(reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk])).content.decode()
    assert "This assignment is not published" in page
    page = client.get(reverse("courses:list")).content.decode()
    assert "not published" in page and reverse("courses:detail", args=[world.a.course.pk]) in page
    client.force_login(world.a.student)  # the student still cannot open either
    assert client.get(reverse("courses:detail", args=[world.a.course.pk])).status_code == 404


def test_the_enrolled_student_gets_the_real_page_not_a_preview(client, world):
    client.force_login(world.a.student)
    page = client.get(reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk])).content.decode()
    assert PREVIEW not in page and "Start on this station</button>" in page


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
