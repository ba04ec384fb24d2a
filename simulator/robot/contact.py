"""Clearance between the robot's convex collision shapes and the current tunnel surface.

The surface moves as concrete builds up, so the check runs against ``env.vertices`` as they are
at this step rather than a collision mesh baked once (which would go stale, and which pybullet
could only hold split into many pieces). One numba kernel does it all: it places each shape
(box, cylinder, sphere) from its link's pose, culls the environment's segments by their
current bounds (``seg_lo``/``seg_hi``) against the shape's box grown by the search reach, and
takes the exact signed distance from the shape to the surviving surface vertices (negative
inside the shape). Inside each segment, groups of runs of consecutive vertices
(:class:`VertexChunks`) are taken nearest first and skipped whole, group or run, when their
bounding sphere is farther than the best distance found so far. :func:`cached_clearances`
keeps each shape's last answer while it provably holds, and a shape that has moved a little
scans only the chunks its last full scan listed near it. The surface is sampled at its
vertices, so a shape face lying between vertices reads up to about 0.6 mesh spacings too far;
:func:`contact_margin` folds that into the touching threshold.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from simulator.environment.geometry import morton_codes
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
    """The collision shapes of the checked links, packed for :func:`cached_clearances`.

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
    """Compact patches of the surface's vertices, at two sizes, with bounding spheres.

    Inside a segment the Environment keeps its vertices in Morton order, so the vertices under
    one node of the octree of those codes are a consecutive run and lie in that node's cell.
    Each segment's run is cut along the octree into **groups** of at most ``GROUP`` vertices,
    and each group into **chunks** of at most ``CHUNK``: cells, so compact patches, where a
    cut by count alone would often join two distant parts of the curve. Before each query, the
    groups of the segments whose ``seg_version`` changed are compared with the vertex positions
    they were last seen at; a group with a vertex that moved gets its spheres refitted and is
    logged, so a contact answer is renewed when one of the few groups near a shape moved rather
    than whenever its segments changed.

    seg_group_ptr : (k+1,) int64, segment s owns groups seg_group_ptr[s]:seg_group_ptr[s+1]
    group_chunk_ptr : (g+1,) int64, group i holds chunks group_chunk_ptr[i]:group_chunk_ptr[i+1]
    chunk_start   : (c+1,) int64, chunk c holds vertices chunk_start[c]:chunk_start[c+1]
    center, radius : (c, 3) and (c,) float64, m: the chunks' spheres;  chunk_box (c, 6): their
                    boxes (lo, hi), around which the groups' spheres are fitted
    group_center, group_radius : (g, 3) and (g,) float64, m: the groups' spheres (each holds
                    its chunks' spheres)
    moved_log[:count[0]] : int64, the groups a vertex of which moved, in the order they did
    version (k,) int64, seen (n,) float64 : the segment versions and vertex thicknesses last
                    seen (:func:`refresh_groups` compares and updates them)
    vertex_group (n,) int64 : each vertex's group;  cursor (3,) int64 : how far into the
                    Environment's log of moved vertices the groups were last refreshed, in
                    which of its epochs, and a count of refreshes (group_mark's stamps);
                    group_mark, candidates (g,) int64 : workspaces of :func:`refresh_groups`
    """

    def __init__(self, env) -> None:
        rest = env.rest_vertices
        # min and max column by column: the same values as reducing (n, 3) over axis 0, which
        # numpy does far more slowly
        lo = np.array([rest[:, axis].min() for axis in range(3)])
        hi = np.array([rest[:, axis].max() for axis in range(3)])
        codes = morton_codes(rest, lo, hi).view(np.int64)  # 63 bits: the same values as int64
        group_start = _octree_runs(codes, env.seg_vertex_ptr, GROUP)
        self.chunk_start = _octree_runs(codes, group_start, CHUNK)
        self.seg_group_ptr = np.searchsorted(group_start[:-1], env.seg_vertex_ptr).astype(np.int64)
        self.group_chunk_ptr = np.searchsorted(self.chunk_start[:-1], group_start).astype(np.int64)
        self.chunk_group = np.repeat(np.arange(len(group_start) - 1, dtype=np.int64), np.diff(self.group_chunk_ptr))
        self.mark = np.zeros(len(group_start) - 1, dtype=np.int64)  # workspaces of cached_clearances
        self.span = np.zeros((len(group_start) - 1, 2), dtype=np.int64)
        self.center = np.zeros((len(self.chunk_start) - 1, 3))
        self.radius = np.zeros(len(self.chunk_start) - 1)
        self.chunk_box = np.zeros((len(self.chunk_start) - 1, 6))  # lo then hi, what groups fit around
        self.group_center = np.zeros((len(group_start) - 1, 3))
        self.group_radius = np.zeros(len(group_start) - 1)
        # the groups whose vertices moved, in order (moved_log[:count[0]]); a shape's memo
        # remembers how far into it it has looked
        self.moved_log = np.zeros(1024, dtype=np.int64)
        self.count = np.zeros(1, dtype=np.int64)
        self.version = np.full(env.n_segments, -1, dtype=np.int64)  # seg_version last seen
        self.seen = np.full(env.n_vertices, np.nan)  # thickness last seen; NaN: every group is new
        self.vertex_group = np.repeat(np.arange(len(group_start) - 1, dtype=np.int64), np.diff(group_start))
        self.cursor = np.array([0, -1, 0], dtype=np.int64)  # epoch -1: the first refresh compares everything
        self.group_mark = np.zeros(len(group_start) - 1, dtype=np.int64)
        self.candidates = np.zeros(len(group_start) - 1, dtype=np.int64)

    @property
    def moved_count(self) -> int:
        """How many entries of ``moved_log`` are in use."""
        return int(self.count[0])

    def grow(self) -> None:
        """Make room in the log for every group moving at once (:func:`refresh_groups`
        answered that it could overflow)."""
        self.moved_log = np.resize(self.moved_log, 2 * len(self.moved_log) + len(self.group_radius))


