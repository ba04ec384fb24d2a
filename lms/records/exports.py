"""The export formats of training records, each a generator that streams.

Every format takes a queryset of certificates (from :func:`lms.records.selectors.records_for`)
and yields its output piece by piece, reading the certificates ``CHUNK`` at a time, so that
memory stays bounded however many there are; the ZIP holds at most one certificate's PDF (or
one report's chunk) at a time. ``progress(done)`` is called after each certificate.

- CSV (:func:`csv_rows`): UTF-8 with a byte-order mark, a header, one row per certificate,
  ISO 8601 dates; the columns are :data:`CSV_COLUMNS` (docs/records.md).
- JSON (:func:`json_stream`): one array, one object per certificate.
- ZIP (:func:`zip_stream`): ``certificates/<code>.pdf`` for each, with ``include_reports``
  ``reports/<code>/attempt-<id>.pdf`` for each passed attempt, and ``manifest.csv`` last.
- xAPI (:func:`xapi_lines`): JSON lines, the statements of each certificate and its attempts.
- Open Badges (:func:`badges_stream`): a JSON array of signed OpenBadgeCredentials.
"""

from __future__ import annotations

import csv
import io
import json
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from datetime import date
from typing import Any

from django.conf import settings
from django.db.models import QuerySet
from django.urls import reverse
from django.utils import timezone

from assignments.models import Attempt, Result
from assignments.report import attempt_report_pdf_now, stored_report_current
from lms.certification.models import Certificate
from lms.certification.wording import certificate_pdf_bytes
from lms.records.models import ExportFormat

# Certificates read from the database at a time.
CHUNK = 200
# Bytes copied at a time from a stored report into the ZIP.
COPY_CHUNK = 64 * 1024
# The manifest is kept in memory up to this size, then in a temporary file.
MANIFEST_IN_MEMORY = 1_000_000
BOM = "\ufeff"

CSV_COLUMNS = ("holder_name", "username", "organisation", "course", "course_version", "status", "issued",
               "valid_until", "code", "verify_url", "passed")

VerifyUrlFor = Callable[[Certificate], str]
Progress = Callable[[int], None] | None


def public_verify_url(certificate: Certificate) -> str:
    """The absolute address of ``certificate``'s verification page at ``SOE_PUBLIC_URL``: for
    exports made without a request (the command, the job)."""
    return settings.SOE_PUBLIC_URL.rstrip("/") + reverse("certification:verify_code", args=[certificate.code])


@dataclass(frozen=True)
class FormatInfo:
    extension: str
    content_type: str


FORMATS: dict[str, FormatInfo] = {
    ExportFormat.CSV: FormatInfo("csv", "text/csv; charset=utf-8"),
    ExportFormat.JSON: FormatInfo("json", "application/json"),
    ExportFormat.ZIP: FormatInfo("zip", "application/zip"),
    ExportFormat.XAPI: FormatInfo("jsonl", "application/x-ndjson"),
    ExportFormat.BADGES: FormatInfo("json", "application/json"),
}


def _each(queryset: QuerySet[Certificate], progress: Progress) -> Iterator[Certificate]:
    for done, certificate in enumerate(queryset.iterator(chunk_size=CHUNK), 1):
        yield certificate
        if progress is not None:
            progress(done)


def _passed_words(certificate: Certificate) -> str:
    return "; ".join(f"{entry.get('assignment', '')} ({entry.get('score', 0):.0f})" for entry in certificate.passed)


def _csv_values(certificate: Certificate, verify_url: str, today: date) -> list[str]:
    return [certificate.holder_name, certificate.holder.get_username(),
            certificate.organisation.name if certificate.organisation else "", certificate.course_title,
            certificate.course_version, certificate.status_on(today).value,
            timezone.localdate(certificate.issued_at).isoformat(), certificate.valid_until.isoformat(),
            certificate.code, verify_url, _passed_words(certificate)]


class _Line:
    """What csv.writer writes to: it hands back each row as a string instead of keeping it."""

    def write(self, text: str) -> str:
        return text


