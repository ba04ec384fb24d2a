"""Login throttling as a user (or an attacker) meets it."""

from __future__ import annotations

import logging
import re
from datetime import timedelta

import pytest
from axes.models import AccessAttempt
from django.conf import settings as django_settings
from django.core.management import call_command
from django.db.models import F

from tests.lms.factories import PASSWORD

ATTACKER = "203.0.113.7"  # documentation addresses (RFC 5737)
OTHER_ADDRESS = "198.51.100.20"


@pytest.fixture
def throttled(settings):
    """Login throttling on, configured as in production (the test settings turn it off)."""
    settings.AXES_ENABLED = True
    return settings


def log_in(client, username: str, password: str, *, url: str = "/login/", address: str = ATTACKER):
    return client.post(url, {"username": username, "password": password}, REMOTE_ADDR=address)


def fail_until_locked(client, username: str, *, url: str = "/login/", address: str = ATTACKER):
    """Wrong passwords until the limit; returns the response to the last one."""
    for _ in range(django_settings.AXES_FAILURE_LIMIT):
        response = log_in(client, username, "not-the-password", url=url, address=address)
    return response


def logged_in(client) -> bool:
    return "_auth_user_id" in client.session


def test_repeated_wrong_passwords_lock_the_account_and_the_right_one_is_refused(client, world, throttled):
    first = log_in(client, "student_a", "wrong")
    assert first.status_code == 200 and b"didn't match" in first.content

    locked = fail_until_locked(client, "student_a")
    assert locked.status_code == 429
    assert "Too many failed logins" in locked.content.decode()

    refused = log_in(client, "student_a", PASSWORD)
    assert refused.status_code == 429
    assert not logged_in(client)
    page = refused.content.decode()
    assert "Too many failed logins" in page and "student_a" in page
    assert f"Wait {django_settings.AXES_COOLOFF_TIME.seconds // 60} minutes" in page
    assert "Traceback" not in page


def test_the_lockout_holds_until_the_cool_off_has_passed_then_a_login_resets_it(client, world, throttled):
    fail_until_locked(client, "student_a")
    cool_off = django_settings.AXES_COOLOFF_TIME

    # A minute before the cool-off ends: still refused (and that try starts the wait again).
    AccessAttempt.objects.update(attempt_time=F("attempt_time") - (cool_off - timedelta(minutes=1)))
    assert log_in(client, "student_a", PASSWORD).status_code == 429
    assert not logged_in(client)

    # The whole cool-off since the last try: the right password logs in, and the count is gone.
    AccessAttempt.objects.update(attempt_time=F("attempt_time") - (cool_off + timedelta(seconds=1)))
    response = log_in(client, "student_a", PASSWORD)
    assert response.status_code == 302 and logged_in(client)
    assert not AccessAttempt.objects.filter(username="student_a").exists()


def test_a_success_before_the_limit_resets_the_count(client, world, throttled):
    for _ in range(django_settings.AXES_FAILURE_LIMIT - 1):
        log_in(client, "student_a", "wrong")
    assert log_in(client, "student_a", PASSWORD).status_code == 302
    client.logout()
    assert log_in(client, "student_a", "wrong").status_code == 200  # one failure, not the limit


def test_logging_in_to_ones_own_account_does_not_forgive_guesses_at_another(client, world, throttled):
    """An attacker with an account of their own, guessing a colleague's password from one
    address, gains nothing from logging in to their own account between guesses."""
    for _ in range(3):
        for _ in range(django_settings.AXES_FAILURE_LIMIT - 1):
            log_in(client, "student_b", "a-guess")
        log_in(client, "student_a", PASSWORD)
        client.logout()
    refused = log_in(client, "student_b", PASSWORD, address=OTHER_ADDRESS)
    assert refused.status_code == 429 and not logged_in(client)


def test_the_admin_login_is_throttled_too(client, world, throttled):
    locked = fail_until_locked(client, "instructor_a", url="/admin/login/")
    assert locked.status_code == 429
    refused = log_in(client, "instructor_a", PASSWORD, url="/admin/login/")
    assert refused.status_code == 429 and not logged_in(client)
    # the lockout is per username, whichever login form is used
    assert log_in(client, "instructor_a", PASSWORD, address=OTHER_ADDRESS).status_code == 429


