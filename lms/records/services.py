"""Writes of training records: asking for an export to be made as a job, making it, pruning.

An export of up to ``RECORDS_EXPORT_INLINE_MAX`` certificates is streamed to the browser
there and then (``lms.records.views``); a larger one becomes an :class:`Export` and a
``records.export`` job (:func:`export_request`), which writes the file (:func:`export_make`)
with its progress; its requester downloads it from the records page when it is ready.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from datetime import date, datetime, timedelta

from django.contrib.auth.models import AbstractBaseUser
from django.core.files import File
from django.db import transaction
from django.utils import timezone
from django.utils.text import slugify

from lms.jobs.services import job_enqueue
from lms.records.exports import FORMATS, export_write
from lms.records.models import Export, ExportFormat
from lms.records.selectors import RecordFilter, Viewer, records_for, records_organisations

JOB_KIND = "records.export"
# Exports older than this may be deleted (manage.py records_prune).
EXPORT_KEEP = timedelta(days=7)


def export_filename(viewer: Viewer, record_filter: RecordFilter, export_format: str, *,
                    today: date | None = None) -> str:
    """``soe-records-<organisation>-<date>.<ext>``: the organisation the filter names, or the
    viewer's one organisation, else ``all``."""
    today = today or timezone.localdate()
    organisations = records_organisations(viewer)
    if record_filter.organisation_ids:
        organisations = organisations.filter(pk__in=record_filter.organisation_ids)
    names = list(organisations.values_list("slug", flat=True)[:2])
    label = slugify(names[0]) if len(names) == 1 else "all"
    return f"soe-records-{label}-{today.isoformat()}.{FORMATS[export_format].extension}"


@transaction.atomic
def export_request(*, requested_by: AbstractBaseUser, record_filter: RecordFilter, export_format: str,
                   include_reports: bool = False) -> Export:
    """An export of what ``record_filter`` shows ``requested_by``, made by a job; ValueError
    for an unknown format."""
    if export_format not in ExportFormat.values:
        raise ValueError(f"Unknown export format {export_format!r}; one of {', '.join(ExportFormat.values)}.")
    export = Export.objects.create(
        requested_by=requested_by, filter=record_filter.to_json(), format=export_format,
        include_reports=include_reports and export_format == ExportFormat.ZIP,
        filename=export_filename(requested_by, record_filter, export_format))
    job_enqueue(kind=JOB_KIND, subject=export.subject)
    return export


def export_make(*, export: Export, progress: Callable[[int, int], None] | None = None) -> Export:
    """Write ``export``'s file from the records its requester may see now, calling
    ``progress(done, total)`` after each certificate. Idempotent: a finished export is left."""
    if export.ready:
        return export
    queryset = records_for(export.requested_by, RecordFilter.from_json(export.filter))
    total = queryset.count()

    def step(done: int) -> None:
        if progress is not None:
            progress(done, total)

    # Written to a temporary file first so that a failure leaves no half file behind.
    with tempfile.TemporaryFile() as scratch:
        export_write(export.format, queryset, scratch, include_reports=export.include_reports, progress=step)
        scratch.seek(0)
        with transaction.atomic():
            export.file.save(export.filename, File(scratch), save=False)
            export.rows, export.finished_at = total, timezone.now()
            export.save(update_fields=["file", "rows", "finished_at"])
    return export


@transaction.atomic
def exports_prune(*, now: datetime | None = None) -> int:
    """Delete the exports older than EXPORT_KEEP, their files too; returns how many."""
    cutoff = (now or timezone.now()) - EXPORT_KEEP
    old = list(Export.objects.filter(created_at__lt=cutoff))
    for export in old:
        if export.file:
            export.file.delete(save=False)
        export.delete()
    return len(old)
