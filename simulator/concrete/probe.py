"""The calibration probe: spray a test panel and measure the split, and the sweep of the bands.

A calibration tool for instructors (``python -m simulator probe``): it answers "what does the
model do at 2 m and 20° off perpendicular, overhead, with a dry mix?" the way rebound is
measured: a square test panel (EFNARC's 600 x 600 mm by default) on a wall, a ceiling or a floor
is sprayed in serpentine passes, the nozzle kept at the given distance and angle, until the new
layer over the panel reaches the target thickness (50 mm by default) or MAX_ROUNDS rounds of
passes are done. The volume sprayed follows from the target, so the result depends on the
volume only through the cushion: the thicker the target, the less of it lands on bare rock.
An existing layer (already set: it cushions but does not sag or slump with the new one) may be
given. ``volume_m3`` instead holds the nozzle still and sprays that volume (the heap a still
nozzle builds: it slumps on a floor and falls out overhead).

The result is one JSON object: the shares that stuck, rebounded, fell out and were overspray
(concrete outside the test panel or above the target), the peak and mean new thickness, and the
setup. :func:`run_sweep` runs the table of :mod:`simulator.concrete.bands` on one panel per
orientation (reset between rows) and checks every row.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from typing import Any

import numpy as np

from simulator.concrete import bands
from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.model import AdhesionModel, SpraySettings
from simulator.environment.mesh import Environment
from simulator.environment.panel import ORIENTATIONS, flat_panel

FOOTPRINT_MIN_M = 0.001
"""New concrete a vertex must get to count in the footprint's mean thickness, m."""

DT_S = 1.0 / 30.0
"""Probe step, s (the jet moves about 2 cm a step along a pass)."""

PASS_SPACING_M = 0.15
"""Distance between neighbouring passes, m (about half the jet's spot at 1.5 m, as a skilled
operator overlaps them)."""

PASSES_TO_TARGET = 2
"""The nozzle's speed is set so that this many passes over each point (one round: up the panel
and back down) lay the target at EXPECTED_ADHESION."""

EXPECTED_ADHESION = 0.9
"""Share of the concrete the speed assumes to stick (good technique on a wall)."""

MAX_ROUNDS = 2
"""Rounds of passes at most: a setup that rebounds most of its concrete stops short of the target."""

PANEL_MARGIN_M = 2.0
"""The mesh extends this far beyond the test panel on each side, m: it catches the spray of an
oblique jet (75° at 4.5 m lays concrete about 1.8 m beyond its aim); what misses it rebounds."""

SPACING_M = 0.03
"""Vertex spacing of the probe's mesh, m."""

_PANELS: dict[tuple[str, float, float], Environment] = {}


def _panel_env(orientation: str, size_m: float, spacing_m: float) -> Environment:
    """The probe's mesh for this orientation (built once, then copied)."""
    key = (orientation, size_m, spacing_m)
    if key not in _PANELS:
        _PANELS[key] = Environment.from_surface(flat_panel(size_m, size_m, spacing_m, orientation))
    return _PANELS[key].copy()


