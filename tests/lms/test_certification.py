"""Certification: completing a course issues one certificate; revoking, renewing and expiry show
on the public verification page, which gives nothing away about unknown codes and is
rate-limited; the expiring list is scoped per role; the PDF's fields say what the page says."""

from __future__ import annotations

import re
from datetime import UTC, date, datetime, timedelta

import pytest
from django.core.cache import caches
from django.core.exceptions import PermissionDenied, ValidationError
from django.urls import reverse
from django.utils import timezone

from assignments import services as assignment_services
from lms.accounts.models import Role
from lms.certification import ratelimit
from lms.certification.codes import ALPHABET, CODE_BITS, code_new, code_normalise
from lms.certification.models import Certificate, CertificateStatus
from lms.certification.selectors import certificate_by_code, certificates_expiring
from lms.certification.services import (
    certificate_issue_if_complete,
    certificate_renew,
    certificate_revoke,
    certificates_check_for,
    course_version_of,
    months_later,
)
from lms.certification.wording import certificate_document_fields
from lms.courses.models import CourseAssignment
from lms.courses.services import enrollment_create
from lms.jobs.models import Job
from lms.jobs.services import jobs_run_pending
from simulator import metrics
from tests.lms.certification_helpers import complete, quiz_submit
from tests.lms.factories import POOR_STATS, assignment, finished_attempt, person

pytestmark = pytest.mark.django_db

CODE_SHAPE = re.compile(r"[A-Z2-7]{4}(-[A-Z2-7]{4}){4}")


@pytest.fixture(autouse=True)
def _fresh_rate_limit():
    """Every test starts with no lookups counted (the counts live in the cache)."""
    caches[ratelimit.CACHE_ALIAS].clear()
    yield
    caches[ratelimit.CACHE_ALIAS].clear()


def issued(company, *, now: datetime | None = None) -> Certificate:
    complete(company)
    certificate = certificate_issue_if_complete(student=company.student, course=company.course, now=now)
    assert certificate is not None
    return certificate


def verify_page(client, code: str):
    return client.get(reverse("certification:verify_code", args=[code]))


# --- issuing ------------------------------------------------------------------------------------


def test_completing_the_course_issues_exactly_one_certificate(world):
    a = world.a
    complete(a)  # the passed final test is the last step: it queues the check a worker runs
    assert not Certificate.objects.filter(holder=a.student).exists()
    assert Job.objects.get(kind="certification.check", subject=f"student:{a.student.pk}").status == "queued"
    jobs_run_pending()
    certificate = Certificate.objects.get(holder=a.student)
    assert certificate.course == a.course and certificate.organisation == a.organisation
    assert certificate.course_title == "Course A" and certificate.status == CertificateStatus.VALID
    assert re.fullmatch(r"v[0-9a-f]{8}", certificate.course_version)
    assert CODE_SHAPE.fullmatch(certificate.code)
    [entry] = certificate.passed
    assert entry["assignment"] == "Wall A" and entry["attempt_id"] == a.attempt.pk and entry["score"] == 100.0
    assert entry["key_figures"] == {metrics.ADHESION_RATIO.name: 0.86, metrics.COVERAGE_RATIO.name: 0.95}

    assert certificates_check_for(student=a.student) == []  # checked again: nothing new
    assert certificate_issue_if_complete(student=a.student, course=a.course) is None
    assert Certificate.objects.filter(holder=a.student).count() == 1


def test_the_last_verified_attempt_issues_the_certificate(world):
    a = world.a
    second = assignment("Second wall", a.organisation)
    CourseAssignment.objects.create(course=a.course, assignment=second, position=2)
    complete(a)
    assert certificates_check_for(student=a.student) == []  # the second wall is not passed yet
    attempt = finished_attempt(a.student, second, verified=False)
    assert not Certificate.objects.filter(holder=a.student).exists()
    assignment_services.attempt_verification_record(attempt=attempt, verified=True)
    jobs_run_pending()
    certificate = Certificate.objects.get(holder=a.student)
    assert [entry["assignment"] for entry in certificate.passed] == ["Wall A", "Second wall"]


