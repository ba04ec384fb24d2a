"""``manage.py export_records``: one organisation's certification records to a file, for
scheduled exports (cron, a systemd timer).

    python manage.py export_records --organisation "Company A" --format csv --since 2026-01-01 --out a.csv

The records are those of the records page and its exports (``lms.records.selectors``), seen
by the system viewer: every certificate issued in that organisation. The file is written
beside ``--out`` under another name and renamed when complete, so a failed export leaves
nothing (and an earlier file as it was).
"""

from __future__ import annotations

import os
import tempfile
from datetime import date
from pathlib import Path

from django.core.management.base import BaseCommand, CommandError, CommandParser

from lms.accounts.models import Organisation
from lms.certification.models import CertificateStatus
from lms.records.exports import export_chunks, export_write
from lms.records.models import ExportFormat
from lms.records.selectors import SYSTEM, RecordFilter, records_for


def _day(text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError as error:
        raise CommandError(f"{text!r} is not a date YYYY-MM-DD.") from error


def organisation_named(name_or_id: str) -> Organisation:
    """The organisation with that id, name or slug (case does not matter); CommandError if none."""
    text = name_or_id.strip()
    found = Organisation.objects.filter(pk=int(text)).first() if text.isdigit() else None
    found = found or Organisation.objects.filter(name__iexact=text).first() \
        or Organisation.objects.filter(slug__iexact=text).first()
    if found is None:
        raise CommandError(f"There is no organisation {name_or_id!r} (give its name, slug or id).")
    return found


class Command(BaseCommand):
    help = "Export one organisation's certification records as CSV, JSON, a ZIP of PDFs, xAPI or Open Badges."

    def add_arguments(self, parser: CommandParser) -> None:
        parser.add_argument("--organisation", required=True, help="The organisation's name, slug or id.")
        parser.add_argument("--format", required=True, choices=ExportFormat.values,
                            help="csv, json, zip (certificate PDFs), xapi (JSON lines) or badges (JSON array).")
        parser.add_argument("--since", type=str, help="First day of issue, YYYY-MM-DD (inclusive).")
        parser.add_argument("--until", type=str, help="Last day of issue, YYYY-MM-DD (inclusive).")
        parser.add_argument("--course", type=int, help="Only this course (its id).")
        parser.add_argument("--status", choices=CertificateStatus.values, help="Only certificates with this status today.")
        parser.add_argument("--include-reports", action="store_true",
                            help="zip only: add each passed attempt's report PDF.")
        parser.add_argument("--out", required=True, help='The file to write; "-" for standard output (text formats).')

    def handle(self, *args, **options) -> None:
        organisation = organisation_named(options["organisation"])
        export_format = options["format"]
        record_filter = RecordFilter(
            organisation_ids=(organisation.pk,), course_id=options["course"], status=options["status"] or "",
            issued_from=_day(options["since"]) if options["since"] else None,
            issued_to=_day(options["until"]) if options["until"] else None)
        if record_filter.issued_from and record_filter.issued_to and record_filter.issued_from > record_filter.issued_to:
            raise CommandError("--since is after --until.")
        if options["include_reports"] and export_format != ExportFormat.ZIP:
            raise CommandError("--include-reports goes with --format zip only.")
        queryset = records_for(SYSTEM, record_filter)
        write = {"include_reports": options["include_reports"]}
        out = options["out"]
        if out == "-":
            if export_format == ExportFormat.ZIP:
                raise CommandError("A ZIP is not written to standard output; give --out a file name.")
            # Each chunk of a text format is whole characters: it decodes on its own.
            for chunk in export_chunks(export_format, queryset, **write):
                self.stdout.write(chunk.decode("utf-8"), ending="")
            return
        target = Path(out)
        if not target.parent.is_dir():
            raise CommandError(f"The folder {target.parent} does not exist.")
        handle, scratch = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part")
        try:
            with os.fdopen(handle, "wb") as destination:
                written = export_write(export_format, queryset, destination, **write)
            os.replace(scratch, target)
        except BaseException:
            Path(scratch).unlink(missing_ok=True)
            raise
        count = queryset.count()
        self.stderr.write(f"{count} certificate{'s' if count != 1 else ''} of {organisation.name} "
                          f"written to {target} ({written:,} bytes).")

