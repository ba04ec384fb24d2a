"""Geometry of the in-scene overlays: the nozzle-path thread, drill targets and the aim marker.

All are emissive (unlit) triangles drawn after lighting, as rows of 7 float32: position (3, m)
and HDR rgba (4). The thread is a ribbon turned to face the eye, so it reads as a line of even
width from any side; older parts fade so the recent stroke stands out; it breaks where its
points do (a nan row). :func:`overlay_colour` is the thickness overlay's colour scale on the
CPU, for its legend. Targets (the balloons of
the manoeuvring drills) are shaded spheres; the aim marker is a ring on the surface at the hit
point, coloured by the potential adhesion (red = poor, green = good).
"""

from __future__ import annotations

import math

import numpy as np

THREAD_COLOUR = (1.0, 0.75, 0.1)
THREAD_WIDTH_M = 0.02


def thread(points: np.ndarray, eye: np.ndarray, width: float = THREAD_WIDTH_M,
           colour: tuple[float, float, float] = THREAD_COLOUR, intensity: float = 3.0
           ) -> np.ndarray:
    """Ribbon triangles (t, 7) float32 through the path ``points`` (k, 3), metres, oldest
    first; a row with a nan breaks the ribbon there (the pieces fade as one path)."""
    points = np.asarray(points, dtype=np.float64)
    gaps = ~np.isfinite(points).all(axis=1) if points.ndim == 2 else np.zeros(len(points), bool)
    if len(points) < 2:
        return np.zeros((0, 7), dtype=np.float32)
    age = np.linspace(0.25, 1.0, len(points))  # oldest dimmest
    pieces = [_ribbon(points[run], age[run], eye, width, colour, intensity)
              for run in np.split(np.arange(len(points)), np.flatnonzero(gaps))]
    return np.concatenate(pieces)


def _ribbon(points: np.ndarray, age: np.ndarray, eye: np.ndarray, width: float,
            colour: tuple[float, float, float], intensity: float) -> np.ndarray:
    """Ribbon triangles (6 (k-1), 7) float32 through ``points`` (k, 3) (a leading nan row is
    dropped), each point's colour scaled by its ``age`` (k,)."""
    keep = np.isfinite(points).all(axis=1)
    points, age = points[keep], age[keep]
    if len(points) < 2:
        return np.zeros((0, 7), dtype=np.float32)
    tangent = np.gradient(points, axis=0)
    to_eye = np.asarray(eye, dtype=np.float64) - points
    side = np.cross(tangent, to_eye)
    norm = np.linalg.norm(side, axis=1, keepdims=True)
    side = np.where(norm > 1e-12, side / np.maximum(norm, 1e-12), [0.0, 0.0, 1.0]) * (width / 2)
    left, right = points - side, points + side
    rgba = np.empty((len(points), 4))
    rgba[:, :3] = np.asarray(colour) * intensity * age[:, None]
    rgba[:, 3] = 1.0
    a, b = slice(0, -1), slice(1, None)
    corners = [left[a], right[a], left[b], left[b], right[a], right[b]]
    colours = [rgba[a], rgba[a], rgba[b], rgba[b], rgba[a], rgba[b]]
    tris = np.stack([np.hstack([p, c]) for p, c in zip(corners, colours, strict=True)], axis=1)
    return tris.reshape(-1, 7).astype(np.float32)


def _midpoint(v: list[np.ndarray], midpoints: dict[tuple[int, int], int], i: int, j: int) -> int:
    """Index of the unit-sphere point between v[i] and v[j], appended to ``v`` once."""
    key = (min(i, j), max(i, j))
    if key not in midpoints:
        m = v[i] + v[j]
        v.append(m / np.linalg.norm(m))
        midpoints[key] = len(v) - 1
    return midpoints[key]


