"""Live statistics at scale: N simulated stations at 10 Hz through two daphne workers on Redis.

For each N of ``--ladder`` (default 50, 100, 200, 300, 400, 500) and each path, the bench
builds a fresh world in a scratch PostgreSQL database (``soe_bench_<pid>``, migrated with
``manage.py migrate``, dropped at the end): one organisation per ``--per-org`` stations
(default 50) with its instructor, N stations each with its key, N students, one published
assignment, and N attempts launched (each station marked online first) and started. It then
starts ``--workers`` daphne processes (default 2) on their own ports, sharing the Redis channel
layer (a spare Redis database, a unique ``REDIS_PREFIX``), and ``--clients`` client processes
(default 2; asyncio + ``websockets``), which spread their sockets over the workers round-robin,
as a load balancer would. Each attempt has its student watching ``/ws/attempts/<id>/`` and each
organisation its instructor's ``/ws/monitor/``. Each station connects with its key, says hello
(``running`` = its attempt), sends a heartbeat at the interval the server gives (from a random
phase), and sends ``live`` frames like a station's (every metric once, about 1 kB) at ``--hz`` for
``--warmup`` + ``--seconds`` + ``--cooldown`` seconds, each carrying its wall-clock send time as ``time_s``
(seconds since the run's epoch, to the microsecond); then ``attempt.ended``, then its result
over HTTP (``POST /station-api/attempts/<id>/result``), retried until it is stored (200/201).

Measured, over frames sent in the ``--seconds`` window after the warm-up: frames delivered to
the student watchers per second; latency station to watcher (receive time minus send time),
p50 and p99; over the whole stream: live frames lost (forwarded by the server, never received:
gaps in ``fwd`` per attempt, up to the largest ``fwd`` seen), frames coalesced away (sent minus
forwarded), results lost (never stored; the database must hold exactly N results for the run);
and the monitor's staleness (receive time minus the send time of each station's frame it shows),
p99. The clients share the machine's cores with the server, Redis and PostgreSQL.

The peer is the same run through ``bench.naive_fanout``: the station consumer with a fan-out
that sends every frame to the attempt's group and the monitor's group, awaited, as it comes.
Each path climbs the ladder until its first failing run; ``max_stations`` is the largest N
with p99 < 250 ms and no result lost.

Prints a row per run and, as its last line, a JSON object (``max_stations``, ``p99_ms_at_200``,
``lost_results``, ``peer_max_stations``, ``peer_p99_ms_at_200``, ``hz``, ``workers``, ``cores``,
and every run's figures in ``runs``).

    python bench/stations.py [--ladder 50,100,200,300,400,500] [--seconds 10] [--warmup 3] [--cooldown 1]
                             [--hz 10] [--workers 2] [--clients 2] [--per-org 50]
                             [--paths real,naive] [--profile DIR]

``--profile DIR`` runs each daphne worker under cProfile (``DIR/<path>-<N>-w<i>.pstats``) and
prints each run's top functions by own time.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import json
import math
import multiprocessing
import os
import random
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

P99_LIMIT_MS = 250.0
APPS = {"real": "lms.asgi:application", "naive": "bench.naive_fanout:application"}
PROFILED_APPS = {"real": "bench.profiled:application", "naive": "bench.naive_fanout:application"}
GRACE_S = 2.0          # how long the watchers listen after the last station ended
UPLOAD_DEADLINE_S = 120.0


# --- the client processes (no Django here) ---------------------------------------------------


def live_template() -> dict:
    """A live payload as a station sends it: the statistics of ``Session.live_stats()`` (every
    metric once, over the assessed region; about 1 kB), two requirements, the nozzle."""
    from simulator import metrics

    stats = {metric.name: round(random.random(), 4) for metric in metrics.METRICS}
    return {"attempt": 0, "time_s": 0.0, "time_left_s": 300.0, "stats": stats,
            "requirements": [{"state": "not_yet", "value": 0.8}, {"state": "met", "value": 0.95}],
            "nozzle": {"position": [1.0, 2.0, 3.0], "direction": [0.0, 1.0, 0.0]}, "spraying": True}


def upload_body(attempt_id: int) -> tuple[bytes, str, str]:
    """A result upload: (multipart body, its content type, the document's sha256)."""
    from simulator import metrics

    log = b"SOELOG bench log " + secrets.token_bytes(64)
    document = json.dumps({
        "attempt": attempt_id, "reason": "2 m3 sprayed", "stopped": None,
        "stats": {metrics.TIME_S.name: 120.0, metrics.SPRAYED_M3.name: 2.0, metrics.ADHESION_RATIO.name: 0.86,
                  metrics.COVERAGE_RATIO.name: 0.95, metrics.THICKNESS_MEAN_MM.name: 55.0},
        "files": {"log": hashlib.sha256(log).hexdigest()}, "station_version": "bench", "build": "b" * 16,
    }).encode()
    boundary = "soebench" + secrets.token_hex(8)
    parts = []
    for name, filename, body, ctype in (("result", "result.json", document, "application/json"),
                                         ("log", "log", log, "application/octet-stream")):
        parts.append((f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{filename}\"\r\n"
                      f"Content-Type: {ctype}\r\n\r\n").encode() + body + b"\r\n")
    body = b"".join(parts) + f"--{boundary}--\r\n".encode()
    return body, f"multipart/form-data; boundary={boundary}", hashlib.sha256(document).hexdigest()


def post_result(port: int, key: str, attempt_id: int, body: bytes, ctype: str, sha: str) -> int:
    from simulator.station import protocol

    request = urllib.request.Request(
        f"http://127.0.0.1:{port}/station-api/attempts/{attempt_id}/result", data=body, method="POST",
        headers={"Content-Type": ctype, "X-SOE-Result-SHA256": sha,
                 protocol.KEY_HEADER: protocol.key_header_value(key)})
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.status
    except urllib.error.HTTPError as error:
        return error.code
    except OSError:
        return 0


async def run_clients(spec: dict, ready, start_q) -> dict:
    """One client process: its stations, watchers and monitors (see the module docstring)."""
    from websockets.asyncio.client import connect

    from simulator.station import protocol

    epoch = spec["epoch"]
    template = live_template()
    probe = dict(template, attempt=1, time_s=1.0)
    protocol.encode("station", "live", probe, seq=1)  # the frames below are of a checked shape
    out = {"stations": {}, "watchers": {}, "monitor_staleness": [], "errors": [], "connect_s": 0.0}
    watcher_sockets, monitor_sockets, station_links = [], [], []
    gate = asyncio.Semaphore(16)  # connections opened at once by this process
    finished = asyncio.Event()

    def wall() -> float:
        return time.time() - epoch

    async def open_socket(path: str, port: int, *, headers: dict, origin: bool):
        async with gate:
            for attempt in range(5):
                try:
                    return await connect(f"ws://127.0.0.1:{port}{path}", additional_headers=headers,
                                         origin=f"http://127.0.0.1:{port}" if origin else None,
                                         compression=None, max_size=2**20, open_timeout=60,
                                         ping_interval=None, max_queue=None)
                except Exception as error:  # noqa: BLE001 - counted and retried
                    out["errors"].append(f"connect {path}: {type(error).__name__}: {error}"[:200])
                    await asyncio.sleep(0.5 + attempt)
            raise RuntimeError(f"could not connect {path}")

    async def watch(item: dict) -> None:
        attempt_id = item["attempt"]
        record = out["watchers"][attempt_id] = {"fwd": [], "lat": []}
        ws = await open_socket(f"/ws/attempts/{attempt_id}/", item["port"],
                               headers={"Cookie": item["cookie"]}, origin=True)
        watcher_sockets.append(ws)
        try:
            first = json.loads(await ws.recv())
        except Exception as error:  # noqa: BLE001 - counted; its frames count as not delivered
            out["errors"].append(f"watcher {attempt_id} closed at connect: {type(error).__name__}: {error}"[:200])
            return None
        if first.get("type") != "attempt.state":
            out["errors"].append(f"watcher {attempt_id}: first frame {first.get('type')}")
        return ws, record

    async def watch_loop(ws, record) -> None:
        try:
            async for text in ws:
                now = wall()
                frame = json.loads(text)
                if frame.get("type") != "live":
                    continue
                record["fwd"].append(frame["fwd"])
                record["lat"].append((now - frame["time_s"], frame["time_s"]))
        except Exception as error:  # noqa: BLE001
            if not finished.is_set():
                out["errors"].append(f"watcher: {type(error).__name__}: {error}"[:200])

    async def monitor(item: dict):
        ws = await open_socket("/ws/monitor/", item["port"], headers={"Cookie": item["cookie"]}, origin=True)
        monitor_sockets.append(ws)
        try:
            first = json.loads(await ws.recv())
        except Exception as error:  # noqa: BLE001 - counted
            out["errors"].append(f"monitor closed at connect: {type(error).__name__}: {error}"[:200])
            return None
        if first.get("type") != "monitor.state":
            out["errors"].append(f"monitor {item['organisation']}: first frame {first.get('type')}")
        return ws

    async def monitor_loop(ws) -> None:
        try:
            async for text in ws:
                now = wall()
                frame = json.loads(text)
                if frame.get("type") != "monitor.update":
                    continue
                for entry in frame["stations"]:
                    live = entry.get("live")
                    if live:
                        out["monitor_staleness"].append((now - live["time_s"], live["time_s"]))
        except Exception as error:  # noqa: BLE001
            if not finished.is_set():
                out["errors"].append(f"monitor: {type(error).__name__}: {error}"[:200])

    async def station_open(item: dict):
        record = out["stations"][item["attempt"]] = {"sent": 0, "lag_max": 0.0, "errors": 0, "ended": False,
                                                     "upload": None, "upload_tries": 0}
        ws = await open_socket("/ws/station/", item["port"], origin=False,
                               headers={protocol.KEY_HEADER: protocol.key_header_value(item["key"])})
        link = {"ws": ws, "seq": 0, "answers": {}, "item": item, "record": record}
        link["seq"] += 1
        await ws.send(protocol.encode("station", "hello", {
            "station_version": "bench", "build": "b" * 16, "protocol": 1, "capabilities": ["autopilot"],
            "boot": f"boot-{item['attempt']}", "running": item["attempt"], "outbox": []}, id="hello", seq=link["seq"]))
        answer = protocol.parse("server", await asyncio.wait_for(ws.recv(), 60))
        if answer.type != "accepted":
            raise RuntimeError(f"station {item['attempt']}: {answer.type} {answer.payload}")
        link["heartbeat_s"] = answer.payload["heartbeat_s"]
        return link

    async def station_reader(link) -> None:
        try:
            async for text in link["ws"]:
                message = protocol.parse("server", text)
                if message.type == "error":
                    link["record"]["errors"] += 1
                    if len(out["errors"]) < 50:
                        out["errors"].append(f"station error frame: {message.payload}"[:200])
                if message.id is not None and message.id in link["answers"]:
                    link["answers"].pop(message.id).set_result(message)
        except Exception as error:  # noqa: BLE001
            if not link["record"]["ended"]:
                out["errors"].append(f"station reader: {type(error).__name__}: {error}"[:200])

    async def call(link, kind: str, payload: dict, call_id: str, timeout: float = 60.0):
        future = asyncio.get_running_loop().create_future()
        link["answers"][call_id] = future
        link["seq"] += 1
        await link["ws"].send(protocol.encode("station", kind, payload, id=call_id, seq=link["seq"]))
        return await asyncio.wait_for(future, timeout)

    async def station_run(link, start: float, stop: float) -> None:
        item, record, ws = link["item"], link["record"], link["ws"]
        period = 1.0 / spec["hz"]
        payload = dict(template, attempt=item["attempt"], stats=dict(template["stats"]))
        heartbeat_s = link["heartbeat_s"]
        phase = start + item["phase"] * period

        async def stream() -> None:
            next_heartbeat, beats, k = start + random.random() * heartbeat_s, 0, 0
            while True:
                due = phase + k * period
                if due >= stop:
                    break
                delay = due - wall()
                if delay > 0:
                    await asyncio.sleep(delay)
                now = wall()
                record["lag_max"] = max(record["lag_max"], now - due)
                if now >= next_heartbeat:
                    beats += 1
                    next_heartbeat += heartbeat_s
                    link["seq"] += 1
                    await ws.send(protocol.encode("station", "heartbeat", {}, id=f"hb-{beats}", seq=link["seq"]))
                payload["time_s"] = round(wall(), 6)
                payload["stats"]["time_s"] = payload["time_s"]
                link["seq"] += 1
                await ws.send(json.dumps({"v": 1, "type": "live", "seq": link["seq"], "payload": payload},
                                         separators=(",", ":")))
                record["sent"] += 1
                k += 1
            answer = await call(link, "attempt.ended", {"attempt": item["attempt"], "reason": "bench over",
                                                        "stopped": None}, "end")
            record["ended"] = answer.type == "result"

        async def upload() -> None:
            body, ctype, sha = upload_body(item["attempt"])
            deadline = time.monotonic() + UPLOAD_DEADLINE_S
            while time.monotonic() < deadline:
                record["upload_tries"] += 1
                status = await asyncio.to_thread(post_result, item["port"], item["key"], item["attempt"], body,
                                                 ctype, sha)
                record["upload"] = status
                if status in (200, 201):
                    break
                await asyncio.sleep(min(5.0, 0.5 * record["upload_tries"]))

        try:
            await stream()
        except Exception as error:  # noqa: BLE001 - the link dropped: counted, the result still goes up
            record["dropped"] = f"{type(error).__name__}: {error}"[:200]
            out["errors"].append(f"station {item['attempt']} link: {record['dropped']}")
        await upload()
        await ws.close()

    began = time.monotonic()
    opened = await asyncio.gather(*(watch(item) for item in spec["watchers"]))
    monitors = await asyncio.gather(*(monitor(item) for item in spec["monitors"]))
    readers = [asyncio.create_task(watch_loop(*pair)) for pair in opened if pair is not None]
    readers += [asyncio.create_task(monitor_loop(ws)) for ws in monitors if ws is not None]
    station_links = await asyncio.gather(*(station_open(item) for item in spec["stations"]))
    readers += [asyncio.create_task(station_reader(link)) for link in station_links]
    out["connect_s"] = time.monotonic() - began
    ready.put(("ready", spec["index"], out["connect_s"]))
    start = await asyncio.to_thread(start_q.get)
    stop = start + spec["warmup"] + spec["seconds"] + spec["cooldown"]
    await asyncio.gather(*(station_run(link, start, stop) for link in station_links))
    await asyncio.sleep(GRACE_S)
    finished.set()
    for ws in watcher_sockets + monitor_sockets:
        await ws.close()
    for task in readers:
        task.cancel()
    await asyncio.gather(*readers, return_exceptions=True)
    return out


def client_main(spec: dict, ready, start_q, results) -> None:
    """The entry point of a client process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us
    try:
        results.put(("done", spec["index"], asyncio.run(run_clients(spec, ready, start_q))))
    except BaseException as error:  # noqa: BLE001 - reported to the parent
        ready.put(("failed", spec["index"], f"{type(error).__name__}: {error}"))
        results.put(("failed", spec["index"], f"{type(error).__name__}: {error}"))


# --- the parent: database, Redis, servers, the world, the figures ----------------------------


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q / 100 * len(ordered)) - 1))]


class Bench:
    """Everything the bench starts, and its cleanup."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.db_name = f"soe_bench_{os.getpid()}"
        self.prefix = f"soebench{os.getpid()}"
        self.data_dir = Path(tempfile.mkdtemp(prefix="soe-bench-"))
        self.servers: list[subprocess.Popen] = []
        self.clients: list[multiprocessing.Process] = []
        self.db_created = False
        self.redis_db = None
        self.env: dict[str, str] = {}

    # set-up and teardown of the shared pieces
    def open(self) -> None:
        import psycopg
        import redis

        for number in range(15, 0, -1):  # a spare Redis database: an empty one
            if redis.Redis(host="127.0.0.1", port=6379, db=number).dbsize() == 0:
                self.redis_db = number
                break
        else:
            raise SystemExit("no empty Redis database (1-15) to use")
        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=postgres", autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{self.db_name}"')
        self.db_created = True
        self.env = {
            **os.environ,
            "PYTHONPATH": str(ROOT),
            "DJANGO_SETTINGS_MODULE": "lms.settings",
            "DATABASE_URL": f"postgres://postgres@127.0.0.1:5432/{self.db_name}",
            "REDIS_URL": f"redis://127.0.0.1:6379/{self.redis_db}",
            "REDIS_PREFIX": self.prefix,
            "SECRET_KEY": secrets.token_urlsafe(50),
            "DEBUG": "0",
            "ALLOWED_HOSTS": "127.0.0.1,localhost",
            "SOE_DATA_DIR": str(self.data_dir),
            "LOG_LEVEL": os.environ.get("BENCH_LOG_LEVEL", "ERROR"),
        }
        started = time.monotonic()
        subprocess.run([sys.executable, "manage.py", "migrate", "--noinput", "-v", "0"], cwd=ROOT, env=self.env,
                       check=True)
        print(f"scratch database {self.db_name} migrated in {time.monotonic() - started:.1f} s; Redis db "
              f"{self.redis_db}, prefix {self.prefix!r}; data in {self.data_dir}", flush=True)
        os.environ.update({k: v for k, v in self.env.items() if k != "PYTHONPATH"})
        import django

        django.setup()

    def close(self) -> None:
        self.stop_clients()
        self.stop_servers()
        try:
            from django.db import connections

            connections.close_all()
        except Exception:  # noqa: BLE001 - Django may not be set up yet
            pass
        if self.db_created:
            import psycopg

            with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=postgres", autocommit=True) as conn:
                conn.execute(f'DROP DATABASE IF EXISTS "{self.db_name}" WITH (FORCE)')
            self.db_created = False
        if self.redis_db is not None:
            import redis

            r = redis.Redis(host="127.0.0.1", port=6379, db=self.redis_db)
            keys = list(r.scan_iter(match=f"{self.prefix}*", count=1000))
            for start in range(0, len(keys), 500):
                r.delete(*keys[start:start + 500])
        if os.environ.get("BENCH_KEEP_LOGS"):  # the daphne logs, for a look afterwards
            keep = Path(os.environ["BENCH_KEEP_LOGS"])
            keep.mkdir(parents=True, exist_ok=True)
            for log in self.data_dir.glob("daphne-*.log"):
                shutil.copy(log, keep / log.name)
        shutil.rmtree(self.data_dir, ignore_errors=True)

    def start_servers(self, path: str, n: int) -> list[int]:
        ports = [free_port() for _ in range(self.args.workers)]
        apps = PROFILED_APPS if self.args.profile else APPS
        self.logs = []
        for index, port in enumerate(ports):
            env = dict(self.env)
            if self.args.profile:
                env["BENCH_PROFILE"] = str(Path(self.args.profile) / f"{path}-{n}-w{index}.pstats")
            log = open(self.data_dir / f"daphne-{path}-{n}-{index}.log", "w")
            self.logs.append(log.name)
            self.servers.append(subprocess.Popen(
                [sys.executable, "-m", "daphne", "-b", "127.0.0.1", "-p", str(port), apps[path]],
                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT))
            log.close()
        deadline = time.monotonic() + 60
        for server, port in zip(self.servers, ports, strict=True):
            while True:
                try:
                    socket.create_connection(("127.0.0.1", port), timeout=1).close()
                    break
                except OSError:
                    if server.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError(f"daphne on {port} did not start: "
                                           f"{Path(self.logs[0]).read_text()[-2000:]}") from None
                    time.sleep(0.2)
        return ports

    def stop_servers(self) -> None:
        for server in self.servers:
            if server.poll() is None:
                server.send_signal(signal.SIGINT)
        for server in self.servers:
            try:
                server.wait(timeout=20)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()
        self.servers = []

    def stop_clients(self) -> None:
        for client in self.clients:
            if client.is_alive():
                client.terminate()
        for client in self.clients:
            client.join(timeout=10)
            if client.is_alive():
                client.kill()
                client.join()
        self.clients = []

    # one run
    def world(self, tag: str, n: int) -> dict:
        """The records of one run: organisations, people, stations, attempts, session cookies."""
        from django.test import Client

        from assignments import services as assignment_services
        from assignments.models import Assignment
        from lms.accounts.models import Role
        from lms.accounts.services import organisation_create, user_create
        from lms.stations.services import station_presence_set, station_register
        from simulator import metrics

        def cookie(user) -> str:
            client = Client()
            client.force_login(user)
            return f"sessionid={client.cookies['sessionid'].value}"

        assignment = Assignment.objects.create(title=f"Bench wall {tag}", organisation=None,
                                               goal="Spray the wall to 50 mm.")
        assignment.requirements.create(position=1, metric=metrics.ADHESION_RATIO.name, op=">=", value=0.7)
        assignment.requirements.create(position=2, metric=metrics.COVERAGE_RATIO.name, op=">=", value=0.9)
        assignment.ending_conditions.create(position=1, metric=metrics.SPRAYED_M3.name, op=">=", value=2.0)
        assignment_services.assignment_publish(assignment=assignment)
        organisations, stations, monitors = [], [], []
        for o in range(math.ceil(n / self.args.per_org)):
            organisation = organisation_create(name=f"Bench {tag} company {o}")
            instructor = user_create(username=f"b{tag}_instructor_{o}", organisation=organisation,
                                     role=Role.INSTRUCTOR)  # no password: signed in by force_login
            organisations.append(organisation)
            monitors.append({"organisation": organisation.pk, "cookie": cookie(instructor)})
        for i in range(n):
            organisation = organisations[i // self.args.per_org]
            student = user_create(username=f"b{tag}_student_{i}", organisation=organisation, role=Role.STUDENT)
            station, key = station_register(name=f"Bench {tag} station {i}", organisation=organisation)
            station_presence_set(station=station, online=True)
            attempt = assignment_services.attempt_launch(student=student, assignment=assignment, station=station)
            assignment_services.attempt_start(attempt=attempt)
            stations.append({"attempt": attempt.pk, "key": key, "cookie": cookie(student),
                             "organisation": organisation.pk})
        return {"stations": stations, "monitors": monitors}

    def run(self, path: str, n: int) -> dict:
        args = self.args
        tag = f"{path[0]}{n}r{secrets.token_hex(2)}"
        started = time.monotonic()
        world = self.world(tag, n)
        setup_s = time.monotonic() - started
        ports = self.start_servers(path, n)
        epoch = time.time() - 1.0
        c = args.clients
        specs = [{"index": j, "epoch": epoch, "hz": args.hz, "warmup": args.warmup, "seconds": args.seconds,
                  "cooldown": args.cooldown,
                  "stations": [], "watchers": [], "monitors": []} for j in range(c)]
        for i, item in enumerate(world["stations"]):
            port = ports[i % len(ports)]                  # round-robin over the workers
            spec = specs[i % c]
            spec["stations"].append({"attempt": item["attempt"], "key": item["key"], "port": port,
                                     "phase": (i / n)})
            spec["watchers"].append({"attempt": item["attempt"], "cookie": item["cookie"],
                                     "port": ports[(i + 1) % len(ports)]})  # a page lands anywhere
        for o, item in enumerate(world["monitors"]):
            specs[o % c]["monitors"].append({**item, "port": ports[o % len(ports)]})
        context = multiprocessing.get_context("spawn")
        ready, results = context.Queue(), context.Queue()
        starts = [context.Queue() for _ in specs]
        for spec, start_q in zip(specs, starts, strict=True):
            process = context.Process(target=client_main, args=(spec, ready, start_q, results), daemon=True)
            self.clients.append(process)
        connect_began = time.monotonic()
        for process in self.clients:
            process.start()
        problems = []
        for _ in specs:
            kind, index, value = ready.get(timeout=600)
            if kind != "ready":
                problems.append(value)
        connect_s = time.monotonic() - connect_began
        if problems:
            raise RuntimeError(f"client process failed while connecting: {problems}")
        start = time.time() - epoch + 0.5
        for start_q in starts:
            start_q.put(start)
        collected = []
        for _ in specs:
            kind, index, value = results.get(timeout=args.warmup + args.seconds + UPLOAD_DEADLINE_S + 300)
            if kind != "done":
                raise RuntimeError(f"client process {index} failed: {value}")
            collected.append(value)
        self.stop_clients()
        self.stop_servers()
        if os.environ.get("BENCH_DUMP"):  # every client's raw records, for a look afterwards
            Path(os.environ["BENCH_DUMP"]).write_text(json.dumps({"start": start, "clients": collected}))
        figures = self.figures(path, n, start, collected, [s["attempt"] for s in world["stations"]])
        figures.update(setup_s=round(setup_s, 1), connect_s=round(connect_s, 1))
        if args.profile:
            figures["profile"] = self.profile_summary(path, n)
        return figures

    def figures(self, path: str, n: int, start: float, collected: list[dict], attempts: list[int]) -> dict:
        from assignments.models import Result

        args = self.args
        w0, w1 = start + args.warmup, start + args.warmup + args.seconds
        latencies, monitor, errors = [], [], []  # (seconds, send time) pairs
        sent = forwarded = received = lost_live = 0
        lost_results = lag_max = error_frames = 0
        for out in collected:
            errors += out["errors"]
            monitor += out["monitor_staleness"]
            for station in out["stations"].values():
                sent += station["sent"]
                lag_max = max(lag_max, station["lag_max"])
                error_frames += station["errors"]
                if station["upload"] not in (200, 201):
                    lost_results += 1
            for watcher in out["watchers"].values():
                fwds = set(watcher["fwd"])
                top = max(fwds) if fwds else 0
                forwarded += top
                received += len(watcher["fwd"])
                lost_live += top - len(fwds)
                latencies += watcher["lat"]
        stored = Result.objects.filter(attempt_id__in=attempts).count()
        if stored != n - lost_results:
            errors.append(f"the database holds {stored} results for {n} attempts "
                          f"({n - lost_results} uploads answered 200/201)")
        lost_results = max(lost_results, n - stored)
        window_lats = [lat for lat, sent_at in latencies if w0 <= sent_at <= w1]
        monitor_window = [stale for stale, sent_at in monitor if w0 <= sent_at <= w1]
        p50, p99 = percentile(window_lats, 50), percentile(window_lats, 99)
        row = {
            "path": path, "stations": n, "hz": args.hz, "workers": args.workers,
            "delivered_fps": round(len(window_lats) / args.seconds, 1),
            "sent_fps": round(sent / (args.warmup + args.seconds + args.cooldown), 1),
            "p50_ms": None if p50 is None else round(p50 * 1e3, 1),
            "p99_ms": None if p99 is None else round(p99 * 1e3, 1),
            "lost_live": lost_live, "coalesced": sent - forwarded, "sent": sent, "forwarded": forwarded,
            "received": received, "lost_results": lost_results, "results_stored": stored,
            "monitor_p99_ms": None if not monitor_window else round(percentile(monitor_window, 99) * 1e3, 1),
            "client_lag_max_ms": round(lag_max * 1e3, 1), "error_frames": error_frames,
            "errors": errors[:10], "error_count": len(errors),
        }
        row["ok"] = row["p99_ms"] is not None and row["p99_ms"] < P99_LIMIT_MS and lost_results == 0
        return row

    def profile_summary(self, path: str, n: int, top: int = 25) -> list[str]:
        import io
        import pstats

        lines = []
        for index in range(self.args.workers):
            target = Path(self.args.profile) / f"{path}-{n}-w{index}.pstats"
            if not target.exists():
                continue
            stream = io.StringIO()
            pstats.Stats(str(target), stream=stream).sort_stats("tottime").print_stats(top)
            lines.append(stream.getvalue())
        return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ladder", default="50,100,200,300,400,500", help="station counts, climbed in order")
    parser.add_argument("--seconds", type=float, default=10.0, help="the measured window, s")
    parser.add_argument("--warmup", type=float, default=3.0, help="frames sent before the window, s")
    parser.add_argument("--cooldown", type=float, default=1.0,
                        help="frames sent after the window, s (so that the window holds no frame caught in "
                             "every station ending at once)")
    parser.add_argument("--hz", type=float, default=10.0, help="live frames a second per station")
    parser.add_argument("--workers", type=int, default=2, help="daphne processes")
    parser.add_argument("--clients", type=int, default=2, help="client processes")
    parser.add_argument("--per-org", type=int, default=50, help="stations per organisation")
    parser.add_argument("--paths", default="real,naive", help="real (lms.asgi) and/or naive (the peer)")
    parser.add_argument("--profile", default=None, help="folder for each worker's cProfile statistics")
    parser.add_argument("--no-stop", dest="stop", action="store_false",
                        help="run the whole ladder even after a failing run")
    args = parser.parse_args()
    ladder = [int(n) for n in args.ladder.split(",") if n.strip()]
    paths = [p.strip() for p in args.paths.split(",") if p.strip()]
    if not ladder or any(n < 1 for n in ladder) or any(p not in APPS for p in paths):
        parser.error("--ladder takes station counts, --paths real and/or naive")
    if args.profile:
        Path(args.profile).mkdir(parents=True, exist_ok=True)

    bench = Bench(args)

    def interrupted(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupted)
    runs: list[dict] = []
    try:
        bench.open()
        load = os.getloadavg()
        print(f"{os.cpu_count()} cores, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; {args.workers} daphne workers "
              f"on Redis, {args.clients} client processes sharing the same cores; {args.per_org} stations an "
              f"organisation; each run {args.warmup:g} s warm-up + {args.seconds:g} s measured + {args.cooldown:g} s "
              f"at {args.hz:g} Hz",
              flush=True)
        header = (f"{'path':<6} {'stations':>8} {'hz':>4} {'workers':>7} {'deliv/s':>8} {'p50 ms':>7} {'p99 ms':>7} "
                  f"{'lost live':>9} {'coalesced':>9} {'lost res':>8} {'mon p99':>8} {'lag ms':>7}  note")
        print(header, flush=True)
        for path in paths:
            for n in ladder:
                row = bench.run(path, n)
                row["load"] = round(os.getloadavg()[0], 2)
                runs.append(row)
                note = (f"sent {row['sent_fps']:.0f}/s, setup {row['setup_s']} s, connect {row['connect_s']} s, "
                        f"load {row['load']}" + ("" if row["ok"] else "  FAIL")
                        + (f"; {row['error_count']} errors: {row['errors'][:2]}" if row["error_count"] else ""))
                print(f"{path:<6} {n:>8} {args.hz:>4g} {args.workers:>7} {row['delivered_fps']:>8.1f} "
                      f"{row['p50_ms'] if row['p50_ms'] is not None else '-':>7} "
                      f"{row['p99_ms'] if row['p99_ms'] is not None else '-':>7} {row['lost_live']:>9} "
                      f"{row['coalesced']:>9} {row['lost_results']:>8} "
                      f"{row['monitor_p99_ms'] if row['monitor_p99_ms'] is not None else '-':>8} "
                      f"{row['client_lag_max_ms']:>7}  {note}", flush=True)
                for text in row.pop("profile", []):
                    print(text, flush=True)
                if not row["ok"] and args.stop:
                    break
    finally:
        bench.close()

    def best(path: str) -> int:
        good = 0
        for row in runs:
            if row["path"] != path:
                continue
            if not row["ok"]:
                break
            good = row["stations"]
        return good

    def at(path: str, n: int):
        return next((row["p99_ms"] for row in runs if row["path"] == path and row["stations"] == n), None)

    result = {
        "max_stations": best("real"), "p99_ms_at_200": at("real", 200),
        "lost_results": sum(row["lost_results"] for row in runs if row["path"] == "real"),
        "peer_max_stations": best("naive"), "peer_p99_ms_at_200": at("naive", 200),
        "peer_lost_results": sum(row["lost_results"] for row in runs if row["path"] == "naive"),
        "hz": args.hz, "workers": args.workers, "clients": args.clients, "cores": os.cpu_count(),
        "seconds": args.seconds, "warmup": args.warmup, "cooldown": args.cooldown, "per_org": args.per_org,
        "runs": [{k: v for k, v in row.items() if k not in ("errors",)} for row in runs],
    }
    print(f"max stations at p99 < {P99_LIMIT_MS:g} ms with no result lost: {result['max_stations']} "
          f"(peer, per-frame group_send: {result['peer_max_stations']})")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