def test_the_best_pass_of_each_assignment_is_listed(world):
    a = world.a
    better = finished_attempt(a.student, a.assignment, {**POOR_STATS, metrics.ADHESION_RATIO.name: 0.95,
                                                          metrics.COVERAGE_RATIO.name: 0.99})
    finished_attempt(a.student, a.assignment, POOR_STATS)  # verified, failed: never listed
    certificate = issued(a)
    [entry] = certificate.passed
    # Both passes score 100: the latest of equals is the one listed, with its own figures.
    assert entry["attempt_id"] == better.pk
    assert entry["key_figures"] == {metrics.ADHESION_RATIO.name: 0.95, metrics.COVERAGE_RATIO.name: 0.99}


def test_no_certificate_before_the_course_is_complete(world):
    a = world.a
    assert certificate_issue_if_complete(student=a.student, course=a.course) is None  # quiz not passed
    quiz_submit(a.course, a.student, right=2)  # 50 %: below the pass mark
    assert certificates_check_for(student=a.student) == []
    assert not Certificate.objects.exists()


def test_the_quiz_alone_does_not_certify(world):
    a = world.a
    newcomer = person("newcomer_a", a.organisation, Role.STUDENT)
    enrollment_create(course=a.course, student=newcomer)
    quiz_submit(a.course, newcomer)
    assert certificates_check_for(student=newcomer) == []


def test_a_rejected_or_unverified_attempt_never_certifies(world):
    a = world.a
    newcomer = person("newcomer_a", a.organisation, Role.STUDENT)
    enrollment_create(course=a.course, student=newcomer)
    quiz_submit(a.course, newcomer)
    waiting = finished_attempt(newcomer, a.assignment, verified=False)
    assert certificates_check_for(student=newcomer) == []
    assignment_services.attempt_verification_record(attempt=waiting, verified=False, note="replay disagrees")
    assert certificates_check_for(student=newcomer) == []
    assert not Certificate.objects.filter(holder=newcomer).exists()


def test_validity_months_are_the_courses(world):
    a = world.a
    a.course.certificate_validity_months = 60
    a.course.save()
    certificate = issued(a, now=datetime(2025, 5, 5, 9, 0, tzinfo=UTC))
    assert certificate.valid_until == date(2030, 5, 5)


def test_validity_from_the_end_of_a_month_ends_on_the_last_day(world):
    a = world.a
    a.course.certificate_validity_months = 1
    a.course.save()
    certificate = issued(a, now=datetime(2025, 1, 31, 9, 0, tzinfo=UTC))
    assert certificate.valid_until == date(2025, 2, 28)


def test_the_course_version_changes_with_what_the_course_requires(world):
    a = world.a
    before = course_version_of(a.course)
    assert course_version_of(a.course) == before
    CourseAssignment.objects.filter(course=a.course).update(passes_required=2)
    assert course_version_of(a.course) != before


def test_the_database_refuses_a_second_current_certificate(world):
    from django.db import IntegrityError, transaction

    certificate = issued(world.a)
    with pytest.raises(IntegrityError), transaction.atomic():
        Certificate.objects.create(holder=certificate.holder, course=certificate.course, course_title="x",
                                   course_version="v0", valid_until=certificate.valid_until, code=code_new())


# --- codes --------------------------------------------------------------------------------------


def test_codes_are_random_readable_and_found_whatever_the_case():
    assert CODE_BITS >= 96
    codes = [code_new() for _ in range(300)]
    assert len(set(codes)) == len(codes)
    assert all(CODE_SHAPE.fullmatch(code) for code in codes)
    # Every character of the alphabet turns up, and the first groups hardly repeat: no counter, no clock.
    assert set("".join(codes).replace("-", "")) == set(ALPHABET)
    assert len({code[:4] for code in codes}) > 250
    code = codes[0]
    assert code_normalise(code.lower().replace("-", " ")) == code
    assert code_normalise(" " + code.replace("-", "") + " ") == code
    assert code_normalise(code[:-1]) is None and code_normalise(code[:-1] + "1") is None


