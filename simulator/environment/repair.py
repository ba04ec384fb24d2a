"""Checks of a builder's Surface and the repairs that are safe to make before it is segmented.

:func:`check_shapes` refuses a surface whose arrays cannot describe a mesh (wrong shapes, indices
or region ids out of range, bad region names); :func:`repair_surface` runs it, then removes
what a usable mesh must not have (triangles touching non-finite vertices, degenerate, duplicate
and non-manifold triangles, unreferenced vertices), makes adjacent triangles agree in winding,
and refuses a mesh that would lose too much. Both raise :class:`SurfaceError` with a message
that says what is wrong and where; :class:`~simulator.environment.mesh.Environment` reports it
as its MeshError.
"""

from __future__ import annotations

import numpy as np

from simulator.environment.geometry import face_areas
from simulator.environment.surface import Surface

MAX_REPAIRED_FACE_SHARE = 0.10
"""A mesh that would lose more than this share of its triangles to repairs is refused."""


class SurfaceError(ValueError):
    """A surface that fails the checks or is too broken to repair; the message says what is
    wrong and where."""


def _plural(count: int, word: str) -> str:
    if count == 1:
        return f"{count} {word}"
    return f"{count} {word[:-1] + 'ices' if word.endswith('vertex') else word + 's'}"


