"""Issuing, revoking and renewing certificates.

A certificate is issued when a student's course is complete (``lms.courses.selectors.
course_progress``): every required assignment has its counted passes and the quiz's final test
is passed. The check runs after every counted result (``lms.certification.receivers``) and as
the job ``certification.check`` (``lms.certification.jobs``); it is idempotent: a student who
holds a current certificate of a course gets no second one. Two checks that find the same
course complete at the same moment both try to insert; the database's partial unique
constraint on the current certificate per holder and course lets one in, and the other returns
that one.
"""

from __future__ import annotations

import calendar
import hashlib
import json
import logging
from datetime import date, datetime

from django.contrib.auth.models import AbstractBaseUser
from django.core.exceptions import PermissionDenied, ValidationError
from django.db import IntegrityError, transaction
from django.db.models import Max
from django.utils import timezone

from assignments.models import AssignmentVersion
from assignments.selectors import counted_results
from lms.accounts.models import Organisation
from lms.accounts.selectors import student_organisations
from lms.certification.codes import code_new
from lms.certification.models import Certificate
from lms.certification.selectors import certificate_manageable_by, current_certificate
from lms.courses.models import Course
from lms.courses.selectors import course_items, course_progress, enrollments_of

logger = logging.getLogger(__name__)

REVOKE_REASON_MAX = 300


def months_later(day: date, months: int) -> date:
    """``day`` moved on by ``months`` calendar months; the 31st becomes the month's last day."""
    index = day.month - 1 + months
    year, month = day.year + index // 12, index % 12 + 1
    return day.replace(year=year, month=month, day=min(day.day, calendar.monthrange(year, month)[1]))


def valid_until_for(course: Course, issued_at: datetime) -> date:
    """The last valid day of a certificate of ``course`` issued at ``issued_at``: the same date
    ``certificate_validity_months`` later (36 months from 5 May 2025: 5 May 2028; from
    31 January, the last day of the month when it has no 31st)."""
    return months_later(timezone.localdate(issued_at), course.certificate_validity_months)


def course_version_of(course: Course) -> str:
    """A short name of what ``course`` requires now: ``v`` and the first 8 hex digits of the
    SHA-256 of its assignments (each with its latest version number, passes required and whether
    it is required) and its quiz with the score needed. Any change of what a student must do
    gives a new name; an unchanged course keeps its name without anyone having to raise it."""
    items = list(course_items(course))
    latest = dict(AssignmentVersion.objects.filter(assignment_id__in=[i.assignment_id for i in items])
                  .values("assignment_id").annotate(top=Max("number")).values_list("assignment_id", "top"))
    requirements = sorted([item.assignment_id, latest.get(item.assignment_id, 0), item.passes_required,
                           item.required] for item in items)
    document = {"assignments": requirements, "quiz": course.quiz_id, "quiz_score": course.quiz_score_needed}
    text = json.dumps(document, sort_keys=True, separators=(",", ":"))
    return "v" + hashlib.sha256(text.encode("utf-8")).hexdigest()[:8]


def passed_assignments(*, student: AbstractBaseUser, course: Course) -> list[dict]:
    """Per assignment of ``course`` that ``student`` passed, the best counted passing result (the
    highest final score, the latest of equals), in course order, as ``Certificate.passed``
    holds it; key figures are the statistics the version's requirements judged."""
    items = list(course_items(course))
    results = (counted_results()
               .filter(attempt__student=student, final_passed=True,
                       attempt__version__assignment_id__in=[i.assignment_id for i in items])
               .select_related("attempt__version__assignment")
               .order_by("-final_score", "-created_at", "-pk").distinct())
    best: dict[int, object] = {}
    for result in results:
        best.setdefault(result.attempt.version.assignment_id, result)
    passed = []
    for item in items:
        result = best.get(item.assignment_id)
        if result is None:
            continue
        figures = {outcome["key"]: result.stats.get(outcome["key"]) for outcome in result.outcomes
                   if "key" in outcome}
        passed.append({
            "assignment": item.assignment.title, "assignment_id": item.assignment_id,
            "version": result.attempt.version.number, "attempt_id": result.attempt_id,
            "score": result.final_score, "passed_on": timezone.localdate(result.created_at).isoformat(),
            "key_figures": figures,
        })
    return passed


def holder_organisation(student: AbstractBaseUser, course: Course) -> Organisation | None:
    """The organisation a certificate of ``course`` is issued in: the course's own when the
    student studies there, else the first (by name) where they are a student."""
    organisations = student_organisations(student).order_by("name")
    if course.organisation_id is not None:
        own = organisations.filter(pk=course.organisation_id).first()
        if own is not None:
            return own
    return organisations.first()


