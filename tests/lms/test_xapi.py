"""xAPI: the statements of verified attempts and certificates, the outbox, and delivery to a
real LRS — Ralph (ralph-malph) with its file-system backend, started on loopback by the tests."""

from __future__ import annotations

import base64
import importlib.util
import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from pathlib import Path

import bcrypt
import pytest
from django.core.management import CommandError, call_command
from django.utils import timezone
from django_tasks import TaskResultStatus
from django_tasks_db.models import DBTaskResult

from assignments.models import AttemptStatus
from lms.certification.models import Certificate
from lms.jobs.models import Job, JobStatus
from lms.jobs.services import jobs_run_pending
from lms.xapi import statements as xs
from lms.xapi.models import XapiStatement
from lms.xapi.services import DELIVER_KIND, xapi_deliver, xapi_queue_attempt
from simulator import metrics
from tests.lms.certification_helpers import complete
from tests.lms.factories import GOOD_STATS, finished_attempt

DOCS = Path(__file__).resolve().parents[2] / "docs" / "xapi.md"
DURATION = re.compile(r"^PT(\d+H)?(\d+M)?(\d+(\.\d{1,2})?S)?$")
LRS_KEY, LRS_SECRET = "soe", "lrs-secret-for-tests"


def rows_of(source: str) -> list[XapiStatement]:
    return list(XapiStatement.objects.filter(source=source).order_by("pk"))


# --- the statements ------------------------------------------------------------------------

def test_a_verified_attempt_is_attempted_then_passed(world, settings):
    attempt, result = world.a.attempt, world.a.attempt.result
    attempted, passed = xs.attempt_statements(attempt)
    base = settings.XAPI_IRI_BASE

    assert attempted["verb"] == {"id": "http://adlnet.gov/expapi/verbs/attempted", "display": {"en-US": "attempted"}}
    assert passed["verb"]["id"] == "http://adlnet.gov/expapi/verbs/passed"
    for statement in (attempted, passed):
        assert str(uuid.UUID(statement["id"])) == statement["id"]
        assert statement["actor"] == {"objectType": "Agent",
                                      "account": {"homePage": base, "name": statement["actor"]["account"]["name"]}}
        assert world.a.student.username not in json.dumps(statement)
        assert statement["object"]["id"] == f"{base}/xapi/activities/assignment/{world.a.assignment.pk}"
        assert statement["object"]["definition"]["type"] == "http://adlnet.gov/expapi/activities/assessment"
        assert statement["object"]["definition"]["name"] == {"en-US": "Wall A"}
        context = statement["context"]
        assert context["platform"] == "SOE"
        assert context["contextActivities"]["parent"][0]["id"] == f"{base}/xapi/activities/course/{world.a.course.pk}"
        assert context["extensions"][f"{base}/xapi/extensions/station"] == {"id": world.a.station.pk,
                                                                             "name": "Station A"}
        assert context["extensions"][f"{base}/xapi/extensions/assignment_version"] == attempt.version.number
    assert attempted["context"]["registration"] == passed["context"]["registration"]
    assert attempted["timestamp"] == (attempt.started_at or attempt.launched_at).isoformat()
    assert passed["timestamp"] == attempt.finished_at.isoformat()
    assert "result" not in attempted

    outcome = passed["result"]
    assert outcome["success"] is True and outcome["completion"] is True
    assert outcome["score"] == {"scaled": round(result.final_score / 100, 4), "raw": round(result.final_score, 2),
                                "min": 0, "max": 100}
    assert 0 <= outcome["score"]["scaled"] <= 1
    assert outcome["duration"] == "PT2M"  # the session's own clock: time_s 120
    assert outcome["extensions"][f"{base}/xapi/extensions/adhesion_ratio"] == 0.86
    assert outcome["extensions"][f"{base}/xapi/extensions/thickness_mean_mm"] == 55.0


def test_a_poor_attempt_failed(world):
    attempt = finished_attempt(world.a.student, world.a.assignment,
                               {**GOOD_STATS, metrics.ADHESION_RATIO.name: 0.55, metrics.COVERAGE_RATIO.name: 0.6})
    verdict = xs.attempt_statements(attempt)[1]
    assert verdict["verb"]["id"] == "http://adlnet.gov/expapi/verbs/failed"
    assert verdict["result"]["success"] is False
    assert 0 <= verdict["result"]["score"]["scaled"] < 1


def test_statements_are_the_same_when_built_again_and_differ_between_records(world):
    first = xs.attempt_statements(world.a.attempt)
    assert xs.attempt_statements(world.a.attempt) == first
    other = xs.attempt_statements(world.b.attempt)
    ids = {s["id"] for s in first} | {s["id"] for s in other}
    assert len(ids) == 4
    assert first[0]["actor"] != other[0]["actor"]
    assert first[0]["context"]["registration"] != other[0]["context"]["registration"]


