"""Clearance between the robot's convex collision shapes and the current tunnel surface.

The surface moves as concrete builds up, so the check runs against ``env.vertices`` as they are
at this step rather than a collision mesh baked once (which would go stale, and which pybullet
could only hold split into many pieces). One numba kernel does it all: it places each shape
(box, cylinder, sphere) from its link's pose, culls the environment's segments by their
current bounds (``seg_lo``/``seg_hi``) against the shape's box grown by the search reach, and
takes the exact signed distance from the shape to the surviving surface vertices (negative
inside the shape). Inside each segment, runs of consecutive vertices
(:class:`VertexChunks`) are skipped whole when their bounding sphere is farther than the best
distance found so far. The surface is sampled at its vertices, so a shape face lying between
vertices reads up to about 0.6 mesh spacings too far; :func:`contact_margin` folds that into
the touching threshold.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from simulator.robot.spec import Shape

KIND = {"box": 0, "cylinder": 1, "sphere": 2}

# A shape face between surface vertices is at most the triangle's circumradius (edge / sqrt(3)
# for an equilateral triangle) from the nearest vertex; 0.6 edges covers it (geometry).
SPACING_FACTOR = 0.6


def contact_margin(spec_margin_m: float, median_edge_m: float) -> float:
    """Clearance below which a shape counts as touching, m: the model's margin, or the
    vertex-sampling error of a coarse mesh when that is larger."""
    return max(spec_margin_m, SPACING_FACTOR * median_edge_m)


class ContactShapes:
    """The collision shapes of the checked links, packed for :func:`shape_clearances`.

    link_slot : (s,) int64 index of each shape's link in the pose arrays
    kind      : (s,) int64 (0 box, 1 cylinder, 2 sphere)
    local_pos : (s, 3) float64 m, local_rot : (s, 3, 3) shape frame in the link frame
    dims      : (s, 3) float64 m: box half extents; cylinder (radius, half length, 0);
                sphere (radius, 0, 0)
    names     : link name of each shape
    """

    def __init__(self, shapes: list[Shape], slots: dict[str, int]) -> None:
        self.names = [shape.link for shape in shapes]
        self.link_slot = np.array([slots[shape.link] for shape in shapes], dtype=np.int64)
        self.kind = np.array([KIND[shape.kind] for shape in shapes], dtype=np.int64)
        self.local_pos = np.array([shape.xyz for shape in shapes], dtype=np.float64).reshape(-1, 3)
        self.local_rot = np.array([shape.rotation() for shape in shapes], dtype=np.float64).reshape(-1, 3, 3)
        dims = []
        for shape in shapes:
            if shape.kind == "box":
                dims.append([s / 2.0 for s in shape.size])
            elif shape.kind == "cylinder":
                dims.append([shape.size[0], shape.size[1] / 2.0, 0.0])
            else:
                dims.append([shape.size[0], 0.0, 0.0])
        self.dims = np.array(dims, dtype=np.float64).reshape(-1, 3)

    def __len__(self) -> int:
        return len(self.names)


class VertexChunks:
    """Runs of ``CHUNK`` consecutive vertices inside each segment, with bounding spheres.

    Inside a segment the Environment keeps its vertices in Morton order, so a run of
    consecutive vertices is a compact patch of surface. The spheres are refreshed for the
    segments whose ``seg_version`` changed (concrete moved their vertices) before each query.

    seg_chunk_ptr : (k+1,) int64, segment s owns chunks seg_chunk_ptr[s]:seg_chunk_ptr[s+1]
    chunk_start   : (c+1,) int64, chunk c holds vertices chunk_start[c]:chunk_start[c+1]
    center, radius : (c, 3) and (c,) float64, m
    """

    def __init__(self, env) -> None:
        counts = np.diff(env.seg_vertex_ptr)
        per_segment = -(-counts // CHUNK)
        self.seg_chunk_ptr = np.r_[0, np.cumsum(per_segment)].astype(np.int64)
        starts = [np.arange(env.seg_vertex_ptr[s], env.seg_vertex_ptr[s + 1], CHUNK) for s in range(len(counts))]
        self.chunk_start = np.r_[np.concatenate(starts) if starts else np.zeros(0), env.seg_vertex_ptr[-1]]
        self.chunk_start = self.chunk_start.astype(np.int64)
        self.center = np.zeros((len(self.chunk_start) - 1, 3))
        self.radius = np.zeros(len(self.chunk_start) - 1)
        self._version = np.full(len(counts), -1, dtype=np.int64)

    def refresh(self, env) -> bool:
        """Bring the spheres of changed segments up to date with ``env.vertices``; whether any
        segment had changed since the last refresh."""
        if np.array_equal(env.seg_version, self._version):
            return False
        changed = np.flatnonzero(env.seg_version != self._version)
        _chunk_spheres(changed, self.seg_chunk_ptr, self.chunk_start, env.vertices, self.center, self.radius)
        self._version[changed] = env.seg_version[changed]
        return True


# vertices per culling chunk; measured on the 1M-vertex tunnel of bench/robot.py, median contact
# check 0.31, 0.27, 0.30-0.32 and 0.38 ms for 16, 32, 64 and 128
CHUNK = 32


@njit(cache=True)
def _chunk_spheres(segments, seg_chunk_ptr, chunk_start, vertices, center, radius):
    for s in segments:
        for c in range(seg_chunk_ptr[s], seg_chunk_ptr[s + 1]):
            lo0 = lo1 = lo2 = np.inf
            hi0 = hi1 = hi2 = -np.inf
            for v in range(chunk_start[c], chunk_start[c + 1]):
                lo0, hi0 = min(lo0, vertices[v, 0]), max(hi0, vertices[v, 0])
                lo1, hi1 = min(lo1, vertices[v, 1]), max(hi1, vertices[v, 1])
                lo2, hi2 = min(lo2, vertices[v, 2]), max(hi2, vertices[v, 2])
            c0, c1, c2 = (lo0 + hi0) / 2, (lo1 + hi1) / 2, (lo2 + hi2) / 2
            r2 = 0.0
            for v in range(chunk_start[c], chunk_start[c + 1]):
                d0, d1, d2 = vertices[v, 0] - c0, vertices[v, 1] - c1, vertices[v, 2] - c2
                r2 = max(r2, d0 * d0 + d1 * d1 + d2 * d2)
            center[c, 0], center[c, 1], center[c, 2] = c0, c1, c2
            radius[c] = np.sqrt(r2)


@njit(cache=True)
def _distance(kind, rot, cx, cy, cz, h0, h1, h2, x, y, z):
    """Signed distance from world point (x, y, z) to a shape centred at (cx, cy, cz) with
    rotation ``rot`` (3, 3); h0..h2 its dims (see :class:`ContactShapes`)."""
    px, py, pz = x - cx, y - cy, z - cz
    q0 = rot[0, 0] * px + rot[1, 0] * py + rot[2, 0] * pz
    q1 = rot[0, 1] * px + rot[1, 1] * py + rot[2, 1] * pz
    q2 = rot[0, 2] * px + rot[1, 2] * py + rot[2, 2] * pz
    if kind == 0:
        e0, e1, e2 = abs(q0) - h0, abs(q1) - h1, abs(q2) - h2
        outside = np.sqrt(max(e0, 0.0) ** 2 + max(e1, 0.0) ** 2 + max(e2, 0.0) ** 2)
        return outside + min(max(e0, max(e1, e2)), 0.0)
    if kind == 1:
        radial = np.sqrt(q0 * q0 + q1 * q1) - h0
        axial = abs(q2) - h1
        outside = np.sqrt(max(radial, 0.0) ** 2 + max(axial, 0.0) ** 2)
        return outside + min(max(radial, axial), 0.0)
    return np.sqrt(q0 * q0 + q1 * q1 + q2 * q2) - h0


@njit(cache=True)
def _place_shapes(link_pos, link_rot, link_slot, kind, local_pos, local_rot, dims, reach, centers, rots, lo, hi):
    """World centre (s, 3), rotation (s, 3, 3) and search box lo/hi (s, 3) of every shape:
    its bounding box grown by ``reach`` (m)."""
    for s in range(link_slot.shape[0]):
        slot = link_slot[s]
        for i in range(3):
            c = link_pos[slot, i]
            for j in range(3):
                c += link_rot[slot, i, j] * local_pos[s, j]
            centers[s, i] = c
            for j in range(3):
                r = 0.0
                for m in range(3):
                    r += link_rot[slot, i, m] * local_rot[s, m, j]
                rots[s, i, j] = r
        if kind[s] == 0:
            h0, h1, h2 = dims[s, 0], dims[s, 1], dims[s, 2]
        elif kind[s] == 1:
            h0, h1, h2 = dims[s, 0], dims[s, 0], dims[s, 1]
        else:
            h0, h1, h2 = dims[s, 0], dims[s, 0], dims[s, 0]
        for i in range(3):
            half = abs(rots[s, i, 0]) * h0 + abs(rots[s, i, 1]) * h1 + abs(rots[s, i, 2]) * h2 + reach
            lo[s, i] = centers[s, i] - half
            hi[s, i] = centers[s, i] + half


@njit(cache=True)
def _overlaps(seg_lo, seg_hi, seg, lo, hi):
    """Whether segment ``seg``'s current bounds overlap the box lo/hi (3,)."""
    return not (seg_lo[seg, 0] > hi[0] or seg_hi[seg, 0] < lo[0] or seg_lo[seg, 1] > hi[1]
                or seg_hi[seg, 1] < lo[1] or seg_lo[seg, 2] > hi[2] or seg_hi[seg, 2] < lo[2])


