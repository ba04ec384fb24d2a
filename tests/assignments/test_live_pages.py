"""The live pages: the attempt page's live panel while an attempt is open, and the instructor's
monitor of the stations with its end-attempt action (who may open them, what they show, and
that a refused end changes nothing)."""

from __future__ import annotations

import html
import json
import re

import pytest
from django.urls import reverse

from assignments import services
from assignments.live_view import KEY_FIGURES, key_figures_json
from assignments.models import Attempt, AttemptStatus
from simulator import metrics

pytestmark = pytest.mark.django_db

MONITOR = reverse("assignments:monitor")


def running_attempt(company) -> Attempt:
    """``company``'s student on its (online) station, the session begun."""
    attempt = services.attempt_launch(student=company.student, assignment=company.assignment,
                                      station=company.station, seed=1)
    return services.attempt_start(attempt=attempt)


def page_config(page: str, element_id: str) -> dict:
    """The JSON a page gives its script in the ``data-config`` attribute of ``element_id``."""
    match = re.search(rf'id="{element_id}"[^>]* data-config="([^"]*)"', page)
    assert match, f"no data-config on #{element_id}"
    return json.loads(html.unescape(match.group(1)))


def end_url(attempt: Attempt) -> str:
    return reverse("assignments:monitor_attempt_end", args=[attempt.pk])


# --- the key figures ------------------------------------------------------------------------

def test_the_key_figures_come_from_the_metric_registry_with_ratios_as_percent():
    figures = {figure["key"]: figure for figure in key_figures_json()}
    assert list(figures) == [metric.name for metric in KEY_FIGURES]
    assert all(metrics.get(key) for key in figures)
    adhesion = figures[metrics.ADHESION_RATIO.name]
    assert (adhesion["label"], adhesion["unit"], adhesion["scale"]) == ("Adhesion", "%", 100)
    thickness = figures[metrics.THICKNESS_MEAN_MM.name]
    assert (thickness["unit"], thickness["scale"]) == ("mm", 1)
    assert figures[metrics.TIME_S.name]["seconds"] is True


# --- the monitor: who may open it -------------------------------------------------------------

def test_an_instructor_sees_only_their_organisations_stations(client, world):
    client.force_login(world.a.instructor)
    response = client.get(MONITOR)
    assert response.status_code == 200
    page = response.content.decode()
    assert "Station A" in page and "Company A" in page
    assert "Station B" not in page and "Company B" not in page
    assert "Online, free" in page  # the factories' station is online and has no open attempt
    config = page_config(page, "monitor-table")
    assert config["socket_path"] == "/ws/monitor/"
    assert [figure["key"] for figure in config["figures"]] == [metric.name for metric in KEY_FIGURES]
    assert 'src="/static/js/monitor.js"' in page and "<script>" not in page


def test_a_superuser_sees_every_station(client, world):
    client.force_login(world.superuser)
    page = client.get(MONITOR).content.decode()
    assert "Station A" in page and "Station B" in page


@pytest.mark.parametrize("who", ["student", "admin"])
def test_students_and_company_admins_may_not_open_the_monitor(client, world, who):
    client.force_login(getattr(world.a, who))
    assert client.get(MONITOR).status_code == 403


def test_the_monitor_asks_an_anonymous_visitor_to_log_in(client, world):
    response = client.get(MONITOR)
    assert response.status_code == 302 and response["Location"].startswith(reverse("login"))


def test_only_instructors_have_the_monitor_in_the_navigation(client, world):
    client.force_login(world.a.instructor)
    assert f'href="{MONITOR}"' in client.get(reverse("courses:list")).content.decode()
    client.force_login(world.a.student)
    assert f'href="{MONITOR}"' not in client.get(reverse("courses:list")).content.decode()


def test_a_busy_station_shows_who_is_on_it_and_the_end_form(client, world):
    attempt = running_attempt(world.a)
    client.force_login(world.a.instructor)
    page = client.get(MONITOR).content.decode()
    assert f'data-attempt="{attempt.pk}"' in page and "Busy" in page
    assert "Stu DentA" in page and "Wall A" in page
    assert f'action="{end_url(attempt)}"' in page and 'name="reason" required' in page


# --- the monitor: ending an attempt -------------------------------------------------------------

