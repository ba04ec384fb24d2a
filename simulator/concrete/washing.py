"""Washing the rock: which parts of the surface the water jet has reached.

Before spraying, the operator washes the rock with water and air through the nozzle, to take off
dust, rock flour and loose scale that would keep the concrete from bonding (EFNARC, *European
Specification for Sprayed Concrete*, 1996, §8.2 "Substrate preparation"). :class:`WashingTracker`
casts the water jet as a small fixed cone of rays against the current surface on every step the
water is on, and marks the vertices of the triangles it hits within the jet's reach. The metric
is the washed share of a region's area (``washed_ratio``).
"""

from __future__ import annotations

import math

import numpy as np

from simulator.checkpoint import StateReader, StateWriter
from simulator.concrete import kernels
from simulator.environment.mesh import Environment

# The water jet: a cone of this half-angle (degrees), sampled by WASH_RAYS rays (a golden-angle
# disc), cleaning up to WASH_REACH_M from the nozzle. A washing jet at 5-7 bar of air clears
# loose material from about 1 to 3 m [EFNARC 1996 §8.2, site practice]; design choices of SOE.
WASH_HALF_ANGLE_DEG = 10.0
WASH_RAYS = 96
WASH_REACH_M = 3.0

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def _disc(count: int, radius: float) -> np.ndarray:
    """(count, 2) points evenly spread over a disc of ``radius`` (gnomonic jet coordinates)."""
    index = np.arange(count, dtype=np.float64)
    r = radius * np.sqrt((index + 0.5) / count)
    angle = index * _GOLDEN_ANGLE
    return np.column_stack([r * np.cos(angle), r * np.sin(angle)])


class WashingTracker:
    """Marks the vertices the water jet has reached.

    env  : the session's Environment;  cast : the concrete engine's ``cast`` (same surface,
           same ray caster as the concrete jet)
    washed : (n,) bool per vertex;  washed_count : how many of them :meth:`step` has marked
    """

    def __init__(self, env: Environment, cast) -> None:
        self.env = env
        self._cast = cast
        self._tan_half = math.tan(math.radians(WASH_HALF_ANGLE_DEG))
        self._ray_uv = _disc(WASH_RAYS, self._tan_half)
        self.washed = np.zeros(env.n_vertices, dtype=bool)
        self.washed_count = 0

    def save_state(self, out: StateWriter) -> None:
        """Write the washed vertices."""
        out.array("washing.washed", np.flatnonzero(self.washed).astype(np.int32))

    def load_state(self, state: StateReader) -> None:
        """Take the washed vertices :meth:`save_state` wrote."""
        index = state.index("washing.washed", len(self.washed))
        self.washed[:] = False
        self.washed[index] = True
        self.washed_count = len(index)

    def step(self, nozzle: np.ndarray, jet_dir: np.ndarray, water: bool) -> int:
        """Wash for one step if ``water`` is on; returns how many vertices became washed.

        nozzle : (3,) float64, m;  jet_dir : (3,) float64, unit jet direction
        """
        if not water:
            return 0
        tri, t, _, _, side = self._cast(np.asarray(nozzle, dtype=np.float64),
                                        np.asarray(jet_dir, dtype=np.float64), self._tan_half, self._ray_uv)
        hit = (side == kernels.FRONT) & (t <= WASH_REACH_M)
        if not hit.any():
            return 0
        corners = np.unique(self.env.faces[tri[hit]].ravel())
        fresh = corners[~self.washed[corners]]
        self.washed[fresh] = True
        self.washed_count += len(fresh)
        return int(len(fresh))
