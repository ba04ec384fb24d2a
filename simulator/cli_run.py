"""``python -m simulator run``: run a scenario headless with a built-in or scripted operator.

``python -m simulator run --scenario FILE --operator autopilot|sloppy|script:FILE --out DIR``
writes to DIR: ``stats.json`` (the final statistics, the rules' verdict and how the run was
set up), ``session.soelog`` (the session log, for ``python -m simulator replay``),
``thickness_map.png`` (the concrete over the assessed region) and ``path.png`` (the nozzle's
path, seen from behind the robot and from the side). A progress bar shows simulated time.

A script is a JSON document of timed control holds, played in order::

    {"steps": [{"for_s": 2.0, "axes": {"boom_lift": 0.4}},
               {"for_s": 30, "axes": {"boom_slew": 0.2}, "buttons": ["spray"]}]}

axis and button names are those of :mod:`simulator.controls.state`; the run stops when the
script ends.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from simulator.cli import CommandError, load_environment_file
from simulator.controls.state import ControlState

# Simulated time after which a run without a time limit is stopped, seconds.
DEFAULT_MAX_TIME_S = 3600.0
# The path plot's side view spans the nozzle's chainage range plus this much either side, m.
SIDE_WINDOW_M = 3.0

Operator = Callable[[Any], ControlState | None]


class ScriptOperator:
    """Plays a script of timed control holds; returns None once it has played them all."""

    def __init__(self, path: Path, dt: float) -> None:
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except OSError as error:
            raise CommandError(f"cannot read script {path}: {error.strerror}") from None
        except json.JSONDecodeError as error:
            raise CommandError(f"script {path} is not valid JSON: {error.msg} at line {error.lineno}") from None
        steps = doc.get("steps") if isinstance(doc, dict) else None
        if not isinstance(steps, list) or not steps:
            raise CommandError(f"script {path}: expected {{\"steps\": [...]}} with at least one step")
        self._holds: list[tuple[int, ControlState]] = []
        for index, step in enumerate(steps):
            where = f"script {path}: steps[{index}]"
            if not isinstance(step, dict) or set(step) - {"for_s", "axes", "buttons"}:
                raise CommandError(f"{where}: expected an object with for_s, axes, buttons")
            seconds = step.get("for_s")
            if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not (
                    math.isfinite(seconds) and seconds > 0):
                raise CommandError(f"{where}.for_s: must be a positive number of seconds")
            axes, buttons = step.get("axes", {}), step.get("buttons", [])
            if not isinstance(axes, dict) or not isinstance(buttons, list):
                raise CommandError(f"{where}: axes must be an object and buttons a list")
            try:
                state = ControlState(axes, buttons)
            except (TypeError, ValueError) as error:
                raise CommandError(f"{where}: {error}") from None
            self._holds.append((max(1, round(seconds / dt)), state))
        self._index = 0
        self._left = self._holds[0][0]

    def __call__(self, session: Any) -> ControlState | None:
        if self._left == 0:
            self._index += 1
            if self._index >= len(self._holds):
                return None
            self._left = self._holds[self._index][0]
        self._left -= 1
        return self._holds[self._index][1]


def autopilot_operator(session: Any, *, sloppy: bool = False, seed: int = 0) -> Operator:
    """The autopilot driving ``session``'s robot over its assessed region: a skilled operator,
    or with ``sloppy`` a careless one (too far, off perpendicular, wandering, top-down)."""
    from simulator.controls.autopilot import Autopilot, AutopilotParams

    scenario = session.scenario
    try:
        pilot = Autopilot(session.robot, session.env, scenario.assessed_region, scenario.target_thickness_m,
                          pump_m3h=session.settings.pump_m3h,
                          params=AutopilotParams.sloppy(seed) if sloppy else AutopilotParams(seed=seed),
                          model=session.model, dt=session.dt)
    except ValueError as error:
        raise CommandError(f"the autopilot cannot spray this scenario: {error}") from None
    return lambda _session: pilot.poll()


def _make_operator(spec: str, session: Any) -> Operator:
    if spec.startswith("script:"):
        return ScriptOperator(Path(spec[len("script:"):]), session.dt)
    if spec in ("autopilot", "sloppy"):
        return autopilot_operator(session, sloppy=(spec == "sloppy"))
    raise CommandError(f"unknown operator {spec!r}; use autopilot, sloppy or script:FILE")


def path_plot_png(session: Any, path: Path, size: tuple[int, int] = (1400, 640)) -> None:
    """Draw the nozzle path over the tunnel outline: cross-section (x, z) and side (y, z).

    Travel is grey; spraying is coloured from blue (early) to red (late).
    """
    from PIL import Image, ImageDraw

    width, height = size
    image = Image.new("RGB", size, "white")
    draw = ImageDraw.Draw(image)
    rest = session.env.rest_vertices
    every = max(1, len(rest) // 40_000)
    outline = rest[::every]
    points = session.path
    spraying = session.path_spraying
    margin, gap = 40, 40
    panel_w = (width - 2 * margin - gap) // 2
    panel_h = height - 2 * margin - 20
    # the side view shows the stretch of tunnel the nozzle worked in, SIDE_WINDOW_M either side
    y_lo, y_hi = points[:, 1].min() - SIDE_WINDOW_M, points[:, 1].max() + SIDE_WINDOW_M
    for panel, (axis, title) in enumerate(((0, "cross-section, looking at the face (x, z)"),
                                           (1, "side view, face to the right (chainage y, z)"))):
        left = margin + panel * (panel_w + gap)
        top = margin + 20
        shown = outline if axis == 0 else outline[(outline[:, 1] >= y_lo) & (outline[:, 1] <= y_hi)]
        both = np.vstack([shown[:, [axis, 2]], points[:, [axis, 2]]])
        lo, hi = both.min(axis=0), both.max(axis=0)
        scale = min(panel_w / max(hi[0] - lo[0], 1e-6), panel_h / max(hi[1] - lo[1], 1e-6))

        def to_px(xy: np.ndarray, lo=lo, scale=scale, left=left, top=top) -> np.ndarray:
            return np.column_stack([left + (xy[:, 0] - lo[0]) * scale,
                                    top + panel_h - (xy[:, 1] - lo[1]) * scale])

        for x, y in to_px(shown[:, [axis, 2]]):
            draw.point((float(x), float(y)), fill=(205, 205, 205))
        pixels = to_px(points[:, [axis, 2]])
        count = len(pixels)
        for i in range(1, count):
            if spraying[i]:
                t = i / max(count - 1, 1)
                colour = (int(255 * t), 40, int(255 * (1 - t)))
                line_width = 2
            else:
                colour, line_width = (150, 150, 150), 1
            draw.line([tuple(pixels[i - 1]), tuple(pixels[i])], fill=colour, width=line_width)
        draw.text((left, margin - 5), title, fill="black")
    draw.text((margin, height - margin + 5),
              f"nozzle path: {session.time_s:.0f} s; grey = moving, blue -> red = spraying, early -> late",
              fill="black")
    image.save(path)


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
    from simulator.concrete.engine import MAX_THREADS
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
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CommandError(f"cannot create {args.out}: {error.strerror}") from None
    log_path = args.out / "session.soelog"
    try:
        session = Session(scenario, args.seed, environment=environment, log_path=log_path,
                          threads=MAX_THREADS if args.threads is None else args.threads)
    except (ScenarioError, SessionError) as error:
        raise CommandError(f"scenario {args.scenario}: {error}") from None
    operator = _make_operator(args.operator, session)

    limit = min(args.max_time, scenario.time_limit_s or math.inf)
    max_steps = math.ceil(limit / session.dt - 1e-9)
    from tqdm import tqdm

    bar = tqdm(total=round(limit), unit="sim s", desc=scenario.name or "run", file=sys.stderr,
               disable=args.quiet, leave=False)
    with session:
        while not session.ended:
            if session.steps >= max_steps:
                session.stop(f"the run's limit of {args.max_time:g} s was reached")
                break
            controls = operator(session)
            if controls is None:
                session.stop("the script ended")
                break
            session.step(controls)
            if session.steps % 60 == 0:
                bar.update(int(session.time_s) - bar.n)
    bar.close()

    stats = session.snapshot()
    evaluation = session.evaluation
    from simulator.concrete.thickness_map import thickness_map_png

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
