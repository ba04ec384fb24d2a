"""Registering job kinds, and what a handler is given when its job runs.

Each app registers its kinds in a module named ``jobs.py`` (``lms.jobs``' AppConfig imports
them all at start-up)::

    from lms.jobs.registry import JobContext, JobFailed, job_kind

    @job_kind("attempts.verify", title="Verification", max_tries=3)
    def attempt_verify(context: JobContext) -> dict:
        attempt = Attempt.objects.get(pk=context.subject.removeprefix("attempt:"))
        for step, total in replay(...):
            context.progress(step / total, f"replaying step {step:,} of {total:,}")
        if broken:
            raise JobFailed("The session log is damaged: ...")
        return {"passed": True}

A handler must be idempotent: it may run again after a worker died in the middle of it.
``JobFailed`` fails the job for good with its message as the error instructors read; any other
exception is tried again later (docs/jobs.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from datetime import timedelta

from django.conf import settings
from django.utils import timezone

from lms.jobs.kinds import JobFailed, JobKind, kind_get, kind_register
from lms.jobs.models import Job, JobStatus

__all__ = ["JobContext", "JobFailed", "job_kind", "kind_get"]

# Progress is written at most this often (seconds): a replay reports every step, the page
# needs a few updates a second at most.
PROGRESS_INTERVAL_S = 0.25

Handler = Callable[["JobContext"], dict | None]


def job_kind(name: str, *, title: str, max_tries: int = 5) -> Callable[[Handler], Handler]:
    """Register the decorated function as the handler of jobs of kind ``name``.

    title : what people see, e.g. "Attempt report"; max_tries : claims before it fails for good
    """

    def register(handler: Handler) -> Handler:
        kind_register(JobKind(name=name, title=title, max_tries=max_tries, handler=handler))
        return handler

    return register


class JobContext:
    """What a running handler knows of its job: the job, its subject, which try this is, and a
    way to report progress (which also tells the queue the worker is still alive)."""

    def __init__(self, job: Job) -> None:
        self.job = job
        self.subject: str = job.subject
        self.tries: int = job.tries
        self._written_at = float("-inf")

    def progress(self, fraction: float, text: str = "") -> None:
        """Report ``fraction`` (0 to 1, clamped) done, with ``text`` saying where, e.g.
        "replaying step 12 000 of 36 000". Written at most every PROGRESS_INTERVAL_S."""
        fraction = min(1.0, max(0.0, float(fraction)))
        self.job.progress, self.job.progress_text = fraction, text[:200]
        now = time.monotonic()
        if now - self._written_at < PROGRESS_INTERVAL_S:
            return
        self._written_at = now
        Job.objects.filter(pk=self.job.pk, status=JobStatus.RUNNING, worker=self.job.worker,
                           tries=self.job.tries).update(
            progress=fraction, progress_text=self.job.progress_text,
            lease_until=timezone.now() + timedelta(seconds=settings.JOBS_LEASE_S), updated_at=timezone.now())
