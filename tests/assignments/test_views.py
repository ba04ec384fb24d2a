"""The attempt pages: the student's outcome per requirement in plain words and units with the
thickness map; the instructor's review with statistics, plots over time and the grade override."""

from __future__ import annotations

import pytest
from django.urls import reverse

from assignments import services
from assignments.models import Result
from simulator import metrics
from tests.lms.factories import GOOD_STATS, POOR_STATS, assignment, finished_attempt

pytestmark = pytest.mark.django_db


def test_the_student_sees_each_requirement_and_the_thickness_map(client, world):
    attempt = finished_attempt(world.a.student, world.a.assignment, POOR_STATS)
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert "Not passed" in page
    assert "Share of the sprayed concrete that stayed on the surface: at least 70 %" in page
    assert "55 %" in page and "✘ not met" in page
    assert reverse("assignments:thickness_map", args=[attempt.pk]) in page
    assert "Change the grade" not in page and "<svg" not in page
    image = client.get(reverse("assignments:thickness_map", args=[attempt.pk]))
    assert image["Content-Type"] == "image/png" and b"".join(image.streaming_content).startswith(b"\x89PNG")


def test_the_results_history_lists_my_attempts(client, world):
    finished_attempt(world.a.student, world.a.assignment, POOR_STATS)
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:results")).content.decode()
    assert page.count("Wall A") == 2 and "not passed" in page and "passed" in page


def test_the_instructor_reviews_and_overrides_with_a_reason(client, world):
    attempt = finished_attempt(world.a.student, world.a.assignment, POOR_STATS)
    client.force_login(world.a.instructor)
    url = reverse("assignments:attempt_detail", args=[attempt.pk])
    page = client.get(url).content.decode()
    assert "Stu DentA" in page and "<svg" in page and "over time" in page
    assert "<code>coverage_ratio</code>" in page and "Change the grade" in page

    override = reverse("assignments:attempt_override", args=[attempt.pk])
    response = client.post(override, {"passed": "1", "reason": ""}, follow=True)
    assert "The grade was not changed" in response.content.decode()
    attempt.result.refresh_from_db()
    assert not attempt.result.final_passed

    response = client.post(override, {"passed": "1", "score": "85", "reason": "collision was a sensor glitch"},
                           follow=True)
    page = response.content.decode()
    assert "Grade changed" in page and "collision was a sensor glitch" in page and "instructor_a" in page
    attempt.result.refresh_from_db()
    assert attempt.result.final_passed and attempt.result.final_score == 85

    client.force_login(world.a.student)
    page = client.get(url).content.decode()
    assert "Passed" in page and "Grade changed by an instructor" in page


def test_a_launched_attempt_says_where_to_go(client, world):
    client.force_login(world.a.student)
    response = client.post(reverse("courses:launch", args=[world.a.course.pk, world.a.assignment.pk]),
                           {"station": world.a.station.pk}, follow=True)
    page = response.content.decode()
    assert "Attempt launched on Station A" in page and "go to Station A and begin" in page


@pytest.mark.parametrize(("actor", "heading"), [
    ("instructor", "My students' results"),
    ("admin", "My organisation's results"),
])
def test_the_results_page_fits_instructors_and_company_admins(client, world, actor, heading):
    client.force_login(getattr(world.a, actor))
    page = client.get(reverse("assignments:results")).content.decode()
    assert "start an assignment" not in page and "My results" not in page
    assert heading in page and "Stu DentA" in page and "Wall A" in page and "Review" in page
    assert "Stu DentB" not in page and "Wall B" not in page


@pytest.mark.parametrize("actor", ["student", "instructor", "admin"])
def test_everyone_with_a_role_finds_the_results_page_in_the_navigation(client, world, actor):
    client.force_login(getattr(world.a, actor))
    page = client.get(reverse("courses:list")).content.decode()
    assert f'href="{reverse("assignments:results")}">Results</a>' in page


def test_the_results_page_when_nobody_has_a_result(client, world):
    Result.objects.all().delete()
    client.force_login(world.a.instructor)
    page = client.get(reverse("assignments:results")).content.decode()
    assert "None of your students has a result yet" in page and "start an assignment" not in page
    client.force_login(world.a.admin)
    page = client.get(reverse("assignments:results")).content.decode()
    assert "Nobody in your organisation has a result yet" in page and "start an assignment" not in page
    client.force_login(world.plain_staff)
    page = client.get(reverse("assignments:results")).content.decode()
    assert "holds no role in an organisation" in page and "start an assignment" not in page
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:results")).content.decode()
    assert "No results yet. Open one of" in page and "start an assignment" in page


def test_how_an_attempt_ended_reads_in_words(client, world):
    made = assignment("Careful boom", world.a.organisation, publish=False)
    made.requirements.create(position=3, metric=metrics.COLLISIONS.name, op="<=", value=0)
    services.assignment_publish(assignment=made)
    attempt = services.attempt_launch(student=world.a.student, assignment=made)
    services.attempt_finish(attempt=attempt, stats={**GOOD_STATS, metrics.COLLISIONS.name: 2.0},
                            stopped="ended by the operator")
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert "<li>Times the boom ran into the rock: none — could no longer be met (reached 2)</li>" in page
    assert "<li>Concrete pumped out of the nozzle reached 2 m³</li>" in page
    assert "<li>Ended by the operator</li>" in page
    assert "collisions &lt;= 0" not in page and "sprayed_m3 &gt;= 2" not in page and "collisions <= 0" not in page


def test_requirements_not_met_at_the_end_are_not_called_failed_for_good(client, world):
    attempt = finished_attempt(world.a.student, world.a.assignment, POOR_STATS)
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert "How it ended:</p><ul" in page and "<li>Concrete pumped out of the nozzle reached 2 m³</li>" in page
    assert "could no longer be met" not in page and "sprayed_m3" not in page