# a moving shape skips its scan only with this much of its bound to spare, m (far above the
# rounding of the distances, about 1e-15 m here)
CERTAIN_M = 1e-9
# how much farther than the warning distance a scan looks, m, so that a link moving a few
# millimetres a step can skip the next scans; a farther look costs every scan more, a nearer
# one makes more scans: of 0.1, 0.25 and 0.5 m, 0.25 measured the fewest scans and the least
# robot time on the replay bench (bench/RESULTS.md)
SCAN_SLACK_M = 0.25
# how much farther than its nearest vertex a full scan lists the chunks to look at first next
# time, m (a shape moving up to half of this since keeps finding its answer among them), and
# how many chunks such a list holds at most (a longer one is not kept)
LIST_SLACK_M = 0.1
LIST_CAP = 512

# most vertices per chunk and per group (octree cells of the Morton order); a segment's few
# dozen groups are culled first, so a shape far from the surface costs a few dozen sphere tests
# per segment instead of some hundreds
CHUNK = 32
GROUP = 512


@njit(cache=True)
def _octree_runs(codes, ptr, limit):
    """Cut each range ptr[i]:ptr[i+1] of ``codes`` (int64 Morton codes, ascending inside each
    range) along their octree into runs of at most ``limit`` vertices (fewer where a cell holds
    fewer); returns the runs' starts and the end, (r+1,) int64, ascending. A node is cut into
    the runs of equal child octant, so unsorted codes still give valid (if less compact) runs."""
    n = codes.shape[0]
    out = np.empty(n + ptr.shape[0], dtype=np.int64)
    count = 0
    stack_a = np.empty(n + 64, dtype=np.int64)
    stack_b = np.empty(n + 64, dtype=np.int64)
    stack_shift = np.empty(n + 64, dtype=np.int64)
    kids_a = np.empty(n + 64, dtype=np.int64)
    kids_b = np.empty(n + 64, dtype=np.int64)
    for r in range(ptr.shape[0] - 1):
        if ptr[r + 1] <= ptr[r]:
            continue
        top = 0
        stack_a[0], stack_b[0], stack_shift[0] = ptr[r], ptr[r + 1], 60
        top = 1
        while top > 0:
            top -= 1
            a, b, shift = stack_a[top], stack_b[top], stack_shift[top]
            if b - a <= limit or shift < 0:
                out[count] = a
                count += 1
                continue
            kids = 0
            i = a
            while i < b:
                octant = (codes[i] >> shift) & 7
                j = i + 1
                while j < b and (codes[j] >> shift) & 7 == octant:
                    j += 1
                kids_a[kids], kids_b[kids] = i, j
                kids += 1
                i = j
            for q in range(kids - 1, -1, -1):  # pushed last to first: popped in order
                stack_a[top], stack_b[top], stack_shift[top] = kids_a[q], kids_b[q], shift - 3
                top += 1
    out[count] = ptr[ptr.shape[0] - 1]
    return out[:count + 1]


