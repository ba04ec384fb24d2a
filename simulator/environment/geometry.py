"""The numba kernels and numpy helpers that compute an Environment's geometry and layout.

Whole-mesh computations on plain arrays, none of which knows about the Environment that uses
them: Morton codes and the cutting of a surface into segment boxes in Morton order, triangle
cross products, area-weighted vertex normals (all of them, or the stale ones again), Voronoi
(mixed) vertex areas, triangle areas, the vertex-triangle and vertex-vertex adjacency, edge
lengths, the triangles touching each segment, each cluster's vertices, and the bounds of
clusters and of index ranges. The concrete engine updates what it moves incrementally with its
own kernels; these build everything from scratch.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from simulator.environment.surface import Surface

MORTON_BITS = 21
"""Bits per axis of the Morton codes (three axes interleaved fill 63 bits of an int64)."""


def morton_codes(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """63-bit Morton codes of ``points`` (k, 3) quantised over the box lo..hi, (k,) uint64.

    Each axis is quantised to ``floor((p - lo) / (hi - lo) * (2**21 - 1))``, clipped to
    0..2**21 - 1 (an empty extent counts as 1e-12 m); bit ``3 * i + axis`` of the code is bit
    ``i`` of the axis' value.
    """
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    lo = np.ascontiguousarray(lo, dtype=np.float64).reshape(3)
    span = np.maximum(np.asarray(hi, dtype=np.float64).reshape(3) - lo, 1e-12)
    return _morton_codes(points, lo, span).view(np.uint64)


@njit(cache=True)
def _morton_codes(points, lo, span):
    top = (1 << MORTON_BITS) - 1
    out = np.empty(points.shape[0], dtype=np.int64)
    for i in range(points.shape[0]):
        code = 0
        for axis in range(3):
            x = (points[i, axis] - lo[axis]) / span[axis] * top
            if x >= top:
                q = top
            elif x >= 1.0:
                q = int(x)
            else:  # below the box, or NaN
                q = 0
            code |= _spread3(q) << axis
        out[i] = code
    return out


@njit(cache=True, inline="always")
def _spread3(x):
    """The low 21 bits of ``x`` spread three apart (bit i to bit 3 i)."""
    x = (x | (x << 32)) & 0x1F00000000FFFF
    x = (x | (x << 16)) & 0x1F0000FF0000FF
    x = (x | (x << 8)) & 0x100F00F00F00F00F
    x = (x | (x << 4)) & 0x10C30C30C30C30C3
    x = (x | (x << 2)) & 0x1249249249249249
    return x


def segment_and_order(surface: Surface, segment_size: float) -> tuple[Surface, np.ndarray, np.ndarray]:
    """Cut the surface into segment boxes and reorder it so segments are contiguous.

    Returns the reordered surface, seg_vertex_ptr (k+1,) int64 and seg_face_ptr (k+1,) int64.
    A triangle is drawn by the segment holding most of its corners (the lowest on a three-way
    tie). Segments are numbered along the tunnel (y), then across (x), then up (z).
    """
    v = surface.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    cell = np.floor((v - lo) / segment_size).astype(np.int64)
    dims = cell.max(axis=0) + 1
    key = (cell[:, 1] * dims[0] + cell[:, 0]) * dims[2] + cell[:, 2]
    cells, vertex_segment = np.unique(key, return_inverse=True)
    morton = morton_codes(v, lo, hi)
    vorder = np.lexsort((morton, vertex_segment))
    new_index = np.empty(len(v), dtype=np.int64)
    new_index[vorder] = np.arange(len(v))
    faces = new_index[surface.faces].astype(np.int32)
    vseg = vertex_segment[vorder]
    s = vseg[faces]
    face_segment = np.where(
        (s[:, 0] == s[:, 1]) | (s[:, 0] == s[:, 2]), s[:, 0],
        np.where(s[:, 1] == s[:, 2], s[:, 1], s.min(axis=1)),
    )
    vs = v[vorder]
    fmorton = morton_codes(vs[faces].mean(axis=1), lo, hi)
    forder = np.lexsort((fmorton, face_segment))
    k = len(cells)
    seg_vertex_ptr = np.r_[0, np.cumsum(np.bincount(vseg, minlength=k))].astype(np.int64)
    seg_face_ptr = np.r_[0, np.cumsum(np.bincount(face_segment, minlength=k))].astype(np.int64)
    ordered = Surface(
        vs, faces[forder], surface.region_id[vorder], surface.region_names,
        surface.chainage[vorder], surface.girth[vorder], surface.meta,
    )
    return ordered, seg_vertex_ptr, seg_face_ptr


@njit(cache=True)
def face_cross(vertices, a, b, c):
    """(b − a) × (c − a) of one triangle: its normal scaled by twice its area, m².

    vertices : (n, 3) float64 m;  a, b, c : vertex indices, counter-clockwise
    """
    ux = vertices[b, 0] - vertices[a, 0]
    uy = vertices[b, 1] - vertices[a, 1]
    uz = vertices[b, 2] - vertices[a, 2]
    vx = vertices[c, 0] - vertices[a, 0]
    vy = vertices[c, 1] - vertices[a, 1]
    vz = vertices[c, 2] - vertices[a, 2]
    return uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals.

    vertices : (n, 3) float64, metres;  faces : (m, 3) int32
    Returns (n, 3) float64 unit vectors (0, 0, 1 where a vertex's triangles cancel out).
    """
    return _vertex_normals(np.ascontiguousarray(vertices, dtype=np.float64),
                           np.ascontiguousarray(faces, dtype=np.int32))


