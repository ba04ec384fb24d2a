"""Background jobs (lms/jobs): asked for once, run once, tried again when they crash, taken over
when their worker dies, and visible on the page and in the admin.

Most tests run the queue in the test process (``jobs_run_pending``, which goes through
django-tasks-db's worker code and the same claim). The slow ones start real worker processes
(``manage.py jobs_worker``) on the test's database: on PostgreSQL the test database itself; on
SQLite, whose test database lives in this process's memory, a copy of it in a file, read back
with sqlite3.
"""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime, timedelta
from html import unescape
from pathlib import Path

import pytest
from django.contrib.auth import get_user_model
from django.contrib.auth.models import Permission
from django.db import connection
from django.template.loader import render_to_string
from django.urls import reverse
from django.utils import timezone
from django_tasks import TaskResultStatus
from django_tasks_db.models import DBTaskResult

from lms.accounts.models import Role
from lms.accounts.services import organisation_create
from lms.jobs import selectors, services
from lms.jobs.jobs import PING
from lms.jobs.models import Job, JobStatus
from lms.jobs.registry import JobContext, JobFailed, job_kind
from lms.jobs.tasks import NOT_CLAIMED, run_job
from tests.live_server import ROOT
from tests.lms.factories import PASSWORD, person

CALLS: dict[str, int] = {}


@pytest.fixture(autouse=True)
def _calls():
    CALLS.clear()


def _count(context: JobContext) -> int:
    CALLS[context.subject] = CALLS.get(context.subject, 0) + 1
    return CALLS[context.subject]


@job_kind("tests.count", title="Counting")
def counting(context: JobContext) -> dict:
    return {"call": _count(context), "try": context.tries}


@job_kind("tests.damaged", title="Verification")
def damaged(context: JobContext) -> None:
    _count(context)
    raise JobFailed("The session log is damaged: the frame at 12.3 s is cut short.")


@job_kind("tests.flaky", title="Flaky", max_tries=3)
def flaky(context: JobContext) -> dict:
    """Crashes until the subject's number of calls: "fail:2" crashes twice, then succeeds."""
    if _count(context) <= int(context.subject.split(":")[1]):
        raise KeyError("step 7")
    return {"try": context.tries}


@job_kind("tests.progress", title="Attempt report")
def reporting(context: JobContext) -> dict:
    context.progress(0.4, "replaying step 12 000 of 36 000")
    seen = Job.objects.get(pk=context.job.pk)
    return {"seen": [seen.progress, seen.progress_text, seen.status]}


@job_kind("tests.overridden", title="Attempt report")
def overridden_mid_run(context: JobContext) -> dict:
    """The first run sees a grade override arrive (the job asked for again) while it runs."""
    if _count(context) == 1:
        services.job_enqueue(kind="tests.overridden", subject=context.subject, again=True)
    return {"call": CALLS[context.subject]}


@job_kind("tests.slow", title="Slow")
def slow(context: JobContext) -> dict:
    """Runs for over two leases without a word of progress, then looks for dead jobs as another worker would."""
    time.sleep(1.4)
    return {"recovered": services.jobs_recover(), "lease_until": Job.objects.get(pk=context.job.pk).lease_until.isoformat()}


def tasks_of(job: Job) -> list[str]:
    return list(DBTaskResult.objects.filter(args_kwargs__args=[job.pk]).values_list("status", flat=True))


def make_due(job: Job) -> None:
    """Let the backoff pass at once."""
    past = timezone.now() - timedelta(seconds=1)
    Job.objects.filter(pk=job.pk).update(run_after=past)
    DBTaskResult.objects.filter(status=TaskResultStatus.READY, args_kwargs__args=[job.pk]).update(run_after=past)


# --- asking for a job -----------------------------------------------------------------------

@pytest.mark.django_db
def test_asking_twice_gives_one_job_and_one_task():
    first = services.job_enqueue(kind="tests.count", subject="attempt:12")
    second = services.job_enqueue(kind="tests.count", subject="attempt:12")
    assert first.pk == second.pk and first.status == JobStatus.QUEUED
    assert Job.objects.count() == 1 and tasks_of(first) == [TaskResultStatus.READY]
    assert selectors.job_for("tests.count", "attempt:12") == first
    assert selectors.job_for("tests.count", "attempt:13") is None
    other = services.job_enqueue(kind="tests.damaged", subject="attempt:12")
    assert list(selectors.jobs_for_subject("attempt:12")) == [first, other]


