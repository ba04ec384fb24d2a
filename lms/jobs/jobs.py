"""The built-in job kind ``jobs.ping``: it does nothing but say which worker ran it and when,
so that tests and a deployment check can see that workers run."""

from __future__ import annotations

from django.utils import timezone
from django.utils.translation import gettext_lazy

from lms.jobs.registry import JobContext, job_kind

PING = "jobs.ping"


@job_kind(PING, title=gettext_lazy("Worker check"), max_tries=3)
def ping(context: JobContext) -> dict:
    """Any subject; returns {"worker": the worker's id, "at": ISO 8601 time}."""
    return {"worker": context.job.worker, "at": timezone.now().isoformat()}
