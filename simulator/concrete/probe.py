"""The calibration probe: spray a test panel from a fixed nozzle and measure the split.

A calibration tool for instructors (``python -m simulator probe``): it answers "what does the model do at 2 m and 20° off
perpendicular, overhead, with a dry mix?" A flat panel (a wall or a ceiling) is sprayed with a
given volume from a nozzle held still at a given distance and angle, optionally onto an existing
layer of concrete (already set: it acts as a cushion but does not sag with the new layer). The
result is one JSON object: the shares that stuck, rebounded and fell out, the peak thickness and
the mean thickness over the footprint (where at least 1 mm of new concrete landed).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.model import AdhesionModel, SpraySettings
from simulator.environment.mesh import Environment
from simulator.environment.panel import flat_panel

FOOTPRINT_MIN_M = 0.001
"""New concrete a vertex must get to count in the footprint's mean thickness, m."""

DT_S = 1.0 / 60.0


def run_probe(volume_m3: float = 0.005, distance_m: float = 1.5, angle_deg: float = 0.0,
              orientation: str = "wall", settings: SpraySettings | None = None,
              layer_m: float = 0.0, model: AdhesionModel | None = None, panel_m: float = 2.5,
              spacing_m: float = 0.015, rays: int = 1024, seed: int = 0) -> dict[str, Any]:
    """Spray ``volume_m3`` at a flat panel and return the split.

    distance_m : nozzle to the panel centre along the jet, m;  angle_deg : jet off the panel's
    normal, degrees (0 = perpendicular);  orientation : "wall", "overhead" or "floor"
    settings : mix, pump, air, accelerator, jet (default SpraySettings());  layer_m : existing
    layer, m;  panel_m, spacing_m : panel edge and vertex spacing, m
    Returns a JSON-friendly dict (ratios of the sprayed volume; thicknesses in mm).
    """
    settings = settings or SpraySettings()
    if not (math.isfinite(volume_m3) and 0 < volume_m3 <= 1.0):
        raise ValueError(f"volume must be between 0 and 1 m³, got {volume_m3!r}")
    if not (math.isfinite(distance_m) and 0.05 <= distance_m <= 5.0):
        raise ValueError(f"distance must be between 0.05 and 5 m, got {distance_m!r}")
    if not (math.isfinite(angle_deg) and 0.0 <= angle_deg <= 75.0):
        raise ValueError(f"angle must be between 0 and 75 degrees, got {angle_deg!r}")
    if not (math.isfinite(layer_m) and 0.0 <= layer_m <= 1.0):
        raise ValueError(f"existing layer must be between 0 and 1000 mm, got {layer_m!r}")
    if settings.pump_m3h <= 0:
        raise ValueError("the pump rate must be positive to spray")
    env = Environment.from_surface(flat_panel(panel_m, panel_m, spacing_m, orientation))
    env.set_thickness(layer_m)
    engine = ConcreteEngine(env, model or AdhesionModel(), rays=rays, seed=seed)

    tilt = math.radians(angle_deg)
    if orientation == "wall":
        offset = np.array([math.cos(tilt), math.sin(tilt), 0.0])
    elif orientation == "overhead":
        offset = np.array([math.sin(tilt), 0.0, -math.cos(tilt)])
    else:
        offset = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    nozzle = distance_m * offset
    jet = -offset
    flow = settings.flow_m3s
    left = volume_m3
    while left > 1e-15:
        dt = min(DT_S, left / flow)
        engine.step(nozzle, jet, settings, dt, True, target_thickness_m=1.0)
        left -= flow * dt
    totals = engine.totals
    new = env.thickness - layer_m
    footprint = new >= FOOTPRINT_MIN_M
    area = env.vertex_area
    sprayed = totals.sprayed_m3
    return {
        "adhered_ratio": totals.adhered_m3 / sprayed,
        "rebound_ratio": totals.rebound_m3 / sprayed,
        "fallout_ratio": totals.fallout_m3 / sprayed,
        "peak_thickness_mm": 1e3 * float(new.max()),
        "mean_thickness_mm": 1e3 * float((new * area)[footprint].sum() / area[footprint].sum())
        if footprint.any() else 0.0,
        "footprint_m2": float(area[footprint].sum()),
        "sprayed_m3": sprayed,
        "adhered_m3": totals.adhered_m3,
        "rebound_m3": totals.rebound_m3,
        "fallout_m3": totals.fallout_m3,
        "fallout_events": totals.fallout_events,
        "spray_time_s": totals.spray_time_s,
        "mean_angle_deg": totals.mean_angle_deg,
        "setup": {"distance_m": distance_m, "angle_deg": angle_deg, "orientation": orientation,
                  "layer_mm": 1e3 * layer_m, "volume_m3": volume_m3, **asdict(settings)},
    }