@transaction.atomic
def certificate_issue_if_complete(*, student: AbstractBaseUser, course: Course,
                                  now: datetime | None = None) -> Certificate | None:
    """Issue ``student``'s certificate of ``course`` if the course is complete and they hold no
    current one. Returns the certificate issued (by this call, or by a check running at the
    same moment that won the race), or None: not complete, or a current one was held already."""
    if current_certificate(student, course) is not None:
        return None
    if not course_progress(course, student).complete:
        return None
    issued_at = now or timezone.now()
    try:
        with transaction.atomic():
            certificate = Certificate.objects.create(
                holder=student, organisation=holder_organisation(student, course), course=course,
                course_title=course.title, course_version=course_version_of(course), issued_at=issued_at,
                valid_until=valid_until_for(course, issued_at), code=code_new(),
                passed=passed_assignments(student=student, course=course))
    except IntegrityError:
        # Another check issued it a moment ago (certificate_one_current_per_holder_and_course):
        # that one is the certificate. Any other broken constraint is a fault, not a race.
        existing = current_certificate(student, course)
        if existing is None:
            raise
        return existing
    logger.info("certificate %s issued to %s for %s", certificate.code, student, course)
    return certificate


def certificates_check_for(*, student: AbstractBaseUser, now: datetime | None = None) -> list[Certificate]:
    """Check every published course ``student`` is enrolled in; returns the certificates issued
    now (none when nothing new is complete). Each course is checked in its own transaction."""
    issued = []
    for enrollment in enrollments_of(student):
        certificate = certificate_issue_if_complete(student=student, course=enrollment.course, now=now)
        if certificate is not None:
            issued.append(certificate)
    return issued


def _current_for_update(certificate: Certificate, action: str) -> Certificate:
    locked = Certificate.objects.select_for_update().get(pk=certificate.pk)
    if not locked.is_current:
        state = "revoked" if locked.revoked_at is not None else "superseded by a newer one"
        raise ValidationError(f"This certificate is {state}: only a current certificate can be {action}.")
    return locked


@transaction.atomic
def certificate_revoke(*, certificate: Certificate, by: AbstractBaseUser, reason: str,
                       now: datetime | None = None) -> Certificate:
    """Revoke a current certificate; the verification page says so from now on.

    by     : an instructor of the organisation it was issued in (any superuser); anyone else
             is refused with PermissionDenied
    reason : required, at most 300 characters; kept with who and when, never shown publicly
    """
    reason = (reason or "").strip()
    if not reason:
        raise ValidationError({"reason": "Give the reason for revoking the certificate."})
    if len(reason) > REVOKE_REASON_MAX:
        raise ValidationError({"reason": f"Keep the reason under {REVOKE_REASON_MAX} characters."})
    if not certificate_manageable_by(certificate, by):
        raise PermissionDenied("Only the instructors of the holder's organisation may revoke a certificate.")
    locked = _current_for_update(certificate, "revoked")
    locked.revoked_at = now or timezone.now()
    locked.revoked_by = by
    locked.revoke_reason = reason
    locked.save(update_fields=["revoked_at", "revoked_by", "revoke_reason"])
    logger.info("certificate %s revoked by %s", locked.code, by)
    return locked


@transaction.atomic
def certificate_renew(*, certificate: Certificate, by: AbstractBaseUser,
                      now: datetime | None = None) -> Certificate:
    """Replace a current certificate (valid or expired) by a new one with a new code and a
    validity counted from now; the old one is superseded by it.

    What the new one certifies: the course as it is now and the holder's best results, when
    the course is complete for them now (after a refresher, say); otherwise the same version
    and assignments as the old one, which the holder earned.
    by : an instructor of the organisation it was issued in (any superuser)
    """
    if not certificate_manageable_by(certificate, by):
        raise PermissionDenied("Only the instructors of the holder's organisation may renew a certificate.")
    old = _current_for_update(certificate, "renewed")
    at = now or timezone.now()
    course, holder = old.course, old.holder
    # Superseded first: the new one may then be the one current certificate of this course.
    old.superseded_at = at
    old.save(update_fields=["superseded_at"])
    if course_progress(course, holder).complete:
        title, version, passed = course.title, course_version_of(course), passed_assignments(student=holder,
                                                                                             course=course)
    else:
        title, version, passed = old.course_title, old.course_version, old.passed
    new = Certificate.objects.create(
        holder=holder, organisation=old.organisation, course=course, course_title=title,
        course_version=version, issued_at=at, valid_until=valid_until_for(course, at), code=code_new(),
        passed=passed)
    old.superseded_by = new
    old.save(update_fields=["superseded_by"])
    logger.info("certificate %s renewed by %s as %s", old.code, by, new.code)
    return new
