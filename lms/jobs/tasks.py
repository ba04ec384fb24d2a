"""The one django-tasks task, :data:`run_job`, and what it does with a job.

:func:`job_run` claims the job with one conditional UPDATE (queued and due, or running with an
expired lease), so a task delivered twice, or two workers holding tasks for the same job, run
the handler once. While the handler runs, a thread renews the lease every JOBS_LEASE_S / 3
seconds, so a long handler that reports no progress is not taken for dead. Every later write
is fenced by (status running, worker, tries): a worker that lost its lease cannot overwrite the
work of the one that took the job over.

Test failpoint: with ``SOE_JOBS_FAILPOINT=hang-after-claim`` in the environment a worker sleeps
for ever right after it has claimed a job, before the handler or the lease renewal starts; the
fault tests kill it there (SIGKILL) and check that another worker runs the job once its lease
has expired.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
import traceback
from datetime import timedelta

from django.conf import settings
from django.db import connection, transaction
from django.db.models import F, Q, QuerySet
from django.utils import timezone
from django_tasks import TaskContext, task

from lms.jobs.kinds import KINDS, JobFailed
from lms.jobs.models import ERROR_MAX_LENGTH, Job, JobStatus
from lms.jobs.registry import JobContext

log = logging.getLogger(__name__)

FAILPOINT_ENV = "SOE_JOBS_FAILPOINT"
FAILPOINT_HANG_AFTER_CLAIM = "hang-after-claim"
NOT_CLAIMED = "not claimed"  # run_job's result when another worker has the job, or it is finished
LEASE_LOST = "lease lost"  # ... when this worker's lease ran out and another took the job over


class WorkerStopped(Exception):
    """Recorded on a task row whose worker died while running it (lms.jobs.services.jobs_recover)."""


def lease() -> timedelta:
    return timedelta(seconds=settings.JOBS_LEASE_S)


def backoff(tries: int) -> timedelta:
    """The wait before the next try after ``tries`` claims: JOBS_BACKOFF_S doubling, capped."""
    seconds = settings.JOBS_BACKOFF_S * 2 ** max(0, min(tries - 1, 30))
    return timedelta(seconds=min(seconds, settings.JOBS_BACKOFF_MAX_S))


@task(takes_context=True)
def run_job(context: TaskContext, job_id: int) -> str:
    """Run job ``job_id`` on the worker that took this task (see :func:`job_run`)."""
    return job_run(job_id=job_id, worker_id=context.task_result.worker_ids[-1])


def job_schedule(job: Job) -> None:
    """Enqueue the task that runs ``job`` at its ``run_after``. Called inside the transaction
    that queued the job: the task row is in the same database, so it commits with the job or
    not at all (an ``on_commit`` hook could be lost between the two)."""
    run_after = job.run_after if job.run_after > timezone.now() else None
    result = run_job.using(run_after=run_after).enqueue(job.pk)
    job.task_id = result.id
    Job.objects.filter(pk=job.pk).update(task_id=result.id)


def job_requeue(job: Job) -> None:
    """Make ``job`` a fresh one, due now (no tries, progress, error or outcome kept), and
    schedule it. The caller holds the row locked in a transaction."""
    kind = KINDS.get(job.kind)
    job.status, job.tries, job.again = JobStatus.QUEUED, 0, False
    job.max_tries = kind.max_tries if kind is not None else job.max_tries
    job.progress, job.progress_text, job.error, job.error_detail, job.outcome = 0.0, "", "", "", None
    job.lease_until, job.started_at, job.finished_at = None, None, None
    job.run_after = timezone.now()
    job.save()
    job_schedule(job)


def job_run(*, job_id: int, worker_id: str) -> str:
    """Claim job ``job_id`` for ``worker_id`` and run it; returns the status this try left it
    in, NOT_CLAIMED when it was not there to claim (running elsewhere, finished, or not yet
    due), or LEASE_LOST."""
    job = _claim(job_id, worker_id)
    if job is None:
        return NOT_CLAIMED
    if os.environ.get(FAILPOINT_ENV) == FAILPOINT_HANG_AFTER_CLAIM:
        log.warning("job %s %s: claimed, now hanging (%s=%s)", job.kind, job.subject, FAILPOINT_ENV,
                    FAILPOINT_HANG_AFTER_CLAIM)
        while True:
            time.sleep(3600)
    log.info("job %s %s: started, try %d of %d, on %s", job.kind, job.subject, job.tries, job.max_tries, worker_id)
    started = time.monotonic()
    kind = KINDS.get(job.kind)
    if kind is None:
        status = _fail(job, f"SOE has no job kind {job.kind!r} any more.", "", retry=False)
    else:
        with _LeaseRenewal(job):
            try:
                outcome = kind.handler(JobContext(job))
                _check_outcome(outcome)
            except JobFailed as error:
                status = _fail(job, _one_line(str(error)) or "The job failed.", traceback.format_exc(), retry=False)
            except Exception as error:  # any other error may pass: tried again later
                status = _fail(job, _one_line(f"{type(error).__name__}: {error}"), traceback.format_exc(),
                               retry=True)
            else:
                status = _finish(job, status=JobStatus.DONE, progress=1.0, outcome=outcome, error="",
                                 error_detail="")
    seconds = time.monotonic() - started
    if status == JobStatus.FAILED:
        log.warning("job %s %s: failed for good after %.1f s, try %d: %s", job.kind, job.subject, seconds,
                    job.tries, job.error)
    elif status == JobStatus.QUEUED:
        log.warning("job %s %s: error after %.1f s, try %d, tried again at %s: %s", job.kind, job.subject,
                    seconds, job.tries, job.run_after.isoformat(timespec="seconds"), job.error)
    else:
        log.info("job %s %s: %s after %.1f s, try %d", job.kind, job.subject, status, seconds, job.tries)
    return status


def _claim(job_id: int, worker_id: str) -> Job | None:
    now = timezone.now()
    due = (Q(status=JobStatus.QUEUED, run_after__lte=now)
           | Q(status=JobStatus.RUNNING, lease_until__lt=now, tries__lt=F("max_tries")))
    claimed = Job.objects.filter(due, pk=job_id).update(
        status=JobStatus.RUNNING, tries=F("tries") + 1, lease_until=now + lease(), worker=worker_id[:64],
        started_at=now, finished_at=None, progress=0.0, progress_text="", updated_at=now)
    return Job.objects.get(pk=job_id) if claimed else None


def _fenced(job: Job) -> QuerySet[Job]:
    """The job's row while it is still this worker's claim."""
    return Job.objects.filter(pk=job.pk, status=JobStatus.RUNNING, worker=job.worker, tries=job.tries)


def _fail(job: Job, error: str, detail: str, *, retry: bool) -> str:
    if retry and job.tries < job.max_tries:
        return _finish(job, status=JobStatus.QUEUED, error=error, error_detail=detail,
                       run_after=timezone.now() + backoff(job.tries))
    if retry:
        error = f"{error} (tried {job.tries} times)"
    return _finish(job, status=JobStatus.FAILED, error=error[:ERROR_MAX_LENGTH], error_detail=detail)


@transaction.atomic
def _finish(job: Job, *, status: str, **fields) -> str:
    """Store the end of this try (done, failed, or queued for the next try) unless the claim was
    lost meanwhile; a job asked for again while it ran is queued afresh once it has finished."""
    current = _fenced(job).select_for_update().first()
    if current is None:
        log.warning("job %s %s: %s lost its lease before it finished; what it did is dropped",
                    job.kind, job.subject, job.worker)
        return LEASE_LOST
    for name, value in {"status": status, "lease_until": None, **fields}.items():
        setattr(current, name, value)
        setattr(job, name, value)
    if status != JobStatus.QUEUED:
        current.finished_at = job.finished_at = timezone.now()
    if status in (JobStatus.DONE, JobStatus.FAILED) and current.again:
        current.save()
        log.info("job %s %s: asked for again while it ran, queued afresh", job.kind, job.subject)
        job_requeue(current)
        return status
    current.save()
    if status == JobStatus.QUEUED:
        job_schedule(current)
    return status


def _check_outcome(outcome: object) -> None:
    if outcome is not None and not isinstance(outcome, dict):
        raise JobFailed(f"The job returned a {type(outcome).__name__}, not a dict.")
    try:
        json.dumps(outcome)
    except (TypeError, ValueError) as error:
        raise JobFailed(f"The job's outcome cannot be stored: {error}.") from error


def _one_line(text: str) -> str:
    return " ".join(text.split())[:ERROR_MAX_LENGTH]


class _LeaseRenewal:
    """A thread that renews the job's lease every JOBS_LEASE_S / 3 seconds while the handler runs.

    It touches the database only when a renewal is due, so a handler shorter than that never
    opens a second connection."""

    def __init__(self, job: Job) -> None:
        self._job = job
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._renew, name=f"job-{job.pk}-lease", daemon=True)

    def __enter__(self) -> _LeaseRenewal:
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stop.set()
        self._thread.join()

    def _renew(self) -> None:
        try:
            while not self._stop.wait(settings.JOBS_LEASE_S / 3):
                _fenced(self._job).update(lease_until=timezone.now() + lease())
        except Exception:  # the worker goes on; at worst the job is taken for dead and run again
            log.exception("job %s %s: the lease could not be renewed", self._job.kind, self._job.subject)
        finally:
            connection.close()
