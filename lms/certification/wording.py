"""A certificate in words: its status, its key figures, and the fields of its PDF.

The verification page, the certificate pages and the PDF (``lms.reports``) say the same things
the same way; they all take them from here.
"""

from __future__ import annotations

from datetime import date, timedelta
from typing import Any

from django.utils import timezone

from assignments.wording import REGION_WORDS, format_value
from lms.certification.models import Certificate, CertificateStatus
from simulator import metrics

ISSUER = "SOE"


def day_words(day: date) -> str:
    """``"4 May 2028"``."""
    return f"{day.day} {day:%B %Y}"


def status_words(certificate: Certificate, today: date | None = None) -> str:
    """The status as the verification page states it: ``Valid``, ``Expired on 5 May 2028``,
    ``Revoked on 2 March 2026``, ``Superseded by a newer certificate``."""
    status = certificate.status_on(today or timezone.localdate())
    if status == CertificateStatus.REVOKED:
        return f"Revoked on {day_words(timezone.localdate(certificate.revoked_at))}"
    if status == CertificateStatus.SUPERSEDED:
        return "Superseded by a newer certificate"
    if status == CertificateStatus.EXPIRED:
        return f"Expired on {day_words(certificate.valid_until + timedelta(days=1))}"
    return "Valid"


def figure_words(key: str, value: float | None) -> str:
    """One key figure: ``"adhesion ratio 86 %"``, ``"coverage ratio on the crown 95 %"``."""
    try:
        metric, region = metrics.split_qualified(key)
    except (KeyError, ValueError):
        return f"{key} {value}"
    where = f" on {REGION_WORDS.get(region, region.replace('_', ' '))}" if region else ""
    return f"{metric.name.replace('_', ' ')}{where} {format_value(metric.name, value)}"


def key_figures_line(entry: dict[str, Any]) -> str:
    """One passed assignment's score and key figures in a line: ``"score 100; adhesion ratio
    86 %; coverage ratio 95 %"``."""
    parts = [f"score {entry.get('score', 0):.0f}"]
    parts += [figure_words(key, value) for key, value in (entry.get("key_figures") or {}).items()]
    return "; ".join(parts)


def certificate_document_fields(certificate: Certificate, *, verify_url: str,
                                today: date | None = None) -> dict[str, Any]:
    """The fields of ``lms.reports.documents.CertificateDocument`` for ``certificate``.

    verify_url  : the absolute address of its verification page (printed, and as the QR code)
    status_note : empty for a valid certificate, else its status in words, so that a PDF of
                  a revoked, superseded or expired one says so on its face
    """
    status = certificate.status_on(today or timezone.localdate())
    return {
        "holder": certificate.holder_name,
        "organisation": certificate.organisation.name if certificate.organisation else "",
        "course": certificate.course_title,
        "course_version": certificate.course_version,
        "issued": timezone.localdate(certificate.issued_at),
        "valid_until": certificate.valid_until,
        "passed": tuple((entry.get("assignment", ""), key_figures_line(entry)) for entry in certificate.passed),
        "code": certificate.code,
        "verify_url": verify_url,
        "status_note": "" if status == CertificateStatus.VALID else status_words(certificate, today),
        "issuer": ISSUER,
    }
