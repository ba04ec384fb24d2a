"""Benchmark: one robot step (motion, link frames, contact check) near the wall of a
1M-vertex tunnel, against pybullet's own closest-point query on the same surface.

The Potenza-class robot is slewed towards the left wall until it is inside the warning
distance, then works there for a while: slew, lift and telescope move back and forth so the
boom and nozzle keep brushing the wall (some motions get blocked, as an operator's would).
Timed per step:

* ``step``    : ``Robot.step`` (joint motion, link frames, contact check, blocking)
* ``contact`` : ``Robot.clearance`` (the contact check alone at the pose reached)
* ``peer``    : pybullet ``getClosestPoints`` between the robot and the tunnel loaded as static
  triangle meshes, one per environment segment (pybullet caps the indices of one mesh shape,
  so the surface has to be split anyway), culled with the same segment bounds. Those meshes
  are baked once: they would go stale as concrete builds, which is why the robot does not use
  them.

Run: ``python bench/robot.py`` (``--spacing`` and ``--length`` size the tunnel, ``--steps`` the
work). The last line is a JSON object with ``step_ms_median`` and ``contact_ms_median``.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from simulator.controls.state import ControlState  # noqa: E402
from simulator.environment.mesh import Environment  # noqa: E402
from simulator.environment.procedural import horseshoe_tunnel  # noqa: E402
from simulator.robot.robot import Robot  # noqa: E402

DT = 1 / 60


def build_tunnel(length: float, spacing: float) -> Environment:
    started = time.perf_counter()
    env = Environment.from_surface(horseshoe_tunnel(length=length, spacing=spacing, seed=1))
    print(f"tunnel: {env.n_vertices:,} vertices, {env.n_faces:,} triangles, {env.n_segments} segments, "
          f"spacing {env.edge_length['median'] * 1000:.1f} mm, built in {time.perf_counter() - started:.1f} s")
    return env


def approach_wall(robot: Robot) -> None:
    """Raise the boom to mid-wall height and slew left until the robot is near the rock."""
    for _ in range(round(3.0 / DT)):
        robot.step(ControlState({"boom_lift": 0.6, "boom2_fold": 0.8}), DT)
    for _ in range(round(20.0 / DT)):
        if robot.step(ControlState({"boom_slew": 1.0}), DT).near_rock:
            return
    raise SystemExit("the boom never came near the wall; check the tunnel size")


def work_controls(i: int) -> ControlState:
    """Back-and-forth work near the wall: slow sweeps of slew, lift and telescope."""
    t = i * DT
    return ControlState({
        "boom_slew": 0.6 * math.sin(2 * math.pi * t / 4.0),
        "boom_lift": 0.5 * math.sin(2 * math.pi * t / 6.0),
        "boom_telescope": 0.4 * math.sin(2 * math.pi * t / 5.0),
        "nozzle_tilt": 0.5 * math.sin(2 * math.pi * t / 3.0),
    })


def pybullet_peer(robot: Robot, env: Environment):
    """Load the tunnel into the robot's pybullet world as one static mesh per segment."""
    import pybullet as p

    client = robot._client  # the bench compares in the same world, with the same robot pose
    bodies = []
    started = time.perf_counter()
    for s in range(env.n_segments):
        faces = env.faces[env.seg_face_ptr[s]:env.seg_face_ptr[s + 1]]
        if not len(faces):
            bodies.append(-1)
            continue
        used, local = np.unique(faces, return_inverse=True)
        shape = p.createCollisionShape(
            p.GEOM_MESH, vertices=env.vertices[used].tolist(), indices=local.ravel().astype(int).tolist(),
            flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=client,
        )
        bodies.append(p.createMultiBody(0, shape, physicsClientId=client))
    print(f"pybullet peer: {len(bodies)} static mesh bodies built in {time.perf_counter() - started:.1f} s")

    def closest(warning: float) -> float:
        robot.sync_pybullet()
        link_pos = robot._link_pos
        lo = link_pos.min(axis=0) - 6.0  # the longest link reaches about 5 m from its frame
        hi = link_pos.max(axis=0) + 6.0
        best = warning
        for s in np.flatnonzero(((env.seg_lo <= hi) & (env.seg_hi >= lo)).all(axis=1)):
            if bodies[s] < 0:
                continue
            for point in p.getClosestPoints(robot._body, bodies[s], warning, physicsClientId=client):
                best = min(best, point[8])
        return best

    return closest


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--length", type=float, default=30.0, help="tunnel length, m (default 30)")
    parser.add_argument("--spacing", type=float, default=0.026, help="vertex spacing, m (default 0.026: ~1M vertices)")
    parser.add_argument("--steps", type=int, default=1200, help="timed steps (default 1200 = 20 s)")
    parser.add_argument("--peer-steps", type=int, default=200, help="steps timed for the pybullet peer")
    args = parser.parse_args()

    env = build_tunnel(args.length, args.spacing)
    robot = Robot("potenza", env, base_pose=(0.0, args.length / 2 - 8.0, 0.0))
    approach_wall(robot)
    robot.step(work_controls(0), DT)  # compile and warm every path before timing

    step_ms, contact_ms, near_flags, blocked, clearances = [], [], [], 0, []
    for i in range(args.steps):
        controls = work_controls(i)
        started = time.perf_counter()
        step = robot.step(controls, DT)
        step_ms.append((time.perf_counter() - started) * 1000)
        started = time.perf_counter()
        robot.clearance()
        contact_ms.append((time.perf_counter() - started) * 1000)
        near_flags.append(step.near_rock)
        blocked += step.collision
        clearances.append(step.min_clearance_m)

    closest = pybullet_peer(robot, env)
    peer_ms, ours_ms, agree = [], [], []
    for i in range(args.steps, args.steps + args.peer_steps):
        robot.step(work_controls(i), DT)
        started = time.perf_counter()
        ours = robot.clearance().min_clearance_m
        ours_ms.append((time.perf_counter() - started) * 1000)
        started = time.perf_counter()
        theirs = closest(robot.spec.warning_m)
        peer_ms.append((time.perf_counter() - started) * 1000)
        if ours < robot.spec.warning_m and theirs < robot.spec.warning_m:
            agree.append(abs(ours - max(theirs, 0.0)))

    result = {
        "vertices": env.n_vertices,
        "segments": env.n_segments,
        "steps": args.steps,
        "step_ms_median": round(statistics.median(step_ms), 4),
        "step_ms_p95": round(float(np.percentile(step_ms, 95)), 4),
        "step_ms_median_near_rock": round(statistics.median(
            [ms for ms, close in zip(step_ms, near_flags, strict=True) if close] or [math.nan]), 4),
        "contact_ms_median": round(statistics.median(contact_ms), 4),
        "contact_ms_p95": round(float(np.percentile(contact_ms, 95)), 4),
        "near_rock_share": round(sum(near_flags) / args.steps, 3),
        "blocked_share": round(blocked / args.steps, 3),
        "clearance_median_m": round(statistics.median(clearances), 4),
        "peer_pybullet_closest_ms_median": round(statistics.median(peer_ms), 4),
        "peer_contact_ms_median": round(statistics.median(ours_ms), 4),
        "peer_over_contact_ratio": round(statistics.median(peer_ms) / statistics.median(ours_ms), 1),
        "peer_clearance_difference_median_m": round(statistics.median(agree), 4) if agree else None,
    }
    print(f"robot step:      median {result['step_ms_median']:.3f} ms (p95 {result['step_ms_p95']:.3f}; "
          f"{result['step_ms_median_near_rock']:.3f} over the steps near the rock), "
          f"near the rock {result['near_rock_share']:.0%} of steps, blocked {result['blocked_share']:.0%}")
    print(f"contact check:   median {result['contact_ms_median']:.3f} ms (p95 {result['contact_ms_p95']:.3f})")
    print(f"pybullet peer:   median {result['peer_pybullet_closest_ms_median']:.3f} ms against "
          f"{result['peer_contact_ms_median']:.3f} ms for the contact check at the same poses "
          f"({result['peer_over_contact_ratio']}x); clearances differ by "
          f"{result['peer_clearance_difference_median_m']} m (median) where both see the rock")
    print(json.dumps(result))
    robot.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
