"""Cost of the cameras' view checks, per frame, while the boom moves.

``python bench/cameras.py [--spacing M] [--frames N]``

A session on the built-in ``drift`` (at ``--spacing``, default 0.1 m) lifts the boom and slews
it to one wall and the other while spraying. Each frame the tracking camera and the fixed
camera (operator's stand) are updated from the session's :class:`~simulator.render.cameras.Focus`;
the peer is the same rig with the view checks left out (a Focus without ``sight`` and
``robot``: clearance only). Timed: building the Focus, and the rig's update. The last line is
a JSON object: per mode the median and 95th-percentile update time, checked and unchecked,
ms, and the median Focus time, ms.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator.controls.state import ControlState  # noqa: E402
from simulator.environment import builtin  # noqa: E402
from simulator.render.cameras import CameraRig, ViewInput  # noqa: E402
from simulator.render.scene import SessionView  # noqa: E402
from simulator.scenario import validate_scenario  # noqa: E402
from simulator.session import Session  # noqa: E402


def _axes(frame: int) -> dict[str, float]:
    if frame < 60:
        return {"boom_lift": 0.5}
    return {"boom_slew": 0.8 if (frame // 100) % 2 == 0 else -0.8}


def run(env, mode: str, frames: int) -> dict[str, float]:
    session = Session(validate_scenario({"environment": env.content_hash}), environment=env)
    try:
        view = SessionView(session)
        checked, unchecked = CameraRig(mode=mode), CameraRig(mode=mode)
        focus = view.focus()
        checked.settle(focus, 1.0)
        unchecked.settle(replace(focus, sight=None, robot=None), 1.0)
        focus_ms, checked_ms, unchecked_ms = [], [], []
        for frame in range(frames):
            view.observe(session.step(ControlState(axes=_axes(frame), buttons={"spray"})))
            t0 = time.perf_counter()
            focus = view.focus()
            t1 = time.perf_counter()
            checked.update(session.dt, ViewInput(), focus)
            t2 = time.perf_counter()
            unchecked.update(session.dt, ViewInput(), replace(focus, sight=None, robot=None))
            t3 = time.perf_counter()
            focus_ms.append((t1 - t0) * 1e3)
            checked_ms.append((t2 - t1) * 1e3)
            unchecked_ms.append((t3 - t2) * 1e3)
    finally:
        session.close()
    return {"focus_ms_median": statistics.median(focus_ms),
            "update_ms_median": statistics.median(checked_ms),
            "update_ms_p95": float(np.percentile(checked_ms, 95)),
            "unchecked_ms_median": statistics.median(unchecked_ms),
            "unchecked_ms_p95": float(np.percentile(unchecked_ms, 95))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacing", type=float, default=0.1)
    parser.add_argument("--frames", type=int, default=400)
    args = parser.parse_args()
    env = builtin.environment("drift", spacing=args.spacing)
    print(f"drift at {args.spacing} m spacing: {env.n_vertices} vertices; load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    out = {"spacing_m": args.spacing, "vertices": int(env.n_vertices), "frames": args.frames}
    for mode in ("tracking", "fixed"):
        figures = run(env, mode, args.frames)
        print(f"{mode:9s} update {figures['update_ms_median']:.2f} ms median, "
              f"{figures['update_ms_p95']:.2f} ms p95 (unchecked peer {figures['unchecked_ms_median']:.2f} / "
              f"{figures['unchecked_ms_p95']:.2f} ms); focus {figures['focus_ms_median']:.2f} ms")
        out[mode] = {k: round(v, 3) for k, v in figures.items()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
