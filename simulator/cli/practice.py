"""``python -m simulator practice``: a free spraying session in a window, with a results screen.

``python -m simulator practice [--env NAME|FILE.npz] [--robot NAME] [--device keyboard|gamepad|serial:PORT]
[--mapping FILE]`` opens the station's 3D view (see :mod:`simulator.station.practice` for the keys)
on the free practice scenario, or on ``--scenario FILE``, with the device read through ``--mapping``
(a file ``controls learn`` wrote; default: the shipped mapping). Nothing is sent anywhere; the results (statistics,
thickness map) are written to ``--out DIR`` when given.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from simulator.cli import CommandError, window_size


def configure(parser: argparse.ArgumentParser) -> None:
    from simulator.render.cameras import MODES
    from simulator.render.stereo import StereoMode

    parser.add_argument("--env", default=None, metavar="NAME|FILE.npz",
                        help="built-in environment name or environment file (default: the scenario's)")
    parser.add_argument("--robot", default=None, help="robot model (default: the scenario's)")
    parser.add_argument("--device", default="keyboard", help="keyboard, gamepad or serial:PORT")
    parser.add_argument("--mapping", type=Path, default=None, metavar="FILE",
                        help="the device's mapping file, e.g. one `controls learn` wrote (default: the shipped one)")
    parser.add_argument("--scenario", default="practice",
                        help="scenario file, or the name of a shipped one (default: practice)")
    parser.add_argument("--size", type=window_size, default=(1280, 720), help="window size, WIDTHxHEIGHT")
    parser.add_argument("--stereo", default="mono", choices=[m.value for m in StereoMode])
    parser.add_argument("--eye-separation-mm", type=float, default=None, help="stereo eye separation")
    parser.add_argument("--focal-m", type=float, default=None, help="stereo focal (screen) distance")
    parser.add_argument("--camera", default="tracking", choices=MODES, help="starting camera mode")
    parser.add_argument("--no-overlay", action="store_true", help="start without the thickness overlay")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="end the session after this much simulated time")
    parser.add_argument("--results-seconds", type=float, default=None, metavar="S",
                        help="close the results screen by itself after S seconds")
    parser.add_argument("--press", action="append", default=[], metavar="KEY@START:END",
                        help="scripted key hold in session seconds (repeatable), e.g. space@1:5")
    parser.add_argument("--out", type=Path, default=None, help="folder for results.json and the map")
    parser.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    from simulator.controls.mapping import MappingError, mapping_for_device
    from simulator.render.scene import load_environment
    from simulator.render.stereo import StereoMode
    from simulator.scenario import ScenarioError, load_scenario
    from simulator.session import Session, SessionError
    from simulator.station.practice import KeyPress, PracticeApp, PracticeError, PracticeOptions

    try:
        scenario = load_scenario(args.scenario)
    except (OSError, ScenarioError) as error:
        raise CommandError(f"scenario {args.scenario}: {error}") from None
    if args.robot is not None:
        scenario = replace(scenario, robot=args.robot)
    try:
        presses = tuple(KeyPress.parse(text) for text in args.press)
        environment = load_environment(args.env or scenario.environment)
    except ValueError as error:
        raise CommandError(str(error)) from None
    if args.duration is not None and not args.duration > 0:
        raise CommandError("--duration must be a positive number of seconds")
    try:
        mapping = mapping_for_device(args.mapping, args.device) if args.mapping is not None else None
    except MappingError as error:
        raise CommandError(f"--mapping: {error}") from None
    for name, value in (("--eye-separation-mm", args.eye_separation_mm), ("--focal-m", args.focal_m)):
        if value is not None and not value > 0:
            raise CommandError(f"{name} must be positive")

    def make_session() -> Session:
        return Session(scenario, args.seed, environment=environment)

    try:
        make_session().close()  # a bad robot name or region fails here, before any window opens
        options = PracticeOptions(
            size=args.size, stereo=StereoMode(args.stereo), camera=args.camera,
            duration_s=args.duration, results_s=args.results_seconds, presses=presses,
            out_dir=args.out, seed=args.seed, overlay=not args.no_overlay,
            eye_separation_m=None if args.eye_separation_mm is None else args.eye_separation_mm / 1000,
            focal_m=args.focal_m, mapping=mapping)
        app = PracticeApp(make_session, args.device, options)
        status = app.run()
    except (ScenarioError, SessionError, PracticeError) as error:
        raise CommandError(str(error)) from None
    if app.results is not None:
        stats = app.results["stats"]
        print(f"practice ended after {stats.get('time_s', 0.0):.1f} s: "
              f"{stats.get('sprayed_m3', 0.0):.3f} m³ sprayed, {app.options.frames} frames; "
              f"results in {Path(app.results['thickness_map']).parent}")
    return status