@njit(cache=True)
def _scan_shape(kd, rot, cx, cy, cz, d0, d1, d2, lo, hi, reach, candidates, count,
                seg_lo, seg_hi, seg_chunk_ptr, chunk_start, chunk_center, chunk_radius, vertices):
    """(clearance m capped at ``reach``, nearest vertex or -1) of one placed shape, over the
    segments ``candidates[:count]`` that overlap its search box lo/hi (3,); the most
    promising chunk is scanned first so the bound prunes the rest hard."""
    best = reach
    best_vertex = -1
    first = -1
    first_near = reach
    for pass_ in range(2):
        for i in range(count):
            seg = candidates[i]
            if not _overlaps(seg_lo, seg_hi, seg, lo, hi):
                continue
            for chunk in range(seg_chunk_ptr[seg], seg_chunk_ptr[seg + 1]):
                if pass_ == 1 and chunk == first:
                    continue
                # every vertex of the chunk is at least this far away (distances are 1-Lipschitz)
                near = _distance(kd, rot, cx, cy, cz, d0, d1, d2, chunk_center[chunk, 0],
                                 chunk_center[chunk, 1], chunk_center[chunk, 2]) - chunk_radius[chunk]
                if pass_ == 0:
                    if near < first_near:
                        first_near, first = near, chunk
                    continue
                if near >= best:
                    continue
                for v in range(chunk_start[chunk], chunk_start[chunk + 1]):
                    d = _distance(kd, rot, cx, cy, cz, d0, d1, d2, vertices[v, 0], vertices[v, 1], vertices[v, 2])
                    if d < best:
                        best = d
                        best_vertex = v
        if pass_ == 0:
            if first < 0:
                break
            for v in range(chunk_start[first], chunk_start[first + 1]):
                d = _distance(kd, rot, cx, cy, cz, d0, d1, d2, vertices[v, 0], vertices[v, 1], vertices[v, 2])
                if d < best:
                    best = d
                    best_vertex = v
    return best, best_vertex


