"""Keeping xAPI statements in the outbox and delivering them to the LRS.

Queueing is idempotent on the statement id (one row per statement), and asks for a delivery
job (``xapi.deliver``, subject ``lrs``) in the same transaction when an LRS is configured. A
delivery pass sends what is unsent in batches; an LRS that is down or failing (no answer, 5xx,
a refused login) leaves every statement unsent with the error noted, and the pass raises
:class:`XapiDeliveryError` so that the job is tried again later: nothing is lost. A statement
the LRS rejects as invalid (400, or 422) is *refused*: kept with the LRS's answer, and not offered
again, so that it does not hold back the others.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from django.conf import settings
from django.db import transaction
from django.utils import timezone

from assignments.models import Attempt
from lms.accounts.models import Organisation
from lms.accounts.selectors import student_organisations
from lms.certification.models import Certificate
from lms.jobs.services import job_enqueue
from lms.xapi.lrs import Answer, Lrs, LrsUnreachable
from lms.xapi.models import XapiStatement
from lms.xapi.selectors import xapi_statements_unsent
from lms.xapi.statements import attempt_statements, certificate_statements

log = logging.getLogger(__name__)

DELIVER_KIND = "xapi.deliver"
DELIVER_SUBJECT = "lrs"
BATCH_SIZE = 50
ACCEPTED = (200, 204)
CONFLICT = 409  # the LRS already holds a statement with this id: it has it
# The statement is not valid: xAPI says 400; FastAPI-based LRSs (Ralph) answer 422.
INVALID = (400, 422)


class XapiDeliveryError(Exception):
    """The LRS could not take the statements now; they stay unsent, to be tried again."""


@dataclass(frozen=True)
class Delivery:
    """What one delivery pass did: statements accepted, refused as invalid, and still unsent."""

    sent: int
    refused: int
    unsent: int


def lrs_configured() -> Lrs | None:
    """The LRS of the settings, or None when ``XAPI_LRS_ENDPOINT`` is blank (statements are then
    kept for export only)."""
    endpoint = settings.XAPI_LRS_ENDPOINT.strip().rstrip("/")
    if not endpoint:
        return None
    return Lrs(endpoint=endpoint, key=settings.XAPI_LRS_KEY, secret=settings.XAPI_LRS_SECRET)


def xapi_delivery_request() -> None:
    """Ask for a delivery pass (in the caller's transaction) when an LRS is configured."""
    if lrs_configured() is not None:
        job_enqueue(kind=DELIVER_KIND, subject=DELIVER_SUBJECT, again=True)


def _keep(statements: list[dict], *, source: str, organisation: Organisation | None) -> list[XapiStatement]:
    kept = [XapiStatement.objects.get_or_create(
                statement_id=statement["id"],
                defaults={"statement": statement, "source": source, "organisation": organisation})[0]
            for statement in statements]
    xapi_delivery_request()
    return kept


@transaction.atomic
def xapi_queue_attempt(*, attempt: Attempt) -> list[XapiStatement]:
    """Keep the statements of the verified ``attempt`` (those already kept stay as they were);
    ValueError for an attempt that is not verified."""
    statements = attempt_statements(attempt)
    organisation = (attempt.station.organisation if attempt.station is not None
                    else student_organisations(attempt.student).order_by("name").first())
    return _keep(statements, source=f"attempt:{attempt.pk}", organisation=organisation)


@transaction.atomic
def xapi_queue_certificate(*, certificate: Certificate) -> list[XapiStatement]:
    """Keep the statement of ``certificate`` (kept once, however often this is called)."""
    return _keep(certificate_statements(certificate), source=f"certificate:{certificate.pk}",
                 organisation=certificate.organisation)


def _describe(answer: Answer) -> str:
    return f"HTTP {answer.status}: {answer.body}".strip()


def _mark_sent(rows: list[XapiStatement]) -> None:
    XapiStatement.objects.filter(pk__in=[row.pk for row in rows]).update(sent_at=timezone.now(), last_error="")


def _mark_failed(rows: list[XapiStatement], error: str) -> None:
    XapiStatement.objects.filter(pk__in=[row.pk for row in rows]).update(last_error=error)


def _deliver_one_by_one(lrs: Lrs, rows: list[XapiStatement]) -> tuple[int, int]:
    """Send each statement of a batch the LRS refused as a whole (a batch is all or nothing):
    returns (sent, refused); raises XapiDeliveryError when the LRS fails meanwhile."""
    sent = refused = 0
    for row in rows:
        try:
            answer = lrs.put_statement(row.statement)
        except LrsUnreachable as error:
            _mark_failed([row], str(error))
            raise XapiDeliveryError(str(error)) from error
        if answer.status in ACCEPTED or answer.status == CONFLICT:
            _mark_sent([row])
            sent += 1
        elif answer.status in INVALID:
            XapiStatement.objects.filter(pk=row.pk).update(refused_at=timezone.now(), last_error=_describe(answer))
            log.warning("xAPI statement %s (%s) refused by the LRS: %s", row.statement_id, row.source,
                        _describe(answer))
            refused += 1
        else:
            _mark_failed([row], _describe(answer))
            raise XapiDeliveryError(f"The LRS answered {_describe(answer)}")
    return sent, refused


def xapi_deliver(*, lrs: Lrs | None = None, batch_size: int = BATCH_SIZE) -> Delivery:
    """Send every unsent statement to ``lrs`` (default: the configured one) in batches of
    ``batch_size``. Not one transaction: each batch's outcome is stored as it comes, so a pass
    that fails half-way keeps what was sent. Running two passes at once is harmless (the
    statement ids are stable: an LRS keeps one of each).

    Raises ValueError when no LRS is configured, XapiDeliveryError when the LRS cannot take
    them now (the statements stay unsent, ``last_error`` says why)."""
    lrs = lrs or lrs_configured()
    if lrs is None:
        raise ValueError("No LRS is configured: set SOE_XAPI_LRS_ENDPOINT (docs/xapi.md).")
    sent = refused = 0
    while rows := list(xapi_statements_unsent()[:batch_size]):
        now = timezone.now()
        for row in rows:
            row.tries += 1
            row.last_tried_at = now
        XapiStatement.objects.bulk_update(rows, ["tries", "last_tried_at"])
        try:
            answer = lrs.post_statements([row.statement for row in rows])
        except LrsUnreachable as error:
            _mark_failed(rows, str(error))
            raise XapiDeliveryError(str(error)) from error
        if answer.status in ACCEPTED:
            _mark_sent(rows)
            sent += len(rows)
        elif answer.status in INVALID or answer.status == CONFLICT:
            batch_sent, batch_refused = _deliver_one_by_one(lrs, rows)
            sent, refused = sent + batch_sent, refused + batch_refused
        else:
            _mark_failed(rows, _describe(answer))
            raise XapiDeliveryError(f"The LRS answered {_describe(answer)}")
    return Delivery(sent=sent, refused=refused, unsent=xapi_statements_unsent().count())