def test_an_instructor_ends_a_running_attempt_with_a_reason(client, world):
    attempt = running_attempt(world.a)
    client.force_login(world.a.instructor)
    response = client.post(end_url(attempt), {"reason": "the station's remote is faulty"}, follow=True)
    assert response.redirect_chain[-1][0] == MONITOR
    assert "was asked to end" in response.content.decode()
    attempt.refresh_from_db()
    assert attempt.end_requested_at is not None and attempt.end_requested_by == world.a.instructor
    assert attempt.end_reason == "the station's remote is faulty"
    assert attempt.status == AttemptStatus.RUNNING  # it ends when the station reports back


def test_ending_a_launched_attempt_cancels_it(client, world):
    attempt = services.attempt_launch(student=world.a.student, assignment=world.a.assignment,
                                      station=world.a.station, seed=1)
    client.force_login(world.a.instructor)
    response = client.post(end_url(attempt), {"reason": "wrong assignment"}, follow=True)
    assert "it is cancelled" in response.content.decode()
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.CANCELLED and attempt.note == "wrong assignment"


def test_ending_without_a_reason_says_why_and_changes_nothing(client, world):
    attempt = running_attempt(world.a)
    client.force_login(world.a.instructor)
    response = client.post(end_url(attempt), {"reason": "   "}, follow=True)
    assert response.redirect_chain[-1][0] == MONITOR
    assert "was not ended: Give the reason for ending the attempt." in response.content.decode()
    attempt.refresh_from_db()
    assert attempt.end_requested_at is None and attempt.status == AttemptStatus.RUNNING


def test_ending_a_finished_attempt_says_why(client, world):
    client.force_login(world.a.instructor)
    response = client.post(end_url(world.a.attempt), {"reason": "late"}, follow=True)
    assert "there is no session to end" in response.content.decode()
    world.a.attempt.refresh_from_db()
    assert world.a.attempt.end_requested_at is None


@pytest.mark.parametrize("who, status", [("b.instructor", 404), ("a.student", 403), ("a.admin", 403)])
def test_nobody_else_ends_an_attempt(client, world, who, status):
    attempt = running_attempt(world.a)
    company, role = who.split(".")
    client.force_login(getattr(getattr(world, company), role))
    assert client.post(end_url(attempt), {"reason": "mischief"}).status_code == status
    attempt.refresh_from_db()
    assert attempt.end_requested_at is None and attempt.status == AttemptStatus.RUNNING


def test_ending_needs_a_post(client, world):
    attempt = running_attempt(world.a)
    client.force_login(world.a.instructor)
    assert client.get(end_url(attempt)).status_code == 405
    attempt.refresh_from_db()
    assert attempt.end_requested_at is None


# --- the attempt page's live panel --------------------------------------------------------------

@pytest.mark.parametrize("who", ["student", "instructor"])
def test_a_running_attempt_shows_the_live_panel(client, world, who):
    attempt = running_attempt(world.a)
    client.force_login(getattr(world.a, who))
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert 'id="live-panel"' in page and 'aria-live="polite"' in page
    assert "Share of the sprayed concrete that stayed on the surface: at least 70 %" in page
    config = page_config(page, "live-panel")
    assert config["socket_path"] == f"/ws/attempts/{attempt.pk}/"
    assert config["status"] == AttemptStatus.RUNNING
    assert [r["text"] for r in config["requirements"]] == [
        "Share of the sprayed concrete that stayed on the surface: at least 70 %",
        "Share of the region's area at or above the target thickness: at least 90 %"]
    assert config["requirements"][0]["scale"] == 100
    assert [figure["key"] for figure in config["figures"]] == [metric.name for metric in KEY_FIGURES]
    assert 'src="/static/js/attempt_live.js"' in page


def test_a_launched_attempt_shows_the_live_panel_beside_the_cancel_form(client, world):
    attempt = services.attempt_launch(student=world.a.student, assignment=world.a.assignment,
                                      station=world.a.station, seed=1)
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert 'id="live-panel"' in page and 'id="waiting-card"' in page and "Cancel this attempt" in page


def test_a_finished_attempt_has_no_live_panel(client, world):
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:attempt_detail", args=[world.a.attempt.pk])).content.decode()
    assert "Passed" in page
    assert 'id="live-panel"' not in page and "data-config" not in page and "attempt_live.js" not in page


def test_a_company_admin_sees_the_status_but_not_the_live_panel(client, world):
    attempt = running_attempt(world.a)
    client.force_login(world.a.admin)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert 'id="attempt-status">Running</dd>' in page and 'id="live-panel"' not in page