@njit(cache=True)
def shape_clearances(
    link_pos, link_rot, link_slot, kind, local_pos, local_rot, dims, reach,
    seg_lo, seg_hi, seg_chunk_ptr, chunk_start, chunk_center, chunk_radius, vertices,
    out_distance, out_vertex,
):
    """Signed clearance of each shape to the nearest surface vertex, capped at ``reach``.

    link_pos  : (L, 3) float64 m, link_rot : (L, 3, 3) link frames in the world
    link_slot, kind, local_pos, local_rot, dims : see :class:`ContactShapes`
    reach     : float m, vertices farther than this are not looked at
    seg_lo, seg_hi : (k, 3) float64 current segment bounds
    seg_chunk_ptr, chunk_start, chunk_center, chunk_radius : see :class:`VertexChunks`
    vertices  : (n, 3) float64 m, the current surface
    out_distance : (s,) float64 written: clearance m (``reach`` when nothing is nearer)
    out_vertex   : (s,) int64 written: the nearest vertex (-1 when none within reach)
    """
    s_count = link_slot.shape[0]
    k = seg_chunk_ptr.shape[0] - 1
    centers = np.empty((s_count, 3))
    rots = np.empty((s_count, 3, 3))
    lo = np.empty((s_count, 3))
    hi = np.empty((s_count, 3))
    _place_shapes(link_pos, link_rot, link_slot, kind, local_pos, local_rot, dims, reach, centers, rots, lo, hi)
    candidates = np.arange(k)
    for s in range(s_count):
        out_distance[s], out_vertex[s] = _scan_shape(
            kind[s], rots[s], centers[s, 0], centers[s, 1], centers[s, 2], dims[s, 0], dims[s, 1], dims[s, 2],
            lo[s], hi[s], reach, candidates, k, seg_lo, seg_hi, seg_chunk_ptr, chunk_start, chunk_center,
            chunk_radius, vertices,
        )