def test_people_are_named_by_email_only_when_configured(world, settings):
    world.a.student.email = "stu.denta@example.com"
    world.a.student.save()
    world.a.attempt.refresh_from_db()
    assert "mbox" not in json.dumps(xs.attempt_statements(world.a.attempt))
    settings.XAPI_ACTOR_EMAIL = True
    named = xs.attempt_statements(world.a.attempt)[0]["actor"]
    assert named == {"objectType": "Agent", "mbox": "mailto:stu.denta@example.com", "name": "Stu DentA"}
    assert "mbox" not in xs.attempt_statements(world.b.attempt)[0]["actor"]  # no e-mail: the account


@pytest.mark.parametrize(("seconds", "text"), [
    (252.5, "PT4M12.5S"), (0, "PT0S"), (3600, "PT1H"), (3725.25, "PT1H2M5.25S"), (59.999, "PT1M"), (0.04, "PT0.04S"),
])
def test_durations_are_iso_8601(seconds, text):
    assert xs.iso8601_duration(seconds) == text
    assert DURATION.match(text)


def test_a_negative_duration_is_refused():
    with pytest.raises(ValueError, match="at least 0"):
        xs.iso8601_duration(-1)


def test_a_certificate_is_a_completed_course(world, settings):
    complete(world.a)
    jobs_run_pending()
    certificate = Certificate.objects.get(holder=world.a.student)
    (statement,) = xs.certificate_statements(certificate)
    base = settings.XAPI_IRI_BASE
    assert statement["verb"]["id"] == "http://adlnet.gov/expapi/verbs/completed"
    assert statement["object"]["id"] == f"{base}/xapi/activities/course/{world.a.course.pk}"
    assert statement["result"] == {"success": True, "completion": True}
    extensions = statement["context"]["extensions"]
    assert extensions[f"{base}/xapi/extensions/certificate_code"] == certificate.code
    assert extensions[f"{base}/xapi/extensions/certificate_valid_until"] == certificate.valid_until.isoformat()
    # issuing it kept it in the outbox; no LRS is configured, so no delivery was asked for
    assert [row.statement for row in rows_of(f"certificate:{certificate.pk}")] == [statement]
    assert not Job.objects.filter(kind=DELIVER_KIND).exists()


# --- the outbox ------------------------------------------------------------------------------

def test_only_verified_attempts_are_kept(world):
    assert len(rows_of(f"attempt:{world.a.attempt.pk}")) == 2
    rejected = finished_attempt(world.a.student, world.a.assignment, verified=False)
    from assignments.services import attempt_verification_record
    attempt_verification_record(attempt=rejected, verified=False, note="the replay disagreed")
    assert rejected.status == AttemptStatus.REJECTED
    assert rows_of(f"attempt:{rejected.pk}") == []
    with pytest.raises(ValueError, match="verified"):
        xs.attempt_statements(rejected)


def test_queueing_again_keeps_one_row_per_statement(world):
    before = XapiStatement.objects.count()
    xapi_queue_attempt(attempt=world.a.attempt)
    world.a.attempt.save()  # saved again while verified: the receiver runs again
    assert XapiStatement.objects.count() == before


def test_extension_iris_resolve_and_are_documented(world, client):
    documented = DOCS.read_text()
    statements = xs.attempt_statements(world.a.attempt)
    iris = {iri for s in statements for part in (s.get("result", {}), s["context"])
            for iri in part.get("extensions", {})}
    iris |= {xs.extension_iri(name) for name in (*metrics.names(), *xs.CONTEXT_EXTENSIONS)}
    for iri in sorted(iris):
        answer = client.get(urllib.parse.urlsplit(iri).path)
        assert answer.status_code == 200, iri
        description = answer.json()
        assert description["iri"] == iri and description["unit"] and description["description"]
        assert f"`{description['name']}`" in documented, f"{description['name']} is not in docs/xapi.md"
    assert client.get("/xapi/extensions/adhesion_ratio").json()["unit"] == "ratio"
    assert client.get("/xapi/extensions/no_such_thing").status_code == 404
    assert not set(metrics.names()) & set(xs.CONTEXT_EXTENSIONS)


