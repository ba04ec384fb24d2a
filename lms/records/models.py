"""Exports of training records that run as a job: what was asked for, by whom, and the file.

An :class:`Export` is written when an export is larger than ``RECORDS_EXPORT_INLINE_MAX``
certificates: the ``records.export`` job (``lms/records/jobs.py``) writes its file and counts
its rows. Its filter is kept as asked for (``RecordFilter.to_json``); whose certificates it
holds is decided again when the job runs, from the requester's roles at that moment
(``lms.records.selectors.records_for``), so that a role taken away meanwhile also takes away
what the export would have held.
"""

from __future__ import annotations

from django.conf import settings
from django.db import models
from django.db.models import Q
from django.utils.translation import gettext_lazy as _


class ExportFormat(models.TextChoices):
    CSV = "csv", "CSV"
    JSON = "json", "JSON"
    ZIP = "zip", _("ZIP of certificate PDFs")
    XAPI = "xapi", _("xAPI statements")
    BADGES = "badges", _("Open Badges credentials")


class Export(models.Model):
    """One export asked for on the records page.

    filter      : the filter as asked (``RecordFilter.to_json()``)
    filename    : what the download is called, e.g. ``soe-records-company-a-2026-05-04.zip``
    rows        : how many certificates it holds (None until written)
    finished_at : when its file was written (None while it is being made)
    """

    requested_by = models.ForeignKey(settings.AUTH_USER_MODEL, on_delete=models.CASCADE,
                                     related_name="records_exports")
    filter = models.JSONField(default=dict, blank=True)
    format = models.CharField(max_length=10, choices=ExportFormat.choices)
    include_reports = models.BooleanField(default=False)
    filename = models.CharField(max_length=200)
    file = models.FileField(upload_to="records-exports/%Y/%m/", blank=True)
    rows = models.PositiveIntegerField(null=True, blank=True)
    created_at = models.DateTimeField(auto_now_add=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at", "-pk"]
        constraints = [
            models.CheckConstraint(condition=Q(format__in=ExportFormat.values), name="records_export_format_known"),
            models.CheckConstraint(condition=Q(finished_at__isnull=True) | (Q(rows__isnull=False) & ~Q(file="")),
                                   name="records_export_finished_with_file"),
        ]

    def __str__(self) -> str:
        return self.filename

    @property
    def subject(self) -> str:
        """The subject of its job: ``export:<id>``."""
        return f"export:{self.pk}"

    @property
    def ready(self) -> bool:
        return self.finished_at is not None and bool(self.file)