def _frame(orientation: str, angle_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(pass direction, across passes, nozzle offset from the aim point, surface normal), unit
    vectors in the panel's frame; the jet tilts in the plane of the normal and the pass direction."""
    tilt = math.radians(angle_deg)
    if orientation == "wall":
        normal, along, across = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    elif orientation == "overhead":
        normal, along, across = np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    else:
        normal, along, across = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    return along, across, math.cos(tilt) * normal + math.sin(tilt) * along, normal


def _check(volume_m3, distance_m, angle_deg, orientation, settings, layer_m, target_m, area_m) -> None:
    if volume_m3 is not None and not (isinstance(volume_m3, (int, float)) and math.isfinite(volume_m3)
                                      and 0 < volume_m3 <= 1.0):
        raise ValueError(f"volume must be between 0 and 1 m³, got {volume_m3!r}")
    if not (math.isfinite(distance_m) and 0.05 <= distance_m <= 5.0):
        raise ValueError(f"distance must be between 0.05 and 5 m, got {distance_m!r}")
    if not (math.isfinite(angle_deg) and 0.0 <= angle_deg <= 75.0):
        raise ValueError(f"angle must be between 0 and 75 degrees, got {angle_deg!r}")
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {', '.join(ORIENTATIONS)}, got {orientation!r}")
    if not (math.isfinite(layer_m) and 0.0 <= layer_m <= 1.0):
        raise ValueError(f"existing layer must be between 0 and 1000 mm, got {layer_m!r}")
    if not (math.isfinite(target_m) and 0.005 <= target_m <= 0.3):
        raise ValueError(f"target layer must be between 5 and 300 mm, got {target_m!r}")
    if not (math.isfinite(area_m) and 0.3 <= area_m <= 3.0):
        raise ValueError(f"test panel must be between 0.3 and 3 m across, got {area_m!r}")
    if settings.pump_m3h <= 0:
        raise ValueError("the pump rate must be positive to spray")


def run_probe(distance_m: float = 1.5, angle_deg: float = 0.0, orientation: str = "wall",
              settings: SpraySettings | None = None, layer_m: float = 0.0, target_m: float = 0.05,
              area_m: float = 0.6, volume_m3: float | None = None, model: AdhesionModel | None = None,
              rays: int = 512, seed: int = 0, engine: ConcreteEngine | None = None) -> dict[str, Any]:
    """Spray a test panel to a target layer (or, with ``volume_m3``, hold the nozzle still) and
    return the split.

    distance_m : nozzle to the surface along the jet, m;  angle_deg : jet off the panel's
    normal, degrees (0 = perpendicular);  orientation : "wall", "overhead" or "floor"
    settings : mix, pump, air, accelerator, jet (default SpraySettings());  layer_m : existing
    layer, m;  target_m : new layer to lay over the test panel, m;  area_m : the test panel's
    edge, m;  volume_m3 : hold the nozzle still at the panel's centre and spray this, m³
    engine : an engine on a probe mesh of this orientation to reuse (its concrete is reset)
    Returns a JSON-friendly dict (ratios of the sprayed volume; thicknesses in mm).
    Bad input raises ValueError.
    """
    settings = settings or SpraySettings()
    _check(volume_m3, distance_m, angle_deg, orientation, settings, layer_m, target_m, area_m)
    if engine is None:
        env = _panel_env(orientation, area_m + 2 * PANEL_MARGIN_M, SPACING_M)
        engine = ConcreteEngine(env, model or AdhesionModel(), rays=rays, seed=seed)
    env = engine.env
    env.set_thickness(layer_m)
    engine.reset()

    along, across, offset, normal = _frame(orientation, angle_deg)
    # distances are to the surface sprayed: the existing layer's, not the rock's
    surface = layer_m * normal
    rest = env.rest_vertices
    half = area_m / 2
    assessed = (np.abs(rest @ along) <= half) & (np.abs(rest @ across) <= half)
    area = env.vertex_area
    assessed_area = float(area[assessed].sum())
    flow = settings.flow_m3s
    target = layer_m + target_m
    jet = -offset
    if volume_m3 is not None:
        nozzle = surface + distance_m * offset
        left = volume_m3
        while left > 1e-15:
            dt = min(DT_S, left / flow)
            engine.step(nozzle, jet, settings, dt, True, target, assessed)
            left -= flow * dt
        rounds = 0.0
    else:
        # serpentine passes along ``along`` at levels PASS_SPACING_M apart across the panel
        levels = np.linspace(-half, half, max(2, round(area_m / PASS_SPACING_M) + 1))
        spacing = area_m / (len(levels) - 1)
        speed = flow * EXPECTED_ADHESION / (spacing * target_m / PASSES_TO_TARGET)
        path = []
        for i, level in enumerate(levels):
            ends = (-half, half) if i % 2 == 0 else (half, -half)
            path.append((ends[0], level))
            path.append((ends[1], level))
        points = np.array(path + path[::-1][1:])  # a round: up the panel and back down
        lengths = np.hypot(*np.diff(points, axis=0).T)
        cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
        round_length = cumulative[-1]
        laid = 0.0
        travelled = 0.0
        while laid < target_m * assessed_area and travelled < MAX_ROUNDS * round_length:
            s = travelled % round_length
            k = min(int(np.searchsorted(cumulative, s, side="right")) - 1, len(lengths) - 1)
            u, w = points[k] + (points[k + 1] - points[k]) * ((s - cumulative[k]) / lengths[k])
            aim = surface + u * along + w * across
            engine.step(aim + distance_m * offset, jet, settings, DT_S, True, target, assessed)
            travelled += speed * DT_S
            laid = float(((env.thickness[assessed] - layer_m) * area[assessed]).sum())
        rounds = travelled / round_length
    totals = engine.totals
    new = env.thickness - layer_m
    footprint = (new >= FOOTPRINT_MIN_M) & (assessed if volume_m3 is None else True)
    sprayed = totals.sprayed_m3
    return {
        "adhered_ratio": totals.adhered_m3 / sprayed,
        "rebound_ratio": totals.rebound_m3 / sprayed,
        "fallout_ratio": totals.fallout_m3 / sprayed,
        "overspray_ratio": totals.overspray_m3 / sprayed,
        "peak_thickness_mm": 1e3 * float(new.max()),
        "mean_thickness_mm": 1e3 * float((new * area)[footprint].sum() / area[footprint].sum())
        if footprint.any() else 0.0,
        "footprint_m2": float(area[footprint].sum()),
        "target_reached": bool(volume_m3 is None and float((new[assessed] * area[assessed]).sum())
                               >= target_m * assessed_area * (1 - 1e-9)),
        "rounds": rounds,
        "sprayed_m3": sprayed,
        "adhered_m3": totals.adhered_m3,
        "rebound_m3": totals.rebound_m3,
        "fallout_m3": totals.fallout_m3,
        "overspray_m3": totals.overspray_m3,
        "fallout_events": totals.fallout_events,
        "spray_time_s": totals.spray_time_s,
        "mean_angle_deg": totals.mean_angle_deg,
        "setup": {"mode": "still" if volume_m3 is not None else "panel", "distance_m": distance_m,
                  "angle_deg": angle_deg, "orientation": orientation, "layer_mm": 1e3 * layer_m,
                  "target_mm": 1e3 * target_m, "panel_m": area_m, "volume_m3": volume_m3, **asdict(settings)},
    }


def run_sweep(orientations=bands.ORIENTATIONS, mixes=bands.MIXES, distances=bands.DISTANCES_M,
              angles=bands.ANGLES_DEG, layers_mm=bands.LAYERS_MM, rays: int = 256, seed: int = 0,
              model: AdhesionModel | None = None, target_m: float = 0.05) -> dict[str, Any]:
    """Probe every combination (to ``target_m`` on the default test panel) and check it against
    :mod:`simulator.concrete.bands`.

    Returns {"rows": [dict per row: the key's fields, rebound, overspray and fall-out ratios,
    band, ok, failures], "outside": count, "rows_total": count, "seconds": wall time}.
    """
    begin = time.perf_counter()
    model = model or AdhesionModel()
    results: dict[bands.Key, dict[str, Any]] = {}
    for orientation in orientations:
        env = _panel_env(orientation, 0.6 + 2 * PANEL_MARGIN_M, SPACING_M)
        engine = ConcreteEngine(env, model, rays=rays, seed=seed)
        for mix in mixes:
            settings = SpraySettings(mix=mix)
            for distance in distances:
                for angle in angles:
                    for layer in layers_mm:
                        results[(orientation, mix, float(distance), float(angle), float(layer))] = run_probe(
                            distance_m=distance, angle_deg=angle, orientation=orientation, settings=settings,
                            layer_m=layer / 1e3, target_m=target_m, engine=engine)
    verdicts = bands.check(results, distances, angles)
    rows = []
    for key, result in results.items():
        orientation, mix, distance, angle, layer = key
        verdict = verdicts[key]
        rows.append({
            "orientation": orientation, "mix": mix, "distance_m": distance, "angle_deg": angle, "layer_mm": layer,
            "rebound_ratio": result["rebound_ratio"], "overspray_ratio": result["overspray_ratio"],
            "fallout_ratio": result["fallout_ratio"], "target_reached": result["target_reached"],
            "band": list(verdict.band), "ok": verdict.ok, "failures": verdict.failures,
        })
    return {"rows": rows, "outside": sum(not row["ok"] for row in rows), "rows_total": len(rows),
            "seconds": time.perf_counter() - begin}