def test_export_writes_an_organisations_statements(world, tmp_path):
    complete(world.a)
    jobs_run_pending()
    out = tmp_path / "a.json"
    call_command("xapi_export", out=str(out), organisation="Company A")
    exported = json.loads(out.read_text())
    expected = {s["id"] for s in xs.attempt_statements(world.a.attempt)}
    expected |= {s["id"] for s in xs.certificate_statements(Certificate.objects.get(holder=world.a.student))}
    assert {s["id"] for s in exported} == expected
    everything = tmp_path / "all.json"
    call_command("xapi_export", out=str(everything))
    assert len(json.loads(everything.read_text())) == len(expected) + 2  # company B's attempt too


def test_export_for_an_unknown_organisation_writes_nothing(world, tmp_path):
    out = tmp_path / "x.json"
    with pytest.raises(CommandError, match="no organisation"):
        call_command("xapi_export", out=str(out), organisation="Company Z")
    assert not out.exists()


def test_delivery_without_an_lrs_says_so(world):
    with pytest.raises(CommandError, match="SOE_XAPI_LRS_ENDPOINT"):
        call_command("xapi_deliver")
    assert XapiStatement.objects.filter(sent_at__isnull=True).count() == 4


# --- a real LRS: Ralph on loopback ----------------------------------------------------------

def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# Ralph's API app under uvicorn, as `ralph runserver` starts it (its command line needs extras
# the LRS does not: click-option-group). Ralph 5.1.0's file-system LRS backend writes every
# batch with the operation "index", which refuses a file that exists, so only its first write
# would be stored; it is made to append, as a file of statements must.
RALPH_LAUNCHER = """
import sys
import uvicorn
from ralph.backends.data.base import BaseOperationType
from ralph.backends.lrs.fs import FSLRSBackend
FSLRSBackend.default_operation_type = BaseOperationType.APPEND
uvicorn.run("ralph.api:app", host="127.0.0.1", port=int(sys.argv[1]), log_level="info")
"""


class Ralph:
    """Ralph's LRS with the file-system backend, in a folder of its own, on a loopback port; stopped and started again
    on the same port and data."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.port = free_port()
        self.endpoint = f"http://127.0.0.1:{self.port}/xAPI"
        (folder / "data").mkdir()
        hashed = bcrypt.hashpw(LRS_SECRET.encode(), bcrypt.gensalt(rounds=4)).decode()
        (folder / "auth.json").write_text(json.dumps([{
            "username": LRS_KEY, "hash": hashed, "scopes": ["all"],
            "agent": {"account": {"homePage": "http://127.0.0.1", "name": LRS_KEY}}}]))
        self.env = {**os.environ, "RALPH_RUNSERVER_BACKEND": "fs", "RALPH_APP_DIR": str(folder),
                    "RALPH_AUTH_FILE": str(folder / "auth.json"),
                    "RALPH_BACKENDS__LRS__FS__DEFAULT_DIRECTORY_PATH": str(folder / "data")}
        if importlib.util.find_spec("requests") is None:
            # Ralph's API imports `requests` for OpenID Connect logins, which its "lrs" extra does
            # not install; basic auth never calls it, so an empty stand-in lets the app load.
            stand_in = folder / "stand-in" / "requests"
            stand_in.mkdir(parents=True)
            (stand_in / "__init__.py").write_text(
                "class RequestException(Exception):\n    pass\n\n\n"
                "class exceptions:\n    RequestException = RequestException\n")
            self.env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(stand_in.parent), os.environ.get("PYTHONPATH")]))
        self.process: subprocess.Popen | None = None

    def start(self) -> None:
        self.log = open(self.folder / "ralph.log", "ab")  # noqa: SIM115 (closed in stop)
        self.process = subprocess.Popen(
            [sys.executable, "-c", RALPH_LAUNCHER, str(self.port)],
            env=self.env, stdout=self.log, stderr=subprocess.STDOUT, cwd=self.folder)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"Ralph stopped: {(self.folder / 'ralph.log').read_text()[-3000:]}")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/__heartbeat__", timeout=2) as answer:
                    if answer.status == 200:
                        return
            except OSError:
                time.sleep(0.2)
        raise RuntimeError("Ralph did not answer within 60 s")

    def stop(self) -> None:
        if self.process is not None:
            self.process.terminate()
            self.process.wait(timeout=30)
            self.process = None
            self.log.close()

    def get(self, query: dict) -> dict:
        credentials = base64.b64encode(f"{LRS_KEY}:{LRS_SECRET}".encode()).decode()
        request = urllib.request.Request(f"{self.endpoint}/statements?{urllib.parse.urlencode(query)}",
                                         headers={"Authorization": f"Basic {credentials}",
                                                  "X-Experience-API-Version": "1.0.3"})
        with urllib.request.urlopen(request, timeout=10) as answer:
            return json.loads(answer.read())

    def statement(self, statement_id: str) -> dict | None:
        """The statement stored under ``statement_id``, None if there is none."""
        try:
            found = self.get({"statementId": statement_id})
        except urllib.error.HTTPError as error:
            if error.code == 404:
                return None
            raise
        # xAPI answers the statement itself; Ralph wraps it in a list, empty when there is none
        if "statements" in found:
            return found["statements"][0] if found["statements"] else None
        return found

    def stored_ids(self) -> list[str]:
        """The id of every statement in Ralph's files, one entry per stored copy."""
        return [json.loads(line)["id"] for path in sorted((self.folder / "data").glob("*.jsonl"))
                for line in path.read_text().splitlines() if line.strip()]


