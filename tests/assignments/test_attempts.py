"""Attempts that cannot pile up: one open attempt per student and per station, Start only on an
online, free station, cancelling a launched attempt (its student and their instructors only),
and launched attempts that expire when their station never starts them."""

from __future__ import annotations

from datetime import timedelta

import pytest
from django.core.exceptions import PermissionDenied, ValidationError
from django.core.management import call_command
from django.db import IntegrityError, transaction
from django.urls import reverse
from django.utils import timezone

from assignments import services
from assignments.models import LAUNCH_EXPIRY, Attempt, AttemptStatus
from lms.accounts.models import Role
from lms.stations.models import PRESENCE_TIMEOUT, Station
from lms.stations.services import station_presence_set, station_register
from tests.lms.factories import GOOD_STATS, person

pytestmark = pytest.mark.django_db


def _launch_url(world) -> str:
    return reverse("courses:launch", args=[world.a.course.pk, world.a.assignment.pk])


def _open_attempts(**filters) -> int:
    return Attempt.objects.filter(status__in=[AttemptStatus.LAUNCHED, AttemptStatus.RUNNING], **filters).count()


def _second_student(world):
    """Another student of company A, enrolled on its course."""
    from lms.courses.services import enrollment_create
    student = person("student_a2", world.a.organisation, Role.STUDENT)
    enrollment_create(course=world.a.course, student=student)
    return student


def _actor(world, name: str):
    """``"instructor_b"`` -> company B's instructor; ``"superuser"``, ``"plain_staff"`` as they are."""
    role, _, letter = name.rpartition("_")
    if letter in ("a", "b") and role:
        return getattr(getattr(world, letter), role)
    return getattr(world, name)


def _age(attempt: Attempt, by: timedelta) -> None:
    Attempt.objects.filter(pk=attempt.pk).update(launched_at=timezone.now() - by)


# --- one open attempt per student and per station

def test_twenty_starts_make_one_launched_attempt(client, world):
    client.force_login(world.a.student)
    for _ in range(20):
        response = client.post(_launch_url(world), {"station": world.a.station.pk}, follow=True)
    assert _open_attempts(student=world.a.student) == 1
    page = response.content.decode()
    assert "You already have an open attempt (Wall A on Station A, launched" in page
    assert "finish it at the station or cancel it on its page first" in page
    assignment_page = client.get(reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk]))
    text = assignment_page.content.decode()
    assert "You have an open attempt: Wall A on Station A, launched." in text
    assert "Start on this station" not in text


def test_a_busy_station_takes_no_second_attempt(client, world):
    services.attempt_launch(student=world.a.student, assignment=world.a.assignment, station=world.a.station)
    other = _second_student(world)
    client.force_login(other)
    response = client.post(_launch_url(world), {"station": world.a.station.pk}, follow=True)
    assert "Station A is busy with another attempt" in response.content.decode()
    assert _open_attempts(station=world.a.station) == 1 and not Attempt.objects.filter(student=other).exists()
    page = client.get(reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk])).content.decode()
    assert f'<option value="{world.a.station.pk}" disabled>Station A (busy)</option>' in page


def test_the_database_holds_one_open_attempt_per_student_and_per_station(world):
    open_one = services.attempt_launch(student=world.a.student, assignment=world.a.assignment,
                                       station=world.a.station)
    other = _second_student(world)
    bay, _ = station_register(name="Bay 2", organisation=world.a.organisation)
    version = open_one.version
    for status in (AttemptStatus.LAUNCHED, AttemptStatus.RUNNING):
        with pytest.raises(IntegrityError), transaction.atomic():   # the same student, another station
            Attempt.objects.create(student=world.a.student, version=version, station=bay, status=status)
        with pytest.raises(IntegrityError), transaction.atomic():   # another student, the same station
            Attempt.objects.create(student=other, version=version, station=world.a.station, status=status)
    # Closed attempts do not count, and an attempt with no station holds none.
    Attempt.objects.create(student=world.a.student, version=version, station=bay, status=AttemptStatus.CANCELLED)
    Attempt.objects.create(student=other, version=version, station=None)


# --- Start only on an online station

