"""Upload to verified: a ten-minute station session, uploaded as a station does, verified by a worker.

Records the session of ``bench/replay.py`` (600 s of the autopilot on the default tunnel, judged
by the built-in course's requirements) with its log, thickness field and map, as a station's
outbox holds them. Then it serves SOE as deployed on loopback — daphne and one job worker
(``manage.py jobs_worker``) on a fresh SQLite database of its own — and, for each run, launches
an attempt of that scenario on a registered station, uploads the result over HTTP with the
station's own uploader (:func:`simulator.station.uploader.upload`) and times until the attempt
reads verified. The first run after the worker starts also pays for loading the compiled
kernels; it is reported apart (``cold_s``) and the figure is the median of the ``--repeat``
runs after it.

Prints each run and, as its last line, a JSON object with ``upload_to_verified_s`` (median of
the warm runs; the issue asks ≤ 10 for a 600-s session), ``runs_s``, ``cold_s``,
``session_s``, ``replay_s`` (the worker's replay alone, median), ``verified`` (every run
verified) and ``log_bytes``.

    python bench/verify.py [--seconds 600] [--repeat 3]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def record(seconds: float, folder: Path) -> dict:
    """The station's side: one autopilot session of ``seconds`` and the files of its upload."""
    import math

    import numpy as np
    from replay import BENCH_REGION, COURSE_RULES, bench_scenario

    from simulator import __version__, operators
    from simulator.build import build_id
    from simulator.concrete.thickness_map import thickness_map_png
    from simulator.session import Session
    from simulator.station.program import SERIES_INTERVAL_S, SERIES_METRICS, finite_stats

    scenario = bench_scenario("practice", seconds, BENCH_REGION, requirements=COURSE_RULES)
    log_path = folder / "session.soelog"
    session = Session(scenario, 0, log_path=log_path, threads=1)  # as on a station
    operator = operators.create("autopilot")
    operator.reset(session)
    series: dict[str, list] = {"time_s": [], **{m.name: [] for m in SERIES_METRICS}}
    next_sample = SERIES_INTERVAL_S
    start = time.perf_counter()
    with session:
        while not session.ended:
            session.step(operator.controls(session))
            if session.time_s + 1e-9 >= next_sample:
                stats = session.stats()
                series["time_s"].append(round(session.time_s, 6))
                for metric in SERIES_METRICS:
                    value = stats.get(metric.name)
                    series[metric.name].append(value if value is not None and math.isfinite(value) else None)
                next_sample += SERIES_INTERVAL_S
    print(f"session: {session.steps:,} steps ({session.time_s:.0f} s) recorded in {time.perf_counter() - start:.1f} s")
    field = folder / "field.npz"
    np.savez_compressed(field, thickness=session.env.thickness, environment_hash=np.array(session.env.content_hash))
    map_path = thickness_map_png(session.env, folder / "thickness_map.png", scenario.target_thickness_m,
                                 mask=session.assessed)
    return {"scenario": scenario, "session_s": session.time_s, "log": log_path, "field": field, "map": map_path,
            "document": {"stats": finite_stats(session.snapshot(), keep_none=False), "series": series,
                         "reason": session.evaluation.reason or "ended", "stopped": None,
                         "station_version": __version__, "build": build_id()}}


