"""``python -m simulator replay LOG [--verify STATS.json]``: re-simulate a session log headless.

Prints the replayed final statistics and the rules' verdict. With ``--verify`` it compares
them with a statistics file (``stats.json`` from ``python -m simulator run``, or a flat JSON
object of metric keys) and exits 1 naming every metric that differs beyond the tolerance
(:data:`simulator.replay.VERIFY_RTOL` relative plus :data:`~simulator.replay.VERIFY_ATOL`
absolute; counts exactly). A damaged or altered log is an error (exit 2). A log recorded by
another build of the simulation (:mod:`simulator.build`) gets a warning on stderr, since a
difference may then come from the changed code.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from simulator.cli import CommandError, load_environment_file
from simulator.replay import VERIFY_ATOL, VERIFY_RTOL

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
    from simulator.replay import usable_cores, verify
    from simulator.scenario import ScenarioError
    from simulator.session import SessionError
    from simulator.sessionlog import LogError

    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be at least 1, not {args.workers}")
    expected = _expected_stats(args.verify) if args.verify else {}
    environment = load_environment_file(args.environment)

    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(unit="step", desc="replay", file=sys.stderr, leave=False)
    try:
        verification = verify(args.log, expected, rtol=args.rtol, atol=args.atol, environment=environment,
                              threads=args.threads,
                              workers=usable_cores() if args.workers is None else args.workers,
                              progress=None if bar is None else (lambda steps: bar.update(steps - bar.n)))
    except (LogError, ScenarioError, SessionError) as error:
        raise CommandError(str(error)) from None
    finally:
        if bar is not None:
            bar.close()
    replay = verification.replay
    stats = replay.stats
    evaluation = replay.session.evaluation

    if args.json:
        print(json.dumps(stats, sort_keys=True))
    else:
        print(f"replayed {replay.steps} steps ({replay.session.time_s:.1f} s simulated) in {replay.wall_s:.2f} s "
              f"({replay.realtime_factor:.0f}x real time)")
        if replay.stretches:
            print(f"  in {len(replay.stretches)} stretches side by side, each ending in its checkpoint's state: "
                  + ", ".join(f"steps {first + 1}-{last}" for first, last in replay.stretches))
        elif replay.stretch_problem:
            print(f"  from the start: {replay.stretch_problem}")
        if not replay.complete:
            print(f"warning: incomplete log: {replay.problem}")
        for key in sorted(stats):
            print(f"  {key:34s} {stats[key]:.6g}")
        verdict = "passed" if evaluation.passed else "not passed"
        print(f"score {evaluation.score:.0f}/100, {verdict}" + (f" ({evaluation.reason})" if evaluation.reason else ""))

    if verification.other_build:
        print(f"warning: {verification.other_build}", file=sys.stderr)
    status = 0
    for differences, heading in ((verification.log_differences, "the log's own final statistics disagree with its replay:"),
                                 (verification.differences, f"verification FAILED against {args.verify}:")):
        if differences:
            print(heading, file=sys.stderr)
            for difference in differences:
                print(f"  {difference}", file=sys.stderr)
            if verification.other_build:
                print(ANOTHER_BUILD, file=sys.stderr)
            status = 1
    if args.verify and not verification.differences:
        print(f"verified against {args.verify}: {len(expected)} metrics "
              f"{'bit-identical' if verification.exact else f'within rtol {args.rtol:g}, atol {args.atol:g}'}",
              file=sys.stderr)
    return status
