"""HTTP hardening as a user (or an attacker) meets it: login throttling, the security headers
on every page, private caching, and request bodies refused before they are read."""

from __future__ import annotations

import asyncio
import base64
import hashlib
import logging
import re
from datetime import timedelta
from html.parser import HTMLParser
from pathlib import Path

import django
import pytest
from axes.models import AccessAttempt
from django.conf import settings as django_settings
from django.contrib import admin
from django.core.management import call_command
from django.db.models import F
from django.urls import URLPattern, URLResolver, get_resolver, reverse

from tests.lms.factories import PASSWORD, World

# ---------------------------------------------------------------- login throttling (django-axes)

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


def test_an_instructor_unlocks_a_student_they_teach_and_the_unlock_is_logged(client, world, throttled, caplog):
    fail_until_locked(client, "student_a")
    instructor = type(client)()
    instructor.force_login(world.a.instructor)
    listing = instructor.get("/admin/axes/accessattempt/")
    assert listing.status_code == 200 and "student_a" in listing.content.decode()
    attempt = AccessAttempt.objects.get(username="student_a")
    with caplog.at_level(logging.WARNING, logger="axes"):
        deleted = instructor.post(f"/admin/axes/accessattempt/{attempt.pk}/delete/", {"post": "yes"})
    assert deleted.status_code == 302
    assert any("unlocked" in record.getMessage() and "student_a" in record.getMessage()
               and "instructor_a" in record.getMessage() for record in caplog.records)
    assert log_in(client, "student_a", PASSWORD).status_code == 302 and logged_in(client)


def test_nobody_else_sees_or_lifts_a_lockout(client, world, throttled):
    """Another organisation's instructor, the student's company admin and staff without a role."""
    fail_until_locked(client, "student_a")
    attempt = AccessAttempt.objects.get(username="student_a")
    for person in (world.b.instructor, world.a.admin, world.plain_staff):
        other = type(client)()
        other.force_login(person)
        listing = other.get("/admin/axes/accessattempt/")
        assert listing.status_code in (302, 403) or "student_a" not in listing.content.decode()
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


# ---------------------------------------------------------------- headers on every page

class InlineContent(HTMLParser):
    """Collects what a strict CSP would block in a page: inline scripts, inline styles (blocks
    and attributes), event-handler attributes, javascript: URLs and resources of other origins."""

    URL_ATTRIBUTES = {("script", "src"), ("link", "href"), ("img", "src"), ("iframe", "src"),
                      ("form", "action"), ("object", "data"), ("embed", "src"), ("source", "src")}

    def __init__(self) -> None:
        super().__init__()
        self.problems: list[str] = []
        self.style_blocks: list[str] = []
        self._in: str | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        for name, value in attrs:
            if name.startswith("on"):
                self.problems.append(f"<{tag} {name}=...> (event handler attribute)")
            if name == "style":
                self.problems.append(f"<{tag} style=...> (style attribute)")
            if value and value.strip().lower().startswith("javascript:"):
                self.problems.append(f"<{tag} {name}={value!r}> (javascript: URL)")
            if (tag, name) in self.URL_ATTRIBUTES and value and re.match(r"^([a-z]+:)?//", value.strip(), re.I):
                self.problems.append(f"<{tag} {name}={value!r}> (another origin)")
        if tag == "script" and "src" not in attributes:
            self._in, self._text = "script", []
        if tag == "style":
            self._in, self._text = "style", []

    def handle_data(self, data):
        if self._in:
            self._text.append(data)

    def handle_endtag(self, tag):
        if tag == self._in:
            text = "".join(self._text)
            if tag == "script" and text.strip():
                self.problems.append(f"inline <script>: {text.strip()[:60]!r}")
            if tag == "style":
                self.style_blocks.append(text)
            self._in = None