@pytest.mark.parametrize(("online", "seen_ago", "launches"), [
    (False, timedelta(seconds=5), False),                             # the station said goodbye
    (True, PRESENCE_TIMEOUT + timedelta(seconds=5), False),           # flag stuck on, not heard from
    (True, None, False),                                              # never seen
    (True, PRESENCE_TIMEOUT - timedelta(seconds=30), True),           # heard from recently
])
def test_start_needs_a_station_that_is_online(client, world, online, seen_ago, launches):
    seen = None if seen_ago is None else timezone.now() - seen_ago
    Station.objects.filter(pk=world.a.station.pk).update(online=online, last_seen_at=seen)
    client.force_login(world.a.student)
    page = client.get(reverse("courses:assignment", args=[world.a.course.pk, world.a.assignment.pk])).content.decode()
    response = client.post(_launch_url(world), {"station": world.a.station.pk}, follow=True)
    assert _open_attempts(student=world.a.student) == (1 if launches else 0)
    if launches:
        assert "Attempt launched on Station A" in response.content.decode()
        assert f'<option value="{world.a.station.pk}">Station A (online)</option>' in page
    else:
        assert "Station A is offline" in response.content.decode()
        assert f'<option value="{world.a.station.pk}" disabled>Station A (offline)</option>' in page


def test_a_station_coming_online_can_take_an_attempt(world):
    Station.objects.filter(pk=world.a.station.pk).update(online=False)
    world.a.station.refresh_from_db()
    with pytest.raises(ValidationError, match="offline"):
        services.attempt_launch(student=world.a.student, assignment=world.a.assignment, station=world.a.station)
    station_presence_set(station=world.a.station, online=True)
    attempt = services.attempt_launch(student=world.a.student, assignment=world.a.assignment, station=world.a.station)
    assert attempt.status == AttemptStatus.LAUNCHED


# --- cancelling a launched attempt

def _launched(world) -> Attempt:
    return services.attempt_launch(student=world.a.student, assignment=world.a.assignment, station=world.a.station)


def test_the_student_cancels_a_launched_attempt_with_a_reason(client, world):
    attempt = _launched(world)
    client.force_login(world.a.student)
    url = reverse("assignments:attempt_detail", args=[attempt.pk])
    page = client.get(url).content.decode()
    assert "Cancel this attempt" in page and reverse("assignments:attempt_cancel", args=[attempt.pk]) in page

    cancel = reverse("assignments:attempt_cancel", args=[attempt.pk])
    response = client.post(cancel, {"reason": "   "}, follow=True)
    assert "The attempt was not cancelled" in response.content.decode()
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.LAUNCHED

    response = client.post(cancel, {"reason": "wrong station"}, follow=True)
    page = response.content.decode()
    assert "Attempt cancelled; Station A is free again." in page
    assert "reason: “wrong station”" in page and "by Stu DentA" in page and "Cancel this attempt" not in page
    attempt.refresh_from_db()
    assert (attempt.status, attempt.note, attempt.cancelled_by) == (AttemptStatus.CANCELLED, "wrong station",
                                                                    world.a.student)
    assert attempt.closed_at is not None
    # The station and the student are free again.
    again = client.post(_launch_url(world), {"station": world.a.station.pk}, follow=True)
    assert "Attempt launched on Station A" in again.content.decode()


@pytest.mark.parametrize(("actor", "status", "cancelled"), [
    ("instructor_a", 302, True),
    ("superuser", 302, True),
    ("admin_a", 403, False),          # company admins see the attempt but do not cancel it
    ("student_b", 404, False),        # another company's people do not see it at all
    ("instructor_b", 404, False),
    ("admin_b", 404, False),
    ("plain_staff", 404, False),
])
def test_only_the_student_and_their_instructors_cancel(client, world, actor, status, cancelled):
    attempt = _launched(world)
    client.force_login(_actor(world, actor))
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk]))
    response = client.post(reverse("assignments:attempt_cancel", args=[attempt.pk]), {"reason": "room needed"})
    assert response.status_code == status
    attempt.refresh_from_db()
    assert (attempt.status == AttemptStatus.CANCELLED) is cancelled
    if page.status_code == 200:
        assert ("Cancel this attempt" in page.content.decode()) is cancelled


