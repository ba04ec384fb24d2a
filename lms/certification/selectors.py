"""Reads of certificates, scoped to who is asking, and the permission decisions of their pages.

Who sees which certificate: its holder; the instructors and the company admins of the
organisation it was issued in (the holder's organisation at issue); a superuser every one.
Who may revoke or renew one: the instructors of that organisation, and superusers. Company
admins see their people's certificates and what expires soon; they do not change them.
Anyone may check a code on the public verification page (:func:`certificate_by_code`), which
shows a few facts of the certificate and nothing of anyone else.
"""

from __future__ import annotations

from datetime import date, timedelta

from django.db.models import Q, QuerySet
from django.utils import timezone

from lms.accounts.models import Role
from lms.accounts.selectors import AnyUser, organisations_taught_by, organisations_with_role
from lms.certification.codes import code_normalise
from lms.certification.models import CURRENT, Certificate, CertificateStatus


def _with_relations(queryset: QuerySet[Certificate]) -> QuerySet[Certificate]:
    return queryset.select_related("holder", "organisation", "course", "revoked_by", "superseded_by")


def certificate_by_code(code: str) -> Certificate | None:
    """The certificate with ``code`` (case, spaces and dashes do not matter), or None."""
    normalised = code_normalise(code)
    if normalised is None:
        return None
    return _with_relations(Certificate.objects.filter(code=normalised)).first()


def certificates_of(student: AnyUser) -> QuerySet[Certificate]:
    """The certificates ``student`` holds, newest first (revoked and superseded ones too)."""
    if not student.is_authenticated:
        return Certificate.objects.none()
    return _with_relations(Certificate.objects.filter(holder=student))


def current_certificate(student: AnyUser, course) -> Certificate | None:
    """The student's certificate of ``course`` that is neither revoked nor superseded, if any."""
    return Certificate.objects.filter(CURRENT, holder=student, course=course).first()


def certificates_visible_to(user: AnyUser) -> QuerySet[Certificate]:
    """Every certificate ``user`` may see: their own, those issued in the organisations they
    teach or administer, all for a superuser."""
    if not user.is_authenticated:
        return Certificate.objects.none()
    if user.is_superuser:
        return _with_relations(Certificate.objects.all())
    organisations = organisations_with_role(user, Role.INSTRUCTOR, Role.COMPANY_ADMIN)
    return _with_relations(Certificate.objects.filter(Q(holder=user) | Q(organisation__in=organisations)))


def certificates_managed_by(user: AnyUser) -> QuerySet[Certificate]:
    """The certificates ``user`` may revoke or renew: those issued in the organisations they
    teach (all for a superuser)."""
    if not user.is_authenticated:
        return Certificate.objects.none()
    if user.is_superuser:
        return _with_relations(Certificate.objects.all())
    return _with_relations(Certificate.objects.filter(organisation__in=organisations_taught_by(user)))


def certificate_visible_to(certificate: Certificate, user: AnyUser) -> bool:
    """Whether ``user`` may see ``certificate``'s page and PDF."""
    return certificates_visible_to(user).filter(pk=certificate.pk).exists()


def certificate_manageable_by(certificate: Certificate, user: AnyUser) -> bool:
    """Whether ``user`` may revoke or renew ``certificate``."""
    return certificates_managed_by(user).filter(pk=certificate.pk).exists()


def certificate_for_viewer(user: AnyUser, code: str) -> Certificate | None:
    """The certificate with ``code`` if ``user`` may see it; None both when there is none and
    when it is someone else's, so that a page never confirms another person's code."""
    certificate = certificate_by_code(code)
    if certificate is None or not certificate_visible_to(certificate, user):
        return None
    return certificate


def status_filter(status: CertificateStatus, today: date) -> Q:
    """The rows whose status on ``today`` is ``status``."""
    return {
        CertificateStatus.VALID: CURRENT & Q(valid_until__gte=today),
        CertificateStatus.EXPIRED: CURRENT & Q(valid_until__lt=today),
        CertificateStatus.REVOKED: Q(revoked_at__isnull=False),
        CertificateStatus.SUPERSEDED: Q(superseded_at__isnull=False),
    }[CertificateStatus(status)]


def certificates_expiring(viewer: AnyUser, *, within_days: int = 90, today: date | None = None
                          ) -> QuerySet[Certificate]:
    """The valid certificates ``viewer`` may see whose last valid day falls within
    ``within_days`` from ``today`` (today included), soonest first."""
    today = today or timezone.localdate()
    return (certificates_visible_to(viewer)
            .filter(status_filter(CertificateStatus.VALID, today),
                    valid_until__lte=today + timedelta(days=within_days))
            .order_by("valid_until", "pk"))
