"""The operators' spraying: waste and its split, coverage, evenness and time, per tunnel.

Runs each operator (the skilled ``autopilot`` and the ``sloppy`` one) on a job-sized stretch
of wall in each tunnel: the built-ins ``drift``, ``curved`` and ``cavern`` (as built for the
stations, full resolution) and a procedural two-lane road tunnel of 16 m span (``span16``),
wet mix at 20 m³/h to a 50 mm target, until the operator finishes (or ``--seconds`` of
simulated time). For each run it prints the waste ratio and its split (overspray, rebound,
fall-out, each a share of the concrete sprayed), the coverage, the layer's evenness over the
assessed region (thickness CV, and p10 / mean / p90 against the target, area-weighted), the
simulated and wall time, and how the run ended; the skilled figures beside the published
anchors (a skilled operator wastes about 18 %, a novice 39 % = 20 overspray + 16 rebound +
3 fall-out, Edvirt's measurements; see docs/concrete.md). The last line is a JSON object with
every run's figures under ``runs`` and ``skilled_max_waste`` / ``sloppy_waste_range``.

    python bench/operators.py [--tunnels drift,curved,cavern,span16] [--operators autopilot,sloppy]
                              [--seconds 1800] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator import metrics, operators  # noqa: E402
from simulator.scenario import validate_scenario  # noqa: E402
from simulator.session import Session  # noqa: E402

TARGET_MM = 50
SKILLED_ANCHOR = 0.18  # Edvirt: a skilled operator's waste
NOVICE_ANCHOR = {"waste": 0.39, "overspray": 0.20, "rebound": 0.16, "fallout": 0.03}

# tunnel -> (how to make it, the stretch of wall sprayed: six metres of the left wall (four in
# the cavern, which is 15 m long), a section of lining sprayed from two set-ups of the carrier,
# far enough from the near end for the carrier to stand back from it inside the tunnel)
TUNNELS = {
    "drift": ("builtin:drift", "left_wall&chainage:13.5-19.5"),
    "curved": ("builtin:curved", "left_wall&chainage:16-22"),
    "cavern": ("builtin:cavern", "left_wall&chainage:10.5-14.5"),
    "span16": ("horseshoe:16x10", "left_wall&chainage:16-22"),
}


def environment(source: str):
    from simulator.environment import builtin
    from simulator.environment.mesh import Environment
    from simulator.environment.procedural import horseshoe_tunnel

    kind, _, name = source.partition(":")
    if kind == "builtin":
        return builtin.environment(name)
    width, height = (float(v) for v in name.split("x"))
    return Environment.from_surface(horseshoe_tunnel(width=width, height=height, length=28.0, spacing=0.08,
                                                     seed=4, face=True))


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cumulative, q * cumulative[-1])])


def run(env, region: str, operator: str, seconds: float, seed: int) -> dict:
    scenario = validate_scenario({
        "environment": env.content_hash, "robot": "potenza",
        "concrete": {"mix": "wet", "pump_m3h": 20, "accelerator_pct": 5, "air_pressure_bar": 6},
        "target_thickness_mm": TARGET_MM, "assessed_region": region, "time_limit_s": seconds,
        "requirements": [{"metric": metrics.COVERAGE_RATIO.name, "op": ">=", "value": 0.9}],
    })
    session = Session(scenario, seed=seed, environment=env)
    pilot = operators.create(operator, seed=seed)
    started = time.perf_counter()
    evaluation = operators.drive(session, pilot)
    wall = time.perf_counter() - started
    stats = session.stats()
    sprayed = stats[metrics.SPRAYED_M3.name]
    sprayed_env = session.env
    mask = sprayed_env.region_mask(region)
    thickness = sprayed_env.thickness[mask] * 1000.0
    area = sprayed_env.vertex_area[mask]
    return {
        "sprayed_m3": round(sprayed, 4),
        "waste": round(stats[metrics.WASTE_RATIO.name], 4),
        "overspray": round(stats[metrics.OVERSPRAY_M3.name] / sprayed, 4) if sprayed else 0.0,
        "rebound": round(stats[metrics.REBOUND_M3.name] / sprayed, 4) if sprayed else 0.0,
        "fallout": round(stats[metrics.FALLOUT_M3.name] / sprayed, 4) if sprayed else 0.0,
        "adhesion": round(stats[metrics.ADHESION_RATIO.name], 4),
        "coverage": round(stats[metrics.COVERAGE_RATIO.name], 4),
        "thickness_cv": round(stats[metrics.THICKNESS_CV.name], 4),
        "p10_mm": round(weighted_quantile(thickness, area, 0.1), 1),
        "mean_mm": round(float(np.average(thickness, weights=area)), 1),
        "p90_mm": round(weighted_quantile(thickness, area, 0.9), 1),
        "area_m2": round(float(area.sum()), 2),
        "sim_s": round(stats[metrics.TIME_S.name], 1),
        "wall_s": round(wall, 1),
        "ended": evaluation.reason,
        "unreachable": getattr(pilot.pilot, "unreachable", None),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tunnels", default=",".join(TUNNELS))
    parser.add_argument("--operators", default="autopilot,sloppy")
    parser.add_argument("--seconds", type=float, default=1800.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    runs = []
    for tunnel in args.tunnels.split(","):
        source, region = TUNNELS[tunnel]
        env = environment(source)
        print(f"== {tunnel}: {source}, {len(env.rest_vertices):,} vertices, {region}", flush=True)
        for operator in args.operators.split(","):
            env.reset_concrete()
            figures = {"tunnel": tunnel, "operator": operator, "region": region,
                       **run(env, region, operator, args.seconds, args.seed)}
            runs.append(figures)
            anchor = (f"(anchor {SKILLED_ANCHOR:.2f})" if operator == "autopilot"
                      else f"(novice anchor {NOVICE_ANCHOR['waste']:.2f} = {NOVICE_ANCHOR['overspray']:.2f}"
                           f" + {NOVICE_ANCHOR['rebound']:.2f} + {NOVICE_ANCHOR['fallout']:.2f})")
            print(f"  {operator:9s} waste {figures['waste']:.3f} {anchor} = overspray {figures['overspray']:.3f}"
                  f" + rebound {figures['rebound']:.3f} + fall-out {figures['fallout']:.3f};"
                  f" coverage {figures['coverage']:.3f}; CV {figures['thickness_cv']:.3f},"
                  f" p10/mean/p90 {figures['p10_mm']:.0f}/{figures['mean_mm']:.0f}/{figures['p90_mm']:.0f} mm"
                  f" (target {TARGET_MM}); {figures['sprayed_m3']:.2f} m³ on {figures['area_m2']:.1f} m²;"
                  f" {figures['sim_s']:.0f} s simulated in {figures['wall_s']:.0f} s; {figures['ended']}",
                  flush=True)
    skilled = [r["waste"] for r in runs if r["operator"] == "autopilot"]
    sloppy = [r["waste"] for r in runs if r["operator"] == "sloppy"]
    print(json.dumps({
        "runs": runs, "target_mm": TARGET_MM, "skilled_anchor": SKILLED_ANCHOR, "novice_anchor": NOVICE_ANCHOR,
        "skilled_max_waste": max(skilled) if skilled else None,
        "sloppy_waste_range": [min(sloppy), max(sloppy)] if sloppy else None,
    }))


if __name__ == "__main__":
    main()
