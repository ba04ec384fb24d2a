"""The production shape of docs/deploy.md on loopback, with the files of ``deploy/``: nginx
(TLS with a certificate made here, run unprivileged from a folder of the test) in front of two
daphne processes started as ``soe-asgi@.service`` starts them, a job worker as
``soe-worker@.service``, a headless autopilot station as ``soe-station.service``, on
PostgreSQL and Redis with the settings of ``deploy/soe.env.example``.

nginx sends browsers (``soe_asgi``) to one daphne and stations (``soe_stations``) to the
other, so the attempt's launch, its live frames and its upload all cross processes: the
student's page and socket on the first, the station's socket and upload on the second, and
the daphne logs show which served what. Then ``deploycheck``, log rotation, and a backup
restored whole by the restore drill, and found lacking once a file is lost.

Runs in the PostgreSQL + Redis pass of scripts/run_tests.py only: it needs both, and a
database of its own on that server (dropped afterwards).
"""

from __future__ import annotations

import contextlib
import http.client
import http.cookiejar
import json
import os
import re
import secrets
import shlex
import shutil
import signal
import socket
import ssl
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.deploy.envfile import read_env_file
from tests.e2e.test_stations import SETUP
from tests.live_server import ROOT, PageSocket, free_port

pytestmark = pytest.mark.slow

DEPLOY = ROOT / "deploy"
UNPRIVILEGED = ("nobody", "nogroup")  # nginx's user when the suite runs as root


def unit_command(unit: str, instance: str = "", env: dict[str, str] | None = None) -> list[str]:
    """The ExecStart= of ``deploy/<unit>`` as systemd would run it here: ``%i`` and ``%H``
    filled in, ``${NAME}`` and ``$NAME`` from ``env``, the checkout's Python for /opt/soe's."""
    [line] = [line for line in (DEPLOY / unit).read_text().splitlines() if line.startswith("ExecStart=")]
    env = env or {}
    words: list[str] = []
    for word in shlex.split(line.removeprefix("ExecStart=")):
        word = word.replace("%i", instance).replace("%H", socket.gethostname())
        if re.fullmatch(r"\$[A-Z_]+", word):  # unbraced: split into words, as systemd does
            words += env.get(word[1:], "").split()
            continue
        word = re.sub(r"\$\{([A-Z_]+)\}", lambda m: env[m.group(1)], word)
        if word == "/opt/soe/.venv/bin/daphne":
            words += [sys.executable, "-m", "daphne"]
        elif word == "/opt/soe/.venv/bin/python":
            words.append(sys.executable)
        else:
            words.append(word)
    return words


def wait_port(port: int, process: subprocess.Popen, log: Path, timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            assert process.poll() is None, log.read_text()
            assert time.monotonic() < deadline, f"nothing listens on {port} after {timeout_s:g} s:\n{log.read_text()}"
            time.sleep(0.2)


@contextlib.contextmanager
def service(command: list[str], env: dict[str, str], log: Path, *, stop: int, port: int | None = None,
            **popen) -> Iterator[subprocess.Popen]:
    """A process as a unit runs it, stopped with its unit's KillSignal; checks it stopped cleanly."""
    with open(log, "w") as out:
        process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, **popen)
    try:
        if port is not None:
            wait_port(port, process, log)
        yield process
    finally:
        if process.poll() is None:
            process.send_signal(stop)
            try:
                process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                process.kill()
                raise
    assert process.returncode == 0, f"{command[:4]} exited with {process.returncode}:\n{log.read_text()[-3000:]}"


def nginx_site(ports: dict[str, int], root: Path) -> str:
    """deploy/nginx.conf with this test's ports and folders; each replaced line is there."""
    site = (DEPLOY / "nginx.conf").read_text()
    replacements = [
        (r"upstream soe_asgi \{[^}]*\}", f"upstream soe_asgi {{\n    server 127.0.0.1:{ports['a']};\n}}"),
        (r"upstream soe_stations \{[^}]*\}", f"upstream soe_stations {{\n    server 127.0.0.1:{ports['b']};\n}}"),
        (r"listen 80;", f"listen 127.0.0.1:{ports['http']};"),
        (r"listen \[::\]:80;\n", ""),
        (r"listen 443 ssl http2;", f"listen 127.0.0.1:{ports['https']} ssl http2;"),
        (r"listen \[::\]:443 ssl http2;\n", ""),
        (r"/etc/letsencrypt/live/lms\.example\.com/fullchain\.pem", str(root / "tls" / "cert.pem")),
        (r"/etc/letsencrypt/live/lms\.example\.com/privkey\.pem", str(root / "tls" / "key.pem")),
        (r"/var/lib/soe/static/", f"{root}/data/static/"),
        (r"/var/log/soe/", f"{root}/logs/"),
    ]
    for pattern, replacement in replacements:
        site, count = re.subn(pattern, replacement, site)
        assert count >= 1, f"deploy/nginx.conf has no {pattern!r} any more: update this test"
    return site


