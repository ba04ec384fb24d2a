"""Mesh checks shared by the environment tests: boundary loops, edge lengths, orientation."""

from __future__ import annotations

import numpy as np


def edges_with_counts(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (e, 2) and how many triangles use each (e,)."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    return np.unique(edges, axis=0, return_counts=True)


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Vertex indices of each closed loop of boundary edges (edges used by one triangle)."""
    edges, counts = edges_with_counts(faces)
    boundary = edges[counts == 1]
    neighbours: dict[int, list[int]] = {}
    for a, b in boundary:
        neighbours.setdefault(int(a), []).append(int(b))
        neighbours.setdefault(int(b), []).append(int(a))
    loops, seen = [], set()
    for start in neighbours:
        if start in seen:
            continue
        loop, previous, current = [start], None, start
        seen.add(start)
        while True:
            options = [v for v in neighbours[current] if v != previous and v not in seen]
            if not options:
                break
            previous, current = current, options[0]
            seen.add(current)
            loop.append(current)
        loops.append(np.array(loop))
    return loops


def edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Length of every unique edge, metres."""
    edges, _ = edges_with_counts(faces)
    return np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals of the triangles (right-hand rule on the vertex order)."""
    v = vertices[faces]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def is_manifold(faces: np.ndarray) -> bool:
    """Every edge shared by at most two triangles, and consistently wound where shared."""
    _, counts = edges_with_counts(faces)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, directed_counts = np.unique(directed, axis=0, return_counts=True)
    return bool(counts.max() <= 2 and directed_counts.max() == 1)
