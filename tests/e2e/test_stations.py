"""Stations online, end to end, with real processes: daphne on a free loopback port, the
station program (``python -m simulator station``, headless, on autopilot), and websocket
clients as the student's attempt page and the instructor's monitor open them.

The student starts the assignment through the web page; the station downloads the
environment by its content hash, runs the session and streams it; the result is graded,
stored once, and verified by a job worker (``manage.py jobs_worker``) replaying its log. Then the faults: the socket dropped mid-attempt, the server restarted, the
station killed between the end of its session and the upload, the key rotated mid-attempt,
uploads sent twice, with a wrong hash, or by a station of another organisation.

The server keeps its records in a SQLite file of the test (read here with sqlite3) and uses
the Redis channel layer when ``REDIS_URL`` is set (the suite's second pass), else the
in-memory one.
"""

from __future__ import annotations

import contextlib
import hashlib
import http.cookiejar
import json
import os
import re
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
import uuid
from pathlib import Path

import pytest

from simulator.station import protocol
from tests.live_server import ROOT, PageSocket, daphne, free_port, job_worker

pytestmark = pytest.mark.slow

SETUP = """
import json, sys
from pathlib import Path
import django; django.setup()
from django.contrib.sessions.backends.db import SessionStore
from django.core.management import call_command
call_command("migrate", verbosity=0)
from assignments.models import Assignment
from assignments.services import assignment_publish
from lms.accounts.models import Role
from lms.accounts.services import organisation_create, user_create
from lms.courses.models import Course, CourseAssignment
from lms.courses.services import enrollment_create
from lms.stations.services import station_register
from simulator import metrics
from simulator.environment.mesh import Environment
from simulator.environment.procedural import horseshoe_tunnel

out = Path(sys.argv[1])
time_limit = float(sys.argv[2])
store = Path(sys.argv[3])
env = Environment.from_surface(horseshoe_tunnel(length=20.0, spacing=0.15, seed=3))
store.mkdir(parents=True, exist_ok=True)
env.save(store / f"{env.content_hash}.npz")

def session_for(user):
    session = SessionStore()
    session["_auth_user_id"] = str(user.pk)
    session["_auth_user_backend"] = "django.contrib.auth.backends.ModelBackend"
    session["_auth_user_hash"] = user.get_session_auth_hash()
    session.create()
    return session.session_key

world = {}
for letter in "ab":
    organisation = organisation_create(name=f"Company {letter.upper()}")
    student = user_create(username=f"student_{letter}", organisation=organisation, role=Role.STUDENT, password="pw-12345678")
    instructor = user_create(username=f"instructor_{letter}", organisation=organisation, role=Role.INSTRUCTOR,
                             password="pw-12345678")
    station, key = station_register(name=f"Bay {letter.upper()}", organisation=organisation)
    (out / f"station_{letter}.key").write_text(key + "\\n")
    assignment = Assignment.objects.create(title=f"Short wall {letter.upper()}", organisation=organisation,
                                           goal="Spray the wall.", environment=env.content_hash,
                                           time_limit_s=time_limit)
    assignment.requirements.create(position=1, metric=metrics.PATH_LENGTH_M.name, op=">=", value=0.5)
    assignment_publish(assignment=assignment)
    course = Course.objects.create(title=f"Course {letter.upper()}", organisation=organisation, published=True)
    CourseAssignment.objects.create(course=course, assignment=assignment, position=1)
    enrollment_create(course=course, student=student)
    world[letter] = {"station": station.pk, "course": course.pk, "assignment": assignment.pk,
                     "student": session_for(student), "instructor": session_for(instructor)}
print(json.dumps(world))
"""


