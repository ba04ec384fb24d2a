"""Records and exports: the records page and every export hold exactly what the viewer may see
and the filter keeps; CSV, JSON and ZIP read back as such; large exports run as a job whose file
only its requester downloads; ``manage.py export_records`` writes one organisation's records."""

from __future__ import annotations

import csv
import io
import json
import zipfile
from datetime import UTC, date, datetime, timedelta

import pytest
from django.core.files.base import ContentFile
from django.core.management import call_command
from django.core.management.base import CommandError
from django.urls import reverse
from django.utils import timezone
from pypdf import PdfReader

from lms.accounts.models import Role
from lms.certification.codes import code_new
from lms.certification.models import Certificate
from lms.jobs import registry
from lms.jobs.models import Job, JobStatus
from lms.jobs.services import jobs_run_pending
from lms.records.exports import BOM, CSV_COLUMNS
from lms.records.management.commands.export_records import Command as ExportRecordsCommand
from lms.records.models import Export
from lms.records.selectors import SYSTEM, RecordFilter, records_for
from lms.records.services import JOB_KIND
from tests.lms.factories import person

pytestmark = pytest.mark.django_db

TODAY = timezone.localdate()


def certificate(company, holder=None, *, issued: date | None = None, valid_days: int = 365,
                revoked: bool = False) -> Certificate:
    """A certificate of ``company``'s course, issued directly (the course's rules are not what
    these tests are about); its passed list names the company's verified attempt."""
    holder = holder or company.student
    issued_at = datetime.combine(issued or TODAY - timedelta(days=10), datetime.min.time(), tzinfo=UTC)
    made = Certificate.objects.create(
        holder=holder, organisation=company.organisation, course=company.course,
        course_title=company.course.title, course_version="v0123abcd", issued_at=issued_at,
        valid_until=TODAY + timedelta(days=valid_days), code=code_new(),
        revoked_at=timezone.now() if revoked else None, revoke_reason="Wrong person" if revoked else "",
        passed=[{"assignment": company.assignment.title, "assignment_id": company.assignment.pk, "version": 1,
                 "attempt_id": company.attempt.pk, "score": 100.0, "key_figures": {"adhesion_ratio": 0.86}}])
    return made


@pytest.fixture
def records(world):
    """Company A: Stu DentA's certificate expiring in 30 days, Åsa Öberg-Ärlig's (issued 40 days
    ago, a year valid) and a revoked one; company B: one certificate."""
    asa = person("asa", world.a.organisation, Role.STUDENT, first_name="Åsa", last_name="Öberg-Ärlig")
    revoked = certificate(world.a, asa, issued=TODAY - timedelta(days=400), valid_days=-30, revoked=True)
    return {
        "a_expiring": certificate(world.a, valid_days=30),
        "a_asa": certificate(world.a, asa, issued=TODAY - timedelta(days=40)),
        "a_revoked": revoked,
        "b": certificate(world.b),
        "asa": asa,
    }


def export(client, user, export_format: str, **fields) -> bytes:
    client.force_login(user)
    response = client.post(reverse("records:export"), {"format": export_format, **fields})
    assert response.status_code == 200, response.content[:300]
    return b"".join(response.streaming_content)


def csv_of(data: bytes) -> list[dict[str, str]]:
    text = data.decode("utf-8")
    assert text.startswith(BOM)
    return list(csv.DictReader(io.StringIO(text.removeprefix(BOM))))


def test_csv_export_reads_back_one_row_per_certificate_with_iso_dates(client, world, records):
    data = export(client, world.a.admin, "csv")
    rows = csv_of(data)
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert sorted(row["code"] for row in rows) == sorted(
        records[key].code for key in ("a_expiring", "a_asa", "a_revoked"))
    asa = next(row for row in rows if row["code"] == records["a_asa"].code)
    assert asa["holder_name"] == "Åsa Öberg-Ärlig" and asa["organisation"] == "Company A"
    assert asa["issued"] == (TODAY - timedelta(days=40)).isoformat()
    assert asa["valid_until"] == (TODAY + timedelta(days=365)).isoformat()
    assert asa["status"] == "valid" and asa["passed"] == "Wall A (100)"
    assert asa["verify_url"] == f"http://testserver/verify/{records['a_asa'].code}"
    assert next(row for row in rows if row["code"] == records["a_revoked"].code)["status"] == "revoked"


