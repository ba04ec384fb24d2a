"""The delivery job: ``xapi.deliver`` (subject ``lrs``) sends the outbox to the configured LRS.

An LRS that is down makes the job raise, so it is tried again with the jobs' backoff; its
statements wait in the outbox meanwhile. Idempotent: what was sent is not sent again, and what
is sent twice (a worker that died mid-pass) the LRS keeps once.
"""

from __future__ import annotations

from django.utils.translation import gettext_lazy

from lms.jobs.registry import JobContext, JobFailed, job_kind
from lms.xapi.services import DELIVER_KIND, lrs_configured, xapi_deliver

# Enough tries, with the jobs' doubling backoff (JOBS_BACKOFF_S, JOBS_BACKOFF_MAX_S), to ride out
# an LRS that is down for hours; after that the next statement queued, or `manage.py
# xapi_deliver`, starts again.
MAX_TRIES = 20


@job_kind(DELIVER_KIND, title=gettext_lazy("xAPI delivery"), max_tries=MAX_TRIES)
def xapi_deliver_job(context: JobContext) -> dict | None:
    """Send the unsent statements; returns ``{"sent", "refused", "unsent"}``."""
    lrs = lrs_configured()
    if lrs is None:
        raise JobFailed("No LRS is configured (SOE_XAPI_LRS_ENDPOINT is blank); the statements are kept.")
    delivery = xapi_deliver(lrs=lrs)
    return {"sent": delivery.sent, "refused": delivery.refused, "unsent": delivery.unsent}