def _edge_keys(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Directed edges of ``faces`` as (3m,) int64 keys of the sorted pair, and the direction.

    Returns (key, forward): ``key = lo * n + hi`` and ``forward`` True where the edge runs
    lo -> hi in the face's winding. Edge ``3 * f + j`` runs from corner j to corner j + 1.
    """
    a = faces.astype(np.int64)
    b = np.roll(a, -1, axis=1)
    lo = np.minimum(a, b).ravel()
    hi = np.maximum(a, b).ravel()
    return lo * n_vertices + hi, (a.ravel() == lo)


def check_shapes(surface: Surface) -> None:
    v, f = surface.vertices, surface.faces
    if v.ndim != 2 or v.shape[1] != 3:
        raise SurfaceError(f"vertices must have shape (n, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise SurfaceError(f"faces must have shape (m, 3), got {f.shape}")
    n = len(v)
    if n < 3 or len(f) == 0:
        raise SurfaceError(f"the mesh is empty ({_plural(n, 'vertex')}, {_plural(len(f), 'triangle')})")
    for name in ("region_id", "chainage", "girth"):
        shape = getattr(surface, name).shape
        if shape != (n,):
            raise SurfaceError(f"{name} must have one value per vertex, shape ({n},), got {shape}")
    names = surface.region_names
    if not names or any(not isinstance(x, str) or not x for x in names) or len(set(names)) != len(names):
        raise SurfaceError(f"region_names must be distinct non-empty strings, got {names!r}")
    bad_region = (surface.region_id < 0) | (surface.region_id >= len(names))
    if bad_region.any():
        raise SurfaceError(
            f"{_plural(int(bad_region.sum()), 'vertex')} have a region id outside 0..{len(names) - 1} "
            f"(first: vertex {int(np.flatnonzero(bad_region)[0])})"
        )
    if f.min() < 0 or f.max() >= n:
        bad = int(np.flatnonzero((f < 0).any(axis=1) | (f >= n).any(axis=1))[0])
        raise SurfaceError(
            f"triangle {bad} refers to vertex {f[bad].tolist()}, but there are only {n} vertices; "
            "the file is corrupt"
        )


def _fix_winding(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, int]:
    """Make adjacent triangles agree in winding; each connected part keeps its majority's.

    faces : (m, 3) int32, manifold (every edge in at most two triangles)
    Returns the faces (flipped where needed) and how many were flipped.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    m = len(faces)
    key, forward = _edge_keys(faces, n_vertices)
    order = np.argsort(key, kind="stable")
    skey = key[order]
    pair = np.flatnonzero(skey[1:] == skey[:-1])
    fa, fb = order[pair] // 3, order[pair + 1] // 3
    # adjacent triangles are consistent when they run their shared edge in opposite directions
    same_direction = forward[order[pair]] == forward[order[pair + 1]]
    if not same_direction.any():
        return faces, 0
    graph = coo_matrix(
        (np.where(same_direction, 2, 1).astype(np.int8), (fa, fb)), shape=(m, m)
    ).tocsr()
    graph = graph + graph.T
    n_parts, part = connected_components(graph, directed=False)
    # the flip of a triangle is the parity of disagreeing edges on its BFS-tree path to the root
    parent = np.arange(m)
    for root in np.unique(part, return_index=True)[1]:
        visit, pred = breadth_first_order(graph, root, directed=False, return_predecessors=True)
        parent[visit[1:]] = pred[visit[1:]]
    child = np.flatnonzero(parent != np.arange(m))
    flip = np.zeros(m, dtype=bool)
    flip[child] = np.asarray(graph[child, parent[child]]).ravel() == 2
    ancestor = parent.copy()
    while True:
        further = ancestor[ancestor]
        if (further == ancestor).all():
            break
        flip = flip ^ flip[ancestor]
        ancestor = further
    for p in range(n_parts):
        members = part == p
        if flip[members].sum() * 2 > members.sum():
            flip[members] = ~flip[members]
    fixed = faces.copy()
    fixed[flip] = fixed[flip][:, ::-1]
    return fixed, int(flip.sum())


def repair_surface(surface: Surface) -> tuple[Surface, list[str]]:
    """Validate ``surface`` and repair what can be repaired safely.

    Removed: triangles touching non-finite vertices, degenerate triangles (a repeated corner or
    zero area), duplicate triangles (same three corners in any order), triangles beyond the
    first two on a non-manifold edge, and vertices no triangle uses. Flipped: triangles whose
    winding disagrees with their neighbours'. Refused with :class:`SurfaceError`: wrong shapes,
    out-of-range indices or region ids, non-finite chainage or girth, an empty result, or a mesh
    that would lose more than ``MAX_REPAIRED_FACE_SHARE`` of its triangles.

    Returns the repaired surface and one plain sentence per repair made.
    """
    check_shapes(surface)
    vertices, faces = surface.vertices, surface.faces
    n, m0 = len(vertices), len(faces)
    repairs: list[str] = []

    finite = np.isfinite(vertices).all(axis=1)
    keep = finite[faces].all(axis=1)
    if not keep.all():
        repairs.append(
            f"removed {_plural(int((~keep).sum()), 'triangle')} touching "
            f"{_plural(int((~finite).sum()), 'vertex')} with NaN or infinite coordinates"
        )
        faces = faces[keep]

    first_edge = np.linalg.norm(vertices[faces[:, 1]] - vertices[faces[:, 0]], axis=1)
    scale = float(np.median(first_edge)) if len(faces) else 1.0
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    degenerate = repeated | (face_areas(vertices, faces) <= 1e-10 * scale * scale)
    if degenerate.any():
        repairs.append(
            f"removed {_plural(int(degenerate.sum()), 'degenerate triangle')} (zero area or a repeated corner)"
        )
        faces = faces[~degenerate]

    import trimesh  # here, not at the top: a station loading a stored environment never needs it

    unique = np.sort(trimesh.grouping.unique_rows(np.sort(faces, axis=1))[0])
    if len(unique) < len(faces):
        repairs.append(f"removed {_plural(len(faces) - len(unique), 'duplicate triangle')}")
        faces = faces[unique]

    key, _ = _edge_keys(faces, n)
    order = np.argsort(key, kind="stable")
    skey = key[order]
    starts = np.r_[0, np.flatnonzero(skey[1:] != skey[:-1]) + 1]
    rank = np.arange(len(skey)) - np.repeat(starts, np.diff(np.r_[starts, len(skey)]))
    extra = np.zeros(len(faces), dtype=bool)
    extra[order[rank >= 2] // 3] = True
    if extra.any():
        n_edges = int(np.unique(skey[rank >= 2]).size)
        repairs.append(
            f"removed {_plural(int(extra.sum()), 'triangle')} beyond the first two on "
            f"{_plural(n_edges, 'non-manifold edge')}"
        )
        faces = faces[~extra]

    if len(faces) == 0 or len(faces) < (1.0 - MAX_REPAIRED_FACE_SHARE) * m0:
        raise SurfaceError(
            f"the mesh is too broken to use: repairs would remove {m0 - len(faces)} of {m0} triangles "
            f"({'; '.join(repairs)})"
        )

    faces, flipped = _fix_winding(np.ascontiguousarray(faces, dtype=np.int32), n)
    if flipped:
        repairs.append(f"flipped {_plural(flipped, 'triangle')} whose winding disagreed with their neighbours")

    used = np.zeros(n, dtype=bool)
    used[faces.ravel()] = True
    if not used.all():
        repairs.append(f"removed {_plural(int((~used).sum()), 'unreferenced vertex')}")
    remap = np.cumsum(used) - 1
    faces = remap[faces].astype(np.int32)
    for name in ("chainage", "girth"):
        values = getattr(surface, name)[used]
        if not np.isfinite(values).all():
            raise SurfaceError(f"{name} is NaN or infinite at {_plural(int((~np.isfinite(values)).sum()), 'vertex')}")
    repaired = Surface(
        vertices[used], faces, surface.region_id[used], surface.region_names,
        surface.chainage[used], surface.girth[used], dict(surface.meta),
    )
    return repaired, repairs
