"""Authoring through the admin, as an instructor does it: an assignment with inline requirements
and ending conditions, a course holding it, a CSV enrolment; then the student's page shows it.
Impossible thresholds are refused with the reason; duplicate, publish and unpublish work.
"""

from __future__ import annotations

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.urls import reverse

from assignments.models import Assignment
from lms.courses.models import Course
from simulator import metrics

pytestmark = pytest.mark.django_db


def inline(prefix: str, rows: list[dict], initial: int = 0) -> dict:
    data = {f"{prefix}-TOTAL_FORMS": str(len(rows)), f"{prefix}-INITIAL_FORMS": str(initial),
            f"{prefix}-MIN_NUM_FORMS": "0", f"{prefix}-MAX_NUM_FORMS": "1000"}
    for index, row in enumerate(rows):
        data.update({f"{prefix}-{index}-{key}": value for key, value in row.items()})
    return data


def assignment_form(world, **changes) -> dict:
    data = {
        "title": "Left wall to 60 mm", "organisation": world.a.organisation.pk,
        "goal": "Spray the left wall to 60 mm without waste.", "environment": "drift", "robot": "potenza",
        "mix": "wet", "pump_m3h": "18", "accelerator_pct": "5", "air_pressure_bar": "7",
        "target_thickness_mm": "60", "assessed_region": "left_wall", "time_limit_s": "600", "step_hz": "60",
        "targets": "[]", "good_distance_min_m": "1", "good_distance_max_m": "2", "good_angle_max_deg": "20",
        "published": "on",
    }
    data.update(changes)
    data.update(inline("requirements", [
        {"position": "1", "metric": metrics.ADHESION_RATIO.name, "op": ">=", "value": "0.8", "region": "", "weight": "1"},
        {"position": "2", "metric": metrics.COVERAGE_RATIO.name, "op": ">=", "value": "0.9", "region": "left_wall", "weight": "2"},
    ]))
    data.update(inline("ending_conditions", [
        {"position": "1", "metric": metrics.SPRAYED_M3.name, "op": ">=", "value": "1.5", "region": ""},
    ]))
    return data


def test_an_assignment_and_course_authored_in_the_admin_reach_the_students_page(client, world):
    client.force_login(world.a.instructor)
    response = client.post(reverse("admin:assignments_assignment_add"), assignment_form(world))
    assert response.status_code == 302, response.content.decode()[:3000]
    made = Assignment.objects.get(title="Left wall to 60 mm")
    assert made.published and made.created_by == world.a.instructor
    assert [(r.metric, r.op, r.value, r.region) for r in made.requirements.all()] == [
        (metrics.ADHESION_RATIO.name, ">=", 0.8, ""), (metrics.COVERAGE_RATIO.name, ">=", 0.9, "left_wall")]
    assert made.versions.count() == 1
    frozen = made.versions.get().scenario
    assert frozen["requirements"][1]["region"] == "left_wall" and frozen["target_thickness_mm"] == 60

    response = client.post(reverse("admin:courses_course_add"), {
        "title": "Wall course", "organisation": world.a.organisation.pk, "description": "Walls only.",
        "quiz": "", "quiz_min_score_pct": "", "quiz_max_tries": "3", "quiz_cooldown_hours": "24",
        "certificate_validity_months": "24", "published": "on",
        **inline("items", [{"position": "1", "assignment": made.pk, "required": "on", "passes_required": "2"}]),
    })
    assert response.status_code == 302, response.content.decode()[:3000]
    course = Course.objects.get(title="Wall course")
    assert list(course.items.values_list("assignment", "passes_required")) == [(made.pk, 2)]

    upload = SimpleUploadedFile("class.csv", b"username,email\nstudent_a,\nnewcomer,new@example.com\n")
    enrol = reverse("admin:courses_course_enrol_csv", args=[course.pk])
    response = client.post(enrol, {"organisation": world.a.organisation.pk, "file": upload})
    assert response.status_code == 200 and "1 to enrol, 1 new account to create" in response.content.decode()
    response = client.post(enrol, {"plan": response.context["plan"].digest, "confirm": "Confirm"})
    assert response.status_code == 200 and "1 enrolled, 1 account created" in response.content.decode()

    client.force_login(world.a.student)
    page = client.get(reverse("courses:detail", args=[course.pk])).content.decode()
    assert "Left wall to 60 mm" in page and "2 verified passes" in page
    page = client.get(reverse("courses:assignment", args=[course.pk, made.pk])).content.decode()
    assert "Spray the left wall to 60 mm without waste." in page
    assert "Share of the sprayed concrete that stayed on the surface: at least 80 %" in page
    assert "on the left wall: at least 90 %" in page
    assert "Ends when concrete pumped out of the nozzle reaches 1.5 m³" in page
    assert "Ends after 600 s" in page and "Station A" in page


@pytest.mark.parametrize(("metric", "op", "value", "message"), [
    (metrics.ADHESION_RATIO.name, ">=", "1.5", "it is never above 1"),
    (metrics.THICKNESS_MEAN_MM.name, ">=", "-5", "it is never below 0"),
    (metrics.COLLISIONS.name, "<=", "0.5", "a count takes whole numbers"),
    (metrics.ADHESION_RATIO.name, ">", "1", "can never hold"),
])
def test_impossible_thresholds_are_refused_with_the_reason(client, world, metric, op, value, message):
    client.force_login(world.a.instructor)
    data = assignment_form(world)
    data.update({"requirements-0-metric": metric, "requirements-0-op": op, "requirements-0-value": value})
    response = client.post(reverse("admin:assignments_assignment_add"), data)
    assert response.status_code == 200
    assert message in response.content.decode()
    assert not Assignment.objects.filter(title="Left wall to 60 mm").exists()


