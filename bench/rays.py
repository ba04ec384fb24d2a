"""Rays per step against replay speed and the statistics: the bench's ten-minute session at several ray counts.

Runs the session of ``bench/replay.py`` (the ``practice`` scenario on the default ``drift``
tunnel, 600 s of autopilot spraying both walls near the face, one engine thread) once for each
ray count in ``--rays``, replays each log ``--repeat`` times on one thread (the median run is
reported) and checks that every replay is bit-identical to its live run. The most rays given
is the reference: for every other count the bench prints

* the replay's real-time factor, against the reference's in the same sitting;
* every metric of :mod:`simulator.metrics` over the whole session, as the largest relative
  difference from the reference (the metric named), and the thickness metrics one by one;
* the thickness left on the surface, vertex by vertex: the root mean square and the 99th
  percentile of the difference from the reference over every vertex either run sprayed, in mm,
  and that RMS as a share of the reference's mean thickness there;
* whether the nozzle took the same path as in the reference run, step for step (when it did,
  the differences above are the jet's sampling alone).

The last line printed is a JSON object: ``rays``, ``replay_wall_seconds``,
``realtime_factor``, ``max_metric_rel_diff``, ``thickness_rms_diff_mm``,
``thickness_rms_diff_share`` and ``same_path`` (one entry per ray count, in ``--rays`` order;
the reference's differences are 0), and ``reference_rays``.

    python bench/rays.py [--rays 256 512 1024 2048] [--seconds 600] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.replay import bench_scenario, timed_replay  # noqa: E402
from simulator import (
    metrics,  # noqa: E402
    operators,  # noqa: E402
)
from simulator.replay import compare_stats  # noqa: E402
from simulator.session import Session  # noqa: E402

# The thickness metrics printed one by one: what a thickness map and a certificate show.
THICKNESS = (metrics.THICKNESS_MEAN_MM, metrics.THICKNESS_P10_MM, metrics.THICKNESS_CV,
             metrics.COVERAGE_RATIO, metrics.OVERTHICK_RATIO)
MM_PER_M = 1000.0


def _run(scenario, seed: int, rays: int, folder: Path, repeat: int) -> dict:
    """The live session at ``rays`` and its replays; what the comparison needs."""
    log_path = folder / f"rays-{rays}.soelog"
    session = Session(scenario, seed, log_path=log_path, threads=1, rays=rays)
    operator = operators.create("autopilot")
    operator.reset(session)
    with session:
        while not session.ended:
            session.step(operator.controls(session))
    live = session.snapshot()
    replays = sorted((timed_replay(log_path, 1) for _ in range(repeat)), key=lambda replay: replay["wall"])
    identical = all(not compare_stats(live, replay["stats"], rtol=0.0, atol=0.0) for replay in replays)
    return {"rays": rays, "stats": live, "thickness": session.env.thickness.copy(), "path": session.path.copy(),
            "sim_seconds": session.time_s, "wall": replays[repeat // 2]["wall"], "identical": identical}


def _relative(value: float, reference: float) -> float:
    if value == reference:
        return 0.0
    if not (math.isfinite(value) and math.isfinite(reference)):
        return math.inf
    return abs(value - reference) / max(abs(reference), 1e-12)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rays", type=int, nargs="+", default=[256, 512, 1024, 2048],
                        help="ray counts to compare; the largest is the reference")
    parser.add_argument("--seconds", type=float, default=600.0, help="simulated session length, s")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3, help="replays of each count; the median is reported")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    if len(set(args.rays)) != len(args.rays) or min(args.rays) < 1:
        parser.error("--rays must be distinct positive counts")

    scenario = bench_scenario(seconds=args.seconds)
    with tempfile.TemporaryDirectory() as folder:
        runs = {rays: _run(scenario, args.seed, rays, Path(folder), args.repeat) for rays in args.rays}

    reference = runs[max(args.rays)]
    names = [metric.name for metric in metrics.METRICS if metric.name in reference["stats"]]
    print(f"reference: {reference['rays']} rays a step; {len(names)} metrics compared; "
          f"{args.repeat} replays of each count on one thread (median)")
    result: dict[str, list] = {key: [] for key in ("rays", "replay_wall_seconds", "realtime_factor",
                                                  "max_metric_rel_diff", "thickness_rms_diff_mm",
                                                  "thickness_rms_diff_share", "same_path")}
    for rays in args.rays:
        run = runs[rays]
        diffs = {name: _relative(run["stats"][name], reference["stats"][name]) for name in names}
        worst = max(diffs, key=diffs.get)
        sprayed = (run["thickness"] > 0.0) | (reference["thickness"] > 0.0)
        delta_mm = (run["thickness"][sprayed] - reference["thickness"][sprayed]) * MM_PER_M
        rms_mm = float(np.sqrt(np.mean(delta_mm ** 2))) if delta_mm.size else 0.0
        p99_mm = float(np.percentile(np.abs(delta_mm), 99)) if delta_mm.size else 0.0
        mean_mm = float(reference["thickness"][sprayed].mean() * MM_PER_M) if delta_mm.size else 0.0
        share = rms_mm / mean_mm if mean_mm > 0 else 0.0
        same_path = bool(np.array_equal(run["path"], reference["path"]))
        factor = run["sim_seconds"] / run["wall"]
        print(f"{rays:5d} rays: replay {run['wall']:.2f} s, {factor:.1f}x real time "
              f"({reference['wall'] / run['wall']:.2f}x the reference's speed), "
              f"{'bit-identical' if run['identical'] else 'NOT IDENTICAL'} to its live run; "
              f"largest metric difference {diffs[worst]:.2e} ({worst}); "
              + ", ".join(f"{metric.name} {run['stats'][metric.name]:.4g}" for metric in THICKNESS)
              + f"; thickness vertex by vertex: RMS {rms_mm:.2f} mm ({share:.1%} of the mean {mean_mm:.1f} mm), "
              f"99th percentile {p99_mm:.2f} mm over {int(sprayed.sum()):,} vertices; "
              f"path {'the same' if same_path else 'different'}")
        result["rays"].append(rays)
        result["replay_wall_seconds"].append(round(run["wall"], 3))
        result["realtime_factor"].append(round(factor, 2))
        result["max_metric_rel_diff"].append(diffs[worst])
        result["thickness_rms_diff_mm"].append(round(rms_mm, 4))
        result["thickness_rms_diff_share"].append(round(share, 5))
        result["same_path"].append(same_path)
    result["reference_rays"] = reference["rays"]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