def test_json_export_is_one_array_of_the_certificates(client, world, records):
    items = json.loads(export(client, world.a.instructor, "json", status="valid"))
    assert sorted(item["code"] for item in items) == sorted([records["a_expiring"].code, records["a_asa"].code])
    asa = next(item for item in items if item["holder"]["username"] == "asa")
    assert asa["holder"]["name"] == "Åsa Öberg-Ärlig"
    assert asa["course"] == {"id": world.a.course.pk, "title": "Course A", "version": "v0123abcd"}
    assert asa["valid_until"] == (TODAY + timedelta(days=365)).isoformat()
    assert asa["passed"][0]["attempt_id"] == world.a.attempt.pk


def test_zip_export_holds_one_readable_pdf_per_certificate_and_a_manifest(client, world, records):
    result = world.a.attempt.result
    result.report_a4.save("stored.pdf", ContentFile(b"%PDF-stored report " * 10_000))
    data = export(client, world.a.admin, "zip", include_reports="1")
    archive = zipfile.ZipFile(io.BytesIO(data))
    assert archive.testzip() is None
    pdfs = sorted(name for name in archive.namelist() if name.startswith("certificates/"))
    assert pdfs == sorted(f"certificates/{records[key].code}.pdf" for key in ("a_expiring", "a_asa", "a_revoked"))
    asa_pdf = PdfReader(io.BytesIO(archive.read(f"certificates/{records['a_asa'].code}.pdf")))
    assert "Öberg-Ärlig" in "".join(page.extract_text() for page in asa_pdf.pages)
    # The stored report of student_a's passed attempt, copied as it is; Åsa's certificates name
    # an attempt that is not hers, so no report of it goes into her records.
    report = f"reports/{records['a_expiring'].code}/attempt-{world.a.attempt.pk}.pdf"
    assert [name for name in archive.namelist() if name.startswith("reports/")] == [report]
    assert archive.read(report) == b"%PDF-stored report " * 10_000
    manifest = csv_of(archive.read("manifest.csv"))
    assert sorted(row["file"] for row in manifest) == pdfs
    assert {row["code"]: row["reports"] for row in manifest}[records["a_expiring"].code] == report


def test_zip_without_reports_renders_only_certificates(client, world, records):
    archive = zipfile.ZipFile(io.BytesIO(export(client, world.b.instructor, "zip")))
    assert sorted(archive.namelist()) == ["certificates/" + records["b"].code + ".pdf", "manifest.csv"]


@pytest.mark.parametrize(("fields", "expected"), [
    ({}, {"a_expiring", "a_asa", "a_revoked"}),
    ({"status": "valid"}, {"a_expiring", "a_asa"}),
    ({"status": "revoked"}, {"a_revoked"}),
    ({"person": "asa"}, {"a_asa", "a_revoked"}),
    ({"issued_from": -45, "issued_to": -20}, {"a_asa"}),
    ({"issued_from": -15}, {"a_expiring"}),
    ({"course": "a"}, {"a_expiring", "a_asa", "a_revoked"}),
])
def test_exports_hold_exactly_the_filtered_certificates(client, world, records, fields, expected):
    posted = {}
    for name, value in fields.items():
        if name == "person":
            posted[name] = records["asa"].pk
        elif name == "course":
            posted[name] = world.a.course.pk
        elif name.startswith("issued"):
            posted[name] = (TODAY + timedelta(days=value)).isoformat()
        else:
            posted[name] = value
    codes = {row["code"] for row in csv_of(export(client, world.a.admin, "csv", **posted))}
    assert codes == {records[key].code for key in expected}
    client.force_login(world.a.admin)
    page = client.get(reverse("records:page"), posted).content.decode()
    table = page.split("<h2>Certificates")[1].split("<h2>Export")[0]
    assert {key for key in ("a_expiring", "a_asa", "a_revoked", "b") if records[key].code in table} == expected


