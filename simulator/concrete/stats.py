"""Thickness statistics of the concrete layer over a region, area-weighted.

Every vertex counts with its Voronoi area, so a finely meshed patch does not outweigh a coarse
one. The keys of the returned dict are the metric names of :mod:`simulator.metrics`; thickness
values are in millimetres there (the registry's unit), ratios in 0..1.
"""

from __future__ import annotations

import numpy as np

from simulator import metrics
from simulator.environment.mesh import Environment

OVERTHICK_TOLERANCE_SHARE = 0.5
"""Default tolerance above the target before concrete counts as over-thick, as a share of the
target (an SOE design choice: 50 mm on a 100 mm target)."""


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The smallest value at or below which a share ``q`` (0..1) of the total weight lies.

    values, weights : (k,) float64, k >= 1, weights >= 0 with a positive sum
    """
    order = np.argsort(values, kind="stable")
    cumulative = np.cumsum(weights[order])
    index = int(np.searchsorted(cumulative, q * cumulative[-1], side="left"))
    return float(values[order][min(index, len(values) - 1)])


def thickness_stats(env: Environment, mask: np.ndarray | None, target_m: float,
                    tolerance_m: float | None = None) -> dict[str, float]:
    """Area-weighted thickness figures over the vertices in ``mask``.

    env : the Environment;  mask : (n,) bool or None (everything);  target_m : target, m
    tolerance_m : over-thick beyond target + tolerance, m (default OVERTHICK_TOLERANCE_SHARE of
    the target)
    Returns {thickness_mean_mm, thickness_min_mm, thickness_p10_mm, thickness_max_mm,
    thickness_cv, coverage_ratio, overthick_ratio}. Raises ValueError for an empty region.
    """
    if mask is None:
        mask = np.ones(env.n_vertices, dtype=bool)
    if mask.shape != (env.n_vertices,):
        raise ValueError(f"mask must have one value per vertex ({env.n_vertices}), got {mask.shape}")
    if not np.isfinite(target_m) or target_m < 0:
        raise ValueError(f"target_m must be finite and not negative, got {target_m!r}")
    thickness = env.thickness[mask]
    area = env.vertex_area[mask]
    total = float(area.sum())
    if len(thickness) == 0 or total <= 0.0:
        raise ValueError("the region selects no surface")
    tolerance = OVERTHICK_TOLERANCE_SHARE * target_m if tolerance_m is None else tolerance_m
    mean = float((thickness * area).sum() / total)
    variance = float((area * (thickness - mean) ** 2).sum() / total)
    return {
        metrics.THICKNESS_MEAN_MM.name: 1e3 * mean,
        metrics.THICKNESS_MIN_MM.name: 1e3 * float(thickness.min()),
        metrics.THICKNESS_P10_MM.name: 1e3 * weighted_quantile(thickness, area, 0.10),
        metrics.THICKNESS_MAX_MM.name: 1e3 * float(thickness.max()),
        metrics.THICKNESS_CV.name: float(np.sqrt(variance) / mean) if mean > 0 else 0.0,
        metrics.COVERAGE_RATIO.name: float(area[thickness >= target_m].sum() / total),
        metrics.OVERTHICK_RATIO.name: float(area[thickness > target_m + tolerance].sum() / total),
    }
