"""A job: one piece of background work on one subject, and everything people see of it.

The queue itself is django-tasks' database backend (``django_tasks_db``): a job is run by its
single task, :data:`lms.jobs.tasks.run_job`. This record adds what that queue lacks: one record
per kind and subject (so asking twice runs once), a lease that a dead worker lets expire,
tries and backoff, progress, and an error an instructor can read. The life of a job::

    queued ──claim──▶ running ──▶ done
      ▲                  │
      └── retry later ◀──┤ (an error, or the worker died: its lease ran out)
                         └──▶ failed (JobFailed, or max_tries reached)
"""

from __future__ import annotations

from django.db import models
from django.db.models import Q
from django.utils.translation import gettext_lazy as _

from lms.jobs.kinds import KIND_MAX_LENGTH, KINDS

SUBJECT_MAX_LENGTH = 200
ERROR_MAX_LENGTH = 500


class JobStatus(models.TextChoices):
    QUEUED = "queued", _("Waiting")
    RUNNING = "running", _("Running")
    DONE = "done", _("Done")
    FAILED = "failed", _("Failed")


class Job(models.Model):
    kind = models.CharField(max_length=KIND_MAX_LENGTH, help_text='The kind of work, e.g. "jobs.ping".')
    subject = models.CharField(max_length=SUBJECT_MAX_LENGTH, help_text='What it works on, e.g. "attempt:12".')
    status = models.CharField(max_length=8, choices=JobStatus.choices, default=JobStatus.QUEUED)
    tries = models.PositiveIntegerField(default=0, help_text="How many times a worker has claimed it.")
    max_tries = models.PositiveIntegerField(default=5, help_text="Claims before it fails for good.")
    again = models.BooleanField(default=False, help_text="Asked for again while running: it runs once more after.")
    progress = models.FloatField(default=0.0, help_text="0 to 1.")
    progress_text = models.CharField(max_length=200, blank=True)
    error = models.CharField(max_length=ERROR_MAX_LENGTH, blank=True,
                             help_text="What went wrong, for an instructor to read.")
    error_detail = models.TextField(blank=True, help_text="The traceback, for an administrator.")
    outcome = models.JSONField(null=True, blank=True, help_text="What the job returned.")
    lease_until = models.DateTimeField(null=True, blank=True,
                                       help_text="A running job whose lease has passed lost its worker.")
    worker = models.CharField(max_length=64, blank=True, help_text="The worker that claimed it last.")
    task_id = models.UUIDField(null=True, blank=True, editable=False,
                               help_text="The django-tasks task that is to run it next.")
    run_after = models.DateTimeField(help_text="Not claimed before this time (the backoff of a retry).")
    created_at = models.DateTimeField(auto_now_add=True)
    started_at = models.DateTimeField(null=True, blank=True)
    finished_at = models.DateTimeField(null=True, blank=True)
    updated_at = models.DateTimeField(auto_now=True)

    class Meta:
        ordering = ["-updated_at", "-pk"]
        constraints = [
            models.UniqueConstraint(fields=["kind", "subject"], name="job_one_per_kind_and_subject"),
            models.CheckConstraint(condition=Q(status__in=JobStatus.values), name="job_status_known"),
            models.CheckConstraint(condition=Q(progress__gte=0.0, progress__lte=1.0), name="job_progress_0_to_1"),
            models.CheckConstraint(condition=Q(max_tries__gte=1), name="job_max_tries_at_least_1"),
            models.CheckConstraint(condition=~Q(status=JobStatus.RUNNING) | Q(lease_until__isnull=False),
                                   name="job_running_has_lease"),
        ]
        indexes = [models.Index(fields=["status", "run_after"], name="job_status_run_after")]

    def __str__(self) -> str:
        return f"{self.kind} {self.subject} ({self.status})"

    @property
    def active(self) -> bool:
        """Waiting or running: a page showing it has an outcome still to come."""
        return self.status in (JobStatus.QUEUED, JobStatus.RUNNING)

    @property
    def percent(self) -> int:
        """Progress in whole per cent."""
        return round(self.progress * 100)

    @property
    def title(self) -> str:
        """The kind's title (the kind's name if no code registers it any more)."""
        kind = KINDS.get(self.kind)
        return str(kind.title) if kind is not None else self.kind
