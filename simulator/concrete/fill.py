"""Corners: where the walls and the crown meet the face, and where the walls meet the invert.

The jet reaches a corner only at an angle, so corners are left thin unless the operator sprays
into them on purpose, first and from the bisecting direction (EFNARC, *European Specification for
Sprayed Concrete*, 1996, §8.4; Norwegian Concrete Association, *Publication 7: Sprayed Concrete
for Rock Support*, 2011). :func:`corner_mask` finds the corner strips of an environment once,
from its rest geometry and regions; :class:`CornerGauge` measures the share of the corner area
at or above the target thickness (``corner_coverage_ratio``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from simulator import metrics
from simulator.environment.mesh import Environment

# Width of a corner strip on each side of the line where two surfaces meet, metres: about the
# radius of the jet's footprint at the working distance (a design choice of SOE).
CORNER_BAND_M = 0.5
# The regions whose meeting lines are corners: (one side, the other sides).
CORNER_PAIRS = (("face", ("left_wall", "crown", "right_wall")), ("invert", ("left_wall", "right_wall")))


def corner_mask(env: Environment) -> np.ndarray:
    """(n,) bool: vertices within CORNER_BAND_M of a line where two corner regions meet."""
    mask = np.zeros(env.n_vertices, dtype=bool)
    names = env.region_names
    for one, others in CORNER_PAIRS:
        if one not in names:
            continue
        first = env.region_id == names.index(one)
        second = np.isin(env.region_id, [names.index(o) for o in others if o in names])
        if not first.any() or not second.any():
            continue
        for side, across in ((first, second), (second, first)):
            distance, _ = cKDTree(env.rest_vertices[across]).query(env.rest_vertices[side],
                                                                   distance_upper_bound=CORNER_BAND_M)
            mask[np.flatnonzero(side)[np.isfinite(distance)]] = True
    return mask


class CornerGauge:
    """The corners of one environment (found on first use) and their coverage."""

    def __init__(self, env: Environment) -> None:
        self.env = env
        self._corners: np.ndarray | None = None

    @property
    def corners(self) -> np.ndarray:
        """(n,) bool corner vertices."""
        if self._corners is None:
            self._corners = corner_mask(self.env)
        return self._corners

    def coverage(self, mask: np.ndarray, target_m: float) -> float:
        """Share of the corner area within ``mask`` (n,) bool at or above ``target_m`` metres of
        concrete, 0..1 (0 when ``mask`` holds no corner)."""
        select = mask & self.corners
        area = self.env.vertex_area[select]
        total = float(area.sum())
        return float(area[self.env.thickness[select] >= target_m].sum()) / total if total > 0 else 0.0

    def stats(self, mask: np.ndarray, target_m: float, region: str | None = None) -> dict[str, float]:
        """``corner_coverage_ratio`` over ``mask``, keyed for ``region`` (None: the bare name)."""
        return {metrics.qualified(metrics.CORNER_COVERAGE_RATIO.name, region): self.coverage(mask, target_m)}
