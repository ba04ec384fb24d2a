"""A certificate in words: its status, its key figures, and the fields of its PDF.

The verification page, the certificate pages and the PDF (``lms.reports``) say the same things
the same way, in the active language; they all take them from here.
"""

from __future__ import annotations

from datetime import date, timedelta
from typing import Any

from django.utils import timezone, translation
from django.utils.formats import date_format
from django.utils.translation import gettext as _
from django.utils.translation import gettext_lazy

from assignments.wording import format_value, region_words
from lms.accounts.selectors import language_of
from lms.certification.models import Certificate, CertificateStatus
from lms.reports.documents import CertificateDocument
from lms.reports.pdf import certificate_pdf
from simulator import metrics

ISSUER = "SOE"


def day_words(day: date) -> str:
    """``"4 May 2028"`` (``"4 maj 2028"`` in Swedish)."""
    return date_format(day, "j F Y")


def status_words(certificate: Certificate, today: date | None = None) -> str:
    """The status as the verification page states it: ``Valid``, ``Expired on 5 May 2028``,
    ``Revoked on 2 March 2026``, ``Superseded by a newer certificate``."""
    status = certificate.status_on(today or timezone.localdate())
    if status == CertificateStatus.REVOKED:
        return _("Revoked on %(day)s") % {"day": day_words(timezone.localdate(certificate.revoked_at))}
    if status == CertificateStatus.SUPERSEDED:
        return _("Superseded by a newer certificate")
    if status == CertificateStatus.EXPIRED:
        return _("Expired on %(day)s") % {"day": day_words(certificate.valid_until + timedelta(days=1))}
    return _("Valid")


# Every metric as a key figure of a certificate names it: short words for the statistics key (the
# key itself is stored and never changes; this is only its label, in the active language).
FIGURE_LABELS = {
    metrics.TIME_S.name: gettext_lazy("time"),
    metrics.SPRAY_TIME_S.name: gettext_lazy("spray time"),
    metrics.SPRAYED_M3.name: gettext_lazy("sprayed"),
    metrics.ADHERED_M3.name: gettext_lazy("adhered"),
    metrics.REBOUND_M3.name: gettext_lazy("rebound"),
    metrics.OVERSPRAY_M3.name: gettext_lazy("overspray"),
    metrics.FALLOUT_M3.name: gettext_lazy("fall-out"),
    metrics.ADHESION_RATIO.name: gettext_lazy("adhesion ratio"),
    metrics.WASTE_RATIO.name: gettext_lazy("waste ratio"),
    metrics.PUMP_MEAN_M3H.name: gettext_lazy("pump mean"),
    metrics.ACCELERATOR_MEAN_PCT.name: gettext_lazy("accelerator mean"),
    metrics.THICKNESS_MEAN_MM.name: gettext_lazy("thickness mean"),
    metrics.THICKNESS_MIN_MM.name: gettext_lazy("thickness min"),
    metrics.THICKNESS_P10_MM.name: gettext_lazy("thickness p10"),
    metrics.THICKNESS_MAX_MM.name: gettext_lazy("thickness max"),
    metrics.THICKNESS_CV.name: gettext_lazy("thickness cv"),
    metrics.COVERAGE_RATIO.name: gettext_lazy("coverage ratio"),
    metrics.OVERTHICK_RATIO.name: gettext_lazy("overthick ratio"),
    metrics.WASHED_RATIO.name: gettext_lazy("washed ratio"),
    metrics.CORNER_COVERAGE_RATIO.name: gettext_lazy("corner coverage ratio"),
    metrics.MEAN_DISTANCE_M.name: gettext_lazy("mean distance"),
    metrics.MEAN_ANGLE_DEG.name: gettext_lazy("mean angle"),
    metrics.GOOD_POSE_RATIO.name: gettext_lazy("good pose ratio"),
    metrics.BOTTOM_UP_SCORE.name: gettext_lazy("bottom up score"),
    metrics.PATH_LENGTH_M.name: gettext_lazy("path length"),
    metrics.COLLISIONS.name: gettext_lazy("collisions"),
    metrics.FALLOUT_EVENTS.name: gettext_lazy("fallout events"),
    metrics.BALLOONS_HIT.name: gettext_lazy("balloons hit"),
    metrics.SEQUENCE_ERRORS.name: gettext_lazy("sequence errors"),
    metrics.PROCEDURE_CYCLES.name: gettext_lazy("procedure cycles"),
}


def figure_words(key: str, value: float | None) -> str:
    """One key figure: ``"adhesion ratio 86 %"``, ``"coverage ratio on the crown 95 %"``."""
    try:
        metric, region = metrics.split_qualified(key)
    except (KeyError, ValueError):
        return f"{key} {value}"
    label = FIGURE_LABELS.get(metric.name)
    label = str(label) if label is not None else metric.name.replace("_", " ")
    if region:
        label = _("%(figure)s on %(region)s") % {"figure": label, "region": region_words(region)}
    return f"{label} {format_value(metric.name, value)}"


def key_figures_line(entry: dict[str, Any]) -> str:
    """One passed assignment's score and key figures in a line: ``"score 100; adhesion ratio
    86 %; coverage ratio 95 %"``."""
    parts = [_("score %(score)s") % {"score": f"{entry.get('score', 0):.0f}"}]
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


def certificate_pdf_bytes(certificate: Certificate, *, verify_url: str, page_size: str = "A4",
                          today: date | None = None) -> bytes:
    """The certificate's PDF in its holder's language (their profile's; English without one),
    whoever asks for it: the same certificate reads the same on every download."""
    with translation.override(language_of(certificate.holder)):
        fields = certificate_document_fields(certificate, verify_url=verify_url, today=today)
        return certificate_pdf(CertificateDocument(**fields), page_size=page_size)