def test_a_code_is_found_case_and_dashes_aside(world):
    certificate = issued(world.a)
    assert certificate_by_code(certificate.code.lower().replace("-", "")) == certificate
    assert certificate_by_code(certificate.code.replace("-", " - ")) == certificate
    assert certificate_by_code("") is None and certificate_by_code("x" * 500) is None


# --- the verification page -------------------------------------------------------------------------


def test_the_verify_page_shows_a_valid_certificate_and_nothing_else_personal(client, world):
    a = world.a
    a.student.email = "stu.denta@example.com"
    a.student.save()
    certificate = issued(a)
    response = verify_page(client, certificate.code.lower())
    page = response.content.decode()
    assert response.status_code == 200
    assert "Valid" in page and "Stu DentA" in page and "Course A" in page and certificate.course_version in page
    assert f"{certificate.valid_until:%B %Y}" in page
    for private in ("student_a", "stu.denta@example.com", "Company A", "Wall A"):
        assert private not in page
    assert response["X-Robots-Tag"].startswith("noindex")
    assert "no-store" in response["Cache-Control"]


def test_the_verify_form_takes_a_code_as_typed(client, world):
    certificate = issued(world.a)
    response = client.get(reverse("certification:verify"), {"code": " " + certificate.code.lower().replace("-", " ")})
    assert response.status_code == 302
    assert response["Location"] == reverse("certification:verify_code", args=[certificate.code])
    blank = client.get(reverse("certification:verify"), {"code": "  "})
    assert blank.status_code == 400 and "Enter the code printed on the certificate." in blank.content.decode()
    form = client.get(reverse("certification:verify"))
    assert form.status_code == 200 and '<label for="id_code">' in form.content.decode()


def test_an_unknown_code_reveals_nothing_and_a_near_miss_looks_like_any_other(client, world):
    certificate = issued(world.a)
    near = certificate.code[:-1] + ("A" if certificate.code[-1] != "A" else "B")
    answers = [verify_page(client, code) for code in (near, code_new(), "not-a-code", certificate.code[:-2])]
    assert {response.status_code for response in answers} == {404}
    bodies = {response.content for response in answers}
    assert len(bodies) == 1
    page = bodies.pop().decode()
    assert "No certificate has this code" in page
    for leak in ("Stu", "DentA", "Course A", "Company A", certificate.code[:4]):
        assert leak not in page


def test_a_revoked_certificate_says_so_on_the_verify_page(client, world):
    a = world.a
    certificate = issued(a)
    with pytest.raises(ValidationError, match="reason"):
        certificate_revoke(certificate=certificate, by=a.instructor, reason="  ")
    with pytest.raises(PermissionDenied):
        certificate_revoke(certificate=certificate, by=a.admin, reason="found a fault")
    with pytest.raises(PermissionDenied):
        certificate_revoke(certificate=certificate, by=world.b.instructor, reason="found a fault")
    certificate.refresh_from_db()
    assert certificate.status == CertificateStatus.VALID
    when = datetime(2026, 3, 2, 10, 0, tzinfo=UTC)
    certificate_revoke(certificate=certificate, by=a.instructor, reason="attempt found to be run by another person",
                       now=when)
    certificate.refresh_from_db()
    assert certificate.status == CertificateStatus.REVOKED and certificate.revoked_by == a.instructor
    with pytest.raises(ValidationError, match="only a current certificate"):
        certificate_revoke(certificate=certificate, by=a.instructor, reason="again")
    page = verify_page(client, certificate.code).content.decode()
    assert "Revoked on 2 March 2026" in page and "Stu DentA" in page
    assert "another person" not in page  # the reason stays in the record


