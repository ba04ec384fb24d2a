"""Named regions of a tunnel surface (invert, walls, crown, face) and chainage ranges.

Regions are computed from geometry, the same way for every builder: each point of the tunnel
shell takes the region of the *design* (smoothed) profile at its girth, judged by the direction
of the profile's inward normal, so that rock roughness never makes a region ragged:

* ``invert``: the normal points up within 45° of vertical (the floor),
* ``crown``: the normal points down within 45° of vertical (overhead),
* ``left_wall`` / ``right_wall``: the rest, on the side whose normal points to +x / -x.

The ``face`` is the end wall across the tunnel at the far chainage. Chainage ranges are not a
region id of their own (a vertex has one id, and chainage is stored per vertex); they combine
with regions in selectors such as ``"left_wall&chainage:2-6"``, which
:meth:`simulator.environment.mesh.Environment.region_mask` evaluates. :func:`region_summary`
lists each region's area and chainage extent, so users know which ranges to select.
"""

from __future__ import annotations

import math

import numpy as np

REGION_NAMES: tuple[str, ...] = ("invert", "left_wall", "crown", "right_wall", "face")
INVERT, LEFT_WALL, CROWN, RIGHT_WALL, FACE = range(len(REGION_NAMES))

# The floor / overhead limit: normals within 45° of vertical. A convention of SOE, not a
# physical constant: it splits the walls from the crown halfway between vertical and overhead.
_VERTICAL_COS = math.cos(math.radians(45.0))


def classify_profile(normals: np.ndarray) -> np.ndarray:
    """Region of each profile point from its inward (air-side) normal.

    normals : (k, 2) float64, unit (x across, z up)
    returns : (k,) int32 in {INVERT, LEFT_WALL, CROWN, RIGHT_WALL}
    """
    normals = np.asarray(normals, dtype=np.float64)
    labels = np.where(normals[:, 0] > 0.0, LEFT_WALL, RIGHT_WALL).astype(np.int32)
    labels[normals[:, 1] >= _VERTICAL_COS] = INVERT
    labels[normals[:, 1] <= -_VERTICAL_COS] = CROWN
    return labels


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A third of the area of every triangle around each vertex (barycentric areas).

    vertices : (n, 3) float64, metres;  faces : (m, 3) int
    returns  : (n,) float64, m²
    """
    v = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    out = np.zeros(len(vertices))
    for column in range(3):
        out += np.bincount(faces[:, column], weights=area / 3.0, minlength=len(vertices))
    return out


def region_areas(
    vertices: np.ndarray, faces: np.ndarray, region_id: np.ndarray, region_names: tuple[str, ...]
) -> dict[str, float]:
    """Surface area of each named region, m² (barycentric split of the triangles)."""
    area = vertex_areas(vertices, faces)
    sums = np.bincount(region_id, weights=area, minlength=len(region_names))
    return {name: float(sums[i]) for i, name in enumerate(region_names)}


def region_summary(
    area: np.ndarray, region_id: np.ndarray, region_names: tuple[str, ...], chainage: np.ndarray
) -> list[dict[str, float | int | str]]:
    """Per region: vertex count, area (m²) and chainage extent (m), in region order.

    area : (n,) float64, m² per vertex;  region_id : (n,) int;  chainage : (n,) float64, metres
    """
    rows = []
    for index, name in enumerate(region_names):
        mask = region_id == index
        count = int(mask.sum())
        rows.append({
            "region": name,
            "vertices": count,
            "area_m2": float(area[mask].sum()),
            "chainage_from_m": float(chainage[mask].min()) if count else float("nan"),
            "chainage_to_m": float(chainage[mask].max()) if count else float("nan"),
        })
    return rows
