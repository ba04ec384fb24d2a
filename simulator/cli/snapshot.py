"""``python -m simulator snapshot``: render one frame of a recorded session, headless.

``python -m simulator snapshot --scenario F --log L --at SECONDS --camera MODE --out PNG``
replays the session log up to ``--at`` seconds (headless, deterministic) and renders the view
through EGL with the full pipeline: for tests, thumbnails and report images.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from simulator.cli import CommandError, window_size


def configure(parser: argparse.ArgumentParser) -> None:
    from simulator.render.cameras import MODES
    from simulator.render.stereo import StereoMode

    parser.add_argument("--scenario", type=Path, required=True, help="the scenario the log was recorded on")
    parser.add_argument("--log", type=Path, required=True, help="session log (.soelog)")
    parser.add_argument("--at", type=float, required=True, metavar="SECONDS", help="session time to show")
    parser.add_argument("--camera", default="tracking", choices=MODES)
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--size", type=window_size, default=(1280, 720), help="WIDTHxHEIGHT")
    parser.add_argument("--stereo", default="mono", choices=[m.value for m in StereoMode])
    parser.add_argument("--environment", default=None, metavar="NAME|FILE.npz",
                        help="environment (default: the scenario's built-in)")
    parser.add_argument("--no-overlay", action="store_true", help="hide the thickness overlay")
    parser.add_argument("--no-hud", action="store_true", help="leave the HUD out")


def run(args: argparse.Namespace) -> int:
    from PIL import Image

    from simulator.render.stereo import StereoMode
    from simulator.scenario import ScenarioError, load_scenario
    from simulator.snapshot import SnapshotError, snapshot

    if not args.at >= 0:
        raise CommandError("--at must be a time in seconds, 0 or more")
    try:
        scenario = load_scenario(args.scenario)
    except (OSError, ScenarioError) as error:
        raise CommandError(f"scenario {args.scenario}: {error}") from None
    try:
        image, shown_s = snapshot(scenario, args.log, args.at, camera=args.camera, size=args.size,
                                  stereo=StereoMode(args.stereo), environment=args.environment,
                                  overlay=not args.no_overlay, hud=not args.no_hud)
    except SnapshotError as error:
        raise CommandError(str(error)) from None
    args.out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(args.out)
    print(f"{args.out}: {args.camera} view at {shown_s:.2f} s")
    return 0