@pytest.fixture
def ralph(settings, tmp_path_factory):
    """A running Ralph, and the settings pointing SOE at it."""
    server = Ralph(tmp_path_factory.mktemp("ralph"))
    server.start()
    settings.XAPI_LRS_ENDPOINT, settings.XAPI_LRS_KEY, settings.XAPI_LRS_SECRET = server.endpoint, LRS_KEY, LRS_SECRET
    settings.JOBS_BACKOFF_S = 3600  # a retry runs when a test says its wait is over
    yield server
    server.stop()


def due(job: Job) -> None:
    """As if the wait before the job's next try were over."""
    now = timezone.now()
    Job.objects.filter(pk=job.pk).update(run_after=now)
    DBTaskResult.objects.filter(status=TaskResultStatus.READY, args_kwargs__args=[job.pk]).update(run_after=now)


def run_jobs() -> None:
    while jobs_run_pending():
        pass


@pytest.mark.slow
def test_ralph_stores_what_soe_sends(ralph, world):
    complete(world.a)  # its certificate is issued by a job, and its statement kept
    run_jobs()
    rows = list(XapiStatement.objects.all())
    assert len(rows) == 5 and all(row.sent_at is not None and row.last_error == "" for row in rows)
    assert Job.objects.get(kind=DELIVER_KIND).status == JobStatus.DONE
    for row in rows:
        stored = ralph.statement(str(row.statement_id))
        assert stored is not None, row.source
        assert {key: stored[key] for key in row.statement} == row.statement
        assert {"stored", "authority"} <= set(stored)


@pytest.mark.slow
def test_sending_again_is_harmless(ralph, world):
    run_jobs()
    sent = XapiStatement.objects.count()
    XapiStatement.objects.update(sent_at=None)  # as if the marks were lost after the LRS took them
    delivery = xapi_deliver()
    assert (delivery.sent, delivery.refused, delivery.unsent) == (sent, 0, 0)
    ids = ralph.stored_ids()
    assert sorted(ids) == sorted(str(row.statement_id) for row in XapiStatement.objects.all())


@pytest.mark.slow
def test_an_lrs_that_is_down_loses_nothing(ralph, world):
    run_jobs()
    ralph.stop()
    later = finished_attempt(world.a.student, world.a.assignment, station=world.a.station)
    run_jobs()
    waiting = rows_of(f"attempt:{later.pk}")
    assert len(waiting) == 2
    assert all(row.sent_at is None and row.tries == 1 and "did not answer" in row.last_error for row in waiting)
    job = Job.objects.get(kind=DELIVER_KIND)
    assert job.status == JobStatus.QUEUED and "did not answer" in job.error  # to be tried again

    ralph.start()
    due(job)
    run_jobs()
    assert all(row.sent_at is not None for row in rows_of(f"attempt:{later.pk}"))
    assert Job.objects.get(pk=job.pk).status == JobStatus.DONE
    for row in waiting:
        assert ralph.statement(str(row.statement_id))["verb"] == row.statement["verb"]


@pytest.mark.slow
def test_a_statement_the_lrs_refuses_does_not_hold_back_the_others(ralph, world):
    # xAPI 1.0.3: a statement has an actor; a statement without one is invalid for any LRS
    broken = {key: value for key, value in xs.attempt_statements(world.a.attempt)[0].items() if key != "actor"}
    broken["id"] = str(uuid.uuid4())
    XapiStatement.objects.create(statement_id=broken["id"], statement=broken, source="attempt:0")
    delivery = xapi_deliver()
    assert (delivery.sent, delivery.refused, delivery.unsent) == (4, 1, 0)
    refused = XapiStatement.objects.get(statement_id=broken["id"])
    assert refused.refused_at is not None and refused.sent_at is None and "actor" in refused.last_error
    assert ralph.statement(broken["id"]) is None
    assert XapiStatement.objects.filter(sent_at__isnull=False).count() == 4
    assert xapi_deliver().sent == 0  # not offered again