def test_one_address_trying_many_usernames_is_locked_out(client, world, throttled):
    names = ["student_a", "student_b", "nobody", "admin_a", "root"]
    for attempt in range(django_settings.AXES_FAILURE_LIMIT):
        log_in(client, names[attempt % len(names)], "wrong")
    # every name has fewer failures than the limit, but the address has reached it
    refused = log_in(client, "instructor_a", PASSWORD)
    assert refused.status_code == 429 and not logged_in(client)
    # the same person from another address is not held back
    assert log_in(client, "instructor_a", PASSWORD, address=OTHER_ADDRESS).status_code == 302


def test_one_username_tried_from_many_addresses_is_locked_out(client, world, throttled):
    for attempt in range(django_settings.AXES_FAILURE_LIMIT):
        log_in(client, "student_a", "wrong", address=f"192.0.2.{attempt + 1}")
    assert log_in(client, "student_a", PASSWORD, address=OTHER_ADDRESS).status_code == 429
    assert not logged_in(client)


def test_an_unknown_username_is_locked_out_exactly_like_a_real_one(client, world, throttled):
    real = fail_until_locked(client, "student_a").content.decode().replace("student_a", "NAME")
    unknown = fail_until_locked(client, "no_such_user", address=OTHER_ADDRESS).content.decode()
    unknown = unknown.replace("no_such_user", "NAME")
    strip = re.compile(r'name="csrfmiddlewaretoken" value="[^"]*"')
    assert strip.sub("", real) == strip.sub("", unknown)


def test_the_lockout_is_logged_with_who_and_from_where(client, world, throttled, caplog):
    with caplog.at_level(logging.WARNING, logger="axes"):
        fail_until_locked(client, "student_a")
    lockouts = [record for record in caplog.records if "Locking out" in record.getMessage()]
    assert len(lockouts) == 1
    message = lockouts[0].getMessage()
    assert "student_a" in message and ATTACKER in message and "/login/" in message
    assert "not-the-password" not in caplog.text
    assert lockouts[0].levelno == logging.WARNING


def test_a_superuser_unlocks_in_the_admin(client, world, throttled):
    fail_until_locked(client, "student_a")
    staff = type(client)()
    staff.force_login(world.superuser)
    listing = staff.get("/admin/axes/accessattempt/?locked_out=yes")
    assert listing.status_code == 200 and "student_a" in listing.content.decode()

    attempt = AccessAttempt.objects.get(username="student_a")
    deleted = staff.post(f"/admin/axes/accessattempt/{attempt.pk}/delete/", {"post": "yes"})
    assert deleted.status_code == 302
    assert log_in(client, "student_a", PASSWORD).status_code == 302 and logged_in(client)


def test_instructors_and_company_admins_cannot_see_or_lift_lockouts(client, world, throttled):
    fail_until_locked(client, "student_a")
    attempt = AccessAttempt.objects.get(username="student_a")
    for person in (world.a.instructor, world.a.admin, world.plain_staff):
        other = type(client)()
        other.force_login(person)
        assert other.get("/admin/axes/accessattempt/").status_code in (302, 403)
        other.post(f"/admin/axes/accessattempt/{attempt.pk}/delete/", {"post": "yes"})
        assert AccessAttempt.objects.filter(pk=attempt.pk).exists()


def test_the_reset_command_unlocks_a_username(client, world, throttled):
    fail_until_locked(client, "student_a")
    call_command("axes_reset_username", "student_a")
    assert log_in(client, "student_a", PASSWORD).status_code == 302 and logged_in(client)


@pytest.mark.django_db(transaction=True)
async def test_the_lockout_page_is_served_over_asgi_too(async_client, world, throttled):
    for _ in range(django_settings.AXES_FAILURE_LIMIT):
        await async_client.post("/login/", {"username": "student_a", "password": "wrong"})
    response = await async_client.post("/login/", {"username": "student_a", "password": PASSWORD})
    assert response.status_code == 429
    assert "Too many failed logins" in response.content.decode()