@pytest.mark.django_db
@pytest.mark.parametrize(("kind", "subject", "message"), [
    ("tests.nothing", "attempt:1", "Unknown job kind 'tests.nothing'"),
    ("tests.count", "", "A job subject is 1 to 200 characters"),
    ("tests.count", " attempt:1", "A job subject is 1 to 200 characters"),
    ("tests.count", "x" * 201, "A job subject is 1 to 200 characters"),
])
def test_a_bad_request_is_refused_and_creates_nothing(kind, subject, message):
    with pytest.raises(ValueError, match=message):
        services.job_enqueue(kind=kind, subject=subject)
    assert not Job.objects.exists() and not DBTaskResult.objects.exists()


@pytest.mark.django_db(transaction=True)
def test_two_requests_asking_at_the_same_moment_get_one_job():
    if connection.vendor != "postgresql":
        pytest.skip("SQLite takes its write lock when a transaction begins, so two requests cannot "
                    "interleave there; the race is PostgreSQL's (and SQLite's in-memory test database "
                    "is not shared between threads)")
    rounds, asked = 10, []

    def ask(subject: str, barrier: threading.Barrier) -> None:
        try:
            barrier.wait()
            asked.append((subject, services.job_enqueue(kind="tests.count", subject=subject).pk))
        finally:
            connection.close()

    for number in range(rounds):
        barrier = threading.Barrier(2)
        threads = [threading.Thread(target=ask, args=(f"attempt:{number}", barrier)) for _ in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    assert len(asked) == 2 * rounds  # neither request failed
    assert len({pk for _, pk in asked}) == rounds == Job.objects.count()
    assert DBTaskResult.objects.count() == rounds  # one task for each job


# --- running it -----------------------------------------------------------------------------

@pytest.mark.django_db
def test_a_job_runs_once_even_when_its_task_is_delivered_twice():
    job = services.job_enqueue(kind="tests.count", subject="attempt:12")
    run_job.enqueue(job.pk)  # a second delivery of the same job
    assert services.jobs_run_pending() == 2
    job.refresh_from_db()
    assert CALLS == {"attempt:12": 1}
    assert (job.status, job.tries, job.progress, job.outcome) == (JobStatus.DONE, 1, 1.0, {"call": 1, "try": 1})
    assert job.worker.startswith("here-") and job.finished_at is not None and job.lease_until is None
    assert tasks_of(job) == [TaskResultStatus.SUCCESSFUL] * 2
    # Run once more by hand: the job is done, so nothing happens.
    assert services.job_run(job_id=job.pk, worker_id="another") == NOT_CLAIMED
    assert CALLS == {"attempt:12": 1}
    # Asked for again without again=True, a done job stays done and is not queued.
    assert services.job_enqueue(kind="tests.count", subject="attempt:12").status == JobStatus.DONE
    assert services.jobs_run_pending() == 0


@pytest.mark.django_db
def test_asking_again_redoes_a_done_job_with_fresh_tries():
    job = services.job_enqueue(kind="tests.count", subject="attempt:12")
    services.jobs_run_pending()
    again = services.job_enqueue(kind="tests.count", subject="attempt:12", again=True)
    assert (again.pk, again.status, again.tries, again.outcome) == (job.pk, JobStatus.QUEUED, 0, None)
    assert services.jobs_run_pending() == 1
    job.refresh_from_db()
    assert (job.status, job.outcome) == (JobStatus.DONE, {"call": 2, "try": 1})


@pytest.mark.django_db
def test_asked_for_again_while_running_it_runs_once_more_after():
    job = services.job_enqueue(kind="tests.overridden", subject="attempt:5")
    services.jobs_run_pending()
    job.refresh_from_db()
    assert CALLS == {"attempt:5": 2}
    assert (job.status, job.outcome, job.again) == (JobStatus.DONE, {"call": 2}, False)


@pytest.mark.django_db
def test_job_failed_fails_for_good_with_the_readable_error():
    job = services.job_enqueue(kind="tests.damaged", subject="attempt:3")
    services.jobs_run_pending()
    job.refresh_from_db()
    assert (job.status, job.tries) == (JobStatus.FAILED, 1)
    assert job.error == "The session log is damaged: the frame at 12.3 s is cut short."
    assert "Traceback" in job.error_detail and "JobFailed" in job.error_detail
    assert services.jobs_run_pending() == 0 and CALLS == {"attempt:3": 1}
    # Asking again without again=True leaves it failed; retrying runs it again.
    assert services.job_enqueue(kind="tests.damaged", subject="attempt:3").status == JobStatus.FAILED
    assert services.job_retry(job=job).status == JobStatus.QUEUED
    services.jobs_run_pending()
    assert CALLS == {"attempt:3": 2}


@pytest.mark.django_db
def test_a_crash_is_tried_again_after_a_growing_wait_then_fails_after_max_tries(settings):
    settings.JOBS_BACKOFF_S = 10
    job = services.job_enqueue(kind="tests.flaky", subject="fail:9")
    for tries, wait_s in ((1, 10), (2, 20)):
        services.jobs_run_pending()
        job.refresh_from_db()
        assert (job.status, job.tries, job.error) == (JobStatus.QUEUED, tries, "KeyError: 'step 7'")
        assert "Traceback" in job.error_detail
        wait = (job.run_after - timezone.now()).total_seconds()
        assert wait_s - 2 < wait <= wait_s
        assert services.jobs_run_pending() == 0  # not before the wait is over
        make_due(job)
    services.jobs_run_pending()
    job.refresh_from_db()
    assert (job.status, job.tries) == (JobStatus.FAILED, 3)
    assert job.error == "KeyError: 'step 7' (tried 3 times)"
    assert services.jobs_run_pending() == 0 and CALLS == {"fail:9": 3}


@pytest.mark.django_db
def test_a_crash_then_a_success_leaves_the_job_done_without_the_old_error():
    job = services.job_enqueue(kind="tests.flaky", subject="fail:1")
    services.jobs_run_pending()
    make_due(job)
    services.jobs_run_pending()
    job.refresh_from_db()
    assert (job.status, job.tries, job.error, job.error_detail, job.outcome) == (JobStatus.DONE, 2, "", "", {"try": 2})


@pytest.mark.django_db
def test_progress_is_stored_while_the_job_runs():
    job = services.job_enqueue(kind="tests.progress", subject="attempt:12")
    services.jobs_run_pending()
    job.refresh_from_db()
    assert job.outcome == {"seen": [0.4, "replaying step 12 000 of 36 000", "running"]}
    assert (job.status, job.progress) == (JobStatus.DONE, 1.0)


@pytest.mark.django_db(transaction=True)
def test_a_long_job_keeps_its_lease_without_reporting_progress(settings):
    settings.JOBS_LEASE_S = 0.6  # renewed every 0.2 s by the worker's lease thread
    job = services.job_enqueue(kind="tests.slow", subject="attempt:12")
    services.jobs_run_pending()
    job.refresh_from_db()
    assert (job.status, job.tries, job.outcome["recovered"]) == (JobStatus.DONE, 1, 0)
    assert datetime.fromisoformat(job.outcome["lease_until"]) > job.started_at + timedelta(seconds=1.0)


# --- recovery -------------------------------------------------------------------------------

def died_running(job: Job, *, tries: int) -> None:
    """As a worker leaves a job it was running when it was killed: claimed, its lease run out."""
    DBTaskResult.objects.filter(pk=job.task_id).update(status=TaskResultStatus.RUNNING,
                                                       started_at=timezone.now() - timedelta(minutes=5))
    Job.objects.filter(pk=job.pk).update(status=JobStatus.RUNNING, tries=tries, worker="dead-1",
                                         lease_until=timezone.now() - timedelta(seconds=1))


@pytest.mark.django_db
def test_recovery_queues_again_a_job_whose_worker_died(settings):
    settings.JOBS_BACKOFF_S = 10
    job = services.job_enqueue(kind="tests.count", subject="attempt:12")
    old_task = job.task_id
    died_running(job, tries=1)
    assert services.jobs_recover() == 1
    job.refresh_from_db()
    assert (job.status, job.tries, job.error) == (JobStatus.QUEUED, 1, "The worker running it stopped 1 time.")
    assert 8 < (job.run_after - timezone.now()).total_seconds() <= 10
    assert DBTaskResult.objects.get(pk=old_task).status == TaskResultStatus.FAILED
    assert job.task_id != old_task and DBTaskResult.objects.get(pk=job.task_id).status == TaskResultStatus.READY
    assert services.jobs_recover() == 0  # nothing left to put right
    make_due(job)
    services.jobs_run_pending()
    job.refresh_from_db()
    assert (job.status, job.tries, CALLS) == (JobStatus.DONE, 2, {"attempt:12": 1})


@pytest.mark.django_db
def test_a_job_whose_worker_keeps_dying_fails_for_good():
    job = services.job_enqueue(kind="tests.count", subject="attempt:12")
    died_running(job, tries=job.max_tries)
    assert services.jobs_recover() == 1
    job.refresh_from_db()
    assert (job.status, job.error) == (JobStatus.FAILED, "The worker running it stopped 5 times.")
    assert services.jobs_run_pending() == 0 and CALLS == {}


@pytest.mark.django_db
def test_a_running_job_with_a_live_lease_is_left_alone():
    job = services.job_enqueue(kind="tests.count", subject="attempt:12")
    died_running(job, tries=1)
    Job.objects.filter(pk=job.pk).update(lease_until=timezone.now() + timedelta(seconds=30))
    assert services.jobs_recover() == 0
    assert Job.objects.get(pk=job.pk).status == JobStatus.RUNNING


@pytest.mark.django_db
def test_recovery_gives_a_queued_job_that_lost_its_task_a_new_one():
    job = services.job_enqueue(kind="tests.count", subject="attempt:12")
    DBTaskResult.objects.all().delete()
    assert services.jobs_run_pending() == 0
    assert services.jobs_recover() == 1
    assert services.jobs_run_pending() == 1
    job.refresh_from_db()
    assert job.status == JobStatus.DONE and CALLS == {"attempt:12": 1}


# --- what people see ------------------------------------------------------------------------

def job_in(status: str, **fields) -> Job:
    return Job(pk=1, kind="tests.progress", subject="attempt:12", status=status, run_after=timezone.now(), **fields)


@pytest.mark.parametrize(("job", "show_errors", "text"), [
    (job_in("queued"), False, "Attempt report: Waiting"),
    (job_in("queued", tries=1, error="KeyError: 'x'"), True, "Attempt report: Waiting to try again (KeyError: 'x')"),
    (job_in("queued", tries=1, error="KeyError: 'x'"), False, "Attempt report: Waiting to try again"),
    (job_in("running", progress=0.4, progress_text="replaying step 12 000 of 36 000"), False,
     "Attempt report: Running — 40 % (replaying step 12 000 of 36 000) 40 %"),
    (job_in("done", progress=1.0), False, "Attempt report: Done"),
    (job_in("failed", error="The session log is damaged: ..."), True, "Attempt report: Failed: The session log is damaged: ..."),
    (job_in("failed", error="The session log is damaged: ..."), False, "Attempt report: Failed; your instructor can see why"),
])
def test_the_status_partial_says_where_each_job_stands(job, show_errors, text):
    html = render_to_string("jobs/_status.html", {"jobs": [job], "show_errors": show_errors})
    words = " ".join(unescape(re.sub(r"<[^>]+>", "", html)).split())
    assert words == text
    if job.status == "running":
        assert '<label for="job-1-progress">' in html and '<progress id="job-1-progress" max="100" value="40">' in html


def test_nothing_is_shown_without_jobs():
    assert render_to_string("jobs/_status.html", {"jobs": [], "show_errors": True}).strip() == ""


# --- the admin ------------------------------------------------------------------------------

@pytest.mark.django_db
def test_the_admin_lists_jobs_and_retries_the_failed_ones(client):
    failed = services.job_enqueue(kind="tests.damaged", subject="attempt:3")
    done = services.job_enqueue(kind="tests.count", subject="attempt:4")
    services.jobs_run_pending()
    client.force_login(get_user_model().objects.create_superuser("root", "root@example.com", PASSWORD))
    changelist = reverse("admin:jobs_job_changelist")
    page = client.get(changelist, {"status__exact": "failed"}).content.decode()
    assert "attempt:3" in page and "The session log is damaged" in page and "attempt:4" not in page
    assert client.get(reverse("admin:jobs_job_change", args=[failed.pk])).status_code == 200
    assert client.get(reverse("admin:jobs_job_add")).status_code == 403
    response = client.post(changelist, {"action": "retry_failed", "_selected_action": [failed.pk, done.pk]}, follow=True)
    assert "1 failed job(s) queued again. 1 that had not failed left as they are." in response.content.decode()
    failed.refresh_from_db()
    done.refresh_from_db()
    assert (failed.status, failed.tries, failed.error) == (JobStatus.QUEUED, 0, "")
    assert done.status == JobStatus.DONE
    services.jobs_run_pending()
    assert CALLS == {"attempt:3": 2, "attempt:4": 1}


@pytest.mark.django_db
def test_the_admin_of_jobs_is_closed_to_instructors_and_read_only_with_the_view_permission(client):
    services.job_enqueue(kind="tests.damaged", subject="attempt:3")
    services.jobs_run_pending()
    changelist = reverse("admin:jobs_job_changelist")
    instructor = person("instructor_a", organisation_create(name="Company A"), Role.INSTRUCTOR)
    client.force_login(instructor)
    assert client.get(changelist).status_code == 403
    clerk = get_user_model().objects.create_user("clerk", password=PASSWORD, is_staff=True)
    clerk.user_permissions.add(Permission.objects.get(codename="view_job"))
    client.force_login(clerk)
    response = client.get(changelist)
    assert response.status_code == 200 and "attempt:3" in response.content.decode()
    assert response.context["action_form"] is None  # no retry without the change permission
    job = Job.objects.get()
    client.post(changelist, {"action": "retry_failed", "_selected_action": [job.pk]})
    assert Job.objects.get().status == JobStatus.FAILED


# --- real worker processes ------------------------------------------------------------------

LEASE_S = 2


class Workers:
    """``manage.py jobs_worker`` processes on this test's database (see the module docstring).
    On SQLite the copy is made when the first worker starts: what the test wrote before is in it."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp = tmp_path
        self.processes: list[subprocess.Popen] = []
        self.env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "DJANGO_SETTINGS_MODULE")}
        self.env.update(DJANGO_SETTINGS_MODULE="lms.settings_test", SOE_DATA_DIR=str(tmp_path / "data"),
                        SOE_JOBS_LEASE_S=str(LEASE_S), SOE_JOBS_BACKOFF_S="1", PYTHONUNBUFFERED="1")
        self.file: Path | None = None

    def _share_database(self) -> None:
        if connection.vendor == "sqlite":
            self.file = self.tmp / "jobs.sqlite3"
            connection.ensure_connection()
            with sqlite3.connect(self.file) as copy:
                connection.connection.backup(copy)
            self.env["DATABASE_URL"] = f"sqlite:///{self.file}"
        else:
            db = connection.settings_dict
            login = db["USER"] + (f":{db['PASSWORD']}" if db["PASSWORD"] else "")
            self.env["DATABASE_URL"] = f"postgres://{login}@{db['HOST'] or '127.0.0.1'}:{db['PORT'] or 5432}/{db['NAME']}"

    def start(self, name: str, **env: str) -> subprocess.Popen:
        if "DATABASE_URL" not in self.env:
            self._share_database()
        with open(self.tmp / f"{name}.log", "w") as log:
            process = subprocess.Popen(
                [sys.executable, "manage.py", "jobs_worker", "--interval", "0.1", "--no-startup-delay",
                 "--worker-id", name], cwd=ROOT, env={**self.env, **env}, stdout=log, stderr=subprocess.STDOUT)
        self.processes.append(process)
        return process

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def jobs(self) -> dict[str, tuple[str, int, str]]:
        """subject -> (status, tries, worker), as stored now."""
        query = "SELECT subject, status, tries, worker FROM jobs_job"
        if self.file is None:
            rows = Job.objects.values_list("subject", "status", "tries", "worker")
        else:
            with sqlite3.connect(self.file, timeout=10) as db:
                rows = db.execute(query).fetchall()
        return {subject: (status, tries, worker) for subject, status, tries, worker in rows}

    def release(self, when) -> None:
        """Make every job and task due now (they were held back until all workers listened)."""
        if self.file is None:
            Job.objects.update(run_after=when)
            DBTaskResult.objects.update(run_after=when)
            return
        stamp = when.astimezone(UTC).replace(tzinfo=None).isoformat(" ")
        with sqlite3.connect(self.file, timeout=10) as db:
            db.execute("UPDATE jobs_job SET run_after = ?", (stamp,))
            db.execute(f"UPDATE {DBTaskResult._meta.db_table} SET run_after = ?", (stamp,))

    def wait_for(self, what, condition, timeout_s: float = 30.0):
        deadline = time.monotonic() + timeout_s
        while not (found := condition()):
            for process in self.processes:
                assert process.poll() is None or process.returncode in (0, -signal.SIGKILL), self.logs()
            assert time.monotonic() < deadline, f"no {what} within {timeout_s:g} s:\n{self.logs()}"
            time.sleep(0.05)
        return found

    def logs(self) -> str:
        return "\n".join(f"--- {path.name}\n{path.read_text()}" for path in sorted(self.tmp.glob("*.log")))

    def stop(self) -> None:
        for process in self.processes:
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(timeout=15)
            except subprocess.TimeoutExpired:
                process.kill()
                raise


@pytest.fixture
def workers(tmp_path):
    pool = Workers(tmp_path)
    yield pool
    pool.stop()


@pytest.mark.slow
@pytest.mark.django_db(transaction=True)
def test_two_workers_racing_run_each_job_once(workers):
    subjects = [f"race:{number}" for number in range(30)]
    for subject in subjects:
        services.job_enqueue(kind=PING, subject=subject)
    Job.objects.update(run_after=timezone.now() + timedelta(days=1))  # held until both listen
    DBTaskResult.objects.update(run_after=timezone.now() + timedelta(days=1))
    pool = workers
    for name in ("w1", "w2"):
        pool.start(name)
    pool.wait_for("worker start", lambda: all("Starting worker" in pool.log(name) for name in ("w1", "w2")))
    pool.release(timezone.now())
    jobs = pool.wait_for("run of every job", lambda: (
        (found := pool.jobs()) and all(status == "done" for status, _, _ in found.values()) and found))
    assert sorted(jobs) == sorted(subjects)
    assert {tries for _, tries, _ in jobs.values()} == {1}
    by = [worker for _, _, worker in jobs.values()]
    assert set(by) == {"w1", "w2"}, f"w1 ran {by.count('w1')}, w2 ran {by.count('w2')}"
    pool.stop()
    assert [process.returncode for process in pool.processes] == [0, 0], pool.logs()
    for name in ("w1", "w2"):
        assert f"job {PING} race:" in pool.log(name) and "done after" in pool.log(name)


@pytest.mark.slow
@pytest.mark.django_db(transaction=True)
def test_a_job_whose_worker_is_killed_mid_job_completes_once_on_another(workers):
    services.job_enqueue(kind=PING, subject="attempt:12")
    pool = workers
    doomed = pool.start("doomed", SOE_JOBS_FAILPOINT="hang-after-claim")
    # claimed (in the database) and at the failpoint (its log line comes just after the claim)
    pool.wait_for("claim", lambda: pool.jobs()["attempt:12"][:2] == ("running", 1)
                  and "claimed, now hanging" in pool.log("doomed"))
    doomed.send_signal(signal.SIGKILL)
    doomed.wait(timeout=10)
    pool.start("rescuer")
    status, tries, worker = pool.wait_for(
        "completion", lambda: (job := pool.jobs()["attempt:12"])[0] == "done" and job, timeout_s=30)
    assert (status, tries, worker) == ("done", 2, "rescuer")
    assert "job jobs.ping attempt:12: started, try 2 of 3, on rescuer" in pool.log("rescuer")
    assert pool.log("rescuer").count("job jobs.ping attempt:12: started") == 1
