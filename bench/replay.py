"""Replay speed: a ten-minute autopilot session on the default tunnel, then its headless replay.

Runs the shipped ``practice`` scenario (the default ``drift`` tunnel) for 600 s with the
autopilot spraying both walls near the face, recording its session log; then replays the log and checks that the replay reproduces the
live statistics bit for bit. Prints the live and replay timings with the share of a replay
step spent in the robot, the concrete engine and the session itself, and as its last line a
JSON object with ``sim_seconds``, ``replay_wall_seconds`` (the whole replay: reading the log,
building the environment and robot, every step) and ``realtime_factor``
(sim_seconds / replay_wall_seconds; the design asks for at least 100).

    python bench/replay.py [--seconds 600] [--scenario practice] [--region SELECTOR] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator.cli_run import autopilot_operator  # noqa: E402
from simulator.scenario import load_scenario, validate_scenario  # noqa: E402
from simulator.session import Session  # noqa: E402
from simulator.sessionlog import LogReader, verify_stats  # noqa: E402

# The stretch the autopilot sprays: five metres of both walls near the face, more than ten
# minutes of work, from one carrier position.
BENCH_REGION = "left_wall&chainage:13-18+right_wall&chainage:13-18"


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
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    doc = load_scenario(args.scenario).to_dict()
    doc.update(time_limit_s=args.seconds, assessed_region=args.region, requirements=[], ending_conditions=[])
    scenario = validate_scenario(doc)

    with tempfile.TemporaryDirectory() as folder:
        log_path = Path(folder) / "bench.soelog"
        start = time.perf_counter()
        session = Session(scenario, args.seed, log_path=log_path)
        setup = time.perf_counter() - start
        operator = autopilot_operator(session)
        start = time.perf_counter()
        with session:
            while not session.ended:
                session.step(operator(session))
        live_wall = time.perf_counter() - start
        live = session.snapshot()
        print(f"environment {scenario.environment!r}: {session.env.n_vertices:,} vertices, "
              f"{session.env.n_faces:,} triangles, {session.rays} rays per step")
        print(f"live:   set-up {setup:.2f} s, {session.steps:,} steps in {live_wall:.2f} s "
              f"({session.time_s / live_wall:.1f}x real time, operator included); sprayed "
              f"{live['sprayed_m3']:.2f} m3, adhesion {live['adhesion_ratio']:.3f}, "
              f"coverage {live['coverage_ratio']:.3f}")
        print(f"log:    {log_path.stat().st_size:,} bytes")

        # The replay loop of simulator.sessionlog.replay_log, with the robot's and the engine's
        # steps timed.
        start = time.perf_counter()
        reader = LogReader(log_path)
        replayed = Session.from_log_header(reader.header)
        robot, engine = _Timed(replayed.robot, "step"), _Timed(replayed.engine, "step")
        for controls in reader:
            replayed.step(controls)
        replay_wall = time.perf_counter() - start
        stats = replayed.snapshot()

    differences = verify_stats(live, stats, rtol=0.0, atol=0.0)
    robot_s, engine_s = robot.seconds, engine.seconds
    steps = reader.steps
    print(f"replay: {steps:,} steps in {replay_wall:.2f} s: {replay_wall / steps * 1e3:.3f} ms per step "
          f"(robot {robot_s / steps * 1e3:.3f}, concrete engine {engine_s / steps * 1e3:.3f}, "
          f"session and log {(replay_wall - robot_s - engine_s) / steps * 1e3:.3f}, set-up included)")
    print("replay statistics: " + ("bit-identical to the live session" if not differences
                                   else f"DIFFER: {'; '.join(differences)}"))
    sim_seconds = replayed.time_s
    print(json.dumps({
        "sim_seconds": round(sim_seconds, 6),
        "replay_wall_seconds": round(replay_wall, 3),
        "realtime_factor": round(sim_seconds / replay_wall, 2),
        "live_wall_seconds": round(live_wall, 3),
        "steps": steps,
        "bit_identical": not differences,
    }))


if __name__ == "__main__":
    main()