@pytest.mark.parametrize(("who", "organisations"), [
    ("a.admin", {"Company A"}), ("a.instructor", {"Company A"}),
    ("b.admin", {"Company B"}), ("b.instructor", {"Company B"}),
    ("superuser", {"Company A", "Company B"}), ("a.student", set()), ("plain_staff", set()),
])
def test_records_are_scoped_to_the_viewers_organisations(world, records, who, organisations):
    viewer = world
    for part in who.split("."):
        viewer = getattr(viewer, part)
    assert {c.organisation.name for c in records_for(viewer, RecordFilter())} == organisations


def test_a_foreign_id_in_any_filter_is_refused_and_shows_no_foreign_rows(client, world, records):
    client.force_login(world.a.admin)
    for field, value in [("organisation", world.b.organisation.pk), ("course", world.b.course.pk),
                         ("person", world.b.student.pk)]:
        page = client.get(reverse("records:page"), {field: value})
        assert page.status_code == 400 and records["b"].code not in page.content.decode()
        answer = client.post(reverse("records:export"), {"format": "csv", field: value})
        assert answer.status_code == 400 and records["b"].code.encode() not in answer.content
    # Below the form, the selector keeps to the scope too.
    for foreign in [RecordFilter(organisation_ids=(world.b.organisation.pk,)),
                    RecordFilter(course_id=world.b.course.pk), RecordFilter(person_id=world.b.student.pk)]:
        assert not records_for(world.a.admin, foreign).exists()


def test_students_and_strangers_are_refused(client, world, records):
    assert client.get(reverse("records:page")).status_code == 302  # to the login page
    client.force_login(world.a.student)
    assert client.get(reverse("records:page")).status_code == 403
    assert client.post(reverse("records:export"), {"format": "csv"}).status_code == 403
    assert b'href="/records/"' not in client.get(reverse("courses:list")).content


def test_page_lists_expiring_certificates_and_links_to_certificate_and_reports(client, world, records):
    client.force_login(world.a.admin)
    response = client.get(reverse("records:page"))
    body = response.content.decode()
    assert response.status_code == 200 and b'href="/records/"' in response.content
    expiring = body.split("Expiring within 90 days")[1].split("<h2>")[0]
    assert records["a_expiring"].code in expiring and records["a_asa"].code not in expiring
    assert reverse("certification:detail", args=[records["a_asa"].code]) in body
    assert reverse("assignments:attempt_report", args=[world.a.attempt.pk]) in body
    assert "Company B" not in body


def test_a_large_export_runs_as_a_job_only_its_requester_downloads(client, world, records, settings, monkeypatch):
    settings.RECORDS_EXPORT_INLINE_MAX = 1
    monkeypatch.setattr(registry, "PROGRESS_INTERVAL_S", 0.0)
    jobs_run_pending()  # what building the world queued
    client.force_login(world.a.admin)
    response = client.post(reverse("records:export"), {"format": "zip", "status": "valid"})
    assert response.status_code == 302
    made = Export.objects.get()
    assert made.requested_by == world.a.admin and not made.ready
    assert client.get(reverse("records:download", args=[made.pk])).status_code == 404  # not ready yet
    waiting = client.get(reverse("records:page")).content.decode()
    assert 'id="job-region" data-active="true"' in waiting and "js/job_status.js" in waiting  # it refreshes
    assert jobs_run_pending() == 1
    job = Job.objects.get(kind=JOB_KIND, subject=f"export:{made.pk}")
    assert job.status == JobStatus.DONE and job.progress == 1.0 and job.progress_text == "2 of 2 certificates"
    made.refresh_from_db()
    assert made.rows == 2 and made.filename.startswith("soe-records-company-a-")
    page = client.get(reverse("records:page")).content.decode()
    assert reverse("records:download", args=[made.pk]) in page and "js/job_status.js" not in page
    download = client.get(reverse("records:download", args=[made.pk]))
    archive = zipfile.ZipFile(io.BytesIO(b"".join(download.streaming_content)))
    assert sorted(archive.namelist()) == sorted(
        [f"certificates/{records['a_expiring'].code}.pdf", f"certificates/{records['a_asa'].code}.pdf",
         "manifest.csv"])
    for other in (world.a.instructor, world.b.admin):
        client.force_login(other)
        assert client.get(reverse("records:download", args=[made.pk])).status_code == 404
        assert reverse("records:download", args=[made.pk]) not in client.get(reverse("records:page")).content.decode()
    assert client.get(reverse("records:download", args=[made.pk + 1000])).status_code == 404


