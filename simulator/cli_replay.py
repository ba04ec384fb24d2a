"""``python -m simulator replay LOG [--verify STATS.json]``: re-simulate a session log headless.

Prints the replayed final statistics and the rules' verdict. With ``--verify`` it compares
them with a statistics file (``stats.json`` from ``python -m simulator run``, or a flat JSON
object of metric keys) and exits 1 naming every metric that differs beyond the tolerance
(:data:`simulator.sessionlog.VERIFY_RTOL` relative plus :data:`~simulator.sessionlog.VERIFY_ATOL`
absolute; counts exactly). A damaged or altered log is an error (exit 2). A log recorded by
another build of the simulation (:mod:`simulator.build`) gets a warning on stderr, since a
difference may then come from the changed code.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from simulator.cli import CommandError, load_environment_file
from simulator.sessionlog import VERIFY_ATOL, VERIFY_RTOL, LogError, other_build, verify_stats

ANOTHER_BUILD = "  (the log comes from another build of the simulator: see the warning above)"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="session log (.soelog) to re-simulate")
    parser.add_argument("--verify", type=Path, metavar="STATS.json",
                        help="exit 1 unless the replay reproduces these statistics")
    parser.add_argument("--environment", type=Path, metavar="ENV.npz",
                        help="the environment file, for a scenario that names a content hash")
    parser.add_argument("--rtol", type=float, default=VERIFY_RTOL,
                        help=f"relative tolerance of --verify (default {VERIFY_RTOL:g})")
    parser.add_argument("--atol", type=float, default=VERIFY_ATOL,
                        help=f"absolute tolerance of --verify, in each metric's unit (default {VERIFY_ATOL:g})")
    parser.add_argument("--json", action="store_true", help="print the statistics as one JSON object")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="the concrete engine's threads (default: every core; the result is the same for any N)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="processes to replay a log's stretches between its checkpoints side by side "
                             "(default: every core; 1: from the start in one; the result is the same)")


def _expected_stats(path: Path) -> dict[str, float]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise CommandError(f"cannot read {path}: {error.strerror}") from None
    except json.JSONDecodeError as error:
        raise CommandError(f"{path} is not valid JSON: {error.msg} at line {error.lineno}") from None
    stats = doc.get("stats", doc) if isinstance(doc, dict) else None
    if not isinstance(stats, dict) or not stats:
        raise CommandError(f"{path} holds no statistics (expected an object of metric keys, "
                           "or stats.json from `python -m simulator run`)")
    return stats


def run(args: argparse.Namespace) -> int:
    from simulator.scenario import ScenarioError
    from simulator.session import SessionError
    from simulator.sessionlog import replay_log, usable_cores

    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be at least 1, not {args.workers}")
    expected = _expected_stats(args.verify) if args.verify else None
    environment = load_environment_file(args.environment)

    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(unit="step", desc="replay", file=sys.stderr, leave=False)
    start = time.perf_counter()
    try:
        session, reader = replay_log(args.log, environment=environment, threads=args.threads,
                                     workers=usable_cores() if args.workers is None else args.workers,
                                     progress=None if bar is None else (lambda steps: bar.update(steps - bar.n)))
    except (LogError, ScenarioError, SessionError) as error:
        raise CommandError(str(error)) from None
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - start
    stats = session.snapshot()
    evaluation = session.evaluation

    if args.json:
        print(json.dumps(stats, sort_keys=True))
    else:
        print(f"replayed {reader.steps} steps ({session.time_s:.1f} s simulated) in {wall:.2f} s "
              f"({session.time_s / wall if wall > 0 else float('inf'):.0f}x real time)")
        if reader.stretches:
            print(f"  in {len(reader.stretches)} stretches side by side, each ending in its checkpoint's state: "
                  + ", ".join(f"steps {first + 1}-{last}" for first, last in reader.stretches))
        elif reader.stretch_problem:
            print(f"  from the start: {reader.stretch_problem}")
        if not reader.complete:
            print(f"warning: incomplete log: {reader.problem}")
        for key in sorted(stats):
            print(f"  {key:34s} {stats[key]:.6g}")
        verdict = "passed" if evaluation.passed else "not passed"
        print(f"score {evaluation.score:.0f}/100, {verdict}" + (f" ({evaluation.reason})" if evaluation.reason else ""))

    another_build = other_build(reader.header)
    if another_build:
        print(f"warning: {another_build}", file=sys.stderr)
    status = 0
    if reader.complete and reader.final_stats:
        differences = verify_stats(reader.final_stats, stats, rtol=args.rtol, atol=args.atol)
        if differences:
            print("the log's own final statistics disagree with its replay:", file=sys.stderr)
            for line in differences:
                print(f"  {line}", file=sys.stderr)
            if another_build:
                print(ANOTHER_BUILD, file=sys.stderr)
            status = 1
    if expected is not None:
        differences = verify_stats(expected, stats, rtol=args.rtol, atol=args.atol)
        if differences:
            print(f"verification FAILED against {args.verify}:", file=sys.stderr)
            for line in differences:
                print(f"  {line}", file=sys.stderr)
            if another_build:
                print(ANOTHER_BUILD, file=sys.stderr)
            status = 1
        else:
            exact = all(stats.get(k) == v for k, v in expected.items())
            print(f"verified against {args.verify}: {len(expected)} metrics "
                  f"{'bit-identical' if exact else f'within rtol {args.rtol:g}, atol {args.atol:g}'}",
                  file=sys.stderr)
    return status