NGINX_MAIN = """
daemon off;
worker_processes 1;
pid {root}/nginx.pid;
error_log {root}/logs/error.log info;
events {{ worker_connections 256; }}
http {{
    include /etc/nginx/mime.types;
    default_type application/octet-stream;
    access_log {root}/logs/access.log;
    client_body_temp_path {root}/tmp/body;
    proxy_temp_path {root}/tmp/proxy;
    fastcgi_temp_path {root}/tmp/fastcgi;
    uwsgi_temp_path {root}/tmp/uwsgi;
    scgi_temp_path {root}/tmp/scgi;
    include {root}/soe-site.conf;
}}
"""


class Browser:
    """A student's browser: cookies, CSRF, HTTPS through nginx, and the page's websocket."""

    def __init__(self, base: str, session_key: str, tls: ssl.SSLContext) -> None:
        self.base, self.tls = base, tls
        self.jar = http.cookiejar.CookieJar()
        self.opener = urllib.request.build_opener(urllib.request.HTTPSHandler(context=tls),
                                                  urllib.request.HTTPCookieProcessor(self.jar))
        self.session_key = session_key

    def open(self, path: str, data: bytes | None = None, referer: str | None = None) -> str:
        cookies = "; ".join([f"sessionid={self.session_key}"] + [f"{c.name}={c.value}" for c in self.jar
                                                                   if c.name == "csrftoken"])
        request = urllib.request.Request(self.base + path, data=data, headers={"Cookie": cookies,
                                                                               **({"Referer": referer} if referer else {})})
        with self.opener.open(request, timeout=15) as response:
            return response.read().decode()

    def launch(self, course: int, assignment: int, station: int) -> None:
        path = f"/courses/{course}/assignments/{assignment}/"
        page = self.open(path)
        token = re.search(r'name="csrfmiddlewaretoken" value="([^"]+)"', page).group(1)
        body = urllib.parse.urlencode({"csrfmiddlewaretoken": token, "station": station}).encode()
        self.open(f"{path}launch/", body, referer=self.base + path)


def fetch(url: str, tls: ssl.SSLContext, *, data: bytes | None = None) -> tuple[int, dict[str, str], bytes]:
    class NoRedirect(urllib.request.HTTPRedirectHandler):
        def redirect_request(self, *args, **kwargs):  # noqa: ANN002, ANN003 (urllib's signature)
            return None

    opener = urllib.request.build_opener(urllib.request.HTTPSHandler(context=tls), NoRedirect)
    try:
        with opener.open(urllib.request.Request(url, data=data), timeout=15) as response:
            return response.status, dict(response.headers), response.read()
    except urllib.error.HTTPError as error:
        return error.code, dict(error.headers), error.read()


def too_big(port: int, tls: ssl.SSLContext, path: str, length: int) -> int:
    """The status nginx answers a POST announcing a body of ``length`` bytes, none sent."""
    connection = http.client.HTTPSConnection("127.0.0.1", port, context=tls, timeout=15)
    try:
        connection.putrequest("POST", path)
        connection.putheader("Content-Length", str(length))
        connection.endheaders()
        return connection.getresponse().status
    finally:
        connection.close()


def psql(database_url: str, sql: str, *args) -> list[tuple]:
    import psycopg

    with psycopg.connect(database_url, autocommit=True) as connection:
        cursor = connection.execute(sql, args)
        return cursor.fetchall() if cursor.description else []


def wait_for(what: str, condition, timeout_s: float = 120, *, why=lambda: "") -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"{what} not within {timeout_s:g} s {why()}"
        time.sleep(0.2)


@pytest.fixture
def deployment_root(tmp_path):
    """A folder the unprivileged nginx can read (pytest's own are the running user's only);
    its logs are copied to the test's own folder afterwards."""
    root = Path(tempfile.mkdtemp(prefix="soe-deploy-"))
    root.chmod(0o755)
    yield root
    if (root / "logs").is_dir():
        shutil.copytree(root / "logs", tmp_path / "logs", dirs_exist_ok=True)
    shutil.rmtree(root, ignore_errors=True)