@njit(cache=True)
def refresh_groups(seg_version, seen_version, seg_group_ptr, group_chunk_ptr, chunk_start, vertices, thickness,
                   seen, center, radius, chunk_box, group_center, group_radius, moved_log, moved_count, touched_log,
                   touched_total, touched_epoch, cursor, vertex_group, group_mark, candidates):
    """Refit the spheres of every group with a vertex that moved since ``seen`` (the
    thicknesses last seen, updated), looking only in the segments whose version differs from
    ``seen_version`` (updated); the groups are appended to ``moved_log`` after
    ``moved_count``, in group order. A vertex sits at its rest position plus its thickness
    along its rest normal, so it moved exactly when its thickness changed: one number to
    compare instead of three. Where the Environment's log of the vertices the concrete engine
    moved (touched_log, touched_total, touched_epoch; see ``Environment``) holds everything
    since the last refresh (``cursor``), only the groups of those vertices are compared; else
    every group of the changed segments. In a group that moved only the chunks with a vertex
    that moved are refitted (``chunk_box`` (c, 6) keeps each chunk's box, what the group's
    sphere is fitted around): the same spheres as refitting every chunk. Returns the new
    count, or -1 (changing nothing) when the log could overflow."""
    k = seg_version.shape[0]
    changed = 0
    for s in range(k):
        if seg_version[s] != seen_version[s]:
            changed += seg_group_ptr[s + 1] - seg_group_ptr[s]
    total = touched_total[0]
    if changed == 0:
        cursor[0], cursor[1] = total, touched_epoch[0]
        return moved_count
    if moved_count + changed > moved_log.shape[0]:
        return -1
    size = touched_log.shape[0]
    if cursor[1] == touched_epoch[0] and total - cursor[0] <= size:
        # every vertex that moved since the last refresh is in the log: its groups, in order
        cursor[2] += 1
        stamp = cursor[2]
        n_candidates = 0
        for i in range(cursor[0], total):
            g = vertex_group[touched_log[i % size]]
            if group_mark[g] != stamp:
                group_mark[g] = stamp
                candidates[n_candidates] = g
                n_candidates += 1
        groups = np.sort(candidates[:n_candidates])
        for s in range(k):
            seen_version[s] = seg_version[s]
    else:
        n_groups = 0
        for s in range(k):
            if seg_version[s] != seen_version[s]:
                seen_version[s] = seg_version[s]
                for g in range(seg_group_ptr[s], seg_group_ptr[s + 1]):
                    candidates[n_groups] = g
                    n_groups += 1
        groups = candidates[:n_groups]
    cursor[0], cursor[1] = total, touched_epoch[0]
    for g in groups:
        moved = False
        for c in range(group_chunk_ptr[g], group_chunk_ptr[g + 1]):
            first, last = chunk_start[c], chunk_start[c + 1]
            same = True
            for v in range(first, last):
                if thickness[v] != seen[v]:
                    same = False
                    break
            if same:
                continue
            # unsigned bounds: numba wraps a signed index it cannot prove non-negative, which
            # made this copy a gather and a scatter
            for v in range(np.uint64(first), np.uint64(last)):
                seen[v] = thickness[v]
            _chunk_sphere(c, chunk_start, vertices, center, radius, chunk_box)
            moved = True
        if moved:
            _group_sphere(g, group_chunk_ptr, center, radius, chunk_box, group_center, group_radius)
            moved_log[moved_count] = g
            moved_count += 1
    return moved_count


@njit(cache=True)
def drop_read(moved_log, count, memo_seen, list_ints):
    """Forget the entries of the log ``moved_log[:count[0]]`` that every shape has taken in
    (the least of ``memo_seen``); count and memo_seen (s,) int64 are lowered to match, and so
    are the positions of the lists (``list_ints``, see :func:`cached_clearances`) made after
    that; a list made before is dropped."""
    done = count[0]
    for s in range(memo_seen.shape[0]):
        done = min(done, memo_seen[s])
    rest = count[0] - done
    for e in range(rest):
        moved_log[e] = moved_log[done + e]
    count[0] = rest
    for s in range(memo_seen.shape[0]):
        memo_seen[s] -= done
        if list_ints[1, s] < done:
            list_ints[0, s] = -1
        list_ints[1, s] = max(list_ints[1, s] - done, 0)


@njit(cache=True)
def _chunk_sphere(c, chunk_start, vertices, center, radius, chunk_box):
    """Fit chunk c's box (chunk_box[c]: lo then hi) and bounding sphere (around the box's centre)."""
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
    chunk_box[c, 0], chunk_box[c, 1], chunk_box[c, 2] = lo0, lo1, lo2
    chunk_box[c, 3], chunk_box[c, 4], chunk_box[c, 5] = hi0, hi1, hi2


