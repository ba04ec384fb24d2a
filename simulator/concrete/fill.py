"""Corners: where the walls and the crown meet the face, and where the walls meet the invert.

The jet reaches a corner only at an angle, so corners are left thin unless the operator sprays
into them on purpose, first and from the bisecting direction (EFNARC, *European Specification for
Sprayed Concrete*, 1996, §8.4; Norwegian Concrete Association, *Publication 7: Sprayed Concrete
for Rock Support*, 2011). The corner strips are the environment's
(:func:`simulator.environment.corners.corner_mask`, found once per environment and carried in
its cache file); :class:`CornerGauge` measures the share of the corner area at or above the
target thickness (``corner_coverage_ratio``).
"""

from __future__ import annotations

import numpy as np

from simulator.concrete.stats import area_share
from simulator.environment.corners import CORNER_BAND_M, CORNER_PAIRS, corner_mask
from simulator.environment.mesh import Environment

__all__ = ["CORNER_BAND_M", "CORNER_PAIRS", "CornerGauge", "corner_mask"]


class CornerGauge:
    """The corners of one environment and their coverage."""

    def __init__(self, env: Environment) -> None:
        self.env = env

    @property
    def corners(self) -> np.ndarray:
        """(n,) bool corner vertices (the environment's, found on first use)."""
        return self.env.corners

    def coverage(self, mask: np.ndarray, target_m: float) -> float:
        """Share of the corner area within ``mask`` (n,) bool at or above ``target_m`` metres of
        concrete, 0..1 (0 when ``mask`` holds no corner)."""
        select = mask & self.corners
        area = self.env.vertex_area[select]
        return area_share(area, float(area.sum()), self.env.thickness[select] >= target_m)