def csv_rows(queryset: QuerySet[Certificate], *, verify_url_for: VerifyUrlFor = public_verify_url,
             progress: Progress = None) -> Iterator[str]:
    """The certificates as CSV: the byte-order mark (so that spreadsheets read UTF-8), the
    header :data:`CSV_COLUMNS`, then one row per certificate; dates ``YYYY-MM-DD``."""
    writer = csv.writer(_Line())
    today = timezone.localdate()
    yield BOM + writer.writerow(CSV_COLUMNS)
    for certificate in _each(queryset, progress):
        yield writer.writerow(_csv_values(certificate, verify_url_for(certificate), today))


def certificate_record(certificate: Certificate, *, verify_url: str, today: date) -> dict[str, Any]:
    """One certificate as a JSON object (docs/records.md)."""
    return {
        "code": certificate.code,
        "holder": {"id": certificate.holder_id, "name": certificate.holder_name,
                   "username": certificate.holder.get_username()},
        "organisation": ({"id": certificate.organisation_id, "name": certificate.organisation.name}
                         if certificate.organisation else None),
        "course": {"id": certificate.course_id, "title": certificate.course_title,
                   "version": certificate.course_version},
        "status": certificate.status_on(today).value,
        "issued_at": certificate.issued_at.isoformat(),
        "issued": timezone.localdate(certificate.issued_at).isoformat(),
        "valid_until": certificate.valid_until.isoformat(),
        "revoked_at": certificate.revoked_at.isoformat() if certificate.revoked_at else None,
        "superseded_at": certificate.superseded_at.isoformat() if certificate.superseded_at else None,
        "verify_url": verify_url,
        "passed": certificate.passed,
    }


def _json_array(objects: Iterable[Any]) -> Iterator[str]:
    """A JSON array written one element at a time."""
    yield "["
    separator = "\n"
    for item in objects:
        yield separator + json.dumps(item, ensure_ascii=False)
        separator = ",\n"
    yield "\n]\n"


def json_stream(queryset: QuerySet[Certificate], *, verify_url_for: VerifyUrlFor = public_verify_url,
                progress: Progress = None) -> Iterator[str]:
    """The certificates as one JSON array of :func:`certificate_record` objects."""
    today = timezone.localdate()
    return _json_array(certificate_record(certificate, verify_url=verify_url_for(certificate), today=today)
                       for certificate in _each(queryset, progress))


def _passed_attempts(certificate: Certificate) -> list[Attempt]:
    ids = [entry["attempt_id"] for entry in certificate.passed if entry.get("attempt_id")]
    return list(Attempt.objects.filter(pk__in=ids, student_id=certificate.holder_id).order_by("pk"))


def xapi_lines(queryset: QuerySet[Certificate], *, progress: Progress = None, **_: Any) -> Iterator[str]:
    """JSON lines: each certificate's xAPI statements, then those of its passed attempts."""
    from lms.xapi.statements import attempt_statements, certificate_statements

    for certificate in _each(queryset, progress):
        statements = certificate_statements(certificate)
        for attempt in _passed_attempts(certificate):
            statements += attempt_statements(attempt)
        yield from (json.dumps(statement, ensure_ascii=False) + "\n" for statement in statements)


def badges_stream(queryset: QuerySet[Certificate], *, progress: Progress = None, **_: Any) -> Iterator[str]:
    """A JSON array of each certificate's signed OpenBadgeCredential."""
    from lms.badges.credentials import certificate_credential

    return _json_array(certificate_credential(certificate) for certificate in _each(queryset, progress))


