"""The plain surface every environment builder produces, before it becomes an Environment.

Coordinate frame used throughout the simulator (right-handed, metres):

* ``x`` across the tunnel; looking towards the face, the left wall is at negative x,
* ``y`` along the tunnel axis (chainage grows towards the face),
* ``z`` up; the invert (floor) of a procedural tunnel lies at z = 0.

For a curved tunnel ``chainage`` and ``girth`` are measured along the curved axis; they are the
unwrapped coordinates used for thickness maps and chainage regions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Surface:
    """A triangle mesh with per-vertex regions and unwrapped coordinates.

    vertices     : (n, 3) float64, metres
    faces        : (m, 3) int32, counter-clockwise seen from the open (air) side, so face
                   normals point out of the rock into the tunnel
    region_id    : (n,) int32, index into ``region_names``
    region_names : tuple of str, e.g. ("invert", "left_wall", "crown", "right_wall", "face")
    chainage     : (n,) float64, metres along the tunnel axis
    girth        : (n,) float64, metres around the profile (0 at the left wall foot, growing
                   over the crown to the right wall foot); on the face, the profile coordinate
    meta         : free JSON-serialisable metadata (name, source, units, recipe, ...)
    """

    vertices: np.ndarray
    faces: np.ndarray
    region_id: np.ndarray
    region_names: tuple[str, ...]
    chainage: np.ndarray
    girth: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int32)
        self.region_id = np.ascontiguousarray(self.region_id, dtype=np.int32)
        self.chainage = np.ascontiguousarray(self.chainage, dtype=np.float64)
        self.girth = np.ascontiguousarray(self.girth, dtype=np.float64)
        self.region_names = tuple(self.region_names)