@njit(cache=True)
def _group_sphere(g, group_chunk_ptr, center, radius, chunk_box, group_center, group_radius):
    """Fit group g's sphere around its chunks' boxes and spheres."""
    glo0 = glo1 = glo2 = np.inf
    ghi0 = ghi1 = ghi2 = -np.inf
    for c in range(group_chunk_ptr[g], group_chunk_ptr[g + 1]):
        glo0, ghi0 = min(glo0, chunk_box[c, 0]), max(ghi0, chunk_box[c, 3])
        glo1, ghi1 = min(glo1, chunk_box[c, 1]), max(ghi1, chunk_box[c, 4])
        glo2, ghi2 = min(glo2, chunk_box[c, 2]), max(ghi2, chunk_box[c, 5])
    g0, g1, g2 = (glo0 + ghi0) / 2, (glo1 + ghi1) / 2, (glo2 + ghi2) / 2
    reach = 0.0
    for c in range(group_chunk_ptr[g], group_chunk_ptr[g + 1]):
        d0, d1, d2 = center[c, 0] - g0, center[c, 1] - g1, center[c, 2] - g2
        reach = max(reach, np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) + radius[c])
    group_center[g, 0], group_center[g, 1], group_center[g, 2] = g0, g1, g2
    group_radius[g] = reach


@njit(cache=True, inline="always")
def _rows(matrix):
    """A (3, 3) array's rows as a tuple of tuples of numbers. The scans take a shape's
    rotation in this form: an array handed to a function counts a reference up and down on
    every call, and the distance is called for every vertex looked at."""
    return ((matrix[0, 0], matrix[0, 1], matrix[0, 2]), (matrix[1, 0], matrix[1, 1], matrix[1, 2]),
            (matrix[2, 0], matrix[2, 1], matrix[2, 2]))


@njit(cache=True)
def _distance(kind, rot, cx, cy, cz, h0, h1, h2, x, y, z):
    """Signed distance from world point (x, y, z) to a shape centred at (cx, cy, cz) with
    rotation ``rot`` (its rows, as :func:`_rows` gives them); h0..h2 its dims (see
    :class:`ContactShapes`)."""
    px, py, pz = x - cx, y - cy, z - cz
    q0 = rot[0][0] * px + rot[1][0] * py + rot[2][0] * pz
    q1 = rot[0][1] * px + rot[1][1] * py + rot[2][1] * pz
    q2 = rot[0][2] * px + rot[1][2] * py + rot[2][2] * pz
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
def _overlapping(seg_lo, seg_hi, lo, hi, out):
    """The segments whose current bounds overlap the box lo/hi (3,), in order, into ``out``;
    returns their count. (One call a shape: a test called per segment would count a reference
    to each of its four arrays up and down every time.)"""
    count = 0
    for seg in range(seg_lo.shape[0]):
        if not (seg_lo[seg, 0] > hi[0] or seg_hi[seg, 0] < lo[0] or seg_lo[seg, 1] > hi[1]
                or seg_hi[seg, 1] < lo[1] or seg_lo[seg, 2] > hi[2] or seg_hi[seg, 2] < lo[2]):
            out[count] = seg
            count += 1
    return count


@njit(cache=True)
def _beyond(ext0, ext1, ext2, cx, cy, cz, x, y, z, r, reach):
    """Whether the ball at (x, y, z) of radius ``r`` lies, along some axis, wholly beyond the
    box cx..cz +- ext0..ext2 grown by ``reach`` + CERTAIN_M: then every point of it is farther
    than ``reach`` from anything inside the box (by more than rounding)."""
    return (abs(x - cx) - r > ext0 + reach + CERTAIN_M or abs(y - cy) - r > ext1 + reach + CERTAIN_M
            or abs(z - cz) - r > ext2 + reach + CERTAIN_M)