def csp_hash(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


def csp_directives(header: str) -> dict[str, list[str]]:
    directives = {}
    for part in header.split(";"):
        words = part.split()
        if words:
            directives[words[0]] = words[1:]
    return directives


def route_kwargs(world: World) -> dict[str, object]:
    """A value for every URL argument of the site's pages: company A's objects."""
    return {"course_id": world.a.course.pk, "assignment_id": world.a.assignment.pk,
            "attempt_id": world.a.attempt.pk, "name": "no-such-environment", "content_hash": "0" * 64,
            "code": "AAAA-AAAA-AAAA-AAAA-AAAA", "export_id": 999_999, "number": 1}


def site_urls(world: World) -> list[str]:
    """Every named page outside the admin (a new route is walked as soon as it exists), and
    every admin page of every registered model: list, add, change and history."""
    values = route_kwargs(world)
    urls = []

    def walk(patterns, namespace, converters):
        for entry in patterns:
            if isinstance(entry, URLResolver):
                if entry.namespace == "admin":
                    continue
                inner = f"{namespace}{entry.namespace}:" if entry.namespace else namespace
                walk(entry.url_patterns, inner, {**converters, **entry.pattern.converters})
            elif isinstance(entry, URLPattern) and entry.name:
                names = {**converters, **entry.pattern.converters}
                missing = set(names) - set(values)
                assert not missing, f"{namespace}{entry.name}: give route_kwargs() a value for {missing}"
                urls.append(reverse(f"{namespace}{entry.name}", kwargs={name: values[name] for name in names}))

    walk(get_resolver().url_patterns, "", {})
    urls += [reverse("admin:index"), reverse("admin:password_change"), reverse("admin:logout")]
    for model in admin.site._registry:
        opts = model._meta
        urls.append(reverse(f"admin:{opts.app_label}_{opts.model_name}_changelist"))
        urls.append(reverse(f"admin:{opts.app_label}_{opts.model_name}_add"))
        first = model._default_manager.order_by("pk").first()
        if first is not None:
            urls.append(reverse(f"admin:{opts.app_label}_{opts.model_name}_change", args=[first.pk]))
            urls.append(reverse(f"admin:{opts.app_label}_{opts.model_name}_history", args=[first.pk]))
    return sorted(set(urls))


ROLES = ["anonymous", "student", "instructor", "company admin", "superuser"]


def as_role(client, world: World, role: str):
    person = {"anonymous": None, "student": world.a.student, "instructor": world.a.instructor,
              "company admin": world.a.admin, "superuser": world.superuser}[role]
    if person is not None:
        client.force_login(person)
    return person


@pytest.mark.parametrize("role", ROLES)
def test_every_page_has_a_strict_csp_that_it_passes(client, world, role):
    as_role(client, world, role)
    urls = site_urls(world)
    assert len(urls) > 40
    failures = []
    html_pages = 0
    for url in urls:
        response = client.get(url)
        header = response.get("Content-Security-Policy")
        if header is None:
            failures.append(f"{url} ({response.status_code}): no Content-Security-Policy")
            continue
        policy = csp_directives(header)
        assert policy["script-src"] == ["'self'"] and policy["default-src"] == ["'none'"], header
        assert "'unsafe-inline'" not in header and "'unsafe-eval'" not in header
        if not response.get("Content-Type", "").startswith("text/html"):
            continue
        html_pages += 1
        page = InlineContent()
        page.feed(response.content.decode())
        failures += [f"{url} ({response.status_code}): {problem}" for problem in page.problems]
        failures += [f"{url}: inline <style> not allowed by the policy: {block.strip()[:60]!r}"
                     for block in page.style_blocks if csp_hash(block) not in policy["style-src"]]
    assert not failures, "\n".join(failures)
    assert html_pages > 10


def test_a_refused_form_gets_soes_own_page_which_the_csp_lets_through(world):
    """A login posted without its CSRF token: Django's stock page has an inline style the CSP
    blocks, so SOE serves its own (templates/403_csrf.html)."""
    from django.test import Client

    response = Client(enforce_csrf_checks=True).post("/login/", {"username": "student_a", "password": PASSWORD})
    assert response.status_code == 403
    html = response.content.decode()
    assert "This form has expired" in html and "soe.css" in html
    page = InlineContent()
    page.feed(html)
    assert not page.problems and not page.style_blocks


def test_the_one_inline_style_allowed_is_the_admin_change_lists(settings):
    """The hash in the policy is that of the <style> block of Django's admin/change_list.html
    (shown on a list without actions): recomputed from the installed Django."""
    template = Path(django.__file__).parent / "contrib/admin/templates/admin/change_list.html"
    blocks = re.findall(r"<style>(.*?)</style>", template.read_text(), re.S)
    assert [csp_hash(block) for block in blocks] == [settings.ADMIN_CHANGE_LIST_STYLE_HASH]
    assert settings.CONTENT_SECURITY_POLICY["DIRECTIVES"]["style-src"] == ["'self'", settings.ADMIN_CHANGE_LIST_STYLE_HASH]


@pytest.mark.parametrize("role", ["anonymous", "student"])
def test_permissions_policy_turns_off_device_features(client, world, role):
    as_role(client, world, role)
    for url in ("/", "/courses/", "/login/", "/healthz", "/admin/"):
        header = client.get(url).get("Permissions-Policy", "")
        for feature in ("camera", "microphone", "geolocation", "payment", "usb"):
            assert f"{feature}=()" in header, (url, header)


def test_pages_of_a_logged_in_user_are_private_and_not_stored(client, world):
    client.force_login(world.a.student)
    for url in ("/", "/courses/", f"/courses/{world.a.course.pk}/", "/results/",
                f"/attempts/{world.a.attempt.pk}/", f"/attempts/{world.a.attempt.pk}/thickness-map.png"):
        response = client.get(url)
        assert response.status_code == 200, url
        directives = {part.strip() for part in response["Cache-Control"].split(",")}
        assert {"private", "no-store"} <= directives, (url, response["Cache-Control"])


def test_public_pages_are_not_marked_private(client, world):
    response = client.get("/")
    assert response.status_code == 200
    assert "private" not in response.get("Cache-Control", "")


def test_logging_in_makes_the_next_page_private(client, world):
    response = client.post("/login/", {"username": "student_a", "password": PASSWORD})
    assert response.status_code == 302
    assert "no-store" in response["Cache-Control"]
    assert "no-store" in client.get("/").get("Cache-Control", "")


# ---------------------------------------------------------------- request body size

def http_scope(method: str, path: str, headers: list[tuple[bytes, bytes]]) -> dict:
    return {
        "type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method,
        "scheme": "http", "path": path, "raw_path": path.encode(), "root_path": "", "query_string": b"",
        "headers": [(b"host", b"testserver"), *headers], "client": ("127.0.0.1", 50000),
        "server": ("testserver", 80),
    }


class Exchange:
    """One HTTP exchange with the ASGI application: what it was sent, what it read."""

    def __init__(self, chunks: list[bytes] | None) -> None:
        self.chunks = chunks  # None: the client sends nothing after the headers
        self.reads = 0
        self.sent: list[dict] = []

    async def receive(self) -> dict:
        self.reads += 1
        if self.chunks is None or not self.chunks:
            await asyncio.Event().wait()  # a client that never sends (more of) its body
        chunk = self.chunks.pop(0)
        return {"type": "http.request", "body": chunk, "more_body": bool(self.chunks)}

    async def send(self, message: dict) -> None:
        self.sent.append(message)

    @property
    def status(self) -> int:
        return next(m["status"] for m in self.sent if m["type"] == "http.response.start")

    @property
    def body(self) -> bytes:
        return b"".join(m.get("body", b"") for m in self.sent if m["type"] == "http.response.body")


async def run(exchange: Exchange, scope: dict) -> Exchange:
    from lms.asgi import application

    await asyncio.wait_for(application(scope, exchange.receive, exchange.send), timeout=5)
    return exchange


async def test_a_declared_body_over_the_limit_gets_413_before_any_of_it_is_read(settings):
    limit = settings.REQUEST_BODY_MAX_BYTES
    scope = http_scope("POST", "/login/", [(b"content-type", b"application/octet-stream"),
                                           (b"content-length", str(30_000_000).encode())])
    exchange = await run(Exchange(chunks=None), scope)
    assert exchange.status == 413
    assert f"at most {limit:,} bytes" in exchange.body.decode()
    assert exchange.reads == 0


@pytest.mark.django_db
async def test_a_chunked_body_is_cut_off_once_it_passes_the_limit(settings):
    limit = settings.REQUEST_BODY_MAX_BYTES
    chunk = b"x" * 65_536
    sent = [chunk] * (limit // len(chunk) + 10)
    exchange = await run(Exchange(chunks=list(sent)), http_scope("POST", "/login/", []))
    assert exchange.status == 413
    # read up to the chunk that passed the limit, and not one more
    assert exchange.reads == limit // len(chunk) + 1
    assert len(exchange.chunks) == len(sent) - exchange.reads


@pytest.mark.django_db
async def test_a_body_within_the_limit_reaches_django():
    body = b"username=someone&password=wrong"
    scope = http_scope("POST", "/login/", [(b"content-type", b"application/x-www-form-urlencoded"),
                                           (b"content-length", str(len(body)).encode())])
    exchange = await run(Exchange(chunks=[body]), scope)
    assert exchange.status == 403  # Django's CSRF check: the request was read and handled
    assert b"This form has expired" in exchange.body


async def test_a_malformed_content_length_is_refused():
    scope = http_scope("POST", "/login/", [(b"content-length", b"12abc")])
    exchange = await run(Exchange(chunks=None), scope)
    assert exchange.status == 400 and exchange.reads == 0


def test_form_fields_of_a_megabyte_and_a_half_are_refused(client, db):
    # under the body limit (2 MB), over what Django keeps of form fields in memory (1 MB)
    response = client.post("/login/", {"username": "x", "password": "y" * 1_500_000})
    assert response.status_code == 400