def test_command_help_lists_its_options():
    text = ExportRecordsCommand().create_parser("manage.py", "export_records").format_help()
    for option in ("--organisation", "--format", "--since", "--until", "--course", "--status",
                   "--include-reports", "--out"):
        assert option in text


def test_command_writes_one_organisations_csv(world, records, tmp_path, settings):
    settings.SOE_PUBLIC_URL = "https://lms.example.com/"
    out = tmp_path / "a.csv"
    call_command("export_records", "--organisation", "company a", "--format", "csv",
                 "--since", (TODAY - timedelta(days=50)).isoformat(), "--out", str(out), stderr=io.StringIO())
    rows = csv_of(out.read_bytes())
    assert {row["code"] for row in rows} == {records["a_expiring"].code, records["a_asa"].code}
    assert rows[0]["verify_url"].startswith("https://lms.example.com/verify/")
    stdout = io.StringIO()
    call_command("export_records", "--organisation", str(world.b.organisation.pk), "--format", "json",
                 "--out", "-", stdout=stdout)
    assert [item["code"] for item in json.loads(stdout.getvalue())] == [records["b"].code]


def test_command_refuses_an_unknown_organisation_or_format_and_writes_nothing(world, records, tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "x.csv"
    with pytest.raises(CommandError, match="no organisation 'Nobody'"):
        call_command("export_records", "--organisation", "Nobody", "--format", "csv", "--out", str(out))
    with pytest.raises(CommandError, match="invalid choice"):
        call_command("export_records", "--organisation", "Company A", "--format", "pdf", "--out", str(out))
    assert list(folder.iterdir()) == []


def test_xapi_export_has_statements_of_each_certificate_and_attempt(client, world, records):
    lines = export(client, world.a.admin, "xapi", person=world.a.student.pk).decode().splitlines()
    statements = [json.loads(line) for line in lines]
    assert all({"id", "actor", "verb", "object"} <= statement.keys() for statement in statements)
    # the one certificate's "completed", then its passed attempt's "attempted" and "passed"
    verbs = [statement["verb"]["id"].rsplit("/", 1)[-1] for statement in statements]
    assert verbs == ["completed", "attempted", "passed"]
    # Åsa's certificates name an attempt that is not hers: its statements are never exported
    lines = export(client, world.a.admin, "xapi", person=records["asa"].pk).decode().splitlines()
    assert [json.loads(line)["verb"]["id"].rsplit("/", 1)[-1] for line in lines] == ["completed", "completed"]


def test_badges_export_is_one_signed_credential_per_certificate(client, world, records):
    credentials = json.loads(export(client, world.a.admin, "badges", status="valid"))
    assert len(credentials) == 2
    assert all("OpenBadgeCredential" in credential["type"] and credential.get("proof") for credential in credentials)


def test_system_viewer_sees_every_organisation(world, records):
    assert records_for(SYSTEM, RecordFilter()).count() == 4