@njit(cache=True)
def _vertex_normals(vertices, faces):
    out = np.zeros(vertices.shape)
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        nx, ny, nz = face_cross(vertices, a, b, c)
        for corner in (a, b, c):
            out[corner, 0] += nx
            out[corner, 1] += ny
            out[corner, 2] += nz
    for v in range(out.shape[0]):
        length = math.sqrt(out[v, 0] ** 2 + out[v, 1] ** 2 + out[v, 2] ** 2)
        if length > 0.0:
            out[v, 0] /= length
            out[v, 1] /= length
            out[v, 2] /= length
        else:
            out[v, 0], out[v, 1], out[v, 2] = 0.0, 0.0, 1.0
    return out


@njit(cache=True)
def renormalise(vertices, faces, vf_ptr, vf_idx, normals, stale, stale_mark, count):
    """Recompute the area-weighted unit normals of the vertices ``stale[:count]`` from the
    current positions (a vertex whose triangles cancel out keeps its normal) and clear their
    ``stale_mark``."""
    for k in range(count):
        w = stale[k]
        nx = ny = nz = 0.0
        for e in range(vf_ptr[w], vf_ptr[w + 1]):
            f = vf_idx[e]
            fx, fy, fz = face_cross(vertices, faces[f, 0], faces[f, 1], faces[f, 2])
            nx += fx
            ny += fy
            nz += fz
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        if length > 0.0:
            normals[w, 0], normals[w, 1], normals[w, 2] = nx / length, ny / length, nz / length
        stale_mark[w] = False