class Server:
    """The LMS as deployed, on loopback, with its own data folder; restartable on its port."""

    def __init__(self, tmp_path: Path, *, time_limit_s: float) -> None:
        self.tmp = tmp_path
        self.env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "DJANGO_SETTINGS_MODULE")}
        self.env.update(DJANGO_SETTINGS_MODULE="lms.settings", DEBUG="0", SOE_DATA_DIR=str(tmp_path / "server"),
                        SECRET_KEY="stations-e2e-" + uuid.uuid4().hex * 2, ALLOWED_HOSTS="127.0.0.1",
                        SOE_STORE_DIR=str(tmp_path / "server-store"), STATION_HEARTBEAT_S="1",
                        REDIS_PREFIX=f"soe-e2e-{uuid.uuid4().hex[:8]}", PYTHONFAULTHANDLER="1")
        setup = subprocess.run([sys.executable, "-c", SETUP, str(tmp_path), str(time_limit_s),
                                self.env["SOE_STORE_DIR"]], cwd=ROOT, env=self.env, capture_output=True,
                               text=True, timeout=300)
        assert setup.returncode == 0, setup.stderr
        self.world = json.loads(setup.stdout.strip().splitlines()[-1])
        self.port = free_port()
        self.runs = 0
        self._stack = contextlib.ExitStack()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, *, worker: bool = False) -> None:
        """Serve (again, on the same port); with ``worker``, a job worker beside it."""
        self.runs += 1
        self._stack.enter_context(daphne(self.env, self.tmp / f"daphne-{self.runs}.log", port=self.port))
        if worker:
            self._stack.enter_context(job_worker(self.env, self.tmp / f"worker-{self.runs}.log"))

    def stop(self) -> None:
        self._stack.close()
        self._stack = contextlib.ExitStack()

    def log(self) -> str:
        return "\n".join(p.read_text() for p in sorted([*self.tmp.glob("daphne-*.log"), *self.tmp.glob("worker-*.log")]))

    def query(self, sql: str, *args) -> list[tuple]:
        with contextlib.closing(sqlite3.connect(self.tmp / "server" / "db.sqlite3", timeout=10)) as db:
            return db.execute(sql, args).fetchall()

    def attempt(self, attempt_id: int) -> tuple[str, str]:
        return self.query("SELECT status, note FROM assignments_attempt WHERE id = ?", attempt_id)[0]

    def results(self, attempt_id: int) -> list[tuple]:
        return self.query("SELECT score, passed, upload_sha256, session_log FROM assignments_result "
                          "WHERE attempt_id = ?", attempt_id)

    def launch(self, letter: str = "a") -> int:
        """Press Start on the assignment page as the student; the new attempt's id."""
        world = self.world[letter]
        jar = http.cookiejar.CookieJar()
        opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(jar))
        opener.addheaders = [("Cookie", f"sessionid={world['student']}")]
        page_url = f"{self.url}/courses/{world['course']}/assignments/{world['assignment']}/"
        page = opener.open(page_url, timeout=10).read().decode()
        token = re.search(r'name="csrfmiddlewaretoken" value="([^"]+)"', page).group(1)
        csrf_cookie = next(c.value for c in jar if c.name == "csrftoken")
        opener.addheaders = [("Cookie", f"sessionid={world['student']}; csrftoken={csrf_cookie}"),
                             ("Referer", page_url)]
        body = urllib.parse.urlencode({"csrfmiddlewaretoken": token, "station": world["station"]}).encode()
        opener.open(f"{page_url}launch/", body, timeout=10).read()
        rows = self.query("SELECT id FROM assignments_attempt WHERE station_id = ? ORDER BY id DESC",
                          world["station"])
        assert rows, "the launch made no attempt"
        return rows[0][0]

    def wait_station(self, letter: str, *, online: bool, timeout_s: float = 120) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            row = self.query("SELECT online FROM stations_station WHERE id = ?", self.world[letter]["station"])
            if bool(row[0][0]) == online:
                return
            time.sleep(0.2)
        raise AssertionError(f"station {letter} not {'online' if online else 'offline'} in {timeout_s} s")

    def wait_status(self, attempt_id: int, statuses: set[str], timeout_s: float = 120) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            status, _ = self.attempt(attempt_id)
            if status in statuses:
                return status
            time.sleep(0.2)
        raise AssertionError(f"attempt {attempt_id} is {self.attempt(attempt_id)}, not {statuses}, after {timeout_s} s")


