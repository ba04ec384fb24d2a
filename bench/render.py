"""Frame time of the station's renderer on the default tunnel, against a bare forward pass.

``python bench/render.py [--frames N] [--size WxH]``

A practice session on the built-in ``drift`` (the default tunnel, about 750,000 vertices) has
the boom raised and sprays, so concrete changes segments every step. Each measured frame first
runs one simulation step (not timed), then renders, in turn and in the same process:

* the **full pipeline**: shadows, the geometry pass, SSAO, shadow visibility and edge marks at
  a quarter size, the lights at half size, the shading pass (material times the light, tone
  mapping), particles, the path thread, FXAA near the edges and the HUD, from the tracking
  camera;
* a **bare forward pass**: the same culled, same-LOD surface geometry in one pass with one
  head light, no textures, shadows or post-processing.

Both wait for the GPU (``ctx.finish()``). The boom is held still while spraying (the boom
lights' shadow maps are then refreshed for the growing concrete every few frames); a second
run moves the boom every step, so a shadow map is redrawn every frame (the two lamps' maps
take turns). The last line is a
JSON object: full_ms_median, bare_ms_median, ratio, triangles_drawn, renderer, and the extra
figures (moving boom; pass times of three still-boom frames, each pass timed from a drained GL
queue to a drained one).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator.controls.state import ControlState  # noqa: E402
from simulator.environment import builtin  # noqa: E402
from simulator.render.cameras import CameraRig  # noqa: E402
from simulator.render.gl import headless_context  # noqa: E402
from simulator.render.renderer import Renderer  # noqa: E402
from simulator.render.scene import SessionView  # noqa: E402
from simulator.scenario import load_scenario  # noqa: E402
from simulator.session import Session  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / "simulator" / "scenarios" / "practice.json"


def measure(session, view, renderer, rig, ctx, frames: int, controls: ControlState):
    """Interleaved (full ms, bare ms, triangles) per frame with ``controls`` applied each step."""
    full, bare, triangles = [], [], []
    for _ in range(frames):
        view.observe(session.step(controls))
        camera = rig.update(session.dt, _still(), view.focus())
        frame = view.frame(camera, camera_mode=rig.mode)
        ctx.finish()
        start = time.perf_counter()
        stats = renderer.render(frame)
        ctx.finish()
        full.append((time.perf_counter() - start) * 1000)
        triangles.append(stats.triangles)
        start = time.perf_counter()
        renderer.render_bare(camera)
        ctx.finish()
        bare.append((time.perf_counter() - start) * 1000)
    return full, bare, triangles


def _still():
    from simulator.render.cameras import ViewInput

    return ViewInput()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--size", default="1280x720")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))

    t0 = time.perf_counter()
    env = builtin.environment("drift")
    print(f"environment drift: {env.n_vertices:,} vertices, {env.n_faces:,} triangles, "
          f"{env.n_segments} segments ({time.perf_counter() - t0:.1f} s to load)")
    session = Session(load_scenario(SCENARIO), environment=env)
    view = SessionView(session)
    raise_boom = ControlState(axes={"boom_lift": 0.6, "boom_telescope": 0.3})
    for _ in range(90):  # lift the boom towards the wall before spraying
        view.observe(session.step(raise_boom))
    for _ in range(60):  # and let the joints come to rest
        view.observe(session.step(ControlState()))
    ctx = headless_context()
    renderer = Renderer(ctx, (width, height))
    renderer.set_environment(session.env, session.assessed)
    rig = CameraRig(mode="tracking")
    rig.aspect = width / height
    rig.settle(view.focus(), 2.0)
    spray = ControlState(buttons={"spray"})
    measure(session, view, renderer, rig, ctx, 3, spray)  # warm-up: shaders, uploads, caches

    full, bare, triangles = measure(session, view, renderer, rig, ctx, args.frames, spray)
    # the pass times come from three more still-boom frames, the view the ratio was measured on
    renderer.profile = True
    passes: dict[str, list[float]] = {}
    for _ in range(3):
        view.observe(session.step(spray))
        stats = renderer.render(view.frame(rig.update(session.dt, _still(), view.focus()),
                                           camera_mode=rig.mode))
        for name, ms in stats.pass_ms.items():
            passes.setdefault(name, []).append(ms)
    renderer.profile = False
    moving = ControlState(axes={"boom_slew": 0.3}, buttons={"spray"})
    full_moving, bare_moving, _ = measure(session, view, renderer, rig, ctx, max(4, args.frames // 2), moving)
    session.close()

    full_ms, bare_ms = statistics.median(full), statistics.median(bare)
    print(f"{width}x{height}, {args.frames} frames each, interleaved, boom still, spraying")
    print(f"  full pipeline   median {full_ms:8.1f} ms   (min {min(full):.1f}, max {max(full):.1f})")
    print(f"  bare forward    median {bare_ms:8.1f} ms   (min {min(bare):.1f}, max {max(bare):.1f})")
    print(f"  ratio           {full_ms / bare_ms:8.2f}")
    moving_ratio = statistics.median(full_moving) / statistics.median(bare_moving)
    print(f"  boom moving: full {statistics.median(full_moving):.1f} ms, bare "
          f"{statistics.median(bare_moving):.1f} ms, ratio {moving_ratio:.2f} (a shadow map every frame)")
    pass_ms = {name: round(statistics.median(values), 1) for name, values in passes.items()}
    print("  pass times (ms, GL drained around each pass):", ", ".join(f"{k} {v}" for k, v in pass_ms.items()))
    print(json.dumps({
        "full_ms_median": round(full_ms, 2),
        "bare_ms_median": round(bare_ms, 2),
        "ratio": round(full_ms / bare_ms, 3),
        "triangles_drawn": int(statistics.median(triangles)),
        "renderer": ctx.info["GL_RENDERER"],
        "size": f"{width}x{height}",
        "frames": args.frames,
        "full_moving_boom_ms_median": round(statistics.median(full_moving), 2),
        "ratio_moving_boom": round(moving_ratio, 3),
        "pass_ms": pass_ms,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