def mixed_vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Voronoi (mixed) area of each vertex, after Meyer et al. (2003), m².

    vertices : (n, 3) float64, metres;  faces : (m, 3) int32
    Returns (n,) float64; the areas add up to the mesh's area. A non-obtuse triangle gives each
    corner its Voronoi share; an obtuse one gives half to the obtuse corner, a quarter to each
    of the others.
    """
    return _mixed_areas(np.ascontiguousarray(vertices, dtype=np.float64),
                        np.ascontiguousarray(faces, dtype=np.int32))


@njit(cache=True)
def _mixed_areas(vertices, faces):
    out = np.zeros(vertices.shape[0])
    edge = np.empty((3, 3))
    length2 = np.empty(3)
    cot = np.empty(3)
    for f in range(faces.shape[0]):
        for i in range(3):  # edge i is opposite corner i
            p, q = faces[f, (i + 1) % 3], faces[f, (i + 2) % 3]
            for axis in range(3):
                edge[i, axis] = vertices[q, axis] - vertices[p, axis]
            length2[i] = edge[i, 0] ** 2 + edge[i, 1] ** 2 + edge[i, 2] ** 2
        cx = edge[1, 1] * edge[2, 2] - edge[1, 2] * edge[2, 1]
        cy = edge[1, 2] * edge[2, 0] - edge[1, 0] * edge[2, 2]
        cz = edge[1, 0] * edge[2, 1] - edge[1, 1] * edge[2, 0]
        double = math.sqrt(cx * cx + cy * cy + cz * cz)
        area = 0.5 * double
        obtuse = -1
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            dot = edge[j, 0] * edge[k, 0] + edge[j, 1] * edge[k, 1] + edge[j, 2] * edge[k, 2]
            cot[i] = -dot / max(double, 1e-300)
            if cot[i] < 0.0:
                obtuse = i
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            if obtuse < 0:
                share = (length2[j] * cot[j] + length2[k] * cot[k]) / 8.0
            else:
                share = area * (0.5 if obtuse == i else 0.25)
            out[faces[f, i]] += share
    return out


@njit(cache=True)
def face_areas(vertices, faces):
    """Area of each triangle, m² (m,)."""
    out = np.empty(faces.shape[0])
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        nx, ny, nz = face_cross(vertices, a, b, c)
        out[f] = 0.5 * math.sqrt(nx * nx + ny * ny + nz * nz)
    return out


@njit(cache=True)
def vertex_faces(faces, n):
    """CSR of the triangles around each vertex, ascending: (ptr (n+1,) int64, idx (3m,) int32)."""
    ptr = np.zeros(n + 1, dtype=np.int64)
    for f in range(faces.shape[0]):
        for j in range(3):
            ptr[faces[f, j] + 1] += 1
    for v in range(n):
        ptr[v + 1] += ptr[v]
    fill = ptr[:-1].copy()
    idx = np.empty(ptr[n], dtype=np.int32)
    for f in range(faces.shape[0]):
        for j in range(3):
            v = faces[f, j]
            idx[fill[v]] = f
            fill[v] += 1
    return ptr, idx


@njit(cache=True)
def vertex_neighbours(faces, vf_ptr, vf_idx):
    """CSR of each vertex's neighbours over the triangle edges, ascending."""
    n = vf_ptr.shape[0] - 1
    mark = np.full(n, -1, dtype=np.int64)
    ptr = np.zeros(n + 1, dtype=np.int64)
    for v in range(n):
        count = 0
        for e in range(vf_ptr[v], vf_ptr[v + 1]):
            for j in range(3):
                w = faces[vf_idx[e], j]
                if w != v and mark[w] != v:
                    mark[w] = v
                    count += 1
        ptr[v + 1] = ptr[v] + count
    mark[:] = -1
    idx = np.empty(ptr[n], dtype=np.int32)
    for v in range(n):
        at = ptr[v]
        for e in range(vf_ptr[v], vf_ptr[v + 1]):
            for j in range(3):
                w = faces[vf_idx[e], j]
                if w != v and mark[w] != v:
                    mark[w] = v
                    idx[at] = w
                    at += 1
        _insertion_sort(idx, ptr[v], ptr[v + 1])
    return ptr, idx


@njit(cache=True, inline="always")
def _insertion_sort(values, start, stop):
    """Sort values[start:stop] in place; for the few neighbours of one vertex, where it beats
    a general sort's set-up many times over."""
    for i in range(start + 1, stop):
        value = values[i]
        j = i - 1
        while j >= start and values[j] > value:
            values[j + 1] = values[j]
            j -= 1
        values[j + 1] = value


