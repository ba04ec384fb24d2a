"""Writes of jobs: asking for one, trying a failed one again, recovering the jobs of dead
workers, and running the queue in this process.

Asking is idempotent: :func:`job_enqueue` keeps one job per kind and subject (the unique
constraint decides between two that ask at once). Running is :func:`job_run`
(:mod:`lms.jobs.tasks`), the body of the one django-tasks task.
"""

from __future__ import annotations

import os
from datetime import datetime

from django.db import IntegrityError, transaction
from django.db.models import Exists, OuterRef, Q, QuerySet
from django.utils import timezone
from django_tasks import DEFAULT_TASK_BACKEND_ALIAS, DEFAULT_TASK_QUEUE_NAME, TaskResultStatus
from django_tasks_db.management.commands.db_worker import Worker
from django_tasks_db.models import DBTaskResult
from django_tasks_db.utils import exclusive_transaction

from lms.jobs.kinds import kind_get
from lms.jobs.models import SUBJECT_MAX_LENGTH, Job, JobStatus
from lms.jobs.tasks import (
    WorkerStopped,
    backoff,
    job_requeue,
    job_run,
    job_schedule,
    lease,
    run_job,
)

__all__ = ["job_enqueue", "job_retry", "job_run", "jobs_recover", "jobs_run_pending"]


@transaction.atomic
def job_enqueue(*, kind: str, subject: str, again: bool = False) -> Job:
    """The job of ``kind`` on ``subject``, queued if there was none.

    A job that exists is returned as it is: queued or running, it will finish; done, its work
    is done; failed, it stays failed (an instructor reads why; :func:`job_retry` tries again).
    ``again=True`` asks for the work to be done once more, for inputs that changed (a report
    after a grade override): a done or failed job is queued afresh; a running one is marked to
    run once more when this run ends (it may have read the old inputs); a queued one has not
    started and is left as it is. An unknown kind or a bad subject is a ValueError.
    """
    spec = kind_get(kind)
    if not subject or len(subject) > SUBJECT_MAX_LENGTH or subject != subject.strip():
        raise ValueError(f"A job subject is 1 to {SUBJECT_MAX_LENGTH} characters without spaces around "
                         f"it, not {subject!r}.")
    job = Job.objects.select_for_update().filter(kind=kind, subject=subject).first()
    if job is None:
        try:
            with transaction.atomic():
                job = Job.objects.create(kind=kind, subject=subject, max_tries=spec.max_tries,
                                         run_after=timezone.now())
        except IntegrityError:  # another process created it since we looked: that one is the job
            job = Job.objects.select_for_update().get(kind=kind, subject=subject)
        else:
            job_schedule(job)
            return job
    if not again:
        return job
    if job.status in (JobStatus.DONE, JobStatus.FAILED):
        job_requeue(job)
    elif job.status == JobStatus.RUNNING and not job.again:
        job.again = True
        job.save(update_fields=["again", "updated_at"])
    return job


@transaction.atomic
def job_retry(*, job: Job) -> Job:
    """Queue the failed ``job`` afresh, with all its tries; ValueError if it has not failed."""
    current = Job.objects.select_for_update().get(pk=job.pk)
    if current.status != JobStatus.FAILED:
        raise ValueError(f"Only a failed job can be tried again; this one is {current.get_status_display().lower()}.")
    job_requeue(current)
    return current


def jobs_recover(*, now: datetime | None = None) -> int:
    """Put right what dead workers left; returns how many jobs it touched.

    A running job whose lease has expired lost its worker: it is queued again after the
    backoff, or fails for good once it has been claimed max_tries times; the task row its worker
    left running is marked failed (django-tasks-db would keep it running for ever). A queued
    job without a live task (none ready, none running for less than a lease) gets a new one.
    Workers call this every JOBS_LEASE_S / 3 seconds; running it in several at once is safe.
    """
    now = now or timezone.now()
    touched = 0
    for job_id in Job.objects.filter(status=JobStatus.RUNNING, lease_until__lt=now).values_list("pk", flat=True):
        touched += _recover_expired(job_id, now)
    orphans = Job.objects.filter(status=JobStatus.QUEUED).exclude(Exists(_live_tasks(now).filter(pk=OuterRef("task_id"))))
    for job_id in orphans.values_list("pk", flat=True):
        touched += _recover_orphan(job_id, now)
    return touched


@transaction.atomic
def _recover_expired(job_id: int, now: datetime) -> int:
    job = Job.objects.select_for_update().filter(pk=job_id, status=JobStatus.RUNNING, lease_until__lt=now).first()
    if job is None:  # finished, renewed, or recovered by another worker meanwhile
        return 0
    if job.task_id is not None:
        DBTaskResult.objects.filter(pk=job.task_id, status=TaskResultStatus.RUNNING).update(
            status=TaskResultStatus.FAILED, finished_at=now,
            exception_class_path=f"{WorkerStopped.__module__}.{WorkerStopped.__qualname__}",
            traceback=f"The worker {job.worker} stopped while it ran this task.")
    stopped = f"The worker running it stopped {job.tries} time{'s' if job.tries != 1 else ''}."
    job.lease_until = None
    if job.tries >= job.max_tries:
        job.status, job.error, job.finished_at = JobStatus.FAILED, stopped, now
        job.save()
        return 1
    job.status, job.error, job.run_after = JobStatus.QUEUED, stopped, now + backoff(job.tries)
    job.save()
    job_schedule(job)
    return 1


@transaction.atomic
def _recover_orphan(job_id: int, now: datetime) -> int:
    job = Job.objects.select_for_update().filter(pk=job_id, status=JobStatus.QUEUED).first()
    # Looked at again under the lock: another worker may have given it a task meanwhile.
    if job is None or (job.task_id is not None and _live_tasks(now).filter(pk=job.task_id).exists()):
        return 0
    job_schedule(job)
    return 1


def _live_tasks(now: datetime) -> QuerySet[DBTaskResult]:
    """The run_job tasks that will still run, or are being run by a worker that lives."""
    return DBTaskResult.objects.filter(task_path=run_job.module_path).filter(
        Q(status=TaskResultStatus.READY) | Q(status=TaskResultStatus.RUNNING, started_at__gte=now - lease()))


def jobs_run_pending(*, limit: int | None = None) -> int:
    """Run the jobs' tasks that are due, here, one after another, until none is left or
    ``limit`` have run; returns how many tasks ran. Each goes the way a worker's does:
    django-tasks-db's claim of the task row and its ``Worker.run_task``, then :func:`job_run`'s
    claim of the job. For tests and one-off use; ``manage.py jobs_worker`` is the worker."""
    worker_id = f"here-{os.getpid()}"
    worker = Worker(queue_names=[DEFAULT_TASK_QUEUE_NAME], interval=0, batch=True,
                    backend_name=DEFAULT_TASK_BACKEND_ALIAS, startup_delay=False, max_tasks=None,
                    worker_id=worker_id, excluded_queue_names=[])
    ran = 0
    while limit is None or ran < limit:
        with exclusive_transaction(DBTaskResult.objects.db):
            task_row = DBTaskResult.objects.ready().filter(task_path=run_job.module_path).get_locked()
            if task_row is None:
                return ran
            task_row.claim(worker_id)
        worker.run_task(task_row)
        ran += 1
    return ran