class Station:
    """The station program as a training centre runs it, headless on autopilot."""

    def __init__(self, server: Server, tmp_path: Path, letter: str = "a", *, via: int | None = None) -> None:
        self.server, self.letter = server, letter
        self.data = tmp_path / f"station-{letter}"
        self.key_file = tmp_path / f"station_{letter}.key"
        self.via = via
        self.process: subprocess.Popen | None = None
        self.runs = 0

    def start(self, **extra_env: str) -> None:
        self.runs += 1
        env = {k: v for k, v in os.environ.items() if k not in ("SOE_STORE_DIR",)}
        env.update(extra_env)
        port = self.via or self.server.port
        self.log_path = self.data.parent / f"station-{self.letter}-{self.runs}.log"
        with open(self.log_path, "w") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "simulator", "station", "--server", f"http://127.0.0.1:{port}",
                 "--key-file", str(self.key_file), "--device", "autopilot", "--headless",
                 "--data-dir", str(self.data)],
                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.process.kill()
                raise
        return self.process.returncode

    def log(self) -> str:
        return "\n".join(p.read_text() for p in sorted(self.data.parent.glob(f"station-{self.letter}-*.log")))

    def wait_log(self, text: str, *, count: int = 1, timeout_s: float = 60) -> None:
        deadline = time.monotonic() + timeout_s
        while self.log().count(text) < count:
            assert time.monotonic() < deadline, f"{text!r} not {count} times in the station's log:\n{self.log()}"
            time.sleep(0.2)

    def outbox(self) -> list[Path]:
        root = self.data / "outbox"
        return sorted(p for p in root.iterdir() if p.is_dir() and p.name != "failed") if root.is_dir() else []


class Proxy(threading.Thread):
    """A TCP relay between the station and the server whose connections the test can cut:
    a network drop that the server sees as a closed socket and the station as a lost link."""

    def __init__(self, target_port: int) -> None:
        super().__init__(daemon=True)
        self.target_port = target_port
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.open: list[socket.socket] = []
        self.lock = threading.Lock()

    def run(self) -> None:
        while True:
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            try:
                upstream = socket.create_connection(("127.0.0.1", self.target_port), timeout=5)
            except OSError:
                client.close()
                continue
            upstream.settimeout(None)
            with self.lock:
                self.open += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(source: socket.socket, sink: socket.socket) -> None:
        with contextlib.suppress(OSError):
            while data := source.recv(65536):
                sink.sendall(data)
        with contextlib.suppress(OSError):
            sink.shutdown(socket.SHUT_WR)

    def cut(self) -> None:
        with self.lock:
            for sock in self.open:
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)
                    sock.close()
            self.open.clear()

    def close(self) -> None:
        self.cut()
        self.listener.close()


def post_upload(server: Server, attempt_id: int, key: str, item: Path, *, sha256: str | None = None) -> int:
    """Post an outbox item's files as the station does; the HTTP status."""
    boundary = uuid.uuid4().hex
    parts = [("result", item / "result.json")] + [(name, item / file) for name, file in
                                                  (("log", "session.soelog"), ("field", "field.npz"),
                                                   ("map", "thickness_map.png")) if (item / file).exists()]
    body = b""
    for name, path in parts:
        body += (f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{path.name}\"\r\n"
                 "Content-Type: application/octet-stream\r\n\r\n").encode() + path.read_bytes() + b"\r\n"
    body += f"--{boundary}--\r\n".encode()
    document_sha = hashlib.sha256((item / "result.json").read_bytes()).hexdigest()
    request = urllib.request.Request(
        f"{server.url}/station-api/attempts/{attempt_id}/result", data=body, method="POST",
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}",
                 protocol.KEY_HEADER: protocol.key_header_value(key), "X-SOE-Result-SHA256": sha256 or document_sha})
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.status
    except urllib.error.HTTPError as error:
        return error.code