def test_a_fellow_student_cannot_cancel(client, world):
    attempt = _launched(world)
    client.force_login(_second_student(world))
    response = client.post(reverse("assignments:attempt_cancel", args=[attempt.pk]), {"reason": "mine now"})
    assert response.status_code == 404
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.LAUNCHED
    with pytest.raises(PermissionDenied):
        services.attempt_cancel(attempt=attempt, by=world.a.admin, reason="x")


@pytest.mark.parametrize("stage", ["running", "finished", "verified", "cancelled"])
def test_only_a_launched_attempt_can_be_cancelled(client, world, stage):
    attempt = _launched(world)
    if stage == "running":
        services.attempt_start(attempt=attempt)
    if stage in ("finished", "verified"):
        services.attempt_finish(attempt=attempt, stats=GOOD_STATS)
    if stage == "verified":
        services.attempt_verification_record(attempt=attempt, verified=True)
    if stage == "cancelled":
        services.attempt_cancel(attempt=attempt, by=world.a.student, reason="first")
    attempt.refresh_from_db()
    before = (attempt.status, attempt.note)
    client.force_login(world.a.student)
    response = client.post(reverse("assignments:attempt_cancel", args=[attempt.pk]), {"reason": "again"},
                           follow=True)
    assert "The attempt was not cancelled. Only a launched attempt can be cancelled." in response.content.decode()
    assert "Cancel this attempt" not in response.content.decode()
    attempt.refresh_from_db()
    assert (attempt.status, attempt.note) == before


# --- launched attempts expire

def test_a_launched_attempt_that_never_starts_expires(client, world):
    attempt = _launched(world)
    client.force_login(world.a.student)
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    deadline = timezone.localtime(attempt.launched_at + LAUNCH_EXPIRY)
    assert f"go to Station A and begin before {deadline:%H:%M}, or it expires" in page

    _age(attempt, LAUNCH_EXPIRY - timedelta(minutes=1))
    client.get(reverse("assignments:results"))
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.LAUNCHED

    _age(attempt, LAUNCH_EXPIRY + timedelta(minutes=1))
    page = client.get(reverse("assignments:attempt_detail", args=[attempt.pk])).content.decode()
    assert "Expired (never started) — Not started at the station within 15 minutes of its launch." in page
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.EXPIRED and attempt.closed_at is not None
    with pytest.raises(ValidationError, match="Only a launched attempt can start"):
        services.attempt_start(attempt=attempt)
    with pytest.raises(ValidationError, match="expired"):
        services.attempt_finish(attempt=attempt, stats=GOOD_STATS)
    # Station and student are free: Start works again.
    response = client.post(_launch_url(world), {"station": world.a.station.pk}, follow=True)
    assert "Attempt launched on Station A" in response.content.decode()


def test_a_launch_expires_a_stale_attempt_first(world):
    stale = _launched(world)
    _age(stale, LAUNCH_EXPIRY + timedelta(seconds=1))
    fresh = _launched(world)
    stale.refresh_from_db()
    assert stale.status == AttemptStatus.EXPIRED and fresh.status == AttemptStatus.LAUNCHED


def test_a_running_attempt_does_not_expire(world):
    attempt = _launched(world)
    services.attempt_start(attempt=attempt)
    _age(attempt, LAUNCH_EXPIRY * 4)
    assert services.attempts_expire() == 0
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.RUNNING


def test_the_expire_command_for_a_scheduler(world, capsys):
    attempt = _launched(world)
    call_command("attempts_expire")
    assert capsys.readouterr().out.strip() == "0 launched attempts expired."
    _age(attempt, LAUNCH_EXPIRY + timedelta(minutes=5))
    call_command("attempts_expire")
    assert capsys.readouterr().out.strip() == "1 launched attempt expired."
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.EXPIRED


def test_two_launches_at_the_same_moment_leave_one_open(world, monkeypatch):
    """Both requests pass the service's checks before either has written: the database lets one in
    and the other is told what happened, not shown an error page."""
    services.attempt_launch(student=world.a.student, assignment=world.a.assignment)
    monkeypatch.setattr(services, "attempt_open_of", lambda student: None)   # the check saw nothing yet
    with pytest.raises(ValidationError, match="Another attempt was launched at the same moment"):
        services.attempt_launch(student=world.a.student, assignment=world.a.assignment)
    assert _open_attempts(student=world.a.student) == 1
