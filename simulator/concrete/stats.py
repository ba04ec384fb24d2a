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


# The metrics of one region's field, in the order RegionGauge.figures gives them: the thickness
# figures of thickness_stats, then the concrete on the region, the washed share and the corners'
# coverage.
THICKNESS_NAMES = (metrics.THICKNESS_MEAN_MM.name, metrics.THICKNESS_MIN_MM.name, metrics.THICKNESS_P10_MM.name,
                   metrics.THICKNESS_MAX_MM.name, metrics.THICKNESS_CV.name, metrics.COVERAGE_RATIO.name,
                   metrics.OVERTHICK_RATIO.name)
FIELD_NAMES = (*THICKNESS_NAMES, metrics.ADHERED_M3.name, metrics.WASHED_RATIO.name,
               metrics.CORNER_COVERAGE_RATIO.name)


def area_share(area: np.ndarray, total: float, selected: np.ndarray) -> float:
    """Share of ``total`` (m²) that the entries of ``area`` where ``selected`` hold, 0..1; 0
    when ``total`` is not positive."""
    return float(area[selected].sum()) / total if total > 0 else 0.0


class RegionGauge:
    """The vertices of one region, gathered once, and the field metrics over them.

    A summary from a boolean mask reads the whole surface each time (three quarters of a
    million vertices on the drift tunnel, several times over), where a region's own vertices
    are a tenth of that. The gauge keeps the region's vertex indices, areas and corners, and
    gives exactly the numbers a mask would (the same values, gathered in the same order, summed
    the same way), computing only the metrics asked for: a rule on ``coverage_ratio`` does not
    sort the region for its 10th percentile.

    env : the Environment;  mask : (n,) bool, the region
    """

    def __init__(self, env: Environment, mask: np.ndarray) -> None:
        if mask.shape != (env.n_vertices,) or mask.dtype != np.bool_:
            raise ValueError(f"mask must have one bool per vertex ({env.n_vertices}), got {mask.dtype} {mask.shape}")
        self.env = env
        self.index = np.flatnonzero(mask)
        self.area = env.vertex_area[self.index]
        self.total = float(self.area.sum())
        self._corners: tuple[np.ndarray, np.ndarray, float] | None = None

    def figures(self, target_m: float, names=FIELD_NAMES, *, washed: np.ndarray | None = None,
                tolerance_m: float | None = None) -> dict[str, float]:
        """The metrics ``names`` (of :data:`FIELD_NAMES`) over the region, keyed by name.

        target_m : target thickness, m;  washed : (n,) bool, the washed vertices (needed for
        ``washed_ratio``);  tolerance_m : as for :func:`thickness_stats`.
        Raises ValueError for an empty region when a thickness figure is asked for.
        """
        if not np.isfinite(target_m) or target_m < 0:
            raise ValueError(f"target_m must be finite and not negative, got {target_m!r}")
        wanted = set(names)
        unknown = wanted.difference(FIELD_NAMES)
        if unknown:
            raise ValueError(f"not a field metric: {', '.join(sorted(unknown))}")
        env, area, total = self.env, self.area, self.total
        thickness = env.thickness[self.index]
        out: dict[str, float] = {}
        if wanted.intersection(THICKNESS_NAMES):
            if len(thickness) == 0 or total <= 0.0:
                raise ValueError("the region selects no surface")
            tolerance = OVERTHICK_TOLERANCE_SHARE * target_m if tolerance_m is None else tolerance_m
            mean = float((thickness * area).sum() / total)
            if metrics.THICKNESS_MEAN_MM.name in wanted:
                out[metrics.THICKNESS_MEAN_MM.name] = 1e3 * mean
            if metrics.THICKNESS_MIN_MM.name in wanted:
                out[metrics.THICKNESS_MIN_MM.name] = 1e3 * float(thickness.min())
            if metrics.THICKNESS_P10_MM.name in wanted:
                out[metrics.THICKNESS_P10_MM.name] = 1e3 * weighted_quantile(thickness, area, 0.10)
            if metrics.THICKNESS_MAX_MM.name in wanted:
                out[metrics.THICKNESS_MAX_MM.name] = 1e3 * float(thickness.max())
            if metrics.THICKNESS_CV.name in wanted:
                variance = float((area * (thickness - mean) ** 2).sum() / total)
                out[metrics.THICKNESS_CV.name] = float(np.sqrt(variance) / mean) if mean > 0 else 0.0
            if metrics.COVERAGE_RATIO.name in wanted:
                out[metrics.COVERAGE_RATIO.name] = float(area[thickness >= target_m].sum() / total)
            if metrics.OVERTHICK_RATIO.name in wanted:
                out[metrics.OVERTHICK_RATIO.name] = float(area[thickness > target_m + tolerance].sum() / total)
        if metrics.ADHERED_M3.name in wanted:
            out[metrics.ADHERED_M3.name] = float((thickness * area).sum())  # m³
        if metrics.WASHED_RATIO.name in wanted:
            if washed is None:
                raise ValueError("washed_ratio needs the washed vertices")
            out[metrics.WASHED_RATIO.name] = area_share(area, total, washed[self.index])
        if metrics.CORNER_COVERAGE_RATIO.name in wanted:
            if self._corners is None:
                corners = self.index[env.corners[self.index]]
                corner_area = env.vertex_area[corners]
                self._corners = corners, corner_area, float(corner_area.sum())
            corners, corner_area, corner_total = self._corners
            out[metrics.CORNER_COVERAGE_RATIO.name] = area_share(corner_area, corner_total,
                                                                 env.thickness[corners] >= target_m)
        return out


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
    return RegionGauge(env, mask.astype(bool, copy=False)).figures(target_m, THICKNESS_NAMES, tolerance_m=tolerance_m)