def key_of(tmp_path: Path, letter: str) -> str:
    return (tmp_path / f"station_{letter}.key").read_text().strip()


@pytest.fixture
def no_tracebacks_in(request):
    """Checks, after the test, that none of the logs it names shows a traceback."""
    logs: list = []
    yield logs.append
    for read in logs:
        text = read()
        assert "Traceback" not in text, text[-4000:]


def test_an_attempt_started_in_the_browser_runs_live_and_is_graded_once(tmp_path, no_tracebacks_in):
    server = Server(tmp_path, time_limit_s=4.0)
    server.start(worker=True)
    station = Station(server, tmp_path)
    no_tracebacks_in(server.log)
    no_tracebacks_in(station.log)
    try:
        station.start()
        server.wait_station("a", online=True)
        monitor = PageSocket(f"ws://127.0.0.1:{server.port}/ws/monitor/", server.url, server.world["a"]["instructor"])
        monitor.start()
        attempt_id = server.launch("a")
        student = PageSocket(f"ws://127.0.0.1:{server.port}/ws/attempts/{attempt_id}/", server.url,
                             server.world["a"]["student"])
        student.start()
        assert server.wait_status(attempt_id, {"finished", "verified"}) in ("finished", "verified")
        # the worker replays the uploaded session log: the attempt counts once it is verified
        assert server.wait_status(attempt_id, {"verified", "rejected"}, timeout_s=120) == "verified"
        deadline = time.monotonic() + 10
        while "finished" not in [f["attempt"]["status"] for f in student.of("attempt.status")]:
            assert time.monotonic() < deadline, student.frames[-5:]
            time.sleep(0.2)
        student.close()
        monitor.close()
    finally:
        assert station.stop() == 0
        server.stop()

    live = student.of("live")
    assert len(live) >= 5, student.frames
    seqs = [frame["seq"] for frame in live]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)  # in order, none twice
    assert [f["fwd"] for f in live] == list(range(live[0]["fwd"], live[0]["fwd"] + len(live)))  # none lost
    assert all(len(f["requirements"]) == 1 for f in live)
    statuses = [f["attempt"]["status"] for f in student.of("attempt.status")]
    assert "finished" in statuses and "running" in statuses
    monitored = [s for f in monitor.of("monitor.update") for s in f["stations"]]
    assert any(s.get("live") for s in monitored) and all(s["id"] == server.world["a"]["station"] for s in monitored)
    assert any(s.get("state") == "busy" for s in monitored)

    [(score, passed, sha, log_name)] = server.results(attempt_id)
    assert passed and score == 100 and len(sha) == 64 and log_name
    assert station.outbox() == []
    # the environment came by its content hash, over HTTP, into the station's own store
    assert list((station.data / "environments").glob("*.npz"))
    assert key_of(tmp_path, "a") not in station.log() + server.log()


def test_the_session_goes_on_through_a_dropped_socket_and_a_server_restart(tmp_path, no_tracebacks_in):
    server = Server(tmp_path, time_limit_s=20.0)
    server.start()
    proxy = Proxy(server.port)
    proxy.start()
    station = Station(server, tmp_path, via=proxy.port)
    no_tracebacks_in(station.log)
    try:
        station.start()
        server.wait_station("a", online=True)
        attempt_id = server.launch("a")
        server.wait_status(attempt_id, {"running"})
        time.sleep(1.5)
        proxy.cut()  # the network drops; the server sees the socket close
        station.wait_log("online as Bay A", count=2)  # the station came back by itself
        time.sleep(3)  # and goes on: heartbeats and live frames on its new socket
        assert server.attempt(attempt_id)[0] == "running"
        server.stop()  # and the server restarts while the station is connected
        time.sleep(1.0)
        server.start()
        station.wait_log("online as Bay A", count=3)
        assert server.wait_status(attempt_id, {"finished"}, timeout_s=120) == "finished"
    finally:
        assert station.stop() == 0
        proxy.close()
        server.stop()
    assert len(server.results(attempt_id)) == 1
    assert station.outbox() == []
    log = station.log()
    assert log.count("online as Bay A") >= 3, log  # the first connection and two reconnects