@njit(cache=True)
def _scan_shape(kd, rot, cx, cy, cz, d0, d1, d2, reach, candidates, count, seg_group_ptr, group_chunk_ptr,
                group_center, group_radius, chunk_start, chunk_center, chunk_radius, vertices, order, order_near):
    """(clearance m capped at ``reach``, nearest vertex or -1, n) of one placed shape, over
    the segments ``candidates[:count]`` that overlap its search box (:func:`_overlapping`);
    the n groups whose spheres come within reach are left in ``order[:n]``, nearest first.

    Distances are 1-Lipschitz, so a sphere's centre distance less its radius bounds every
    vertex inside it from below. The groups within reach are sorted by that bound and scanned
    nearest first; once a group's bound is no better than the best vertex found, the rest
    cannot be either. Inside a group, chunks whose bound is no better are skipped. Before
    those distances, spheres and vertices lying beyond the shape's bounding box grown by the
    distance to beat are passed over (a few comparisons instead of a distance), and a box's
    vertex whose squared outside distance is beyond the best one's square is passed over
    without its root: both only skip what the exact test would also reject.
    order (g,) int64 and order_near (g,) float64: workspaces.
    """
    ext0, ext1, ext2 = _extents(kd, rot, d0, d1, d2)
    best = reach
    best_vertex = -1
    n = 0
    for i in range(count):
        seg = candidates[i]
        for g in range(seg_group_ptr[seg], seg_group_ptr[seg + 1]):
            gx, gy, gz, gr = group_center[g, 0], group_center[g, 1], group_center[g, 2], group_radius[g]
            if _beyond(ext0, ext1, ext2, cx, cy, cz, gx, gy, gz, gr, reach):
                continue
            near = _distance(kd, rot, cx, cy, cz, d0, d1, d2, gx, gy, gz) - gr
            if near >= reach:
                continue
            n = _insert(order, order_near, n, g, near)
    for i in range(n):
        if order_near[i] >= best:
            break
        g = order[i]
        for chunk in range(group_chunk_ptr[g], group_chunk_ptr[g + 1]):
            best, best_vertex = _visit_chunk(kd, rot, cx, cy, cz, d0, d1, d2, ext0, ext1, ext2,
                                             _chunk(chunk, chunk_start, chunk_center, chunk_radius), vertices,
                                             best, best_vertex)
    return best, best_vertex, n


@njit(cache=True)
def _extents(kd, rot, d0, d1, d2):
    """Half extents (3 floats, m) of the axis-aligned box around a placed shape."""
    if kd == 0:
        h0, h1, h2 = d0, d1, d2
    elif kd == 1:
        h0, h1, h2 = d0, d0, d1
    else:
        h0, h1, h2 = d0, d0, d0
    return (abs(rot[0][0]) * h0 + abs(rot[0][1]) * h1 + abs(rot[0][2]) * h2,
            abs(rot[1][0]) * h0 + abs(rot[1][1]) * h1 + abs(rot[1][2]) * h2,
            abs(rot[2][0]) * h0 + abs(rot[2][1]) * h1 + abs(rot[2][2]) * h2)


@njit(cache=True, inline="always")
def _chunk(c, chunk_start, chunk_center, chunk_radius):
    """Chunk c's sphere (centre, radius) and its range of vertices, as numbers: what
    :func:`_visit_chunk` takes instead of the arrays, each of which it would count a
    reference to up and down on every call."""
    return chunk_center[c, 0], chunk_center[c, 1], chunk_center[c, 2], chunk_radius[c], chunk_start[c], chunk_start[c + 1]


@njit(cache=True)
def _visit_chunk(kd, rot, cx, cy, cz, d0, d1, d2, ext0, ext1, ext2, chunk, vertices, best, best_vertex):
    """(best, best_vertex) after looking at the vertices of a chunk (``chunk``: its
    :func:`_chunk`) that can be nearer than ``best`` (the chunk is passed over when its sphere
    cannot be)."""
    kx, ky, kz, kr, first, last = chunk
    if _beyond(ext0, ext1, ext2, cx, cy, cz, kx, ky, kz, kr, best):
        return best, best_vertex
    if _distance(kd, rot, cx, cy, cz, d0, d1, d2, kx, ky, kz) - kr >= best:
        return best, best_vertex
    for v in range(first, last):
        x, y, z = vertices[v, 0], vertices[v, 1], vertices[v, 2]
        if _beyond(ext0, ext1, ext2, cx, cy, cz, x, y, z, 0.0, best):
            continue
        if kd == 0 and best > 0.0:
            # outside the box its distance is the root of this (sqrt is monotonic and
            # correctly rounded; the factor covers the rounding of the square)
            px, py, pz = x - cx, y - cy, z - cz
            e0 = abs(rot[0][0] * px + rot[1][0] * py + rot[2][0] * pz) - d0
            e1 = abs(rot[0][1] * px + rot[1][1] * py + rot[2][1] * pz) - d1
            e2 = abs(rot[0][2] * px + rot[1][2] * py + rot[2][2] * pz) - d2
            if max(e0, 0.0) ** 2 + max(e1, 0.0) ** 2 + max(e2, 0.0) ** 2 > best * best * (1.0 + 1e-12):
                continue
        d = _distance(kd, rot, cx, cy, cz, d0, d1, d2, x, y, z)
        if d < best:
            best = d
            best_vertex = v
    return best, best_vertex


