"""Reads of jobs: the jobs of a subject (for its page), one job by kind and subject."""

from __future__ import annotations

from django.db.models import QuerySet

from lms.jobs.models import Job


def jobs_for_subject(subject: str) -> QuerySet[Job]:
    """Every job on ``subject`` (e.g. "attempt:12"), oldest first."""
    return Job.objects.filter(subject=subject).order_by("created_at", "pk")


def job_for(kind: str, subject: str) -> Job | None:
    """The job of ``kind`` on ``subject``, or None if nobody asked for it."""
    return Job.objects.filter(kind=kind, subject=subject).first()
