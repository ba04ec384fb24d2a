"""Replay speed: a ten-minute autopilot session on the default tunnel, then its headless replay.

Runs the shipped ``practice`` scenario (the default ``drift`` tunnel) for 600 s with the
autopilot spraying both walls near the face, recording its session log (with a checkpoint
every ``CHECKPOINT_EVERY_S``, as a station writes it), on one engine thread as a station does;
then, after an untimed replay of the log's start on each thread count (the kernels compile on
their first call), replays the log as ``python -m simulator replay`` does: its stretches
between checkpoints side by side, one process per core (``replay_log(workers=...)``, each
stretch checked to end in the state of the checkpoint the next one starts from). For
comparison it replays the log from the start in one process, on every core and on one thread
(``--no-serial`` skips that), each kind ``--repeat`` times (default 3, alternating; the
figures are the median run's, of an even count the slower middle one, as the machine's load
moves single runs), and checks that every replay reproduces the live statistics bit for bit.
Prints the live and replay timings with the share of a one-process replay step spent in the
robot, the concrete engine and the session itself, and as its last line a JSON object with
``sim_seconds``, ``replay_wall_seconds`` (the whole verifying replay: reading the log,
building the environment and robot in each process, every step, the checks of the stretches'
ends and the final statistics that a verification compares), ``realtime_factor``
(sim_seconds / replay_wall_seconds; the design asks for at least 100), ``workers`` and
``stretches``, ``log_bytes`` and ``checkpoints``, ``realtime_factor_one_process`` (from the
start, ``threads`` engine threads) and ``realtime_factor_one_thread``, each run's factor
(``realtime_factors``, ``realtime_factors_one_process``, ``realtime_factors_one_thread``),
and ``rules``.

The session is judged as a verification judges an attempt (``--rules course``, the default):
by requirements of the built-in course (:data:`COURSE_RULES`), which the session summarises
the thickness field for twice a second; ``--rules none`` runs it without rules.

    python bench/replay.py [--seconds 600] [--scenario practice] [--region SELECTOR] [--rules course|none]
                           [--seed 0] [--repeat 3] [--no-serial]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator import operators  # noqa: E402
from simulator.concrete.engine import MAX_THREADS  # noqa: E402
from simulator.replay import compare_stats, replay_log, usable_cores  # noqa: E402
from simulator.scenario import Scenario, load_scenario, validate_scenario  # noqa: E402
from simulator.session import Session  # noqa: E402
from simulator.sessionlog import LogReader, log_checkpoints  # noqa: E402

# The stretch the autopilot sprays: five metres of both walls near the face, more than ten
# minutes of work, from one carrier position.
BENCH_REGION = "left_wall&chainage:13-18+right_wall&chainage:13-18"
# The rules a verification judges (--rules course): the requirements of the built-in course's
# "overbreak" and "final-test" assignments that no single event can fail for good, without
# their ending conditions, so that the session runs its ten minutes. The field ones
# (coverage_ratio, thickness_p10_mm, bottom_up_score) are summarised twice a second.
COURSE_RULES = [
    {"metric": "coverage_ratio", "op": ">=", "value": 0.9},
    {"metric": "thickness_p10_mm", "op": ">=", "value": 45},
    {"metric": "bottom_up_score", "op": ">=", "value": 0.3},
    {"metric": "adhesion_ratio", "op": ">=", "value": 0.75},
    {"metric": "mean_angle_deg", "op": "<=", "value": 15},
    {"metric": "good_pose_ratio", "op": ">=", "value": 0.75},
]


class _Timed:
    """Wraps a method and adds up the seconds spent in it."""

    def __init__(self, owner: object, name: str) -> None:
        self.inner = getattr(owner, name)
        self.seconds = 0.0
        setattr(owner, name, self)

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.inner(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="simulated session length, s")
    parser.add_argument("--scenario", default="practice", help="scenario file or shipped name")
    parser.add_argument("--region", default=BENCH_REGION,
                        help=f"region the autopilot sprays (default {BENCH_REGION!r})")
    parser.add_argument("--rules", choices=("course", "none"), default="course",
                        help="judge the built-in course's requirements as a verification does (default), or none")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3, help="replays of each kind; the median is reported")
    parser.add_argument("--no-serial", dest="serial", action="store_false",
                        help="skip the second replay on one thread")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")

    scenario = bench_scenario(args.scenario, args.seconds, args.region,
                              requirements=COURSE_RULES if args.rules == "course" else [])

    with tempfile.TemporaryDirectory() as folder:
        log_path = Path(folder) / "bench.soelog"
        start = time.perf_counter()
        session = Session(scenario, args.seed, log_path=log_path, threads=1)  # as on a station
        setup = time.perf_counter() - start
        operator = operators.create("autopilot")
        operator.reset(session)
        start = time.perf_counter()
        with session:
            while not session.ended:
                session.step(operator.controls(session))
        live_wall = time.perf_counter() - start
        live = session.snapshot()
        print(f"environment {scenario.environment!r}: {session.env.n_vertices:,} vertices, "
              f"{session.env.n_faces:,} triangles, {session.rays} rays per step; rules: "
              + (", ".join(rule.describe() for rule in scenario.rules.requirements) or "none"))
        print(f"live:   set-up {setup:.2f} s, {session.steps:,} steps in {live_wall:.2f} s "
              f"({session.time_s / live_wall:.1f}x real time, operator included); sprayed "
              f"{live['sprayed_m3']:.2f} m3, adhesion {live['adhesion_ratio']:.3f}, "
              f"coverage {live['coverage_ratio']:.3f}")
        checkpoints = len(log_checkpoints(log_path)[0])
        log_bytes = log_path.stat().st_size
        print(f"log:    {log_bytes:,} bytes, {checkpoints} checkpoints")

        # The replay loop of simulator.replay.replay_log (every core, as `python -m
        # simulator replay` runs), with the robot's and the engine's steps timed; then the same
        # on one thread, the station's setting, for comparison.
        counts = [MAX_THREADS] + ([1] if args.serial and MAX_THREADS > 1 else [])
        for threads in counts:
            warm_up(log_path, threads)
        workers = usable_cores()
        stretched: list[dict] = []
        runs: dict[int, list[dict]] = {threads: [] for threads in counts}
        for _ in range(args.repeat):  # alternating, so a change in the machine's load hits every kind
            stretched.append(timed_stretches(log_path, workers))
            for threads in counts:
                runs[threads].append(timed_replay(log_path, threads))

    for replay in stretched:
        differences = compare_stats(live, replay["stats"], rtol=0.0, atol=0.0)
        replay["bit_identical"] = not differences
        print(f"replay in {len(replay['stretches'])} stretches side by side ({workers} processes): "
              f"{replay['wall']:.2f} s, {replay['sim_seconds'] / replay['wall']:.1f}x real time "
              f"(steps {', '.join(f'{a + 1}-{b}' for a, b in replay['stretches'])}"
              + (f"; from the start: {replay['problem']}" if replay["problem"] else "") + "); statistics "
              + ("bit-identical to the live session" if not differences else f"DIFFER: {'; '.join(map(str, differences))}"))
    for replay in (replay for threads in counts for replay in runs[threads]):
        differences = compare_stats(live, replay["stats"], rtol=0.0, atol=0.0)
        replay["bit_identical"] = not differences
        steps, wall = replay["steps"], replay["wall"]
        robot_s, engine_s = replay["robot_s"], replay["engine_s"]
        print(f"replay on {replay['threads']} thread{'s' if replay['threads'] > 1 else ''}: {steps:,} steps in "
              f"{wall:.2f} s, {replay['sim_seconds'] / wall:.1f}x real time: {wall / steps * 1e3:.3f} ms per step "
              f"(robot {robot_s / steps * 1e3:.3f}, concrete engine {engine_s / steps * 1e3:.3f}, "
              f"session and log {(wall - robot_s - engine_s - replay['setup'] - replay['stats_s']) / steps * 1e3:.3f}; "
              f"set-up {replay['setup']:.2f} s, final statistics {replay['stats_s']:.2f} s); statistics "
              + ("bit-identical to the live session" if not differences
                 else f"DIFFER: {'; '.join(map(str, differences))}"))
    def median(kind: list[dict]) -> dict:
        return sorted(kind, key=lambda replay: replay["wall"])[args.repeat // 2]

    def factor(replay: dict) -> float:
        return round(replay["sim_seconds"] / replay["wall"], 2)

    verifying, replays = median(stretched), [median(runs[threads]) for threads in counts]
    result = {
        "sim_seconds": round(verifying["sim_seconds"], 6),
        "replay_wall_seconds": round(verifying["wall"], 3),
        "realtime_factor": factor(verifying),
        "workers": workers,
        "stretches": len(verifying["stretches"]),
        "log_bytes": log_bytes,
        "checkpoints": checkpoints,
        "threads": replays[0]["threads"],
        "live_wall_seconds": round(live_wall, 3),
        "steps": replays[0]["steps"],
        "bit_identical": all(replay["bit_identical"] for replay in stretched)
        and all(replay["bit_identical"] for threads in counts for replay in runs[threads]),
        "realtime_factors": [factor(r) for r in stretched],
        "realtime_factor_one_process": factor(replays[0]),
        "realtime_factors_one_process": [factor(r) for r in runs[counts[0]]],
        "rules": args.rules,
    }
    if len(replays) > 1:
        result["realtime_factor_one_thread"] = factor(replays[1])
        result["realtime_factors_one_thread"] = [factor(r) for r in runs[1]]
    print(f"median of {args.repeat}: {result['realtime_factor']}x real time in {result['stretches']} stretches "
          f"side by side; from the start in one process {result['realtime_factor_one_process']}x on "
          f"{replays[0]['threads']} threads" + (f", {result['realtime_factor_one_thread']}x on one" if len(replays) > 1
                                                 else ""))
    print(json.dumps(result))


def bench_scenario(name: str = "practice", seconds: float = 600.0, region: str = BENCH_REGION,
                   requirements: list[dict] | None = None) -> Scenario:
    """The bench's scenario: ``name`` for ``seconds`` on ``region``, judged by ``requirements``
    (default none), with no ending condition to end it early."""
    doc = load_scenario(name).to_dict()
    doc.update(time_limit_s=seconds, assessed_region=region, requirements=requirements or [],
               ending_conditions=[])
    return validate_scenario(doc)


def warm_up(log_path: Path, threads: int, spray_steps: int = 64) -> None:
    """Replay the log's start on ``threads`` until ``spray_steps`` steps have sprayed, untimed:
    the threaded kernels compile on their first call (a minute after any change to the
    sources), and the live session, on one thread, never calls them. A verifying server has
    compiled them with its first log."""
    reader = LogReader(log_path)
    session = Session.from_log_header(reader.header, threads=threads)
    for controls in reader:
        session.step(controls)
        if session.engine.running_totals.spray_steps >= spray_steps:
            break


def timed_stretches(log_path: Path, workers: int) -> dict:
    """Replay the log as ``python -m simulator replay`` does: its stretches side by side."""
    start = time.perf_counter()
    replay = replay_log(log_path, workers=workers, threads=1)
    wall = time.perf_counter() - start
    return {"wall": wall, "sim_seconds": replay.session.time_s, "stats": replay.stats, "stretches": replay.stretches,
            "problem": replay.stretch_problem}


def timed_replay(log_path: Path, threads: int) -> dict:
    """Replay the log as simulator.replay.replay_log does, timing its parts."""
    start = time.perf_counter()
    reader = LogReader(log_path)
    replayed = Session.from_log_header(reader.header, threads=threads)
    setup = time.perf_counter() - start
    robot, engine = _Timed(replayed.robot, "step"), _Timed(replayed.engine, "step")
    for controls in reader:
        replayed.step(controls)
    before_stats = time.perf_counter()
    stats = replayed.snapshot()
    end = time.perf_counter()
    wall = end - start
    return {"threads": threads, "wall": wall, "setup": setup, "steps": reader.steps,
            "robot_s": robot.seconds, "engine_s": engine.seconds, "sim_seconds": replayed.time_s,
            "stats_s": end - before_stats, "stats": stats}

if __name__ == "__main__":
    main()