def wait_listening(port: int, process: subprocess.Popen, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise SystemExit(f"the server exited ({process.returncode})")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            time.sleep(0.1)
    raise SystemExit("the server did not start")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="simulated session length, s")
    parser.add_argument("--repeat", type=int, default=3, help="timed uploads after the first; the median is reported")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="soe-bench-verify-") as temp:
        temp_path = Path(temp)
        env = {**os.environ, "DJANGO_SETTINGS_MODULE": "lms.settings", "DEBUG": "1",
               "SOE_DATA_DIR": str(temp_path / "data"), "PYTHONPATH": str(ROOT)}
        env.pop("DATABASE_URL", None)
        env.pop("REDIS_URL", None)
        os.environ.update({k: env[k] for k in ("DJANGO_SETTINGS_MODULE", "DEBUG", "SOE_DATA_DIR")})
        os.environ.pop("DATABASE_URL", None)
        os.environ.pop("REDIS_URL", None)
        station_files = temp_path / "station"
        station_files.mkdir()
        recorded = record(args.seconds, station_files)

        subprocess.run([sys.executable, "manage.py", "migrate", "--verbosity", "0"], cwd=ROOT, env=env, check=True)
        import django

        django.setup()
        from django.utils import timezone

        from assignments.models import Assignment, AssignmentVersion, Attempt, AttemptStatus
        from lms.accounts.models import Membership, Organisation, Role
        from lms.stations.services import station_register
        from simulator.station import outbox as outbox_module
        from simulator.station import uploader

        organisation = Organisation.objects.create(name="Bench Tunnelling AB")
        from django.contrib.auth import get_user_model

        student = get_user_model().objects.create_user("bench-student", password="x" * 20)
        Membership.objects.create(user=student, organisation=organisation, role=Role.STUDENT)
        station, key = station_register(name="Bench station", organisation=organisation)
        assignment = Assignment.objects.create(title="Bench: ten minutes on the walls", goal="Spray the walls.",
                                               organisation=organisation, published=True)
        scenario = recorded["scenario"].to_dict()
        version = AssignmentVersion.objects.create(
            assignment=assignment, number=1, scenario=scenario,
            digest=hashlib.sha256(json.dumps(scenario, sort_keys=True).encode()).hexdigest())

        port = free_port()
        logs = temp_path / "logs"
        logs.mkdir()
        server = subprocess.Popen([sys.executable, "-m", "daphne", "-b", "127.0.0.1", "-p", str(port),
                                   "lms.asgi:application"], cwd=ROOT, env=env,
                                  stdout=open(logs / "daphne.log", "w"), stderr=subprocess.STDOUT)
        worker = subprocess.Popen([sys.executable, "manage.py", "jobs_worker", "--interval", "0.05"],
                                  cwd=ROOT, env=env, stdout=open(logs / "worker.log", "w"), stderr=subprocess.STDOUT)
        try:
            wait_listening(port, server)
            origin = f"http://127.0.0.1:{port}"
            outbox = outbox_module.Outbox(temp_path / "outbox")
            runs, replays, verified = [], [], True
            for run in range(args.repeat + 1):
                attempt = Attempt.objects.create(student=student, version=version, station=station, seed=0,
                                                 status=AttemptStatus.RUNNING, started_at=timezone.now())
                item = outbox.add(attempt.pk, f"/station-api/attempts/{attempt.pk}/result",
                                  {"attempt": attempt.pk, **recorded["document"]},
                                  {"log": recorded["log"], "field": recorded["field"], "map": recorded["map"]})
                start = time.perf_counter()
                outcome = uploader.upload(item, origin, key)
                if outcome.kind != uploader.DELIVERED:
                    raise SystemExit(f"the upload was not stored: {outcome.detail}")
                outbox.delivered(item)
                while True:
                    attempt.refresh_from_db(fields=["status"])
                    if attempt.status in (AttemptStatus.VERIFIED, AttemptStatus.REJECTED):
                        break
                    if worker.poll() is not None:
                        raise SystemExit(f"the worker exited ({worker.returncode}); see {logs / 'worker.log'}")
                    time.sleep(0.02)
                seconds = time.perf_counter() - start
                verification = attempt.result.verification
                verified = verified and attempt.status == AttemptStatus.VERIFIED
                label = "cold" if run == 0 else f"run {run}"
                print(f"{label}: upload to {attempt.status} in {seconds:.2f} s (replay {verification.replay_s:.2f} s "
                      f"in {verification.stretches or 1} stretch(es)){'' if verification.verified else ': ' + verification.summary}")
                if run == 0:
                    cold = seconds
                else:
                    runs.append(seconds)
                    replays.append(verification.replay_s)
                # the report and the course check follow; let them finish before the next upload
                from lms.jobs.models import Job

                deadline = time.monotonic() + 120
                while Job.objects.exclude(status__in=("done", "failed")).exists() and time.monotonic() < deadline:
                    time.sleep(0.05)
        finally:
            for process in (worker, server):
                process.send_signal(signal.SIGTERM)
            for process in (worker, server):
                try:
                    process.wait(30)
                except subprocess.TimeoutExpired:
                    process.kill()
        median = statistics.median(runs)
        print(f"upload to verified: median {median:.2f} s over {len(runs)} runs ({', '.join(f'{r:.2f}' for r in runs)}); "
              f"first after the worker started {cold:.2f} s; session {recorded['session_s']:.0f} s")
        print(json.dumps({"upload_to_verified_s": round(median, 3), "runs_s": [round(r, 3) for r in runs],
                          "cold_s": round(cold, 3), "session_s": recorded["session_s"],
                          "replay_s": round(statistics.median(replays), 3), "verified": verified,
                          "log_bytes": recorded["log"].stat().st_size}))


if __name__ == "__main__":
    main()