class _Drain(io.RawIOBase):
    """A write-only, unseekable file for zipfile: it keeps what was written until drained.
    zipfile then writes each entry's sizes after its data (a data descriptor), never seeking."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._written = 0

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        self._parts.append(bytes(data))
        self._written += len(data)
        return len(data)

    def tell(self) -> int:
        return self._written

    def drain(self) -> bytes:
        data = b"".join(self._parts)
        self._parts.clear()
        return data


def certificate_pdf_name(certificate: Certificate) -> str:
    return f"certificates/{certificate.code}.pdf"


def _report_entries(certificate: Certificate) -> Iterator[tuple[str, Result | None, Attempt]]:
    attempts = _passed_attempts(certificate)
    results = {result.attempt_id: result for result in Result.objects.filter(attempt__in=attempts)}
    for attempt in attempts:
        yield f"reports/{certificate.code}/attempt-{attempt.pk}.pdf", results.get(attempt.pk), attempt


def zip_stream(queryset: QuerySet[Certificate], *, include_reports: bool = False,
               verify_url_for: VerifyUrlFor = public_verify_url, progress: Progress = None) -> Iterator[bytes]:
    """A ZIP of the certificates' PDFs (A4), written as it goes: one certificate's PDF is
    rendered, compressed and handed on before the next is read. With ``include_reports`` each
    passed attempt's report follows its certificate: the stored A4 file, copied in chunks, or
    rendered now where none is stored. ``manifest.csv`` comes last: the CSV columns plus
    ``file`` (the certificate's PDF in the ZIP) and ``reports`` (its reports, ``;``-joined)."""
    sink = _Drain()
    today = timezone.localdate()
    manifest = tempfile.SpooledTemporaryFile(max_size=MANIFEST_IN_MEMORY, mode="w+", encoding="utf-8", newline="")
    manifest_writer = csv.writer(manifest)
    manifest_writer.writerow((*CSV_COLUMNS, "file", "reports"))
    with manifest, zipfile.ZipFile(sink, mode="w", compression=zipfile.ZIP_DEFLATED) as archive:
        for certificate in _each(queryset, progress):
            verify_url = verify_url_for(certificate)
            archive.writestr(certificate_pdf_name(certificate),
                             certificate_pdf_bytes(certificate, verify_url=verify_url, page_size="A4", today=today))
            yield sink.drain()
            reports = []
            if include_reports:
                for name, result, attempt in _report_entries(certificate):
                    with archive.open(name, mode="w") as entry:
                        if result is not None and result.report_a4 and stored_report_current(
                                attempt, result.report_a4.name):
                            with result.report_a4.open("rb") as stored:
                                while chunk := stored.read(COPY_CHUNK):
                                    entry.write(chunk)
                                    yield sink.drain()
                        else:
                            entry.write(attempt_report_pdf_now(attempt, page_size="A4"))
                    yield sink.drain()
                    reports.append(name)
            manifest_writer.writerow((*_csv_values(certificate, verify_url, today),
                                      certificate_pdf_name(certificate), ";".join(reports)))
        manifest.seek(0)
        with archive.open("manifest.csv", mode="w") as entry:
            entry.write(BOM.encode())
            while text := manifest.read(COPY_CHUNK):
                entry.write(text.encode("utf-8"))
                yield sink.drain()
    yield sink.drain()


def export_chunks(export_format: str, queryset: QuerySet[Certificate], *, include_reports: bool = False,
                  verify_url_for: VerifyUrlFor = public_verify_url, progress: Progress = None) -> Iterator[bytes]:
    """Any format's output as bytes (text formats in UTF-8); ValueError for an unknown format."""
    if export_format == ExportFormat.ZIP:
        yield from (chunk for chunk in zip_stream(queryset, include_reports=include_reports,
                                                  verify_url_for=verify_url_for, progress=progress) if chunk)
        return
    writers = {ExportFormat.CSV: csv_rows, ExportFormat.JSON: json_stream, ExportFormat.XAPI: xapi_lines,
               ExportFormat.BADGES: badges_stream}
    if export_format not in writers:
        raise ValueError(f"Unknown export format {export_format!r}; one of {', '.join(FORMATS)}.")
    for text in writers[export_format](queryset, verify_url_for=verify_url_for, progress=progress):
        yield text.encode("utf-8")


def export_write(export_format: str, queryset: QuerySet[Certificate], destination, **options: Any) -> int:
    """Write the export to the binary file ``destination``; returns the bytes written."""
    written = 0
    for chunk in export_chunks(export_format, queryset, **options):
        destination.write(chunk)
        written += len(chunk)
    return written


__all__ = ["CSV_COLUMNS", "FORMATS", "csv_rows", "json_stream", "zip_stream", "xapi_lines", "badges_stream",
           "export_chunks", "export_write", "public_verify_url"]
