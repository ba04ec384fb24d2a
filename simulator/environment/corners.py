"""Corner strips: where the walls and the crown meet the face, and where the walls meet the invert.

The jet reaches a corner only at an angle, so corners are left thin unless the operator sprays
into them on purpose, first and from the bisecting direction (EFNARC, *European Specification for
Sprayed Concrete*, 1996, §8.4; Norwegian Concrete Association, *Publication 7: Sprayed Concrete
for Rock Support*, 2011). :func:`corner_mask` finds the corner strips of a surface from its rest
geometry and regions. They depend on nothing else, so an environment finds them once
(``Environment.corners``) and a cache file carries them with its other derived structures.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# Width of a corner strip on each side of the line where two surfaces meet, metres: about the
# radius of the jet's footprint at the working distance (a design choice of SOE).
CORNER_BAND_M = 0.5
# The regions whose meeting lines are corners: (one side, the other sides).
CORNER_PAIRS = (("face", ("left_wall", "crown", "right_wall")), ("invert", ("left_wall", "right_wall")))


def corner_mask(rest_vertices: np.ndarray, region_id: np.ndarray, region_names: Sequence[str]) -> np.ndarray:
    """(n,) bool: vertices within CORNER_BAND_M of a line where two corner regions meet.

    rest_vertices : (n, 3) float64, metres;  region_id : (n,) index into ``region_names``
    """
    mask = np.zeros(len(rest_vertices), dtype=bool)
    names = list(region_names)
    cells = None
    for one, others in CORNER_PAIRS:
        if one not in names:
            continue
        first = region_id == names.index(one)
        second = np.isin(region_id, [names.index(o) for o in others if o in names])
        if not first.any() or not second.any():
            continue
        if cells is None:
            cells = _Cells(rest_vertices, CORNER_BAND_M)
        for found in cells.within_each_other(np.flatnonzero(first), np.flatnonzero(second)):
            mask[found] = True
    return mask


class _Cells:
    """The points (n, 3) in a grid of cells about ``band`` wide, to find the points of one set
    within ``band`` of another set exactly as a k-d tree query of all of one against all of the
    other does, asking the tree only about points in a cell next to (or in) a cell of the other
    set: no other point can be that close, and on a tunnel the corner strips are a small part
    of each surface."""

    def __init__(self, points: np.ndarray, band: float) -> None:
        # cells a hair wider than the band, so that rounding in the division never puts two
        # points within the band two cells apart
        cells = np.floor(points / (band * (1.0 + 1e-9))).astype(np.int64)
        cells -= cells.min(axis=0) - 1  # every neighbour of a cell has non-negative coordinates
        size = cells.max(axis=0) + 2
        self.keys = (cells[:, 0] * size[1] + cells[:, 1]) * size[2] + cells[:, 2]
        self.steps = np.array([(i * size[1] + j) * size[2] + k
                               for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)])
        self.points, self.band = points, band

    def _near(self, mine: np.ndarray, theirs: np.ndarray) -> np.ndarray:
        """The indices of ``mine`` in a cell next to (or in) a cell of ``theirs``."""
        reach = np.unique((np.unique(self.keys[theirs])[:, None] + self.steps).ravel())
        keys = self.keys[mine]
        at = np.minimum(np.searchsorted(reach, keys), len(reach) - 1)
        return mine[reach[at] == keys]

    def within_each_other(self, first: np.ndarray, second: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The indices of ``first`` whose point lies within ``band`` of a point of ``second``,
        and those of ``second`` within ``band`` of ``first``."""
        first, second = self._near(first, second), self._near(second, first)
        return self._within(first, second), self._within(second, first)

    def _within(self, side: np.ndarray, across: np.ndarray) -> np.ndarray:
        """The indices of ``side`` whose point lies within ``band`` of a point of ``across``."""
        if not len(side) or not len(across):
            return side[:0]
        # an unbalanced tree without shrunk boxes builds and answers these queries several
        # times faster here; the distances, and so the answer, are the same
        from scipy.spatial import cKDTree  # here: importing scipy.spatial costs a third of a second

        tree = cKDTree(self.points[across], balanced_tree=False, compact_nodes=False)
        distance, _ = tree.query(self.points[side], distance_upper_bound=self.band)
        return side[np.isfinite(distance)]