def test_a_result_survives_a_station_killed_before_its_upload_and_is_stored_once(tmp_path, no_tracebacks_in):
    server = Server(tmp_path, time_limit_s=3.0)
    server.start()
    station = Station(server, tmp_path)
    no_tracebacks_in(server.log)
    try:
        station.start(SOE_STATION_FAILPOINT="before-upload")
        server.wait_station("a", online=True)
        attempt_id = server.launch("a")
        assert station.process.wait(timeout=120) == 70  # gone, between the session's end and the upload
        [item] = station.outbox()
        assert server.attempt(attempt_id)[0] == "running" and server.results(attempt_id) == []
        copy = tmp_path / "copy-of-the-upload"
        shutil.copytree(item, copy)

        station.start()  # the next start delivers it
        assert server.wait_status(attempt_id, {"finished"}) == "finished"
        deadline = time.monotonic() + 30
        while station.outbox():
            assert time.monotonic() < deadline
            time.sleep(0.2)
        [(_, _, sha, _)] = server.results(attempt_id)

        key_a, key_b = key_of(tmp_path, "a"), key_of(tmp_path, "b")
        assert post_upload(server, attempt_id, key_a, copy) == 200  # the same upload again: stored once
        assert post_upload(server, attempt_id, key_a, copy, sha256="0" * 64) == 400  # a wrong hash
        assert post_upload(server, attempt_id, key_b, copy) == 403  # another organisation's station
        assert post_upload(server, attempt_id, "soe_x_y", copy) == 401
        assert server.results(attempt_id) == [server.results(attempt_id)[0]] and server.results(attempt_id)[0][2] == sha
    finally:
        assert station.stop() == 0
        server.stop()


def test_a_key_rotated_mid_attempt_is_refused_at_once_and_the_result_waits_for_the_new_key(tmp_path, no_tracebacks_in):
    server = Server(tmp_path, time_limit_s=6.0)
    server.start()
    station = Station(server, tmp_path)
    no_tracebacks_in(station.log)
    rotate = """
import sys, django; django.setup()
from lms.stations.models import Station
from lms.stations.services import station_key_rotate
print(station_key_rotate(station=Station.objects.get(pk=int(sys.argv[1]))))
"""
    try:
        station.start()
        server.wait_station("a", online=True)
        attempt_id = server.launch("a")
        server.wait_status(attempt_id, {"running"})
        new_key = subprocess.run([sys.executable, "-c", rotate, str(server.world["a"]["station"])], cwd=ROOT,
                                 env=server.env, capture_output=True, text=True, timeout=60, check=True
                                 ).stdout.strip().splitlines()[-1]
        server.wait_station("a", online=False, timeout_s=10)  # its open socket is closed at once
        deadline = time.monotonic() + 60
        while not station.outbox():  # the session went on, and its result is kept
            assert time.monotonic() < deadline, station.log()
            time.sleep(0.3)
        time.sleep(2.0)
        assert server.attempt(attempt_id)[0] == "running" and station.outbox()  # refused: 401, kept
        assert station.stop() == 0
        (tmp_path / "station_a.key").write_text(new_key + "\n")
        station.start()
        assert server.wait_status(attempt_id, {"finished"}) == "finished"
    finally:
        assert station.stop() == 0
        server.stop()
    assert len(server.results(attempt_id)) == 1
    assert "key" in station.log().lower() and new_key not in station.log()
