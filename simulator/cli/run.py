"""``python -m simulator run``: run a scenario headless with a built-in or scripted operator.

``python -m simulator run --scenario FILE --operator autopilot|sloppy|script:FILE --out DIR``
writes to DIR: ``stats.json`` (the final statistics, the rules' verdict and how the run was
set up), ``session.soelog`` (the session log, for ``python -m simulator replay``),
``thickness_map.png`` (the concrete over the assessed region) and ``path.png`` (the nozzle's
path, seen from behind the robot and from the side). A progress bar shows simulated time. The
operators are those of :mod:`simulator.operators` (a script's format is in
:mod:`simulator.operators.script`); the run stops when a script ends.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from simulator.cli import CommandError, load_environment_file

# Simulated time after which a run without a time limit is stopped, seconds.
DEFAULT_MAX_TIME_S = 3600.0


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True,
                        help="scenario JSON file, or the name of a shipped one (simulator/scenarios/)")
    parser.add_argument("--operator", required=True, help="autopilot, sloppy or script:FILE")
    parser.add_argument("--out", required=True, type=Path, help="output directory (created)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the spray sampling (default 0)")
    parser.add_argument("--environment", type=Path, metavar="ENV.npz",
                        help="the environment file, for a scenario that names a content hash")
    parser.add_argument("--max-time", type=float, default=DEFAULT_MAX_TIME_S, metavar="S",
                        help="stop after this much simulated time if nothing else ends the run "
                             f"(default {DEFAULT_MAX_TIME_S:g} s)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="the concrete engine's threads (default: every core; the result is the same for any N)")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from simulator import operators
    from simulator.concrete.engine import MAX_THREADS
    from simulator.concrete.thickness_map import thickness_map_png
    from simulator.render.path_plot import path_plot_png
    from simulator.scenario import ScenarioError, load_scenario
    from simulator.session import Session, SessionError

    if not (math.isfinite(args.max_time) and args.max_time > 0):
        raise CommandError("--max-time must be a positive number of seconds")
    if args.seed < 0:
        raise CommandError("--seed must be a whole number >= 0")
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as error:
        raise CommandError(f"scenario {args.scenario}: {error}") from None
    environment = load_environment_file(args.environment)
    try:
        operator = operators.from_spec(args.operator)
    except operators.OperatorError as error:
        raise CommandError(str(error)) from None
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CommandError(f"cannot create {args.out}: {error.strerror}") from None
    log_path = args.out / "session.soelog"
    try:
        session = Session(scenario, args.seed, environment=environment, log_path=log_path,
                          threads=MAX_THREADS if args.threads is None else args.threads)
    except (ScenarioError, SessionError) as error:
        raise CommandError(f"scenario {args.scenario}: {error}") from None
    limit = min(args.max_time, scenario.time_limit_s or math.inf)
    bar = tqdm(total=round(limit), unit="sim s", desc=scenario.name or "run", file=sys.stderr,
               disable=args.quiet, leave=False)

    def progress(result) -> None:
        if result.step % 60 == 0:
            bar.update(int(result.time_s) - bar.n)

    with session:
        try:
            operators.drive(session, operator, max_steps=math.ceil(limit / session.dt - 1e-9),
                            limit_reason=f"the run's limit of {args.max_time:g} s was reached",
                            finished_reason="the script ended", each_step=progress)
        except operators.OperatorError as error:
            raise CommandError(str(error)) from None
    bar.close()

    stats = session.snapshot()
    evaluation = session.evaluation
    thickness_map_png(session.env, args.out / "thickness_map.png", scenario.target_thickness_m,
                      mask=session.assessed)
    path_plot_png(session, args.out / "path.png")
    document = {
        "scenario": scenario.to_dict(),
        "seed": args.seed,
        "operator": args.operator,
        "steps": session.steps,
        "log": log_path.name,
        "stats": stats,
        "evaluation": evaluation.to_dict(),
    }
    (args.out / "stats.json").write_text(json.dumps(document, indent=2, sort_keys=True) + "\n")

    verdict = "PASSED" if evaluation.passed else "NOT PASSED"
    print(f"{scenario.name or args.scenario}: {verdict}, score {evaluation.score:.0f}/100 "
          f"after {session.time_s:.1f} s ({evaluation.reason})")
    for result in evaluation.requirements:
        value = "n/a" if result.value is None else f"{result.value:.4g}"
        print(f"  {result.state.value:8s} {result.requirement.describe():40s} now {value}")
    print(f"wrote {args.out}/stats.json, {log_path.name}, thickness_map.png, path.png")
    return 0