@njit(cache=True)
def _insert(order, order_near, n, g, near):
    """Insert group g with bound ``near`` into the sorted order[:n] (by bound, then group
    index: the order of a scan of every candidate segment); returns n + 1."""
    j = n
    while j > 0 and (order_near[j - 1] > near or (order_near[j - 1] == near and order[j - 1] > g)):
        order[j] = order[j - 1]
        order_near[j] = order_near[j - 1]
        j -= 1
    order[j] = g
    order_near[j] = near
    return n + 1


@njit(cache=True)
def _list_chunks(kd, rot, cx, cy, cz, d0, d1, d2, limit, order, order_near, n, group_chunk_ptr, chunk_center,
                 chunk_radius, out):
    """Write into ``out`` the chunks, group by group, of the groups order[:n] whose spheres
    come nearer than ``limit``; their count, or -1 when ``out`` is too short."""
    count = 0
    for i in range(n):
        if order_near[i] >= limit:
            break
        g = order[i]
        for chunk in range(group_chunk_ptr[g], group_chunk_ptr[g + 1]):
            if _distance(kd, rot, cx, cy, cz, d0, d1, d2, chunk_center[chunk, 0], chunk_center[chunk, 1],
                         chunk_center[chunk, 2]) - chunk_radius[chunk] < limit:
                if count == out.shape[0]:
                    return -1
                out[count] = chunk
                count += 1
    return count


@njit(cache=True)
def _rescan_listed(kd, rot, cx, cy, cz, d0, d1, d2, reach, listed, n_listed, chunk_group, moved_log, since,
                   moved_count, mark, span, group_chunk_ptr, group_center, group_radius, chunk_start, chunk_center,
                   chunk_radius, vertices, order, order_near):
    """A scan of one placed shape over only the chunks ``listed[:n_listed]`` (group by group)
    and the whole of every group logged as moved since position ``since``: (clearance m capped
    at ``reach``, nearest vertex or -1, n), visiting them in the order a full scan would, so
    that wherever every other vertex is farther than the answer, it is the full scan's answer.
    mark (g,) int64 zeros (left zeros); span (g, 2) int64 and order, order_near: workspaces."""
    for e in range(since, moved_count):
        mark[moved_log[e]] = 1
    n = 0
    i = 0
    while i < n_listed:
        g = chunk_group[listed[i]]
        j = i + 1
        while j < n_listed and chunk_group[listed[j]] == g:
            j += 1
        if mark[g] == 1:
            span[g, 0], span[g, 1] = -1, -1  # moved: the whole group
        else:
            span[g, 0], span[g, 1] = i, j
        mark[g] = 2
        near = _distance(kd, rot, cx, cy, cz, d0, d1, d2, group_center[g, 0], group_center[g, 1],
                         group_center[g, 2]) - group_radius[g]
        if near < reach:
            n = _insert(order, order_near, n, g, near)
        i = j
    for e in range(since, moved_count):
        g = moved_log[e]
        if mark[g] == 1:
            mark[g] = 2
            span[g, 0], span[g, 1] = -1, -1
            near = _distance(kd, rot, cx, cy, cz, d0, d1, d2, group_center[g, 0], group_center[g, 1],
                             group_center[g, 2]) - group_radius[g]
            if near < reach:
                n = _insert(order, order_near, n, g, near)
    for e in range(since, moved_count):
        mark[moved_log[e]] = 0
    for i in range(n_listed):
        mark[chunk_group[listed[i]]] = 0
    ext0, ext1, ext2 = _extents(kd, rot, d0, d1, d2)
    best = reach
    best_vertex = -1
    for i in range(n):
        if order_near[i] >= best:
            break
        g = order[i]
        if span[g, 0] < 0:
            for chunk in range(group_chunk_ptr[g], group_chunk_ptr[g + 1]):
                best, best_vertex = _visit_chunk(kd, rot, cx, cy, cz, d0, d1, d2, ext0, ext1, ext2,
                                                 _chunk(chunk, chunk_start, chunk_center, chunk_radius), vertices,
                                                 best, best_vertex)
        else:
            for m in range(span[g, 0], span[g, 1]):
                best, best_vertex = _visit_chunk(kd, rot, cx, cy, cz, d0, d1, d2, ext0, ext1, ext2,
                                                 _chunk(listed[m], chunk_start, chunk_center, chunk_radius), vertices,
                                                 best, best_vertex)
    return best, best_vertex, n


