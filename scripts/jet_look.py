"""Frames of the spray jet from the tracking camera, to look at (headless, PNG).

``python scripts/jet_look.py [--pump 10 25] [--size 960x540] [--env drift] [--out DIR]``

For each pump rate (m³/h) a practice session on the environment (a built-in name) lifts the
boom towards the wall, lets it settle, sprays for ``--spray`` seconds and renders the tracking
camera's view with the HUD, as a trainee sees it: ``DIR/jet_<rate>m3h.png``. With ``--pump 0``
the trigger is held with the pump stopped (nothing must show). Each file's path is printed.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator.controls.state import ControlState  # noqa: E402
from simulator.environment import builtin  # noqa: E402
from simulator.render.cameras import CameraRig, ViewInput  # noqa: E402
from simulator.render.gl import headless_context  # noqa: E402
from simulator.render.renderer import Renderer  # noqa: E402
from simulator.render.scene import SessionView  # noqa: E402
from simulator.scenario import validate_scenario  # noqa: E402
from simulator.session import Session  # noqa: E402

PRACTICE = Path(__file__).resolve().parents[1] / "simulator" / "scenarios" / "practice.json"


def jet_frame(env, pump_m3h: float, size: tuple[int, int], spray_s: float, ctx):
    """(h, w, 3) uint8: the tracking view after ``spray_s`` seconds of spraying at ``pump_m3h``."""
    doc = json.loads(PRACTICE.read_text())
    doc.update(environment=env.content_hash, concrete={"pump_m3h": max(pump_m3h, 1.0)})
    session = Session(validate_scenario(doc), environment=env)
    if pump_m3h <= 0.0:
        session.settings = replace(session.settings, pump_m3h=0.0)
    view = SessionView(session)
    for _ in range(90):  # lift the boom towards the wall
        view.observe(session.step(ControlState(axes={"boom_lift": 0.6, "boom_telescope": 0.3})))
    for _ in range(60):  # and let the joints come to rest
        view.observe(session.step(ControlState()))
    rig = CameraRig(mode="tracking")
    rig.aspect = size[0] / size[1]
    rig.settle(view.focus(), 2.0)
    for _ in range(int(spray_s / session.dt)):
        view.observe(session.step(ControlState(buttons={"spray"})))
        rig.update(session.dt, ViewInput(), view.focus())
    renderer = Renderer(ctx, size)
    renderer.set_environment(session.env, session.assessed)
    renderer.render(view.frame(rig.camera, camera_mode=rig.mode))
    image = renderer.image()
    session.close()
    return image


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pump", type=float, nargs="+", default=[10.0, 25.0], help="pump rates, m³/h")
    parser.add_argument("--size", default="960x540")
    parser.add_argument("--env", default="drift", help="a built-in environment")
    parser.add_argument("--spray", type=float, default=1.0, help="seconds of spraying before the frame")
    parser.add_argument("--out", type=Path, default=Path("jet_look"))
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    from PIL import Image

    env = builtin.environment(args.env)
    ctx = headless_context()
    args.out.mkdir(parents=True, exist_ok=True)
    for pump in args.pump:
        path = args.out / f"jet_{pump:g}m3h.png"
        Image.fromarray(jet_frame(env.copy(), pump, (width, height), args.spray, ctx)).save(path)
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