def _sphere(subdivisions: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: vertices (v, 3), faces (f, 3)."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
             (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    v = [np.array(p, dtype=np.float64) / np.linalg.norm(p) for p in verts]
    for _ in range(subdivisions):
        midpoints: dict[tuple[int, int], int] = {}
        refined = []
        for a, b, c in faces:
            ab, bc, ca = (_midpoint(v, midpoints, i, j) for i, j in ((a, b), (b, c), (c, a)))
            refined += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = refined
    return np.array(v), np.array(faces)


UNIT_SPHERE = _sphere()


def target(centre: np.ndarray, radius: float, colour: tuple[float, float, float],
           intensity: float = 1.5) -> np.ndarray:
    """A shaded sphere (t, 7) float32: a drill target at ``centre`` (3,) of ``radius`` metres."""
    verts, faces = UNIT_SPHERE
    shade = 0.45 + 0.55 * np.clip(verts[:, 2] * 0.6 + 0.4, 0.0, 1.0)
    rows = np.empty((len(verts), 7))
    rows[:, :3] = np.asarray(centre) + verts * radius
    rows[:, 3:6] = np.asarray(colour) * intensity * shade[:, None]
    rows[:, 6] = 1.0
    return rows[faces.ravel()].astype(np.float32)


def aim_marker(point: np.ndarray, normal: np.ndarray, adhesion: float, radius: float = 0.15,
               segments: int = 32) -> np.ndarray:
    """A flat ring (6 segments, 7) float32 lying on the surface at ``point`` (3,), facing ``normal``."""
    normal = np.asarray(normal, dtype=np.float64)
    normal = normal / max(np.linalg.norm(normal), 1e-12)
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    angles = np.linspace(0.0, 2 * math.pi, segments + 1)
    ring = np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v
    centre = np.asarray(point, dtype=np.float64) + normal * 0.02
    outer, inner = centre + ring * radius, centre + ring * radius * 0.7
    good = float(np.clip(adhesion, 0.0, 1.0))
    rgba = np.array([2.0 * (1.0 - good), 2.0 * good, 0.2, 1.0])
    a, b = slice(0, -1), slice(1, None)
    quads = np.stack([outer[a], inner[a], outer[b], outer[b], inner[a], inner[b]], axis=1)
    rows = np.empty(quads.shape[:2] + (7,))
    rows[..., :3] = quads
    rows[..., 3:] = rgba
    return rows.reshape(-1, 7).astype(np.float32)


# the thickness overlay's colours (display rgb 0..1), as common.glsl's thickness_colour
OVERLAY_THIN = (0.05, 0.25, 1.0)
OVERLAY_HALF_WAY = (0.0, 0.75, 0.9)
OVERLAY_ON_TARGET = (0.1, 0.9, 0.15)
OVERLAY_THICK = (1.0, 0.08, 0.05)
BARE_ROCK = (0.45, 0.42, 0.40)  # what the legend shows for uncoloured rock (the rock's own tone)


def overlay_colour(ratio: np.ndarray, tolerance: float, assessed: bool = True) -> np.ndarray:
    """Display rgb (k, 3) 0..1 of the thickness overlay for thickness / target ``ratio`` (k,):
    blue when thin, cyan at half the target, green from the target to ``tolerance`` above it,
    red when too thick. Outside the assessed region (``assessed`` False) bare rock keeps its
    own colour (:data:`BARE_ROCK` here) and concrete fades in from the half-way colour."""
    r = np.clip(np.asarray(ratio, dtype=np.float64), 0.0, 2.0)[:, None]

    def ramps(x: np.ndarray) -> np.ndarray:
        thin, half, on, thick = (np.array(c) for c in (OVERLAY_THIN, OVERLAY_HALF_WAY,
                                                       OVERLAY_ON_TARGET, OVERLAY_THICK))
        return (thin + (half - thin) * np.clip(x * 2.0, 0.0, 1.0)
                + (on - half) * np.clip(x * 2.0 - 1.0, 0.0, 1.0)
                + (thick - on) * np.clip((x - 1.0 - tolerance) * 4.0, 0.0, 1.0))

    if assessed:
        return ramps(r)
    return np.array(BARE_ROCK) + (ramps(np.maximum(r, 0.5)) - BARE_ROCK) * np.clip(r * 2.0, 0.0, 1.0)