@njit(cache=True)
def cached_clearances(
    link_pos, link_rot, link_slot, kind, local_pos, local_rot, dims, reach, slack,
    seg_lo, seg_hi, seg_group_ptr, group_chunk_ptr, group_center, group_radius, chunk_start,
    chunk_center, chunk_radius, vertices, moved_log, moved_count,
    memo_center, memo_rot, memo_bound, memo_seen, memo_candidate, memo_valid, out_distance, out_vertex,
    chunk_group, mark, span, list_chunks, list_pose, list_ints,
):
    """Signed clearance of each shape to the nearest surface vertex, capped at ``reach``,
    re-scanning only the shapes whose answer can have changed.

    link_pos  : (L, 3) float64 m, link_rot : (L, 3, 3) link frames in the world
    link_slot, kind, local_pos, local_rot, dims : see :class:`ContactShapes`
    reach     : float m, vertices farther than this are not looked at
    slack     : float m, how much farther a scan looks, to let a moving shape skip scans
    seg_lo, seg_hi : (k, 3) float64 current segment bounds
    seg_group_ptr ... chunk_radius : see :class:`VertexChunks`
    vertices  : (n, 3) float64 m, the current surface
    moved_log[:moved_count] : (int64) the groups whose vertices moved, in the order they did
                (:attr:`VertexChunks.moved_log`)

    A scan looks ``reach + slack`` far and keeps the distance B of the nearest vertex it saw
    (or reach + slack): every vertex is at least B from the shape as it was then. The answer it
    gives is the nearest vertex if nearer than ``reach`` (the same vertex and distance a scan
    limited to ``reach`` finds: the groups beyond reach come after all nearer ones in its
    order and can only hold farther vertices), and (``reach``, -1) otherwise. A shape keeps
    its answer without a scan, exactly, when

    * its centre and rotation are bit for bit those of its last scan and no group that moved
      since was within reach + slack of it then or is now: the scan would repeat exactly; or
    * it has moved, but by so little that B less the most any point of it has moved
      (``|dc| + |dR|_F * rho``, rho the shape's radius about its centre; distances are
      1-Lipschitz) is still at least ``reach``, and every group that moved since the scan is
      at least B from the shape as it was then: the answer is (``reach``, -1).

    memo_center (s, 3), memo_rot (s, 3, 3) float64 the pose of the last scan, memo_bound (s,)
    its B, memo_seen (s,) int64 (how much of the log the shape has taken in), memo_candidate
    (s, g) bool (the groups within reach + slack at its last scan), memo_valid (s,) bool: each
    shape's last scan (updated here)
    out_distance : (s,) float64 clearance m (``reach`` when nothing is nearer), out_vertex : (s,)
    int64 the nearest vertex (-1 when none within reach): written, and holding the last answers
    on entry

    A shape that must scan again looks first at a list made at its last full scan: the chunks
    whose spheres came within ``L = min(B + LIST_SLACK_M, reach + slack)`` of it (every other
    vertex was at least L away then). Having moved by at most t since (as above), every vertex
    off the list that has not moved is at least L - t away now; so a scan of the listed chunks
    and of the groups moved since, in a full scan's order, that finds its nearest vertex closer
    than L - t (by CERTAIN_M) has found the full scan's answer, vertex for vertex (every vertex
    left out is farther). Otherwise, or without a list, it scans in full and lists anew.
    chunk_group (c,) int64 each chunk's group; mark (g,) int64 zeros and span (g, 2) int64
    workspaces; list_chunks (s, LIST_CAP) int64, list_pose (s, 13) float64 (centre, rotation
    and L of the full scan that made the list), list_ints (2, s) int64 (list length, -1 for
    none; the log position it was made at): updated here.
    Returns the number of shapes scanned.
    """
    s_count = link_slot.shape[0]
    k = seg_group_ptr.shape[0] - 1
    far = reach + slack
    order = np.empty(group_radius.shape[0], dtype=np.int64)
    order_near = np.empty(group_radius.shape[0])
    centers = np.empty((s_count, 3))
    rots = np.empty((s_count, 3, 3))
    lo = np.empty((s_count, 3))
    hi = np.empty((s_count, 3))
    _place_shapes(link_pos, link_rot, link_slot, kind, local_pos, local_rot, dims, far, centers, rots, lo, hi)
    candidates = np.empty(k, dtype=np.int64)
    scanned = 0
    for s in range(s_count):
        kd, d0, d1, d2 = kind[s], dims[s, 0], dims[s, 1], dims[s, 2]
        cx, cy, cz = centers[s, 0], centers[s, 1], centers[s, 2]
        # views and rows taken once: a view made inside a loop, or an array handed to a
        # function, costs a reference count each time
        rot, box_lo, box_hi, then_rot = _rows(rots[s]), lo[s], hi[s], _rows(memo_rot[s])
        if kd == 0:
            rho = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        elif kd == 1:
            rho = np.sqrt(d0 * d0 + d1 * d1)
        else:
            rho = 0.0
        keep = memo_valid[s]
        if keep:
            moved2 = 0.0
            turned2 = 0.0
            for i in range(3):
                moved2 += (centers[s, i] - memo_center[s, i]) ** 2
                for j in range(3):
                    turned2 += (rots[s, i, j] - memo_rot[s, i, j]) ** 2
            if moved2 == 0.0 and turned2 == 0.0:
                for e in range(memo_seen[s], moved_count):
                    g = moved_log[e]
                    if memo_candidate[s, g] or _distance(kd, rot, cx, cy, cz, d0, d1, d2, group_center[g, 0],
                                                         group_center[g, 1], group_center[g, 2]) - group_radius[g] < far:
                        keep = False
                        break
            else:
                travel = np.sqrt(moved2) + np.sqrt(turned2) * rho
                bound = memo_bound[s]
                keep = bound - travel - CERTAIN_M >= reach
                if keep:
                    mx, my, mz = memo_center[s, 0], memo_center[s, 1], memo_center[s, 2]
                    for e in range(memo_seen[s], moved_count):
                        g = moved_log[e]
                        if _distance(kd, then_rot, mx, my, mz, d0, d1, d2, group_center[g, 0], group_center[g, 1],
                                     group_center[g, 2]) - group_radius[g] < bound:
                            keep = False
                            break
                if keep:
                    out_distance[s], out_vertex[s] = reach, -1
        memo_seen[s] = moved_count
        if keep:
            continue
        listed = False
        if list_ints[0, s] >= 0:
            moved2 = 0.0
            turned2 = 0.0
            for i in range(3):
                moved2 += (centers[s, i] - list_pose[s, i]) ** 2
                for j in range(3):
                    turned2 += (rots[s, i, j] - list_pose[s, 3 + 3 * i + j]) ** 2
            travel = np.sqrt(moved2) + np.sqrt(turned2) * rho
            if 2.0 * travel < LIST_SLACK_M:  # else the list would hardly hold the answer
                best, vertex, n_near = _rescan_listed(
                    kd, rot, cx, cy, cz, d0, d1, d2, far, list_chunks[s], list_ints[0, s], chunk_group, moved_log,
                    list_ints[1, s], moved_count, mark, span, group_chunk_ptr, group_center, group_radius,
                    chunk_start, chunk_center, chunk_radius, vertices, order, order_near,
                )
                listed = best < list_pose[s, 12] - travel - CERTAIN_M
        if not listed:
            count = _overlapping(seg_lo, seg_hi, box_lo, box_hi, candidates)
            best, vertex, n_near = _scan_shape(
                kd, rot, cx, cy, cz, d0, d1, d2, far, candidates, count, seg_group_ptr, group_chunk_ptr,
                group_center, group_radius, chunk_start, chunk_center, chunk_radius, vertices, order, order_near,
            )
            limit = min(best + LIST_SLACK_M, far)
            list_ints[0, s] = _list_chunks(kd, rot, cx, cy, cz, d0, d1, d2, limit, order, order_near, n_near,
                                           group_chunk_ptr, chunk_center, chunk_radius, list_chunks[s])
            list_ints[1, s] = moved_count
            for i in range(3):
                list_pose[s, i] = centers[s, i]
                for j in range(3):
                    list_pose[s, 3 + 3 * i + j] = rots[s, i, j]
            list_pose[s, 12] = limit
        memo_bound[s] = best
        if best < reach:
            out_distance[s], out_vertex[s] = best, vertex
        else:
            out_distance[s], out_vertex[s] = reach, -1
        memo_candidate[s, :] = False
        for i in range(n_near):
            memo_candidate[s, order[i]] = True
        memo_center[s] = centers[s]
        memo_rot[s] = rots[s]
        memo_valid[s] = True
        scanned += 1
    return scanned