@njit(cache=True)
def edge_lengths(vertices, vv_ptr, vv_idx):
    """Length of every edge once (from its lower-numbered end), m."""
    out = np.empty(vv_idx.shape[0] // 2 + 1)
    count = 0
    for v in range(vv_ptr.shape[0] - 1):
        for e in range(vv_ptr[v], vv_ptr[v + 1]):
            w = vv_idx[e]
            if w > v:
                dx = vertices[w, 0] - vertices[v, 0]
                dy = vertices[w, 1] - vertices[v, 1]
                dz = vertices[w, 2] - vertices[v, 2]
                out[count] = math.sqrt(dx * dx + dy * dy + dz * dz)
                count += 1
    return out[:count]


@njit(cache=True)
def segment_touch(vf_ptr, vf_idx, seg_vertex_ptr, n_faces):
    """CSR of the triangles touching each segment's vertices, ascending."""
    k = seg_vertex_ptr.shape[0] - 1
    mark = np.full(n_faces, -1, dtype=np.int64)
    ptr = np.zeros(k + 1, dtype=np.int64)
    for s in range(k):
        count = 0
        for v in range(seg_vertex_ptr[s], seg_vertex_ptr[s + 1]):
            for e in range(vf_ptr[v], vf_ptr[v + 1]):
                if mark[vf_idx[e]] != s:
                    mark[vf_idx[e]] = s
                    count += 1
        ptr[s + 1] = ptr[s] + count
    mark[:] = -1
    idx = np.empty(ptr[k], dtype=np.int32)
    for s in range(k):
        at = ptr[s]
        for v in range(seg_vertex_ptr[s], seg_vertex_ptr[s + 1]):
            for e in range(vf_ptr[v], vf_ptr[v + 1]):
                if mark[vf_idx[e]] != s:
                    mark[vf_idx[e]] = s
                    idx[at] = vf_idx[e]
                    at += 1
        idx[ptr[s]:ptr[s + 1]].sort()
    return ptr, idx


@njit(cache=True)
def cluster_bounds(vertices, faces, cluster_face_ptr):
    """Current (lo, hi) (c, 3) of each cluster's triangles."""
    c = cluster_face_ptr.shape[0] - 1
    lo = np.full((c, 3), np.inf)
    hi = np.full((c, 3), -np.inf)
    for i in range(c):
        for f in range(cluster_face_ptr[i], cluster_face_ptr[i + 1]):
            for j in range(3):
                v = faces[f, j]
                for axis in range(3):
                    lo[i, axis] = min(lo[i, axis], vertices[v, axis])
                    hi[i, axis] = max(hi[i, axis], vertices[v, axis])
    return lo, hi


def range_bounds(points: np.ndarray, ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-range min and max of ``points`` (p, 3) over the ranges ptr[i]:ptr[i+1] (empty -> +-inf)."""
    count = len(ptr) - 1
    lo = np.full((count, 3), np.inf)
    hi = np.full((count, 3), -np.inf)
    full = np.flatnonzero(ptr[1:] > ptr[:-1])
    if len(full):
        lo[full] = np.minimum.reduceat(points, ptr[full], axis=0)
        hi[full] = np.maximum.reduceat(points, ptr[full], axis=0)
    return lo, hi


def cluster_vertices(faces: np.ndarray, cluster_face_ptr: np.ndarray, n: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each cluster's vertices, each once, in order of first use by its triangles, and each
    triangle's corners as places in its cluster's list: (ptr (c+1,) int64, vertices int32, the
    cluster's in ``vertices[ptr[c]:ptr[c + 1]]``; corners (m, 3) uint8). The cone cast projects
    a cluster's vertices once rather than each triangle's corners (a vertex is a corner of up
    to six of the cluster's triangles). A cluster holds at most 85 triangles, so that its
    corners' places fit in uint8."""
    if len(cluster_face_ptr) > 1 and 3 * int(np.diff(cluster_face_ptr).max()) > 256:
        raise ValueError("a cluster's corners must fit in uint8 places")
    ptr = np.empty(len(cluster_face_ptr), dtype=np.int64)
    vertices = np.empty(3 * len(faces), dtype=np.int32)  # pages past the end are never touched
    corners = np.empty((len(faces), 3), dtype=np.uint8)
    used = _fill_cluster_vertices(faces, cluster_face_ptr, np.zeros(n, dtype=np.int32),
                                  np.empty(n, dtype=np.uint8), ptr, vertices, corners)
    return ptr, vertices[:used], corners


@njit(cache=True)
def _fill_cluster_vertices(faces, cluster_face_ptr, mark, place, ptr, vertices, corners):
    """The arrays of :func:`cluster_vertices` (mark, zeros, and place: (n,) workspaces);
    returns how many vertex entries there are."""
    ptr[0] = 0
    used = 0
    for c in range(cluster_face_ptr.shape[0] - 1):
        first = used
        for f in range(cluster_face_ptr[c], cluster_face_ptr[c + 1]):
            for j in range(3):
                v = faces[f, j]
                if mark[v] != c + 1:
                    mark[v] = c + 1
                    place[v] = used - first
                    vertices[used] = v
                    used += 1
                corners[f, j] = place[v]
        ptr[c + 1] = used
    return used
