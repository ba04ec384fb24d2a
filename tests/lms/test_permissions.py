"""Every page, admin view and endpoint refuses the wrong role (403, or the login page for the
anonymous and for non-staff in the admin) and the wrong organisation (404: another company's
object looks exactly like one that does not exist). One table, one row per page and actor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import pytest
from django.urls import reverse

from tests.lms.factories import World

ACTORS = ("anon", "student_a", "student_b", "instructor_a", "instructor_b", "admin_a", "admin_b",
          "plain_staff", "superuser")


@dataclass(frozen=True)
class Case:
    name: str
    url: Callable[[World], str]
    expected: dict[str, int]
    method: str = "get"
    data: Callable[[World], dict] | None = None


def expect(default: int, **overrides: int) -> dict[str, int]:
    """Expected status per actor: ``default`` for everyone logged in, 302 for the anonymous."""
    table = {actor: default for actor in ACTORS}
    table["anon"] = 302
    table.update(overrides)
    return table


ENROLLED_ONLY = expect(404, student_a=200)
# Its instructors (and superusers) see a student's page as a preview, with nothing to submit.
ENROLLED_OR_PREVIEW = expect(404, student_a=200, instructor_a=200, superuser=200)
ADMIN_VIEW = dict(anon=302, student_a=302, student_b=302, admin_a=302, admin_b=302, plain_staff=403)

CASES = [
    # --- student pages
    Case("my courses", lambda w: reverse("courses:list"), expect(200)),
    Case("course page", lambda w: reverse("courses:detail", args=[w.a.course.pk]), ENROLLED_OR_PREVIEW),
    Case("assignment page", lambda w: reverse("courses:assignment", args=[w.a.course.pk, w.a.assignment.pk]),
         ENROLLED_OR_PREVIEW),
    Case("launch", lambda w: reverse("courses:launch", args=[w.a.course.pk, w.a.assignment.pk]),
         expect(404, student_a=302), method="post", data=lambda w: {"station": w.a.station.pk}),
    Case("quiz", lambda w: reverse("courses:quiz", args=[w.a.course.pk]), ENROLLED_OR_PREVIEW),
    Case("practice quiz", lambda w: reverse("courses:quiz_practice", args=[w.a.course.pk]), ENROLLED_OR_PREVIEW),
    Case("quiz start", lambda w: reverse("courses:quiz", args=[w.a.course.pk]),
         expect(404, student_a=302, instructor_a=403, superuser=403), method="post",
         data=lambda w: {"action": "start"}),
    Case("my results", lambda w: reverse("assignments:results"), expect(200)),
    Case("attempt", lambda w: reverse("assignments:attempt_detail", args=[w.a.attempt.pk]),
         expect(404, student_a=200, instructor_a=200, admin_a=200, superuser=200)),
    Case("thickness map", lambda w: reverse("assignments:thickness_map", args=[w.a.attempt.pk]),
         expect(404, student_a=200, instructor_a=200, admin_a=200, superuser=200)),
    # --- instructor and company pages
    Case("roster", lambda w: reverse("courses:roster", args=[w.a.course.pk]),
         expect(403, instructor_a=200, instructor_b=404, admin_a=200, admin_b=404, superuser=200)),
    Case("organisation", lambda w: reverse("courses:organisation"),
         expect(403, admin_a=200, admin_b=200, superuser=200)),
    Case("grade override", lambda w: reverse("assignments:attempt_override", args=[w.a.attempt.pk]),
         expect(404, student_a=403, admin_a=403, instructor_a=302, superuser=302), method="post",
         data=lambda w: {"passed": "0", "reason": "replay showed a boom collision"}),
    Case("change password", lambda w: reverse("accounts:password_change"), expect(200)),
    Case("health", lambda w: reverse("healthz"), {actor: 200 for actor in ACTORS}),
    Case("environment preview", lambda w: reverse("assignments:environment_preview", args=["drift"]),
         expect(403, instructor_a=200, instructor_b=200, superuser=200)),
    # --- the admin
    Case("admin index", lambda w: reverse("admin:index"),
         expect(200, student_a=302, student_b=302, admin_a=302, admin_b=302)),
    Case("admin assignments", lambda w: reverse("admin:assignments_assignment_changelist"), expect(200, **ADMIN_VIEW)),
    Case("admin assignment", lambda w: reverse("admin:assignments_assignment_change", args=[w.a.assignment.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin assignment delete", lambda w: reverse("admin:assignments_assignment_delete", args=[w.a.assignment.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin assignment history", lambda w: reverse("admin:assignments_assignment_history", args=[w.a.assignment.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin assignment add", lambda w: reverse("admin:assignments_assignment_add"), expect(200, **ADMIN_VIEW)),
    Case("admin course", lambda w: reverse("admin:courses_course_change", args=[w.a.course.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin CSV enrolment", lambda w: reverse("admin:courses_course_enrol_csv", args=[w.a.course.pk]),
         expect(200, instructor_b=404, **{**ADMIN_VIEW, "plain_staff": 404})),
    Case("admin enrolments", lambda w: reverse("admin:courses_enrollment_changelist"), expect(200, **ADMIN_VIEW)),
    Case("admin enrolment add", lambda w: reverse("admin:courses_enrollment_add"), expect(200, **ADMIN_VIEW)),
    Case("admin courses", lambda w: reverse("admin:courses_course_changelist"), expect(200, **ADMIN_VIEW)),
    Case("admin course add", lambda w: reverse("admin:courses_course_add"), expect(200, **ADMIN_VIEW)),
    Case("admin quizzes", lambda w: reverse("admin:courses_quiz_changelist"), expect(200, **ADMIN_VIEW)),
    Case("admin stations", lambda w: reverse("admin:stations_station_changelist"), expect(200, **ADMIN_VIEW)),
    Case("admin station add", lambda w: reverse("admin:stations_station_add"), expect(200, **ADMIN_VIEW)),
    Case("admin attempts", lambda w: reverse("admin:assignments_attempt_changelist"), expect(200, **ADMIN_VIEW)),
    Case("admin course delete", lambda w: reverse("admin:courses_course_delete", args=[w.a.course.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin quiz", lambda w: reverse("admin:courses_quiz_change", args=[w.a.quiz.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin question", lambda w: reverse("admin:courses_question_change", args=[w.a.quiz.questions.first().pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin station", lambda w: reverse("admin:stations_station_change", args=[w.a.station.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin attempt", lambda w: reverse("admin:assignments_attempt_change", args=[w.a.attempt.pk]),
         expect(200, instructor_b=404, **ADMIN_VIEW)),
    Case("admin grade changes", lambda w: reverse("admin:assignments_gradeoverride_changelist"),
         expect(200, **ADMIN_VIEW)),
    Case("admin organisations", lambda w: reverse("admin:accounts_organisation_changelist"),
         expect(403, superuser=200, **{k: v for k, v in ADMIN_VIEW.items() if v == 302})),
    Case("admin users", lambda w: reverse("admin:auth_user_changelist"),
         expect(403, superuser=200, **{k: v for k, v in ADMIN_VIEW.items() if v == 302})),
]


def actor_user(world: World, actor: str):
    if actor in ("anon",):
        return None
    if actor in ("plain_staff", "superuser"):
        return getattr(world, actor)
    role, letter = actor.split("_")
    return getattr(getattr(world, letter), role)


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_each_actor_gets_what_their_role_and_organisation_allow(client, world, case):
    statuses = {}
    for actor in ACTORS:
        client.logout()
        user = actor_user(world, actor)
        if user is not None:
            client.force_login(user)
        data = case.data(world) if case.data else None
        response = getattr(client, case.method)(case.url(world), data)
        statuses[actor] = response.status_code
    assert statuses == case.expected


def test_the_anonymous_are_sent_to_the_right_login_page(client, world):
    assert reverse("login") in client.get(reverse("courses:list"))["Location"]
    assert reverse("admin:login") in client.get(reverse("admin:assignments_assignment_changelist"))["Location"]


def test_lists_never_show_another_companys_data(client, world):
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:assignments_assignment_changelist")).content.decode()
    assert "Wall A" in page and "Wall B" not in page
    page = client.get(reverse("admin:assignments_attempt_changelist")).content.decode()
    assert "student_a" in page and "student_b" not in page
    page = client.get(reverse("admin:stations_station_changelist")).content.decode()
    assert "Station A" in page and "Station B" not in page
    page = client.get(reverse("courses:list")).content.decode()
    assert "Course A" in page and "Course B" not in page

    client.force_login(world.a.admin)
    page = client.get(reverse("courses:organisation")).content.decode()
    assert "DentA" in page and "DentB" not in page and "Company B" not in page

    client.force_login(world.a.student)
    page = client.get(reverse("assignments:results")).content.decode()
    assert "Wall A" in page and "Wall B" not in page


def test_a_student_cannot_launch_on_another_companys_station(client, world):
    client.force_login(world.a.student)
    url = reverse("courses:launch", args=[world.a.course.pk, world.a.assignment.pk])
    response = client.post(url, {"station": world.b.station.pk})
    assert response.status_code == 302 and response["Location"].endswith(
        reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk]))
    assert world.a.student.attempts.count() == 1


def test_an_instructor_cannot_attach_another_companys_objects_through_the_admin(client, world):
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:courses_course_change", args=[world.a.course.pk])).content.decode()
    assert "Wall A" in page and "Wall B" not in page and "Theory B" not in page
    response = client.post(reverse("admin:stations_station_add"),
                           {"name": "Sneaky", "organisation": world.b.organisation.pk})
    assert response.status_code == 200  # the form is shown again with the error
    assert not world.b.organisation.stations.filter(name="Sneaky").exists()


def test_a_student_changes_the_initial_password(client, world):
    from tests.lms.factories import PASSWORD

    client.force_login(world.a.student)
    response = client.post(reverse("accounts:password_change"), {
        "old_password": PASSWORD, "new_password1": "a-new-long-passphrase-7", "new_password2": "a-new-long-passphrase-7"})
    assert response.status_code == 302
    world.a.student.refresh_from_db()
    assert world.a.student.check_password("a-new-long-passphrase-7")
    client.logout()
    assert client.get(reverse("accounts:password_change")).status_code == 302


def test_a_shared_course_shows_each_instructor_only_their_own_students(client, world):
    from lms.courses.services import enrollment_create
    from tests.lms.factories import assignment, course, finished_attempt

    shared = assignment("Shared wall", None)
    catalogue = course("Shared course", None, [shared])
    for company in (world.a, world.b):
        enrollment_create(course=catalogue, student=company.student)
    attempt_b = finished_attempt(world.b.student, shared)
    client.force_login(world.a.instructor)
    page = client.get(reverse("courses:roster", args=[catalogue.pk])).content.decode()
    assert "DentA" in page and "DentB" not in page
    assert client.get(reverse("assignments:attempt_detail", args=[attempt_b.pk])).status_code == 404
    assert client.post(reverse("assignments:attempt_override", args=[attempt_b.pk]),
                       {"passed": "1", "reason": "x"}).status_code == 404
    page = client.get(reverse("admin:courses_course_change", args=[catalogue.pk])).content.decode()
    assert 'name="title"' not in page  # the catalogue is read-only for instructors
