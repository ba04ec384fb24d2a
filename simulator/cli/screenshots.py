"""``python -m simulator screenshots``: the documentation's screenshots of the station, headless.

``python -m simulator screenshots [--out docs/images] [--size 960x540] [--seconds 30]`` runs a
short autopilot session of free practice in the built-in ``drift`` and writes each camera
mode, practice with the thickness overlay and its legend, and the results screen as PNGs
(:mod:`simulator.station.screenshots`), for ``docs/render.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from simulator.cli import CommandError, window_size


def configure(parser: argparse.ArgumentParser) -> None:
    from simulator.station.screenshots import DEFAULT_SCENARIO, DEFAULT_SECONDS

    parser.add_argument("--out", type=Path, default=Path("docs/images"),
                        help="folder to write the PNGs into (default docs/images)")
    parser.add_argument("--size", type=window_size, default=(960, 540), help="WIDTHxHEIGHT (default 960x540)")
    parser.add_argument("--seconds", type=float, default=DEFAULT_SECONDS,
                        help=f"session time the autopilot works first (default {DEFAULT_SECONDS:g})")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO,
                        help=f"scenario JSON file or shipped name (default {DEFAULT_SCENARIO})")


def run(args: argparse.Namespace) -> int:
    from simulator.operators import OperatorError
    from simulator.render.gl import RenderError
    from simulator.scenario import ScenarioError
    from simulator.session import SessionError
    from simulator.station.screenshots import take_screenshots

    if not args.seconds > 0:
        raise CommandError("--seconds must be a positive number of seconds")
    try:
        paths = take_screenshots(args.out, size=args.size, scenario=args.scenario, seconds=args.seconds)
    except (ScenarioError, SessionError, OperatorError, RenderError) as error:
        raise CommandError(str(error)) from None
    except OSError as error:
        raise CommandError(f"cannot write to {args.out}: {error.strerror or error}") from None
    for path in paths:
        print(path)
    return 0