@pytest.fixture
def nginx() -> str:
    """The nginx program; the test is skipped, saying why, only where none is installed
    (scripts/test.sh installs the Debian package, so the suite's own runs always have it)."""
    found = shutil.which("nginx") or next((p for p in ("/usr/sbin/nginx",) if Path(p).is_file()), None)
    if found is None:
        pytest.skip("nginx is not installed (the Debian package nginx; scripts/test.sh installs it)")
    for tool, package in (("logrotate", "logrotate"), ("pg_dump", "postgresql-client"), ("openssl", "openssl")):
        assert shutil.which(tool), f"{tool} is missing: install the Debian package {package} (scripts/test.sh does)"
    return found


@pytest.fixture
def database(expected_backends):
    """A PostgreSQL database of this test, on the server of the suite's DATABASE_URL."""
    if expected_backends != "services":
        pytest.skip("the production shape runs in the PostgreSQL + Redis pass (scripts/run_tests.py)")
    server = os.environ["DATABASE_URL"].rsplit("/", 1)[0]
    name = f"soe_deploy_{secrets.token_hex(4)}"
    psql(f"{server}/postgres", f'CREATE DATABASE "{name}"')
    try:
        yield server, name
    finally:
        psql(f"{server}/postgres", f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def test_an_attempt_crosses_daphne_processes_behind_nginx_and_its_backup_restores(nginx, deployment_root, database):
    root = deployment_root
    server, db_name = database
    for folder in ("tls", "data", "logs", "tmp", "station", "backups"):
        (root / folder).mkdir()
    ports = {name: free_port() for name in ("a", "b", "http", "https")}
    origin = f"https://127.0.0.1:{ports['https']}"

    # a self-signed certificate for 127.0.0.1, trusted by the station and this test only
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=127.0.0.1",
                    "-addext", "subjectAltName=IP:127.0.0.1", "-keyout", str(root / "tls" / "key.pem"),
                    "-out", str(root / "tls" / "cert.pem")], check=True, capture_output=True, timeout=60)
    tls = ssl.create_default_context(cafile=str(root / "tls" / "cert.pem"))

    # /etc/soe/soe.env: the example with this machine's names, a real key and the test's services
    settings = read_env_file()
    settings.update(SECRET_KEY=secrets.token_urlsafe(50), ALLOWED_HOSTS="127.0.0.1", CSRF_TRUSTED_ORIGINS=origin,
                    SOE_PUBLIC_URL=origin, DATABASE_URL=f"{server}/{db_name}", REDIS_URL=os.environ["REDIS_URL"],
                    SOE_DATA_DIR=str(root / "data"), REDIS_PREFIX=f"soe-deploy-{secrets.token_hex(4)}",
                    STATION_HEARTBEAT_S="1", SOE_STORE_DIR=str(root / "server-store"))
    env_file = root / "soe.env"
    env_file.write_text("".join(f"{key}={value}\n" for key, value in settings.items()))
    env = {k: v for k, v in os.environ.items() if k not in ("DJANGO_SETTINGS_MODULE", "DATABASE_URL", "REDIS_URL")}
    env.update(settings, PYTHONUNBUFFERED="1")

    setup = subprocess.run([sys.executable, "-c", SETUP, str(root), "6.0", settings["SOE_STORE_DIR"]], cwd=ROOT,
                           env={**env, "DJANGO_SETTINGS_MODULE": "lms.settings"}, capture_output=True, text=True,
                           timeout=300)
    assert setup.returncode == 0, setup.stderr
    world = json.loads(setup.stdout.strip().splitlines()[-1])["a"]
    subprocess.run([sys.executable, "manage.py", "collectstatic", "--no-input", "-v", "0"], cwd=ROOT, env=env,
                   check=True, timeout=120)

    def deploycheck() -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "manage.py", "deploycheck", "--worker-timeout", "10"], cwd=ROOT,
                              env=env, capture_output=True, text=True, timeout=120)

    # before any worker runs, deploycheck says so, and only that
    before = deploycheck()
    assert before.returncode == 1
    assert [line.split(":")[0] for line in before.stdout.splitlines() if line.startswith("FAIL")] == ["FAIL workers"], \
        before.stdout

    (root / "soe-site.conf").write_text(nginx_site(ports, root))
    (root / "nginx.conf").write_text(NGINX_MAIN.format(root=root))
    unprivileged = {}
    if os.geteuid() == 0:  # nginx's master as an unprivileged user, owning its folder
        for path in [root, *root.rglob("*")]:
            shutil.chown(path, *UNPRIVILEGED)
        unprivileged = {"user": UNPRIVILEGED[0], "group": UNPRIVILEGED[1], "extra_groups": []}
    test_nginx = subprocess.run([nginx, "-t", "-p", str(root), "-c", str(root / "nginx.conf"), "-e", str(root / "logs" / "error.log")],
                                capture_output=True, text=True, timeout=30, **unprivileged)
    assert test_nginx.returncode == 0, test_nginx.stderr

    logs = {name: root / "logs" / f"{name}.log" for name in ("daphne-a", "daphne-b", "worker", "nginx", "station")}
    station_env = {k: v for k, v in os.environ.items() if k != "SOE_STORE_DIR"}
    station_env.update(SSL_CERT_FILE=str(root / "tls" / "cert.pem"), SOE_SERVER=origin,
                       SOE_STATION_KEY_FILE=str(root / "station_a.key"), SOE_STATION_DEVICE="autopilot",
                       SOE_STATION_ARGS=f"--headless --data-dir {root / 'station'}")
    station_command = unit_command("soe-station.service", env=station_env)
    assert station_command[1:4] == ["-m", "simulator", "station"]

    with contextlib.ExitStack() as stack:
        for name in ("a", "b"):
            stack.enter_context(service(unit_command("soe-asgi@.service", str(ports[name])), env, logs[f"daphne-{name}"],
                                        stop=signal.SIGINT, port=ports[name]))
        stack.enter_context(service(unit_command("soe-worker@.service", "1"), env, logs["worker"], stop=signal.SIGTERM))
        stack.enter_context(service([nginx, "-p", str(root), "-c", str(root / "nginx.conf"), "-e", str(root / "logs" / "error.log")],
                                    env, logs["nginx"], stop=signal.SIGQUIT, port=ports["https"], **unprivileged))

        after = deploycheck()
        assert after.returncode == 0, after.stdout + after.stderr
        assert "ok   workers: " in after.stdout and "deploycheck: every check passed" in after.stdout

        # nginx: plain HTTP redirected, TLS, static files from disk, bodies over the limit refused
        status, headers, _ = fetch(f"http://127.0.0.1:{ports['http']}/healthz", tls)
        assert status == 301 and headers["Location"] == "https://127.0.0.1/healthz"
        status, _, body = fetch(f"{origin}/healthz", tls)
        assert status == 200 and json.loads(body)["channel_layer"]["backend"] == "RedisChannelLayer"
        status, headers, body = fetch(f"{origin}/static/css/soe.css", tls)
        assert status == 200 and body == (ROOT / "static" / "css" / "soe.css").read_bytes() and "Expires" in headers
        assert too_big(ports["https"], tls, "/login/", 3_000_000) == 413
        assert too_big(ports["https"], tls, "/station-api/attempts/1/result", 70 * 2**20) == 413

        station = stack.enter_context(service(station_command, station_env, logs["station"], stop=signal.SIGTERM))
        wait_for("the station online", lambda: psql(settings["DATABASE_URL"], "SELECT online FROM stations_station "
                                                    "WHERE id = %s", world["station"])[0][0],
                 why=lambda: logs["station"].read_text()[-2000:])
        Browser(origin, world["student"], tls).launch(world["course"], world["assignment"], world["station"])
        [(attempt_id,)] = psql(settings["DATABASE_URL"], "SELECT id FROM assignments_attempt WHERE station_id = %s",
                               world["station"])
        page = PageSocket(f"wss://127.0.0.1:{ports['https']}/ws/attempts/{attempt_id}/", origin, world["student"], tls)
        page.start()

        def status_of() -> str:
            return psql(settings["DATABASE_URL"], "SELECT status FROM assignments_attempt WHERE id = %s", attempt_id)[0][0]

        wait_for("the attempt verified", lambda: status_of() in ("verified", "rejected"), timeout_s=180,
                 why=lambda: status_of() + logs["station"].read_text()[-2000:])
        assert status_of() == "verified"
        wait_for("the page told 'finished'",
                 lambda: "finished" in [f["attempt"]["status"] for f in page.of("attempt.status")], timeout_s=20)
        page.close()
        [(log_name,)] = psql(settings["DATABASE_URL"], "SELECT session_log FROM assignments_result "
                                                       "WHERE attempt_id = %s", attempt_id)
        assert (root / "data" / "media" / log_name).is_file()

        # log rotation: deploy/logrotate.conf moves nginx's log aside and nginx opens a new one
        rotate = root / "logrotate.conf"
        rotate.write_text((DEPLOY / "logrotate.conf").read_text().replace("/var/log/soe/", f"{root}/logs/nginx-")
                          .replace("/run/nginx.pid", f"{root}/nginx.pid"))
        rotate.chmod(0o644)
        rotated = subprocess.run(["logrotate", "--force", "--state", str(root / "logrotate.state"), str(rotate)],
                                 capture_output=True, text=True, timeout=60)
        assert rotated.returncode == 0, rotated.stderr
        assert "/healthz" in (root / "logs" / "nginx-access.log.1").read_text()
        fetch(f"{origin}/healthz?after-rotation", tls)
        wait_for("nginx writing its new log", lambda: "after-rotation" in
                 ((root / "logs" / "nginx-access.log").read_text()
                  if (root / "logs" / "nginx-access.log").exists() else ""), timeout_s=10)

        # backup while everything runs; the drill restores it beside the live deployment
        backup_env = {**os.environ, "SOE_ENV_FILE": str(env_file), "PYTHON": sys.executable,
                      "DRILL_DATABASE": f"{db_name}_drill", "TMPDIR": str(root / "tmp")}
        for name in ("DATABASE_URL", "REDIS_URL", "DJANGO_SETTINGS_MODULE"):
            backup_env.pop(name, None)
        made = subprocess.run([str(DEPLOY / "backup.sh"), str(root / "backups")], env=backup_env, capture_output=True,
                              text=True, timeout=300)
        assert made.returncode == 0, made.stderr
        backup = Path(made.stdout.strip().splitlines()[-1])
        assert sorted(p.name for p in backup.iterdir()) == ["SHA256SUMS", "database.dump", "media.tar.gz"]
        drill = subprocess.run([str(DEPLOY / "restore-drill.sh"), str(backup)], env=backup_env, capture_output=True,
                               text=True, timeout=300)
        assert drill.returncode == 0, drill.stdout + drill.stderr
        assert re.search(r"ok   files: all [1-9]\d* files the records name", drill.stdout), drill.stdout
        assert "restore drill: " in drill.stdout
        assert psql(f"{server}/postgres", "SELECT 1 FROM pg_database WHERE datname = %s", f"{db_name}_drill") == []

        # a backup that lost a file fails the drill, naming it
        (root / "data" / "media" / log_name).unlink()
        time.sleep(1.1)  # backups are named to the second
        made = subprocess.run([str(DEPLOY / "backup.sh"), str(root / "backups")], env=backup_env, capture_output=True,
                              text=True, timeout=300)
        lacking = subprocess.run([str(DEPLOY / "restore-drill.sh"), made.stdout.strip().splitlines()[-1]],
                                 env=backup_env, capture_output=True, text=True, timeout=300)
        assert lacking.returncode == 1 and "FAIL files: 1 of the" in lacking.stdout and log_name in lacking.stdout

        assert station.poll() is None

    # the crossing: the student's page, launch and socket on daphne a; the station's socket,
    # its environment and its upload on daphne b
    a, b = logs["daphne-a"].read_text(), logs["daphne-b"].read_text()
    course_page = f"/courses/{world['course']}/assignments/{world['assignment']}/"
    for served in (f'"GET {course_page}" 200', f'"POST {course_page}launch/" 302',
                   f'"WSCONNECT /ws/attempts/{attempt_id}/"'):
        assert served in a, a[-4000:]
    for served in ('"WSCONNECT /ws/station/"', f'"POST /station-api/attempts/{attempt_id}/result" 201'):
        assert served in b, b[-4000:]
    assert "/ws/station/" not in a and "/station-api/" not in a, a[-4000:]
    assert "/ws/attempts/" not in b and "/courses/" not in b, b[-4000:]
    assert "/static/" not in a + b and '"POST /login/"' not in a + b  # nginx served or refused them
    # every request and socket came with nginx's X-Forwarded-For (daphne then logs port 0)
    clients = re.findall(r'^(\S+) - - \[[^]]+\] "(?:HTTP|GET|POST|WS)', a + b, re.M)
    assert clients and set(clients) == {"127.0.0.1:0"}, sorted(set(clients))

    live = page.of("live")
    seen = [(frame["seq"], frame["fwd"], round(frame["time_s"], 2)) for frame in live]
    assert len(live) >= 5, f"live frames (seq, fwd, time_s): {seen}\nstation:\n{logs['station'].read_text()[-2000:]}"
    seqs = [frame["seq"] for frame in live]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs), seen
    # none lost on its way from daphne b through Redis to daphne a (coalesced ones are not counted)
    assert [f["fwd"] for f in live] == list(range(live[0]["fwd"], live[0]["fwd"] + len(live))), seen
    for name, log in logs.items():
        assert "Traceback" not in log.read_text(), f"{name}:\n{log.read_text()[-3000:]}"
