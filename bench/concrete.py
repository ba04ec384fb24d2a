"""Benchmark of the concrete engine on a million-vertex tunnel, against Embree.

A procedural horseshoe tunnel of at least 1,000,000 vertices; a 1024-ray jet about 1.5 m from
the left wall, sweeping back and forth and rising while it sprays. Two engines spray the same
pass side by side, one on one thread and one on two (``ConcreteEngine(threads=...)``), each on
its own copy of the tunnel, their steps alternating so that other work on the machine slows
both alike; every step (jet, cast, deposition with adhesion and sag, normals and bounds, the
bookkeeping) is timed, and the two layers must come out bit-identical. At evenly spread steps
Embree (through embreex) takes the deformed mesh (a full scene rebuild: it has no cheaper way
to accept moved vertices) and casts the same rays; our caster and Embree are timed on those
rays the same way (five calls from Python, median) and their hits
compared: that ratio is ``cast_ratio_vs_embree``. Prints its figures, then one JSON object as
the last line.

Run: ``python bench/concrete.py`` (``--help`` for sizes; ``--vertices 10000000`` makes the
tunnel as long as ten million vertices need). The machine may be shared: figures are medians,
and the load average is printed alongside.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from simulator.concrete.engine import MAX_THREADS, ConcreteEngine  # noqa: E402
from simulator.concrete.model import SpraySettings  # noqa: E402
from simulator.environment import procedural  # noqa: E402
from simulator.environment.mesh import Environment  # noqa: E402


def nozzle_path(step: int, dt: float, wall_x: float) -> tuple[np.ndarray, np.ndarray]:
    """A skilled-looking pass: 1.5 m off the wall, sweeping ±0.6 m along it, rising 0.2 m/s."""
    t = step * dt
    y = 14.0 + 0.6 * math.sin(2.0 * math.pi * t / 3.0)
    z = 1.2 + 0.2 * t
    nozzle = np.array([wall_x + 1.5, y, z])
    jet = np.array([-1.0, 0.05 * math.cos(2.0 * math.pi * t / 3.0), -0.05])
    return nozzle, jet / np.linalg.norm(jet)


def embree_scene(vertices: np.ndarray, faces: np.ndarray):
    """Build an Embree scene of the mesh and force its commit (one ray)."""
    from embreex import mesh_construction, rtcore_scene

    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, vertices.astype(np.float32), faces)
    scene.run(np.zeros((1, 3), dtype=np.float32), np.array([[1.0, 0.0, 0.0]], dtype=np.float32))
    return scene


def ray_directions(axis: np.ndarray, ray_uv: np.ndarray) -> np.ndarray:
    from simulator.concrete.jet import orthonormal_basis

    e1, e2, axis = orthonormal_basis(axis)
    dirs = axis + ray_uv[:, :1] * e1 + ray_uv[:, 1:] * e2
    return dirs / np.linalg.norm(dirs, axis=1)[:, None]


def length_for(vertices: int, spacing: float) -> float:
    """Tunnel length, m (a multiple of 0.5, at least 28), whose tunnel has at least ``vertices``.

    A tunnel's vertex count is close to linear in its length at a given spacing (rings of the
    same profile plus one face); two short tunnels give the line, and half a metre more makes
    up for what the line misses.
    """
    short = procedural.horseshoe_tunnel(length=4.0, spacing=spacing, seed=3).vertices.shape[0]
    longer = procedural.horseshoe_tunnel(length=8.0, spacing=spacing, seed=3).vertices.shape[0]
    per_metre = (longer - short) / 4.0
    return max(28.0, math.ceil(2.0 * (4.0 + (vertices - short) / per_metre)) / 2.0 + 0.5)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacing", type=float, default=0.025, help="vertex spacing, m")
    parser.add_argument("--length", type=float, default=28.0, help="tunnel length, m")
    parser.add_argument("--vertices", type=int, default=None,
                        help="at least this many vertices instead: the tunnel at --spacing made as long as needed")
    parser.add_argument("--steps", type=int, default=300, help="timed spray steps (>= 200)")
    parser.add_argument("--rays", type=int, default=1024)
    parser.add_argument("--samples", type=int, default=8, help="steps compared against Embree")
    args = parser.parse_args()
    dt = 1.0 / 60.0
    settings = SpraySettings()

    if args.vertices is not None:
        args.length = length_for(args.vertices, args.spacing)
    started = time.perf_counter()
    surface = procedural.horseshoe_tunnel(length=args.length, spacing=args.spacing, seed=3)
    built = time.perf_counter()
    env = Environment.from_surface(surface)
    ready = time.perf_counter()
    print(f"tunnel: {args.length:g} m, {env.n_vertices:,} vertices, {env.n_faces:,} triangles, "
          f"{env.n_segments} segments, {env.n_clusters:,} clusters; built in {built - started:.1f} s, environment in {ready - built:.1f} s")
    left = env.region_mask("left_wall") & (np.abs(env.rest_vertices[:, 1] - 14.0) < 1.0)
    wall_x = float(np.median(env.rest_vertices[left, 0]))
    target = 0.05

    threads = min(2, MAX_THREADS)
    warm = ConcreteEngine(env.copy(), rays=args.rays, seed=1)
    warm_threaded = ConcreteEngine(env.copy(), rays=args.rays, seed=1, threads=threads)
    for step in range(5):
        for engine in (warm, warm_threaded):
            engine.step(*nozzle_path(step, dt, wall_x), settings, dt, True, target)
            engine.cast(*engine.last_jet)

    threaded_env = env.copy()
    engine = ConcreteEngine(env, rays=args.rays, seed=0)
    threaded = ConcreteEngine(threaded_env, rays=args.rays, seed=0, threads=threads)
    sample_every = max(1, args.steps // args.samples)
    step_ms: dict[int, list[float]] = {1: [], threads: []}
    ours_ms: list[float] = []
    embree_ms: list[float] = []
    update_ms: list[float] = []
    agree = 0
    compared = 0
    first_version = env.seg_version.copy()
    for step in range(args.steps):
        nozzle, jet = nozzle_path(step, dt, wall_x)
        for sprayer in ((engine, threaded) if step % 2 else (threaded, engine)):
            begin = time.perf_counter()
            sprayer.step(nozzle, jet, settings, dt, True, target)
            step_ms[sprayer.threads].append((time.perf_counter() - begin) * 1e3)
        if step % sample_every != sample_every // 2:
            continue
        origin, axis, tan_half, ray_uv, reach = engine.last_jet
        for _ in range(5):
            begin = time.perf_counter()
            tri, t, _, _, side = engine.cast(origin, axis, tan_half, ray_uv, reach)
            ours_ms.append((time.perf_counter() - begin) * 1e3)
        begin = time.perf_counter()
        scene = embree_scene(env.vertices, env.faces)
        update_ms.append((time.perf_counter() - begin) * 1e3)
        origins = np.repeat(origin[None].astype(np.float32), len(ray_uv), axis=0)
        dirs = ray_directions(axis, ray_uv).astype(np.float32)
        reach_array = np.full(len(dirs), reach, dtype=np.float32)
        for _ in range(5):
            begin = time.perf_counter()
            result = scene.run(origins, dirs, dists=reach_array, output=1)
            embree_ms.append((time.perf_counter() - begin) * 1e3)
        prim = result["primID"]
        same = (prim == tri) | ((prim >= 0) & (tri >= 0) & (np.abs(result["tfar"] - t) < 1e-4))
        same |= (prim < 0) & (tri < 0)
        agree += int(same.sum())
        compared += len(same)

    def median(values: list[float]) -> float:
        return float(statistics.median(values))

    cast = median(ours_ms)
    embree_cast = median(embree_ms)
    totals = engine.totals
    changed = int((env.seg_version != first_version).sum())
    identical = bool(np.array_equal(env.thickness, threaded_env.thickness) and totals == threaded.totals)
    step_1, step_n = median(step_ms[1]), median(step_ms[threads])
    report = {
        "vertices": env.n_vertices,
        "faces": env.n_faces,
        "length_m": args.length,
        "rays": args.rays,
        "threads": [1, threads],
        "steps": args.steps,
        "step_ms_median": step_1,
        "step_ms_p90": float(np.percentile(step_ms[1], 90)),
        "step_ms_median_2_threads": step_n,
        "step_ms_p90_2_threads": float(np.percentile(step_ms[threads], 90)),
        "step_speedup_2_threads": step_1 / step_n,
        "threads_bit_identical": identical,
        "threaded_steps": threaded.threaded_steps,
        "cast_kernel_ms_median": cast,
        "cast_mrays_per_s": args.rays / cast / 1e3,
        "embree_cast_ms_median": embree_cast,
        "embree_update_ms": median(update_ms),
        "cast_ratio_vs_embree": cast / embree_cast,
        "step_vs_embree_update": step_1 / median(update_ms),
        "hit_agreement": agree / compared,
        "segments_changed": changed,
        "sprayed_m3": totals.sprayed_m3,
        "adhesion_ratio": totals.adhered_m3 / totals.sprayed_m3,
        "load_average": os.getloadavg()[0],
    }
    print(f"step   median {step_1:.3f} ms (p90 {report['step_ms_p90']:.3f}) on one thread, {step_n:.3f} ms "
          f"(p90 {report['step_ms_p90_2_threads']:.3f}) on {threads}: x{report['step_speedup_2_threads']:.2f}, "
          f"{'bit-identical' if identical else 'NOT IDENTICAL'}; {args.steps} steps each, "
          f"{threaded.threaded_steps} of them on threads (the rest fell back to one)")
    print(f"same rays, same mesh: embree {embree_cast:.3f} ms, ours {cast:.3f} ms on one thread "
          f"({report['cast_mrays_per_s']:.1f} Mrays/s; ratio {report['cast_ratio_vs_embree']:.2f}); "
          f"embree takes the deformed mesh in "
          f"{report['embree_update_ms']:.0f} ms")
    print(f"hits agree on {100 * report['hit_agreement']:.3f} % of {compared} rays; "
          f"{changed} segments changed; adhesion {report['adhesion_ratio']:.3f}; load average "
          f"{report['load_average']:.2f} (other work on the machine inflates every figure)")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