def test_renewal_supersedes_the_old_certificate(client, world):
    a = world.a
    old = issued(a, now=timezone.now() - timedelta(days=400))
    new = certificate_renew(certificate=old, by=a.instructor)
    old.refresh_from_db()
    assert old.superseded_by == new and old.status == CertificateStatus.SUPERSEDED
    assert new.code != old.code and new.status == CertificateStatus.VALID
    assert new.valid_until == months_later(timezone.localdate(), 36) and new.valid_until > old.valid_until
    assert new.passed == old.passed and new.holder == old.holder
    assert "Superseded by a newer certificate" in verify_page(client, old.code).content.decode()
    assert "Valid" in verify_page(client, new.code).content.decode()
    with pytest.raises(ValidationError, match="superseded"):
        certificate_renew(certificate=old, by=a.instructor)
    with pytest.raises(PermissionDenied):
        certificate_renew(certificate=new, by=a.admin)
    assert Certificate.objects.filter(holder=a.student).count() == 2


def test_an_expired_certificate_says_when_and_can_be_renewed(client, world):
    a = world.a
    a.course.certificate_validity_months = 12
    a.course.save()
    certificate = issued(a, now=datetime(2020, 6, 1, 8, 0, tzinfo=UTC))
    assert certificate.valid_until == date(2021, 6, 1) and certificate.status == CertificateStatus.EXPIRED
    page = verify_page(client, certificate.code).content.decode()
    assert "Expired on 2 June 2021" in page and "Stu DentA" in page
    # Still the current one: completing the course again issues none until it is renewed.
    assert certificate_issue_if_complete(student=a.student, course=a.course) is None
    renewed = certificate_renew(certificate=certificate, by=a.instructor)
    assert renewed.status == CertificateStatus.VALID


def test_the_verify_page_is_rate_limited_per_address(client, world):
    certificate = issued(world.a)
    for _ in range(ratelimit.LOOKUPS_PER_WINDOW):
        assert verify_page(client, certificate.code).status_code == 200
    refused = verify_page(client, certificate.code)
    assert refused.status_code == 429
    assert 1 <= int(refused["Retry-After"]) <= ratelimit.WINDOW_S
    page = refused.content.decode()
    assert "Too many lookups" in page and "Stu DentA" not in page
    assert refused["X-Robots-Tag"].startswith("noindex")
    # Unknown codes count the same: guessing is limited too. Another address is not affected.
    assert verify_page(client, code_new()).status_code == 429
    other = client.get(reverse("certification:verify_code", args=[certificate.code]), REMOTE_ADDR="192.0.2.7")
    assert other.status_code == 200


def test_ipv6_clients_count_by_their_network():
    assert ratelimit.client_bucket("2001:db8:1:2:aaaa::1") == ratelimit.client_bucket("2001:db8:1:2:bbbb::9")
    assert ratelimit.client_bucket("2001:db8:1:3::1") != ratelimit.client_bucket("2001:db8:1:2::1")
    assert ratelimit.client_bucket("::ffff:192.0.2.1") == "192.0.2.1"


# --- the list of certificates expiring soon ---------------------------------------------------------


def test_the_expiring_list_is_scoped_per_role(client, world):
    a, b = world.a, world.b
    today = timezone.localdate()
    soon = issued(a)
    Certificate.objects.filter(pk=soon.pk).update(valid_until=today + timedelta(days=30))
    later = issued(b)
    Certificate.objects.filter(pk=later.pk).update(valid_until=today + timedelta(days=200))
    assert list(certificates_expiring(a.instructor)) == [soon]
    assert list(certificates_expiring(a.admin)) == [soon]
    assert list(certificates_expiring(b.instructor)) == []
    assert list(certificates_expiring(b.admin, within_days=365)) == [later]
    assert list(certificates_expiring(world.superuser)) == [soon]
    assert list(certificates_expiring(a.student)) == [soon]
    assert list(certificates_expiring(b.student)) == []
    assert list(certificates_expiring(a.instructor, today=today + timedelta(days=31))) == []  # expired by then

    client.force_login(a.admin)
    page = client.get(reverse("certification:list")).content.decode()
    assert "Expiring within 90 days" in page and "Stu DentA" in page and "DentB" not in page
    client.force_login(b.instructor)
    page = client.get(reverse("certification:list")).content.decode()
    assert "None of the certificates you see expires within 90 days." in page and "DentA" not in page