def test_a_per_region_threshold_on_a_whole_session_metric_is_refused(client, world):
    client.force_login(world.a.instructor)
    data = assignment_form(world)
    data.update({"requirements-0-region": "crown"})  # adhesion_ratio is not computed per region
    response = client.post(reverse("admin:assignments_assignment_add"), data)
    assert response.status_code == 200 and "is not computed per region" in response.content.decode()


def test_bad_scenario_fields_are_refused_on_the_field(client, world):
    client.force_login(world.a.instructor)
    response = client.post(reverse("admin:assignments_assignment_add"),
                           assignment_form(world, targets='[{"position": [1, 2]}]'))
    page = response.content.decode()
    assert response.status_code == 200
    assert "must be [x, y, z] in metres, not 2 numbers" in page
    assert not Assignment.objects.filter(title="Left wall to 60 mm").exists()


def test_the_metric_dropdown_offers_every_metric_with_its_unit(client, world):
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:assignments_assignment_add")).content.decode()
    for metric in metrics.METRICS:
        assert f'value="{metric.name}"' in page
    assert f"{metrics.THICKNESS_MIN_MM.name} [mm]" in page and f"{metrics.ADHESION_RATIO.name} [ratio 0–1]" in page


def test_an_instructor_duplicates_a_catalogue_assignment_into_their_organisation(client, world):
    from tests.lms.factories import assignment

    catalogue = assignment("Catalogue wall", None)
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:assignments_assignment_change", args=[catalogue.pk])).content.decode()
    assert 'name="title"' not in page  # read-only for instructors
    response = client.post(reverse("admin:assignments_assignment_changelist"),
                           {"action": "duplicate", "_selected_action": [catalogue.pk]})
    assert response.status_code == 302
    copy = Assignment.objects.get(title="Catalogue wall (copy)")
    assert copy.organisation == world.a.organisation and not copy.published
    assert [r.metric for r in copy.requirements.all()] == [r.metric for r in catalogue.requirements.all()]
    assert copy.ending_conditions.count() == catalogue.ending_conditions.count()


def test_publish_and_unpublish_actions(client, world):
    client.force_login(world.a.instructor)
    url = reverse("admin:assignments_assignment_changelist")
    client.post(url, {"action": "unpublish", "_selected_action": [world.a.assignment.pk, world.b.assignment.pk]})
    world.a.assignment.refresh_from_db()
    world.b.assignment.refresh_from_db()
    assert not world.a.assignment.published
    assert world.b.assignment.published  # another company's: untouched
    client.post(url, {"action": "publish", "_selected_action": [world.a.assignment.pk]})
    world.a.assignment.refresh_from_db()
    assert world.a.assignment.published


def test_a_station_registered_in_the_admin_shows_its_key_once(client, world):
    from lms.stations.selectors import station_authenticate

    client.force_login(world.a.instructor)
    response = client.post(reverse("admin:stations_station_add"),
                           {"name": "Bay 3", "organisation": world.a.organisation.pk}, follow=True)
    page = response.content.decode()
    key = page.split("<code>")[1].split("</code>")[0]
    station = station_authenticate(key)
    assert station is not None and station.name == "Bay 3"
    assert key not in client.get(reverse("admin:stations_station_change", args=[station.pk])).content.decode()
    assert station.key_hash != key and key[-20:] not in station.key_hash


def test_the_assignment_page_shows_the_environments_preview(client, world, settings):
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:assignments_assignment_change", args=[world.a.assignment.pk])).content.decode()
    url = reverse("assignments:environment_preview", args=["drift"])
    assert f'src="{url}"' in page
    image = client.get(url)
    assert image.status_code == 200 and image.content.startswith(b"\x89PNG")
    assert (settings.MEDIA_ROOT / "environment-previews" / "drift.png").read_bytes() == image.content
    assert client.get(reverse("assignments:environment_preview", args=["nowhere"])).status_code == 404


def test_an_instructor_membership_added_in_the_admin_makes_the_user_staff(client, world):
    from django.contrib.auth import get_user_model

    newcomer = get_user_model().objects.create_user("newteacher", password="x-long-password-1")
    client.force_login(world.superuser)
    organisation = world.a.organisation
    members = list(organisation.memberships.all())
    data = {"name": organisation.name, "slug": organisation.slug,
            **inline("memberships", [{"id": m.pk, "organisation": organisation.pk, "user": m.user.pk, "role": m.role}
                                     for m in members] + [{"organisation": organisation.pk, "user": newcomer.pk,
                                                           "role": "instructor"}], initial=len(members))}
    response = client.post(reverse("admin:accounts_organisation_change", args=[organisation.pk]), data)
    assert response.status_code == 302, response.content.decode()[:2000]
    newcomer.refresh_from_db()
    assert newcomer.is_staff


@pytest.mark.parametrize(("changes", "message"), [
    ({"environment": "tunnel9"}, "there is no built-in environment &#x27;tunnel9&#x27;"),
    ({"assessed_region": "left_wal"}, "&#x27;left_wal&#x27; is not a region of drift"),
    ({"assessed_region": "left_wall&chainage:15-30"}, "drift runs from chainage 0 to 20 m"),
    ({"requirements-1-region": "roof"}, "drift has no region &#x27;roof&#x27;"),
])
def test_names_the_environment_does_not_have_are_refused(client, world, changes, message):
    client.force_login(world.a.instructor)
    response = client.post(reverse("admin:assignments_assignment_add"), {**assignment_form(world), **changes})
    assert response.status_code == 200 and message in response.content.decode()
    assert not Assignment.objects.filter(title="Left wall to 60 mm").exists()
