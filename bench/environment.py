"""Benchmark: ten million laser-scan points to a simulation-ready Environment.

A synthetic scan (simulator.environment.synthetic: range-dependent density, range noise, tripod
holes, a ventilation duct's shadow and points, dust and multipath outliers, survey coordinates)
of a 60 m bolted horseshoe drift with a face is written to a LAZ file as it is drawn. A fresh
process then times the whole path a user runs: read the LAZ in chunks while reconstructing
(axis, unwrap, filter, fill, triangulate), and make the segmented Environment; its peak
resident memory is the peak_mb (also given after each stage). The rebuilt surface is then
measured against the true one, both ways.

Peer, in the same run: the first step of a generic point-cloud pipeline (statistical outlier
removal as in PCL or Open3D), a KD-tree over the points and each point's 8 nearest neighbours
(scipy cKDTree, all cores), on the same points; it alone is printed with its ratio (not run
above PEER_MAX_POINTS points).

Run: ``python bench/environment.py`` (``--help`` for sizes). The machine may be shared: the
load average is printed alongside. The last line is one JSON object: points, seconds, peak_mb,
peak_mb_reconstruct, peak_mb_environment, triangles (and more).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from simulator.environment import procedural, scan, synthetic  # noqa: E402
from simulator.environment.importer import sample_surface  # noqa: E402
from simulator.environment.mesh import Environment  # noqa: E402

# The peer holds every point, a tree over them and each one's neighbours: above this many
# points it would need more memory than the pipeline it is compared with.
PEER_MAX_POINTS = 20_000_000


def pipeline(cloud: Path, spacing: float, out: Path) -> None:
    """The timed part, run in its own process; prints one JSON line of figures."""
    def peak() -> float:
        # VmHWM is this process's own high-water mark; ru_maxrss would carry over the parent's
        # resident size at the fork (Linux keeps it across exec).
        try:
            with open("/proc/self/status") as status:
                for line in status:
                    if line.startswith("VmHWM:"):
                        return int(line.split()[1]) / 1024.0
        except OSError:
            pass
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    stages: dict[str, float] = {"peak_mb_start": peak()}
    start = time.perf_counter()
    surface, report = scan.reconstruct(scan.open_points(cloud), spacing=spacing, name="bench drift")
    stages["reconstruct_s"] = time.perf_counter() - start
    stages["peak_mb_reconstruct"] = peak()
    mark = time.perf_counter()
    env = Environment.from_surface(surface)
    stages["environment_s"] = time.perf_counter() - mark
    stages["peak_mb_environment"] = peak()
    seconds = time.perf_counter() - start
    env.save(out)
    print(json.dumps({
        "seconds": seconds, "peak_mb": peak(), **stages, "vertices": env.n_vertices,
        "triangles": env.n_faces, "spacing_mean_m": env.edge_length["mean"],
        "spacing_max_m": env.edge_length["max"], "report": report.as_dict(),
    }))


def distances(a_vertices: np.ndarray, a_faces: np.ndarray, b_vertices: np.ndarray,
              b_faces: np.ndarray, count: int = 300_000) -> np.ndarray:
    """Distance from points spread over surface A to surface B (sampled 20x denser), metres."""
    from scipy.spatial import cKDTree

    on_a = sample_surface(a_vertices, a_faces, count, seed=1)
    on_b = sample_surface(b_vertices, b_faces, 20 * count, seed=2)
    return cKDTree(on_b).query(on_a, workers=-1)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=10_000_000)
    parser.add_argument("--length", type=float, default=60.0, help="tunnel length, m")
    parser.add_argument("--spacing", type=float, default=0.05, help="output vertex spacing, m")
    parser.add_argument("--pipeline", nargs=3, metavar=("CLOUD", "SPACING", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pipeline:
        pipeline(Path(args.pipeline[0]), float(args.pipeline[1]), Path(args.pipeline[2]))
        return

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    truth = procedural.horseshoe_tunnel(length=args.length, spacing=0.05, bolt_spacing=1.5, seed=7)
    with tempfile.TemporaryDirectory() as folder:
        cloud = Path(folder) / "drift.laz"
        mark = time.perf_counter()
        scanned = synthetic.write_scan(truth, cloud, points=args.points, setup_every=10.0, seed=7)
        print(f"synthetic scan: {args.points:,} points of a {args.length:g} m drift written to "
              f"{cloud.name}, {cloud.stat().st_size / 1e6:.0f} MB, in {time.perf_counter() - mark:.1f} s (not timed)")

        out = Path(folder) / "drift.npz"
        child = subprocess.run([sys.executable, __file__, "--pipeline", str(cloud), str(args.spacing), str(out)],
                               capture_output=True, text=True, check=False)
        if child.returncode != 0:
            sys.exit(f"pipeline failed:\n{child.stderr}")
        figures = json.loads(child.stdout.strip().splitlines()[-1])
        env = Environment.load(out)
        points = scan.load_points(cloud) if args.points <= PEER_MAX_POINTS else None

    print(f"reconstruct     {figures['reconstruct_s']:6.1f} s   (reading the file twice)   "
          f"peak {figures['peak_mb_reconstruct']:,.0f} MB")
    print(f"environment     {figures['environment_s']:6.1f} s   peak {figures['peak_mb_environment']:,.0f} MB")
    print(f"total           {figures['seconds']:6.1f} s   (target < 60 s)   peak {figures['peak_mb']:,.0f} MB "
          f"(of it {figures['peak_mb_start']:,.0f} MB before reading: Python and the libraries)")
    report = figures["report"]
    print(f"surface         {figures['vertices']:,} vertices, {figures['triangles']:,} triangles, "
          f"spacing mean {figures['spacing_mean_m']:.3f} m max {figures['spacing_max_m']:.3f} m")
    print(f"points dropped  {report['points_noise']:,} noise, {report['points_equipment']:,} on equipment; "
          f"holes filled {report['holes']} ({report['holes_area_m2']:.1f} m2); face {report['face']}")

    to_source = np.array(env.meta["to_source"])
    rebuilt = scanned.to_truth(env.rest_vertices @ to_source[:3, :3].T + to_source[:3, 3])
    to_truth = distances(rebuilt, env.faces, truth.vertices, truth.faces)
    covered = np.all(truth.vertices[truth.faces][:, :, 1] > rebuilt[:, 1].min(), axis=1)
    to_surface = distances(truth.vertices, truth.faces[covered], rebuilt, env.faces)
    for label, d in (("surface->truth", to_truth), ("truth->surface", to_surface)):
        print(f"{label:<15} mean {1000 * d.mean():5.1f} mm  p95 {1000 * np.percentile(d, 95):5.1f} mm  "
              f"p99 {1000 * np.percentile(d, 99):5.1f} mm")

    peer = None
    if points is not None:
        from scipy.spatial import cKDTree

        points -= points.mean(axis=0)
        mark = time.perf_counter()
        tree = cKDTree(points)
        tree.query(points, k=9, workers=-1)
        peer = time.perf_counter() - mark
        print(f"peer: KD-tree + 8 nearest neighbours of every point (outlier-removal step alone) "
              f"{peer:.1f} s; ours end to end / peer = {figures['seconds'] / peer:.2f}")
    else:
        print(f"peer: not run above {PEER_MAX_POINTS:,} points (it holds every point and its neighbours)")

    print(json.dumps({
        "points": args.points, "seconds": round(figures["seconds"], 2),
        "peak_mb": round(figures["peak_mb"], 1), "peak_mb_reconstruct": round(figures["peak_mb_reconstruct"], 1),
        "peak_mb_environment": round(figures["peak_mb_environment"], 1), "triangles": figures["triangles"],
        "vertices": figures["vertices"],
        "reconstruct_s": round(figures["reconstruct_s"], 2),
        "environment_s": round(figures["environment_s"], 2),
        "mean_error_mm": round(1000 * float(max(to_truth.mean(), to_surface.mean())), 2),
        "p95_error_mm": round(1000 * float(max(np.percentile(to_truth, 95), np.percentile(to_surface, 95))), 2),
        "peer_knn_s": None if peer is None else round(peer, 2), "load_average": round(os.getloadavg()[0], 2),
    }))


if __name__ == "__main__":
    main()