def test_the_list_filters_by_status(client, world):
    a = world.a
    certificate = issued(a)
    certificate_revoke(certificate=certificate, by=a.instructor, reason="wrong person")
    client.force_login(a.instructor)
    assert "Stu DentA" in client.get(reverse("certification:list"), {"status": "revoked"}).content.decode()
    assert "Stu DentA" not in client.get(reverse("certification:list"), {"status": "valid"}).content.decode()
    bad = client.get(reverse("certification:list"), {"status": "bogus"}).content.decode()
    assert "Select a valid choice" in bad and "Stu DentA" in bad


def test_a_student_sees_their_own_certificates_with_links(client, world):
    certificate = issued(world.a)
    client.force_login(world.a.student)
    page = client.get(reverse("certification:list")).content.decode()
    assert certificate.code in page
    assert reverse("certification:pdf", args=[certificate.code]) in page
    assert reverse("certification:verify_code", args=[certificate.code]) in page
    client.force_login(world.b.student)
    page = client.get(reverse("certification:list")).content.decode()
    assert certificate.code not in page and "You hold no certificate yet." in page


def test_revoking_on_the_page_needs_a_reason(client, world):
    a = world.a
    certificate = issued(a)
    client.force_login(a.instructor)
    url = reverse("certification:revoke", args=[certificate.code])
    response = client.post(url, {"reason": ""}, follow=True)
    assert "Give the reason for revoking the certificate." in response.content.decode()
    certificate.refresh_from_db()
    assert certificate.revoked_at is None
    client.post(url, {"reason": "result replaced after an appeal"})
    certificate.refresh_from_db()
    assert certificate.revoke_reason == "result replaced after an appeal"


def test_renewing_on_the_page_opens_the_new_certificate(client, world):
    a = world.a
    certificate = issued(a)
    client.force_login(a.instructor)
    response = client.post(reverse("certification:renew", args=[certificate.code]))
    certificate.refresh_from_db()
    assert response["Location"] == reverse("certification:detail", args=[certificate.superseded_by.code])


# --- the PDF's fields --------------------------------------------------------------------------------


def test_the_document_fields_say_what_the_certificate_holds(world):
    a = world.a
    certificate = issued(a, now=datetime(2025, 5, 5, 9, 0, tzinfo=UTC))
    fields = certificate_document_fields(certificate, verify_url="https://lms.example.com/verify/X",
                                         today=date(2025, 6, 1))
    assert fields == {
        "holder": "Stu DentA", "organisation": "Company A", "course": "Course A",
        "course_version": certificate.course_version, "issued": date(2025, 5, 5), "valid_until": date(2028, 5, 5),
        "passed": (("Wall A", "score 100; adhesion ratio 86 %; coverage ratio 95 %"),),
        "code": certificate.code, "verify_url": "https://lms.example.com/verify/X", "status_note": "",
        "issuer": "SOE",
    }
    certificate_revoke(certificate=certificate, by=a.instructor, reason="fraud",
                       now=datetime(2025, 7, 1, 9, 0, tzinfo=UTC))
    certificate.refresh_from_db()
    assert certificate_document_fields(certificate, verify_url="u")["status_note"] == "Revoked on 1 July 2025"
    expired = certificate_document_fields(certificate, verify_url="u", today=date(2029, 1, 1))
    assert expired["status_note"] == "Revoked on 1 July 2025"  # revoked stays revoked after its date
