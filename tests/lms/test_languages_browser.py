"""The pages' scripts speak the page's language in a real browser (Chromium): the words they
write come from Django's JavaScript catalogue (docs/languages.md)."""

from __future__ import annotations

import pytest
from django.conf import settings
from django.test import Client
from django.urls import reverse

from assignments import services as assignment_services
from lms.accounts.services import profile_set_language
from tests.lms.factories import two_companies

CHROMIUM = "/usr/bin/chromium"


@pytest.mark.slow
@pytest.mark.parametrize(("language", "written"), [
    ("en", "connecting…|Lost the connection"), ("sv", "ansluter…|Anslutningen bröts")])
def test_the_live_attempt_page_script_writes_in_the_students_language(transactional_db, live_server, media,
                                                                      language, written):
    """Against a server without websockets the live panel's script says it lost (or is making)
    its connection: in English for an English student, in Swedish for a Swedish one, and with
    no error in the browser's console."""
    from playwright.sync_api import sync_playwright

    world = two_companies()
    student = world.a.student
    profile_set_language(user=student, language=language)
    client = Client()
    client.force_login(student)
    session = client.cookies[settings.SESSION_COOKIE_NAME].value
    waiting = assignment_services.attempt_launch(student=student, assignment=world.a.assignment,
                                                 station=world.a.station, seed=2)
    path = reverse("assignments:attempt_detail", args=[waiting.pk])

    errors: list[str] = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM)
        try:
            context = browser.new_context()
            context.add_cookies([{"name": settings.SESSION_COOKIE_NAME, "value": session, "url": live_server.url}])
            page = context.new_page()
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(live_server.url + path)
            assert page.locator("html").get_attribute("lang") == language
            # the server wrote "not live"; the script replaces it with the state of its link
            page.wait_for_function("pattern => new RegExp(pattern).test(document.getElementById('live-link')"
                                   ".textContent)", arg=written, timeout=15_000)
            text = page.locator("#live-link").text_content()
        finally:
            browser.close()
    assert errors == []
    assert ("Inte direkt" in text) is False and ("Not live" in text) is False, text


@pytest.fixture
def media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
