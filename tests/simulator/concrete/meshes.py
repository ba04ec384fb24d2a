"""Small fixture meshes and a brute-force ray caster shared by the concrete tests."""

from __future__ import annotations

import functools

import numpy as np

from simulator.environment import procedural
from simulator.environment.mesh import Environment
from simulator.environment.panel import flat_panel


@functools.cache
def _tunnel() -> Environment:
    surface = procedural.horseshoe_tunnel(length=6.0, spacing=0.12, seed=2)
    return Environment.from_surface(surface, segment_size=1.5)


def tunnel() -> Environment:
    """A small rough horseshoe tunnel (6 m long, 0.12 m spacing), a fresh copy each call."""
    return _tunnel().copy()


@functools.cache
def _panel(orientation: str, spacing: float, size: float) -> Environment:
    return Environment.from_surface(flat_panel(size, size, spacing, orientation), segment_size=0.5)


def panel(orientation: str = "wall", spacing: float = 0.03, size: float = 1.5) -> Environment:
    """A flat panel Environment (wall: plane x = 0 facing +x; overhead: z = 0 facing down)."""
    return _panel(orientation, spacing, size).copy()


def brute_force_cast(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray,
                     dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of each ray against every triangle (Möller–Trumbore, float64, numpy).

    Returns (triangle (N,) int or -1, distance (N,) m or inf).
    """
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    e1, e2 = b - a, c - a
    tri = np.full(len(dirs), -1)
    dist = np.full(len(dirs), np.inf)
    for i, d in enumerate(dirs):
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = det != 0
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = origin - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (u <= 1) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        if hit.any():
            j = np.flatnonzero(hit)[np.argmin(t[hit])]
            tri[i], dist[i] = j, t[j]
    return tri, dist


def directions(axis: np.ndarray, ray_uv: np.ndarray) -> np.ndarray:
    """Unit ray directions (N, 3) of gnomonic coordinates ``ray_uv`` around ``axis``."""
    from simulator.concrete.jet import orthonormal_basis

    e1, e2, axis = orthonormal_basis(axis / np.linalg.norm(axis))
    d = axis + ray_uv[:, :1] * e1 + ray_uv[:, 1:] * e2
    return d / np.linalg.norm(d, axis=1)[:, None]
