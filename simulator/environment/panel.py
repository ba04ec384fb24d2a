"""A flat calibration panel, as a wall, a ceiling or a floor, for the spray probe and for tests.

The panel is centred on the origin. As a ``"wall"`` it stands in the plane x = 0 facing +x
(like a left wall seen from the tunnel); as ``"overhead"`` it lies in the plane z = 0 facing
down (-z, like the crown seen from below); as ``"floor"`` it lies in the plane z = 0 facing up
(+z, like a slab or the invert). It is a regular grid of squares, each cut into two
triangles along alternating diagonals so the mesh has no preferred direction.
"""

from __future__ import annotations

import math

import numpy as np

from simulator.environment.surface import Surface

ORIENTATIONS = ("wall", "overhead", "floor")


def flat_panel(
    width: float = 2.5, height: float = 2.5, spacing: float = 0.02, orientation: str = "wall"
) -> Surface:
    """A width x height panel with vertices ``spacing`` apart.

    width, height, spacing : metres (width along y; height along z for a wall, along x overhead
    and on the floor)
    orientation : "wall" (plane x = 0, normal +x), "overhead" (plane z = 0, normal -z) or
    "floor" (plane z = 0, normal +z)
    Returns a Surface with one region, "panel"; chainage is y and girth runs across the other
    in-plane axis from 0.
    """
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {', '.join(ORIENTATIONS)}, got {orientation!r}")
    for name, value in (("width", width), ("height", height), ("spacing", spacing)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number of metres, got {value!r}")
    nu = max(1, round(width / spacing)) + 1
    nv = max(1, round(height / spacing)) + 1
    if nu * nv > 20_000_000:
        raise ValueError(f"a {width} x {height} m panel at {spacing} m spacing is too large")
    u = np.linspace(-width / 2, width / 2, nu)
    v = np.linspace(-height / 2, height / 2, nv)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    uu, vv = uu.ravel(), vv.ravel()
    zeros = np.zeros_like(uu)
    if orientation == "wall":
        vertices = np.column_stack([zeros, uu, vv])
    else:
        vertices = np.column_stack([vv, uu, zeros])

    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    i, j = i.ravel(), j.ravel()
    a = i * nv + j
    b = (i + 1) * nv + j
    c = (i + 1) * nv + j + 1
    d = i * nv + j + 1
    alternate = (i + j) % 2 == 1
    first = np.where(alternate[:, None], np.column_stack([a, b, d]), np.column_stack([a, b, c]))
    second = np.where(alternate[:, None], np.column_stack([b, c, d]), np.column_stack([a, c, d]))
    faces = np.concatenate([first, second])
    p = vertices[faces]
    normal_now = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    wanted = {"wall": (1.0, 0.0, 0.0), "overhead": (0.0, 0.0, -1.0), "floor": (0.0, 0.0, 1.0)}[orientation]
    flip = normal_now @ np.array(wanted) < 0
    faces[flip] = faces[flip][:, ::-1]
    return Surface(
        vertices=vertices,
        faces=faces,
        region_id=np.zeros(len(vertices), dtype=np.int32),
        region_names=("panel",),
        chainage=uu,
        girth=vv - vv.min(),
        meta={"name": f"flat panel ({orientation})", "source": "panel", "units": "m",
              "recipe": {"width": width, "height": height, "spacing": spacing, "orientation": orientation}},
    )