@njit(cache=True)
def cached_clearances(
    link_pos, link_rot, link_slot, kind, local_pos, local_rot, dims, reach,
    seg_lo, seg_hi, seg_version, seg_chunk_ptr, chunk_start, chunk_center, chunk_radius, vertices,
    memo_center, memo_rot, memo_version, memo_overlap, memo_valid, out_distance, out_vertex,
):
    """:func:`shape_clearances` that re-scans only the shapes whose answer can have changed.

    A shape's answer is a function of its world pose and of the segments its search box
    overlaps (their bounds, chunk spheres and vertices, which change only together with the
    segment's ``seg_version``). A shape keeps its last answer (``out_distance[s]``,
    ``out_vertex[s]``) when its centre and rotation are bit for bit those of the last scan and
    no segment that overlapped its box then, or overlaps it now, has a new version: the scan
    would repeat exactly, so the answer is exact, not a bound.

    seg_version : (k,) int64 the environment's segment versions
    memo_center (s, 3), memo_rot (s, 3, 3) float64, memo_version (s, k) int64, memo_overlap
    (s, k) bool, memo_valid (s,) bool: each shape's last scan (updated here)
    out_distance, out_vertex : as :func:`shape_clearances`; hold the last answers on entry
    Returns the number of shapes scanned.
    """
    s_count = link_slot.shape[0]
    k = seg_chunk_ptr.shape[0] - 1
    centers = np.empty((s_count, 3))
    rots = np.empty((s_count, 3, 3))
    lo = np.empty((s_count, 3))
    hi = np.empty((s_count, 3))
    _place_shapes(link_pos, link_rot, link_slot, kind, local_pos, local_rot, dims, reach, centers, rots, lo, hi)
    candidates = np.empty(k, dtype=np.int64)
    scanned = 0
    for s in range(s_count):
        same = memo_valid[s]
        for i in range(3):
            if not same:
                break
            if centers[s, i] != memo_center[s, i]:
                same = False
            for j in range(3):
                if rots[s, i, j] != memo_rot[s, i, j]:
                    same = False
        if same:
            for seg in range(k):
                if seg_version[seg] != memo_version[s, seg] and (
                        memo_overlap[s, seg] or _overlaps(seg_lo, seg_hi, seg, lo[s], hi[s])):
                    same = False
                    break
        if same:
            continue
        count = 0
        for seg in range(k):
            inside = _overlaps(seg_lo, seg_hi, seg, lo[s], hi[s])
            memo_overlap[s, seg] = inside
            memo_version[s, seg] = seg_version[seg]
            if inside:
                candidates[count] = seg
                count += 1
        out_distance[s], out_vertex[s] = _scan_shape(
            kind[s], rots[s], centers[s, 0], centers[s, 1], centers[s, 2], dims[s, 0], dims[s, 1], dims[s, 2],
            lo[s], hi[s], reach, candidates, count, seg_lo, seg_hi, seg_chunk_ptr, chunk_start, chunk_center,
            chunk_radius, vertices,
        )
        memo_center[s] = centers[s]
        memo_rot[s] = rots[s]
        memo_valid[s] = True
        scanned += 1
    return scanned


@njit(cache=True)
def quaternions_to_matrices(quats):
    """(L, 4) unit quaternions (x, y, z, w) -> (L, 3, 3) rotation matrices."""
    out = np.empty((quats.shape[0], 3, 3))
    for i in range(quats.shape[0]):
        x, y, z, w = quats[i, 0], quats[i, 1], quats[i, 2], quats[i, 3]
        out[i, 0, 0] = 1 - 2 * (y * y + z * z)
        out[i, 0, 1] = 2 * (x * y - z * w)
        out[i, 0, 2] = 2 * (x * z + y * w)
        out[i, 1, 0] = 2 * (x * y + z * w)
        out[i, 1, 1] = 1 - 2 * (x * x + z * z)
        out[i, 1, 2] = 2 * (y * z - x * w)
        out[i, 2, 0] = 2 * (x * z - y * w)
        out[i, 2, 1] = 2 * (y * z + x * w)
        out[i, 2, 2] = 1 - 2 * (x * x + y * y)
    return out
