"""Who may do what with a certificate: one table, one row per page and action, one column per
actor. Another organisation's certificate answers 404, exactly like a code that does not exist;
a page for another role answers 403; the public verification page answers everyone."""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass

import pytest
from django.contrib.auth.models import AnonymousUser
from django.core.cache import caches
from django.urls import reverse
from pypdf import PdfReader

from lms.certification import ratelimit
from lms.certification.models import Certificate
from lms.certification.selectors import certificate_manageable_by, certificate_visible_to
from lms.certification.services import certificate_issue_if_complete
from tests.lms.certification_helpers import complete
from tests.lms.factories import World
from tests.lms.test_permissions import ACTORS, actor_user, expect

pytestmark = pytest.mark.django_db

# Who may see student A's certificate, and who may change it.
SEES = {"student_a", "instructor_a", "admin_a", "superuser"}
MANAGES = {"instructor_a", "superuser"}


@dataclass(frozen=True)
class Case:
    name: str
    url: Callable[[World, Certificate], str]
    expected: dict[str, int]
    method: str = "get"
    data: dict | None = None


SEEN = expect(404, **{actor: 200 for actor in SEES})
CHANGED = expect(404, student_a=403, admin_a=403, instructor_a=302, superuser=302)
ADMIN = dict(anon=302, student_a=302, student_b=302, admin_a=302, admin_b=302, plain_staff=403)

CASES = [
    Case("list", lambda w, c: reverse("certification:list"), expect(200)),
    Case("detail", lambda w, c: reverse("certification:detail", args=[c.code]), SEEN),
    Case("detail, code in lower case", lambda w, c: reverse("certification:detail", args=[c.code.lower()]), SEEN),
    Case("revoke", lambda w, c: reverse("certification:revoke", args=[c.code]), CHANGED, method="post",
         data={"reason": "the attempt was run by someone else"}),
    Case("renew", lambda w, c: reverse("certification:renew", args=[c.code]), CHANGED, method="post"),
    Case("PDF of another size", lambda w, c: reverse("certification:pdf", args=[c.code]) + "?size=tabloid",
         expect(404, **{actor: 400 for actor in SEES})),
    Case("verify", lambda w, c: reverse("certification:verify_code", args=[c.code]), {a: 200 for a in ACTORS}),
    Case("verify form", lambda w, c: reverse("certification:verify"), {a: 200 for a in ACTORS}),
    Case("admin list", lambda w, c: reverse("admin:certification_certificate_changelist"), expect(200, **ADMIN)),
    Case("admin certificate", lambda w, c: reverse("admin:certification_certificate_change", args=[c.pk]),
         expect(200, instructor_b=404, **ADMIN)),
    Case("admin add", lambda w, c: reverse("admin:certification_certificate_add"), expect(403, **ADMIN)),
    Case("admin delete", lambda w, c: reverse("admin:certification_certificate_delete", args=[c.pk]),
         expect(403, instructor_b=404, **ADMIN)),
]


@pytest.fixture
def certificate(world) -> Certificate:
    caches[ratelimit.CACHE_ALIAS].clear()
    complete(world.a)
    return certificate_issue_if_complete(student=world.a.student, course=world.a.course)


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_each_actor_gets_what_their_role_and_organisation_allow(client, world, certificate, case):
    statuses = {}
    for actor in ACTORS:
        client.logout()
        user = actor_user(world, actor)
        if user is not None:
            client.force_login(user)
        response = getattr(client, case.method)(case.url(world, certificate), case.data)
        statuses[actor] = response.status_code
    assert statuses == case.expected


def test_the_decisions_behind_the_pages(world, certificate):
    for actor in ACTORS:
        user = actor_user(world, actor)
        user = AnonymousUser() if user is None else user
        assert certificate_visible_to(certificate, user) == (actor in SEES), actor
        assert certificate_manageable_by(certificate, user) == (actor in MANAGES), actor


def test_only_those_who_may_change_it_see_the_revoke_form(client, world, certificate):
    url = reverse("certification:detail", args=[certificate.code])
    for actor, offered in (("instructor_a", True), ("admin_a", False), ("student_a", False)):
        client.force_login(actor_user(world, actor))
        assert ("Revoke this certificate" in client.get(url).content.decode()) == offered, actor


def test_the_refused_changed_nothing(client, world, certificate):
    for actor in ("student_a", "admin_a", "instructor_b", "admin_b", "student_b"):
        client.force_login(actor_user(world, actor))
        client.post(reverse("certification:revoke", args=[certificate.code]), {"reason": "no"})
        client.post(reverse("certification:renew", args=[certificate.code]))
    certificate.refresh_from_db()
    assert certificate.is_current and Certificate.objects.count() == 1


def test_the_pdf_is_served_only_to_those_who_may_see_it(client, world, certificate):
    """Needs lms.reports (the PDF documents)."""
    statuses = {}
    for actor in ACTORS:
        client.logout()
        user = actor_user(world, actor)
        if user is not None:
            client.force_login(user)
        statuses[actor] = client.get(reverse("certification:pdf", args=[certificate.code])).status_code
    assert statuses == expect(404, **{actor: 200 for actor in SEES})
    client.force_login(world.a.student)
    for size, width_pt in (("a4", 595), ("letter", 612)):
        response = client.get(reverse("certification:pdf", args=[certificate.code]), {"size": size})
        assert response["Content-Type"] == "application/pdf"
        reader = PdfReader(io.BytesIO(response.content))
        page = reader.pages[0]
        assert round(float(min(page.mediabox.width, page.mediabox.height))) == width_pt
        text = "".join(p.extract_text() for p in reader.pages)
        assert "Stu DentA" in text and certificate.code in text
