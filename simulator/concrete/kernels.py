"""The numba kernels of the spray: cone ray casting, deposition, fall-out, normals and bounds.

The caster exploits what a spray is, a narrow cone from one point. It culls segments, then
their clusters, by bounding sphere against the cone; projects the surviving triangles into the
jet's gnomonic plane (where the cone is a disc and every ray is a point, and straight edges stay
straight). There a ray meets a triangle exactly where its point lies inside the triangle's
corners, so each triangle takes the rays of the grid cells its box covers, refuses those
clearly outside its edges, and tests the few left with a float64 Möller–Trumbore test, which
decides. Nothing is built per step beyond the sorted rays, so a mesh that changes every step
costs nothing extra, unlike a BVH rebuild.

Deposition spreads each ray's adhered volume over the vertices within the deposit radius of its
hit (the hit triangle's corners and their one-ring), weighted by ``(1 - (r / R)^2)^2``. A spray
step is one call, :func:`spray_step`: the jet and its cast (:func:`cast_cone`), adhesion and
deposition (:func:`shade_deposit`), the slump of fresh concrete on floors (:func:`slump_layer`),
the new layer (:func:`apply_layer`) and
:func:`refresh_geometry`, which moves the touched vertices along their rest normals, drops
fresh layers beyond the sag limit, marks the normals of the touched one-ring stale (the
Environment recomputes them when they are read: nothing in a spray step reads them) and refits
only the clusters and segments that changed. All sums run in a fixed order so a step is bit-for-bit
reproducible.

Threads. The loops whose iterations write only their own rows (the rays' adhesion, the
sharing of each hit triangle's rays over its candidates) are ``prange`` loops; compiled as
usual they are plain loops, and :func:`shade_deposit_parallel` and :func:`spray_step_parallel`
are the same functions compiled with numba's ``parallel=True`` (the cast is serial: its
triangles write to the rays they cover, and it is cheaper on one core than its rays were on
two). Every sum over rays or candidates stays a serial loop in the
serial order, so the twins give the same bits for any thread count
(``numba.set_num_threads``). The engine runs the serial kernels unless told otherwise: on a
two-core station the renderer has the other core, and a parallel region waits for every
thread, so one descheduled thread stalls the step for a time slice, many times the serial
step on a loaded machine (bench/RESULTS.md). Where a core is free they pay (see
docs/concrete.md).
"""

from __future__ import annotations

import math
import types

import numpy as np
from numba import njit, prange

from simulator.concrete.jet import jet_pattern
from simulator.concrete.model import RAY_PARAMS, ray_adhesion, sag_limit

MISS = np.int8(0)
FRONT = np.int8(1)
BACK = np.int8(2)
# Columns of the per-ray rows the deposit phases pass on (see _shade_ray).
RAY_COLUMNS = 10

# Rays start this far past the nozzle, m (so a nozzle touching the surface still sees it).
T_MIN = 1e-9
# Triangle corners closer than this to the nozzle's plane are treated as straddling it, m.
Z_NEAR = 1e-6
# The caster refuses a ray whose point in the gnomonic plane lies outside a triangle's edge by
# more than this share of the triangle's size there (far above the rounding of points and edges,
# about 1e-16 of them, and of the Möller–Trumbore test on a triangle that is not a sliver; far
# below any real distance from an edge).
EDGE_MARGIN = 1e-6
# The slump moves no concrete for a slope this little steeper than the slump angle, m of height
# between neighbours (a tenth of a millimetre: far below a layer's roughness, and it ends the
# relaxation).
SLUMP_TOLERANCE_M = 1e-4
# Neighbour pairs the slump may adjust in one step, per vertex it starts from, and in all at least
# SLUMP_MIN_MOVES: a heap that a step steepened relaxes to the slump angle in a few dozen moves
# per touched vertex; the bound keeps a step's cost tied to what it sprayed, never to the mesh.
SLUMP_MOVES = 64
SLUMP_MIN_MOVES = 4096
# Share of a vertex's fresh layer the slump leaves in place when it would move it all (a floor of
# rounding: the fresh layer and the thickness never go below zero).
SLUMP_KEEP = 1e-6
# A triangle whose area in the gnomonic plane is below this share of its size squared (seen
# nearly edge-on, where the Möller–Trumbore test's rounding grows) is tested on every ray of
# its cells, without the refusal.
SLIVER = 1e-3


# acos(x) = sqrt(1 - x) (a0 + a1 x + ... + a7 x^7) on [0, 1], to 2e-8 rad: Abramowitz and
# Stegun, Handbook of Mathematical Functions (1964), 4.4.46, after Hastings. Measured against
# the library's acos on two million points of [-1, 1]: within 2.2e-8 rad (1.25e-6 degrees).
ACOS_COEFFICIENTS = (1.5707963050, -0.2145988016, 0.0889789874, -0.0501743046, 0.0308918810,
                     -0.0170881256, 0.0066700901, -0.0012624911)


@njit(cache=True, inline="always")
def incidence_angle_deg(cos_incidence: float) -> float:
    """The angle whose cosine is ``cos_incidence`` (clamped to [-1, 1]), in degrees, within
    1.25e-6 degrees (:data:`ACOS_COEFFICIENTS`): each ray's angle for the step's mean angle.
    A polynomial and a square root rather than the library's acos, which measured several times
    dearer a ray (bench/RESULTS.md)."""
    x = min(max(cos_incidence, -1.0), 1.0)
    a = abs(x)
    c = ACOS_COEFFICIENTS
    poly = c[0] + a * (c[1] + a * (c[2] + a * (c[3] + a * (c[4] + a * (c[5] + a * (c[6] + a * c[7]))))))
    angle = math.sqrt(1.0 - a) * poly
    if x < 0.0:
        angle = math.pi - angle
    return math.degrees(angle)


@njit(cache=True, inline="always")
def _sphere_in_cone(lo, hi, i, origin, axis, cos_h, sin_h, max_range) -> bool:
    cx = 0.5 * (lo[i, 0] + hi[i, 0]) - origin[0]
    cy = 0.5 * (lo[i, 1] + hi[i, 1]) - origin[1]
    cz = 0.5 * (lo[i, 2] + hi[i, 2]) - origin[2]
    rx, ry, rz = hi[i, 0] - lo[i, 0], hi[i, 1] - lo[i, 1], hi[i, 2] - lo[i, 2]
    radius = 0.5 * math.sqrt(rx * rx + ry * ry + rz * rz)
    dist2 = cx * cx + cy * cy + cz * cz
    if dist2 <= radius * radius:
        return True
    along = cx * axis[0] + cy * axis[1] + cz * axis[2]
    if along - radius > max_range:
        return False
    perp = math.sqrt(max(dist2 - along * along, 0.0))
    # nearest point of the cone's generator in the (along, perp) half-plane lies behind the apex
    if along * cos_h + perp * sin_h < 0.0:
        return False
    return perp * cos_h - along * sin_h <= radius


@njit(cache=True, inline="always")
def _box_in_disc(lo, hi, i, origin, axis, e1, e2, limit) -> bool:
    """Whether box i, seen from ``origin``, may overlap the jet's disc in the gnomonic plane.

    The box's corners are projected; their bounding rectangle holds the projection of the whole
    box (a convex set in front of the nozzle), so a rectangle clear of the disc rules it out.
    A box reaching behind the nozzle's plane is kept.
    """
    umin = vmin = np.inf
    umax = vmax = -np.inf
    for corner in range(8):
        wx = (hi[i, 0] if corner & 1 else lo[i, 0]) - origin[0]
        wy = (hi[i, 1] if corner & 2 else lo[i, 1]) - origin[1]
        wz = (hi[i, 2] if corner & 4 else lo[i, 2]) - origin[2]
        z = wx * axis[0] + wy * axis[1] + wz * axis[2]
        if z <= Z_NEAR:
            return True
        iz = 1.0 / z
        u = (wx * e1[0] + wy * e1[1] + wz * e1[2]) * iz
        v = (wx * e2[0] + wy * e2[1] + wz * e2[2]) * iz
        umin = min(umin, u)
        umax = max(umax, u)
        vmin = min(vmin, v)
        vmax = max(vmax, v)
    nu = 0.0 if umin <= 0.0 <= umax else min(abs(umin), abs(umax))
    nv = 0.0 if vmin <= 0.0 <= vmax else min(abs(vmin), abs(vmax))
    return nu * nu + nv * nv <= limit * limit


@njit(cache=True, inline="always")
def triangle_terms(vertices, faces, f, origin):
    """The parts of triangle f's Möller–Trumbore test that do not depend on the ray: its edges
    from corner 0 (f1, f2), origin - corner 0 (s), s x f1 (q) and the distance numerator f2 . q."""
    a0 = faces[f, 0]
    a1 = faces[f, 1]
    a2 = faces[f, 2]
    ax, ay, az = vertices[a0, 0], vertices[a0, 1], vertices[a0, 2]
    f1x, f1y, f1z = vertices[a1, 0] - ax, vertices[a1, 1] - ay, vertices[a1, 2] - az
    f2x, f2y, f2z = vertices[a2, 0] - ax, vertices[a2, 1] - ay, vertices[a2, 2] - az
    sx, sy, sz = origin[0] - ax, origin[1] - ay, origin[2] - az
    qx = sy * f1z - sz * f1y
    qy = sz * f1x - sx * f1z
    qz = sx * f1y - sy * f1x
    return f1x, f1y, f1z, f2x, f2y, f2z, sx, sy, sz, qx, qy, qz, f2x * qx + f2y * qy + f2z * qz


@njit(cache=True, inline="always")
def exact_hit(dx, dy, dz, f1x, f1y, f1z, f2x, f2y, f2z, sx, sy, sz, qx, qy, qz, tn):
    """The float64 Möller–Trumbore test of the unit direction (dx, dy, dz) against a triangle's
    :func:`triangle_terms` (f1, f2, s, q, tn): (whether it passes inside the closed triangle,
    distance, barycentrics of corners 1 and 2, det: positive on the front face)."""
    px = dy * f2z - dz * f2y
    py = dz * f2x - dx * f2z
    pz = dx * f2y - dy * f2x
    det = f1x * px + f1y * py + f1z * pz
    if det == 0.0:
        return False, 0.0, 0.0, 0.0, det
    nu = sx * px + sy * py + sz * pz
    nv = dx * qx + dy * qy + dz * qz
    inv = 1.0 / det
    bu = nu * inv
    if bu < 0.0 or bu > 1.0:
        return False, 0.0, bu, 0.0, det
    bv = nv * inv
    if bv < 0.0 or bu + bv > 1.0:
        return False, 0.0, bu, bv, det
    return True, tn * inv, bu, bv, det


@njit(cache=True, inline="always")
def _row_terms(local, k):
    """Row k of the cast's table of :func:`triangle_terms`, as the tuple."""
    return (local[k, 0], local[k, 1], local[k, 2], local[k, 3], local[k, 4], local[k, 5], local[k, 6],
            local[k, 7], local[k, 8], local[k, 9], local[k, 10], local[k, 11], local[k, 12])


@njit(cache=True)
def _segments_near(origin, axis, limit, max_range, seg_grid, seg_grid_frame, n_segments):
    """The segments a cast within ``max_range`` may hit, ascending: those whose grid cells meet
    the box of the capped cone (nozzle to nozzle + max_range axis, widened by max_range times
    ``limit``, the rays' largest gnomonic radius, and by seg_grid_frame[4], how far a segment's
    bounds reach beyond its cell). Returns (count, segments); count == n_segments (segments
    unused) means every segment: no range limit, a box over most of the grid, or a nozzle off
    the numbers. A hit within reach lies in that box, so a segment outside it holds none.
    """
    if not (max_range < np.inf) or n_segments == 0:
        return n_segments, np.empty(0, dtype=np.int32)
    size = seg_grid_frame[3]
    # the rounding of the cells' edges and of the cast's own sums, with room to spare
    widen = max_range * limit + seg_grid_frame[4] + 1e-6
    first = np.empty(3, dtype=np.int64)
    last = np.empty(3, dtype=np.int64)
    dims = (seg_grid.shape[1], seg_grid.shape[0], seg_grid.shape[2])  # x, y, z
    count = 1
    for j in range(3):
        a = origin[j]
        b = origin[j] + max_range * axis[j]
        lo = (min(a, b) - widen - seg_grid_frame[j]) / size
        hi = (max(a, b) + widen - seg_grid_frame[j]) / size
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return n_segments, np.empty(0, dtype=np.int32)
        if hi < 0.0 or lo >= dims[j]:
            return 0, np.empty(0, dtype=np.int32)
        first[j] = int(math.floor(max(lo, 0.0)))
        last[j] = int(math.floor(min(hi, dims[j] - 1.0)))
        count *= last[j] - first[j] + 1
    if count >= n_segments:
        return n_segments, np.empty(0, dtype=np.int32)
    visit = np.empty(count, dtype=np.int32)
    n = 0
    # the grid's (y, x, z) order is the segments' order
    for y in range(first[1], last[1] + 1):
        for x in range(first[0], last[0] + 1):
            for z in range(first[2], last[2] + 1):
                s = seg_grid[y, x, z]
                if s >= 0:
                    visit[n] = s
                    n += 1
    return n, visit


@njit(cache=True)
def cast_cone(origin, axis, e1, e2, tan_half, max_range, ray_uv, vertices, faces, seg_lo, seg_hi,
              seg_grid, seg_grid_frame, seg_block_ptr, block_lo, block_hi, block_cluster_ptr, cluster_lo, cluster_hi,
              cluster_face_ptr, cluster_vertex_ptr, cluster_vertex, face_corner, cluster_buf, grid_scale,
              out_tri, out_t, out_u, out_v, out_side, out_dir):
    """Cast the rays of one jet against the current surface.

    origin, axis, e1, e2 : (3,) nozzle position (m) and the jet's orthonormal basis
    tan_half    : tangent of the cone's half-angle (rays must lie within it)
    max_range   : hits farther than this from the nozzle are misses, m (np.inf: no limit)
    ray_uv      : (N, 2) ray directions in the gnomonic plane: dir = axis + u e1 + v e2, normalised
    vertices (n, 3) float64 m, faces (m, 3) int32, segment, block and cluster ranges and bounds,
    each cluster's vertices and each triangle's corners among them, the segment grid
    (seg_grid, seg_grid_frame): the Environment's arrays;
    cluster_buf : (c,) int32 workspace; grid_scale : bins per
    square root of the triangles in the cone
    out_tri (N,) int32 hit triangle or -1; out_t (N,) distance m (inf on a miss);
    out_u, out_v (N,) barycentrics of corners 1 and 2; out_side (N,) int8 MISS, FRONT or BACK;
    out_dir (N, 3) each ray's unit direction (what the deposit's adhesion takes)
    Returns (4,) int64: candidate segments, clusters, triangles and the (ray, triangle) pairs
    given the exact test (for benchmarks).
    """
    stats = np.empty(4, dtype=np.int64)
    stats[0] = 0
    cos_h = 1.0 / math.sqrt(1.0 + tan_half * tan_half)
    sin_h = tan_half * cos_h
    limit = tan_half * (1.0 + 1e-7) + 1e-12
    n_clusters = 0
    n_faces = 0
    n_visit, visit = _segments_near(origin, axis, limit, max_range, seg_grid, seg_grid_frame, seg_lo.shape[0])
    for q in range(n_visit):
        s = visit[q] if n_visit < seg_lo.shape[0] else q
        if not _sphere_in_cone(seg_lo, seg_hi, s, origin, axis, cos_h, sin_h, max_range):
            continue
        stats[0] += 1
        for b in range(seg_block_ptr[s], seg_block_ptr[s + 1]):
            if not _sphere_in_cone(block_lo, block_hi, b, origin, axis, cos_h, sin_h, max_range):
                continue
            for c in range(block_cluster_ptr[b], block_cluster_ptr[b + 1]):
                if (_sphere_in_cone(cluster_lo, cluster_hi, c, origin, axis, cos_h, sin_h, max_range)
                        and _box_in_disc(cluster_lo, cluster_hi, c, origin, axis, e1, e2, limit)):
                    cluster_buf[n_clusters] = c
                    n_clusters += 1
                    n_faces += cluster_face_ptr[c + 1] - cluster_face_ptr[c]
    stats[1] = n_clusters

    face_id = np.empty(n_faces, dtype=np.int32)
    box = np.empty((n_faces, 4))
    flat = np.empty((n_faces, 6))
    straddle = np.empty(n_faces, dtype=np.int32)
    # a cluster's vertices' points: its triangles have at most three corners each
    most = 0
    for k in range(n_clusters):
        c = cluster_buf[k]
        most = max(most, cluster_vertex_ptr[c + 1] - cluster_vertex_ptr[c])
    point_u = np.empty(most)
    point_v = np.empty(most)
    point_front = np.empty(most, dtype=np.bool_)
    n_in = 0
    n_straddle = 0
    for k in range(n_clusters):
        c = cluster_buf[k]
        # the cluster's vertices' points, each projected once (a vertex is a corner of up to
        # six of its triangles); a vertex at or behind the nozzle's plane is marked
        first = cluster_vertex_ptr[c]
        for q in range(cluster_vertex_ptr[c + 1] - first):
            p = cluster_vertex[first + q]
            wx = vertices[p, 0] - origin[0]
            wy = vertices[p, 1] - origin[1]
            wz = vertices[p, 2] - origin[2]
            z = wx * axis[0] + wy * axis[1] + wz * axis[2]
            if z <= Z_NEAR:
                point_front[q] = False
                continue
            iz = 1.0 / z
            point_u[q] = (wx * e1[0] + wy * e1[1] + wz * e1[2]) * iz
            point_v[q] = (wx * e2[0] + wy * e2[1] + wz * e2[2]) * iz
            point_front[q] = True
        for f in range(cluster_face_ptr[c], cluster_face_ptr[c + 1]):
            umin = vmin = np.inf
            umax = vmax = -np.inf
            behind = 0
            for j in range(3):
                q = face_corner[f, j]
                if not point_front[q]:
                    behind += 1
                    continue
                u = point_u[q]
                v = point_v[q]
                # the corner's point, kept where the triangle lands in the disc (row n_in)
                flat[n_in, 2 * j] = u
                flat[n_in, 2 * j + 1] = v
                umin = min(umin, u)
                umax = max(umax, u)
                vmin = min(vmin, v)
                vmax = max(vmax, v)
            if behind == 3:
                continue
            if behind > 0:
                straddle[n_straddle] = f
                n_straddle += 1
                continue
            if umax < -limit or umin > limit or vmax < -limit or vmin > limit:
                continue
            nu = min(max(0.0, umin), umax) if umin > 0.0 or umax < 0.0 else 0.0
            nv = min(max(0.0, vmin), vmax) if vmin > 0.0 or vmax < 0.0 else 0.0
            if nu * nu + nv * nv > limit * limit:
                continue
            face_id[n_in] = f
            box[n_in, 0] = umin
            box[n_in, 1] = umax
            box[n_in, 2] = vmin
            box[n_in, 3] = vmax
            n_in += 1
    stats[2] = n_in + n_straddle

    # per-triangle parts of the Möller–Trumbore test that do not depend on the ray (the corner,
    # the edges, origin - corner, its cross product with the first edge and the t numerator):
    # computed once here instead of once per ray and bin entry, with the same arithmetic.
    # Triangles in the disc come first (local index k), then the straddling ones.
    n_local = n_in + n_straddle
    local = np.empty((n_local, 13))
    local_face = np.empty(n_local, dtype=np.int32)
    for k in range(n_local):
        f = face_id[k] if k < n_in else straddle[k - n_in]
        local_face[k] = f
        f1x, f1y, f1z, f2x, f2y, f2z, sx, sy, sz, qx, qy, qz, tn = triangle_terms(vertices, faces, f, origin)
        local[k, 0], local[k, 1], local[k, 2], local[k, 3], local[k, 4], local[k, 5] = f1x, f1y, f1z, f2x, f2y, f2z
        local[k, 6], local[k, 7], local[k, 8], local[k, 9], local[k, 10], local[k, 11] = sx, sy, sz, qx, qy, qz
        local[k, 12] = tn

    # Each ray is a point of the gnomonic plane, and a triangle wholly in front of the nozzle is
    # the triangle of its corners' points there (the projection keeps straight lines straight),
    # so a ray meets it exactly where its point lies inside. The rays are sorted into a grid by
    # their points; each triangle takes the rays of the cells its box covers, a row of cells at
    # a time (a contiguous range), refuses those whose point lies clearly outside one of its
    # edges, and passes the rest to the Möller–Trumbore test, which decides as before. The
    # refusal's margin (EDGE_MARGIN of the triangle's size) lies far above the rounding of the
    # points and the edges and far below any real distance, so the test sees every ray it could
    # accept; a sliver (a triangle seen nearly edge-on, where the test's own rounding grows)
    # skips the refusal. Each ray keeps the nearest hit, the lower triangle index on a tie: the
    # same answer in any order of the candidates.
    grid = min(max(int(grid_scale * math.sqrt(n_in + 1.0)), 1), 128)
    cell = 2.0 * limit / grid
    # cells by multiplication: the same monotone map for triangles' boxes and rays' points, so
    # every triangle whose box holds a ray's point covers that ray's cell
    per_cell = 1.0 / cell
    n_rays = ray_uv.shape[0]
    ray_start = np.empty(grid * grid + 1, dtype=np.int64)
    for b in range(grid * grid + 1):
        ray_start[b] = 0
    ray_cell = np.empty(n_rays, dtype=np.int64)
    for r in range(n_rays):
        i = min(max(int((ray_uv[r, 0] + limit) * per_cell), 0), grid - 1)
        j = min(max(int((ray_uv[r, 1] + limit) * per_cell), 0), grid - 1)
        ray_cell[r] = j * grid + i
        ray_start[j * grid + i + 1] += 1
    for b in range(grid * grid):
        ray_start[b + 1] += ray_start[b]
    # the rays in cell order (stable): point, unit direction, and the best hit so far
    ray_id = np.empty(n_rays, dtype=np.int32)
    ray = np.empty((n_rays, 5))
    best = np.empty((n_rays, 4))
    best_f = np.empty(n_rays, dtype=np.int32)
    fill = np.empty(grid * grid, dtype=np.int64)
    for b in range(grid * grid):
        fill[b] = ray_start[b]
    for r in range(n_rays):
        p = fill[ray_cell[r]]
        fill[ray_cell[r]] = p + 1
        u0 = ray_uv[r, 0]
        v0 = ray_uv[r, 1]
        dx = axis[0] + u0 * e1[0] + v0 * e2[0]
        dy = axis[1] + u0 * e1[1] + v0 * e2[1]
        dz = axis[2] + u0 * e1[2] + v0 * e2[2]
        norm = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
        ray_id[p] = r
        ray[p, 0], ray[p, 1] = u0, v0
        ray[p, 2], ray[p, 3], ray[p, 4] = dx * norm, dy * norm, dz * norm
        best[p, 0] = np.inf
        best[p, 1] = best[p, 2] = best[p, 3] = 0.0
        best_f[p] = -1

    pairs = 0
    for k in range(n_in):
        i0 = min(max(int((box[k, 0] + limit) * per_cell), 0), grid - 1)
        i1 = min(max(int((box[k, 1] + limit) * per_cell), 0), grid - 1)
        j0 = min(max(int((box[k, 2] + limit) * per_cell), 0), grid - 1)
        j1 = min(max(int((box[k, 3] + limit) * per_cell), 0), grid - 1)
        # the edges as a u + b v + c, positive inside, and what each may fall short by
        p0u, p0v, p1u, p1v, p2u, p2v = flat[k, 0], flat[k, 1], flat[k, 2], flat[k, 3], flat[k, 4], flat[k, 5]
        area = (p1u - p0u) * (p2v - p0v) - (p1v - p0v) * (p2u - p0u)
        size = max(box[k, 1] - box[k, 0], box[k, 3] - box[k, 2])
        orient = 1.0 if area > 0.0 else -1.0
        a0, b0 = orient * (p0v - p1v), orient * (p1u - p0u)
        a1, b1 = orient * (p1v - p2v), orient * (p2u - p1u)
        a2, b2 = orient * (p2v - p0v), orient * (p0u - p2u)
        c0 = -(a0 * p0u + b0 * p0v)
        c1 = -(a1 * p1u + b1 * p1v)
        c2 = -(a2 * p2u + b2 * p2v)
        if abs(area) > SLIVER * size * size:
            m0 = -EDGE_MARGIN * size * (abs(a0) + abs(b0))
            m1 = -EDGE_MARGIN * size * (abs(a1) + abs(b1))
            m2 = -EDGE_MARGIN * size * (abs(a2) + abs(b2))
        else:
            m0 = m1 = m2 = -np.inf
        f1x, f1y, f1z, f2x, f2y, f2z, sx, sy, sz, qx, qy, qz, tn = _row_terms(local, k)
        f = local_face[k]
        for j in range(j0, j1 + 1):
            for p in range(ray_start[j * grid + i0], ray_start[j * grid + i1 + 1]):
                u0, v0 = ray[p, 0], ray[p, 1]
                if (a0 * u0 + b0 * v0 + c0 < m0 or a1 * u0 + b1 * v0 + c1 < m1
                        or a2 * u0 + b2 * v0 + c2 < m2):
                    continue
                pairs += 1
                hit, t, bu, bv, det = exact_hit(ray[p, 2], ray[p, 3], ray[p, 4], f1x, f1y, f1z, f2x, f2y, f2z,
                                                sx, sy, sz, qx, qy, qz, tn)
                if hit and T_MIN < t <= max_range and (t < best[p, 0] or (t == best[p, 0] and f < best_f[p])):
                    best[p, 0], best[p, 1], best[p, 2], best[p, 3] = t, bu, bv, det
                    best_f[p] = f
    # the triangles reaching behind the nozzle's plane: every ray
    for q in range(n_straddle):
        f1x, f1y, f1z, f2x, f2y, f2z, sx, sy, sz, qx, qy, qz, tn = _row_terms(local, n_in + q)
        f = local_face[n_in + q]
        for p in range(n_rays):
            hit, t, bu, bv, det = exact_hit(ray[p, 2], ray[p, 3], ray[p, 4], f1x, f1y, f1z, f2x, f2y, f2z,
                                            sx, sy, sz, qx, qy, qz, tn)
            if hit and T_MIN < t <= max_range and (t < best[p, 0] or (t == best[p, 0] and f < best_f[p])):
                best[p, 0], best[p, 1], best[p, 2], best[p, 3] = t, bu, bv, det
                best_f[p] = f
    stats[3] = pairs + n_straddle * n_rays

    for p in range(n_rays):
        r = ray_id[p]
        out_tri[r] = best_f[p]
        out_t[r] = best[p, 0]
        out_u[r] = best[p, 1]
        out_v[r] = best[p, 2]
        out_side[r] = MISS if best_f[p] < 0 else (FRONT if best[p, 3] > 0.0 else BACK)
        out_dir[r, 0], out_dir[r, 1], out_dir[r, 2] = ray[p, 2], ray[p, 3], ray[p, 4]
    return stats


@njit(cache=True, inline="always")
def _flush_pool(pool, pool_volume, count, vertex_area, delta, touched_mark, touched, n_touched, stamp):
    """Each gathered candidate's concrete onto its vertex, in gathering order; returns the new
    number of touched vertices."""
    for k in range(count):
        if pool_volume[k] <= 0.0:
            continue
        v = pool[k]
        delta[v] += pool_volume[k] / vertex_area[v]
        if touched_mark[v] != stamp:
            touched_mark[v] = stamp
            touched[n_touched] = v
            n_touched += 1
    return n_touched


@njit(cache=True)
def _gather(first_ray, n_gathered, generation, tri, ray_out, faces, vertices, normals, vertex_area, vv_ptr, vv_idx,
            visit, stamp, face_mark, face_slot, pool_ptr, pool, pool_xyz, pool_volume, max_candidates,
            ray_slot, slot_ray_ptr, slot_rays, cand_start, cand_pool, cand_used):
    """Gather, from ray ``first_ray`` on, the deposit candidates of each triangle hit by a ray with
    concrete to deposit, in order of first hit, until the pool is full; then list each slot's
    rays in ray order (``slot_rays[slot_ray_ptr[s]:slot_ray_ptr[s + 1]]``). A triangle's
    candidates (its corners, then each corner's one-ring, each vertex once) are found once and
    kept, as long as there is room, for the steps after: ``cand_pool[cand_start[f]]`` holds
    their count and the next entries the list (cand_start -1 until then; cand_used[0] entries
    taken).
    Returns (slots, the first ray left for the next generation, triangles gathered so far)."""
    n = ray_out.shape[0]
    n_slots = 0
    pool_ptr[0] = 0
    r = first_ray
    while r < n:
        if ray_out[r, 0] <= 0.0:
            ray_slot[r] = -1
            r += 1
            continue
        f = tri[r]
        if face_mark[f] != stamp + generation:
            if n_slots + 1 >= pool_ptr.shape[0] or pool_ptr[n_slots] + max_candidates > pool.shape[0]:
                break
            face_mark[f] = stamp + generation
            face_slot[f] = n_slots
            mark = stamp + n_gathered + 1
            n_gathered += 1
            size = pool_ptr[n_slots]
            start = cand_start[f]
            if start >= 0:
                # gathered on an earlier step: the list kept then (the mesh's topology is fixed)
                count = cand_pool[start]
                for q in range(count):
                    pool[size + q] = cand_pool[start + 1 + q]
                size += count
            else:
                first = size
                for j in range(3):
                    v = faces[f, j]
                    visit[v] = mark
                    pool[size] = v
                    size += 1
                for j in range(3):
                    c = faces[f, j]
                    for e in range(vv_ptr[c], vv_ptr[c + 1]):
                        nb = vv_idx[e]
                        if visit[nb] != mark:
                            visit[nb] = mark
                            pool[size] = nb
                            size += 1
                count = size - first
                used = cand_used[0]
                if used + 1 + count <= cand_pool.shape[0]:
                    cand_pool[used] = count
                    for q in range(count):
                        cand_pool[used + 1 + q] = pool[first + q]
                    cand_start[f] = used
                    cand_used[0] = used + 1 + count
            # the candidates' positions, normals and areas, a row each, for the rays to stream
            for k in range(pool_ptr[n_slots], size):
                v = pool[k]
                pool_volume[k] = 0.0
                pool_xyz[0, k], pool_xyz[1, k], pool_xyz[2, k] = vertices[v, 0], vertices[v, 1], vertices[v, 2]
                pool_xyz[3, k], pool_xyz[4, k], pool_xyz[5, k] = normals[v, 0], normals[v, 1], normals[v, 2]
                pool_xyz[6, k] = vertex_area[v]
            n_slots += 1
            pool_ptr[n_slots] = size
        ray_slot[r] = face_slot[f]
        r += 1
    # a counting sort of the rays by slot, stable: slot s's rays end at slot_ray_ptr[s + 1]
    for s in range(n_slots + 2):
        slot_ray_ptr[s] = 0
    for q in range(first_ray, r):
        if ray_slot[q] >= 0:
            slot_ray_ptr[ray_slot[q] + 2] += 1
    for s in range(2, n_slots + 2):
        slot_ray_ptr[s] += slot_ray_ptr[s - 1]
    for q in range(first_ray, r):
        s = ray_slot[q]
        if s >= 0:
            slot_rays[slot_ray_ptr[s + 1]] = q
            slot_ray_ptr[s + 1] += 1
    return n_slots, r, n_gathered


@njit(cache=True)
def shade_deposit(origin, ray_dir, weights, volume, tri, t, bu, bv, side, faces,
                  vertices, normals, thickness, params, radius, visit, stamp, face_mark, face_slot,
                  pool_ptr, pool, pool_xyz, pool_volume, max_candidates, vertex_area, vv_ptr,
                  vv_idx, delta, touched_mark, touched, totals, ray_out, ray_slot, slot_ray_ptr,
                  slot_rays, weight, cand_start, cand_pool, cand_used):
    """Adhesion of every ray at its hit, and the spreading of what sticks over the vertices near it.

    ray_dir (N, 3) unit directions, weights (N,) shares of ``volume`` (m³, this step's
    concrete); the cast's outputs tri, t, bu, bv, side; the Environment's faces, vertices, thickness and the normals
    that set the incidence angle and orientation (the engine passes the rest normals); params
    from AdhesionModel.ray_params (the first RAY_PARAMS are the adhesion's).

    Deposition: the candidates of a ray are the corners of its hit triangle and their one-ring
    (gathered once per hit triangle and step); each facing the hit (its normal against the
    interpolated normal at the hit) and within ``radius`` of the hit gets weight
    ``(1 - (r / R)^2)^2`` times its area, and the ray's concrete is shared in proportion: the
    splash is a thickness profile, so a vertex's layer does not depend on how much surface the
    mesh gives it (shared by weight alone, a small vertex got a thicker layer). At the meshes'
    resolution (the radius about one edge) that is every vertex within the radius: a vertex two
    rings out lies farther than the radius from any point of the triangle, all but on small or
    sliver triangles, where its weight is near zero anyway. A ray with no candidate within the
    radius shares its concrete in equal thirds between the triangle's corners. Each candidate's
    concrete is added to ``delta`` (thickness, m, zero where untouched on entry) once, after
    all rays, triangle by triangle in order of first hit.

    It runs in phases: each ray's adhesion and hit (one row of ``ray_out`` per ray: what sticks,
    what rebounds, distance and angle times its share, the hit point and the normal there), the totals added in ray order, the gathering of the candidates in order of first
    hit (:func:`_gather`), each triangle's rays shared over its candidates in ray order and
    the candidates onto ``delta`` in gathering order: every sum in the same order as a single
    pass over the rays. The rays' phase and the triangles' phase write only their own rows and
    ranges, so :func:`shade_deposit_parallel` shares them among threads with the same bits.

    Workspaces: visit (n,) int64 vertex marks (stamp + g + 1 marks the g-th gathering of a
    triangle's candidates, g < N); face_mark (m,) int64 and face_slot (m,) int32 (triangles
    gathered since the last flush carry ``stamp + flushes``); pool int32, pool_xyz (7,
    len(pool)), pool_volume and weight (len(pool),) float64 hold the gathered candidates, pool_ptr
    (S + 1,) int64 where each triangle's start, for up to S triangles at a time (len(pool) at
    least ``max_candidates``, the most a triangle can have: three plus its corners' valences);
    when either is full, what was gathered goes onto ``delta`` and the gathering starts over (on
    a jet of a thousand rays it never is); touched_mark (n,) int64 holds ``stamp`` for vertices
    already in ``touched`` (the output list, (n,) int32 capacity); ray_out (N, RAY_COLUMNS)
    float64, ray_slot and slot_rays (N,) int32 and slot_ray_ptr (S + 2,) int64 the rays'
    rows and their triangles' slots; cand_start (m,) int32, cand_pool int32 and cand_used (1,)
    int64 the candidate lists kept from step to step (see :func:`_gather`).
    Writes totals (8,) float64: adhered, rebound, missed volume, blocked volume (back-face
    hits, m³), mass-weighted distance sum (m * share), angle sum (deg * share), hit share,
    front hits. Returns the number of touched vertices.
    """
    n = weights.shape[0]
    # the adhesion's parameters as a tuple of numbers: handing the array itself to the inlined
    # formula would count a reference to it up and down on every ray
    terms = (params[0], params[1], params[2], params[3], params[4], params[5], params[6], params[7], params[8],
             params[9], params[10], params[11])
    # each ray's adhesion at its hit: row r of ray_out only
    for r in prange(n):
        if side[r] != FRONT:
            ray_out[r, 0] = 0.0
            continue
        share = weights[r]
        ray_volume = volume * share
        dx, dy, dz = ray_dir[r, 0], ray_dir[r, 1], ray_dir[r, 2]
        f = tri[r]
        w0 = 1.0 - bu[r] - bv[r]
        a0, a1, a2 = faces[f, 0], faces[f, 1], faces[f, 2]
        nx = w0 * normals[a0, 0] + bu[r] * normals[a1, 0] + bv[r] * normals[a2, 0]
        ny = w0 * normals[a0, 1] + bu[r] * normals[a1, 1] + bv[r] * normals[a2, 1]
        nz = w0 * normals[a0, 2] + bu[r] * normals[a1, 2] + bv[r] * normals[a2, 2]
        length = math.sqrt(nx * nx + ny * ny + nz * nz)
        if length > 0.0:
            nx, ny, nz = nx / length, ny / length, nz / length
        cos_inc = -(dx * nx + dy * ny + dz * nz)
        layer = w0 * thickness[a0] + bu[r] * thickness[a1] + bv[r] * thickness[a2]
        angle = incidence_angle_deg(cos_inc)
        a = ray_adhesion(terms, t[r], cos_inc, nz, layer, angle)
        stuck = a * ray_volume
        ray_out[r, 0] = stuck
        ray_out[r, 1] = ray_volume - stuck
        ray_out[r, 2] = t[r] * share
        ray_out[r, 3] = angle * share
        ray_out[r, 4] = origin[0] + t[r] * dx
        ray_out[r, 5] = origin[1] + t[r] * dy
        ray_out[r, 6] = origin[2] + t[r] * dz
        ray_out[r, 7] = nx
        ray_out[r, 8] = ny
        ray_out[r, 9] = nz

    # the totals, in ray order
    for c in range(8):
        totals[c] = 0.0
    for i in range(n):
        part = weights[i]
        part_volume = volume * part
        if side[i] == MISS:
            totals[2] += part_volume
            totals[1] += part_volume
            continue
        if side[i] == BACK:
            totals[3] += part_volume
            totals[1] += part_volume
            continue
        totals[0] += ray_out[i, 0]
        totals[1] += ray_out[i, 1]
        totals[4] += ray_out[i, 2]
        totals[5] += ray_out[i, 3]
        totals[6] += part
        totals[7] += 1.0

    r2 = radius * radius
    inv_r2 = 1.0 / r2
    px, py, pz, qx, qy, qz = pool_xyz[0], pool_xyz[1], pool_xyz[2], pool_xyz[3], pool_xyz[4], pool_xyz[5]
    pa = pool_xyz[6]
    first_ray = 0
    n_gathered = 0
    n_touched = 0
    generation = 0
    while True:
        n_slots, first_ray, n_gathered = _gather(
            first_ray, n_gathered, generation, tri, ray_out, faces, vertices, normals, vertex_area, vv_ptr, vv_idx,
            visit, stamp, face_mark, face_slot, pool_ptr, pool, pool_xyz, pool_volume, max_candidates,
            ray_slot, slot_ray_ptr, slot_rays, cand_start, cand_pool, cand_used)
        # each triangle's rays, in ray order, shared over its candidates: its own range only
        for slot in prange(n_slots):
            first = pool_ptr[slot]
            # the candidates' loops run on unsigned indices: numba wraps every signed index it
            # cannot prove non-negative, and in these loops that wrap made every load a gather
            # (the same arithmetic, so the same bits)
            begin, end = np.uint64(first), np.uint64(pool_ptr[slot + 1])
            for q in range(slot_ray_ptr[slot], slot_ray_ptr[slot + 1]):
                ray = slot_rays[q]
                sticks = ray_out[ray, 0]
                hx, hy, hz = ray_out[ray, 4], ray_out[ray, 5], ray_out[ray, 6]
                mx, my, mz = ray_out[ray, 7], ray_out[ray, 8], ray_out[ray, 9]
                # the weights in a loop of their own (no running sum in it, so the compiler
                # may take several candidates at once), then their sum, in candidate order
                for k in range(begin, end):
                    ex = px[k] - hx
                    ey = py[k] - hy
                    ez = pz[k] - hz
                    d2 = ex * ex + ey * ey + ez * ez
                    facing = qx[k] * mx + qy[k] * my + qz[k] * mz
                    x = 1.0 - d2 * inv_r2
                    weight[k] = x * x * pa[k] if (d2 < r2) & (facing > 0.0) else 0.0
                total = 0.0
                for k in range(begin, end):
                    total += weight[k]
                if total <= 0.0:
                    # no vertex within the radius: equal thirds between the triangle's corners
                    for j in range(3):
                        pool_volume[first + j] += sticks / 3.0
                    continue
                scale = sticks / total
                for k in range(begin, end):
                    pool_volume[k] += weight[k] * scale
        # then each candidate's concrete onto its vertex, triangle by triangle in order of first hit
        n_touched = _flush_pool(pool, pool_volume, pool_ptr[n_slots], vertex_area, delta, touched_mark,
                                touched, n_touched, stamp)
        if first_ray >= n:
            return n_touched
        generation += 1


@njit(cache=True)
def slump_layer(n_touched, touched, touched_mark, stamp, delta, thickness, fresh, fresh_time, now, set_time,
                rest_vertices, rest_normals, vertex_area, vv_ptr, vv_idx, tan_slope, min_normal_z, queue,
                queued, mark):
    """Let the fresh layer on upward-facing surfaces slump to the slump angle, before it is added.

    Surfaces whose rest normal has z of at least ``min_normal_z`` (within the slump angle of
    level) take part. Starting from the touched ones, each vertex in turn compares its surface
    height (rest z plus thickness and this step's ``delta`` along the rest normal) with each
    such neighbour's; where the slope between them is steeper than ``tan_slope`` (by more than
    SLUMP_TOLERANCE_M), fresh concrete moves from the higher to the lower, just enough to bring
    the slope to the limit, and the vertex's neighbours are queued in turn (those that took
    concrete, and those above it, now steeper over it; first in, first out: the same order on
    every run). Only the fresh layer moves (``fresh`` set as :func:`apply_layer` sets
    it), volume for volume (``delta`` m, of thickness: volume / vertex area). A vertex that
    receives concrete joins ``touched`` (``touched_mark[v] = stamp``), so the layer, the log of
    moved vertices and the refresh treat it as the deposit's own. At most SLUMP_MOVES moves per
    vertex it started from (and at least SLUMP_MIN_MOVES).

    touched (n,) int32, the first ``n_touched`` listed; delta (n,) m; thickness, fresh,
    fresh_time (n,) as in apply_layer; now, set_time s; rest_vertices (n, 3), rest_normals (n, 3),
    vertex_area (n,) m²; vv_ptr, vv_idx the vertex adjacency; queue (n,) int32 and queued (n,)
    int64 workspaces (``queued[v] == mark`` while v waits; reset to 0 when it leaves).
    Returns the new number of touched vertices.
    """
    n = queue.shape[0]
    size = 0
    for k in range(n_touched):
        v = touched[k]
        if rest_normals[v, 2] >= min_normal_z and queued[v] != mark:
            queued[v] = mark
            queue[size] = v
            size += 1
    if size == 0:
        return n_touched
    moves = max(SLUMP_MOVES * size, SLUMP_MIN_MOVES)
    head = 0
    while head < size and moves > 0:
        v = queue[head % n]
        head += 1
        queued[v] = 0
        age = now - fresh_time[v]
        available = (fresh[v] * math.exp(-age / set_time) if age > 0.0 else fresh[v]) + delta[v]
        if available <= 0.0:
            continue
        nz = rest_normals[v, 2]
        area = vertex_area[v]
        x, y = rest_vertices[v, 0], rest_vertices[v, 1]
        height = rest_vertices[v, 2] + (thickness[v] + delta[v]) * nz
        gave = False
        for e in range(vv_ptr[v], vv_ptr[v + 1]):
            nb = vv_idx[e]
            nz_nb = rest_normals[nb, 2]
            if nz_nb < min_normal_z:
                continue
            dx = rest_vertices[nb, 0] - x
            dy = rest_vertices[nb, 1] - y
            below = rest_vertices[nb, 2] + (thickness[nb] + delta[nb]) * nz_nb
            excess = height - below - tan_slope * math.sqrt(dx * dx + dy * dy)
            if excess <= SLUMP_TOLERANCE_M:
                continue
            moves -= 1
            # the volume that levels the pair to the limit, at most what is fresh here
            volume = min(excess / (nz / area + nz_nb / vertex_area[nb]), (1.0 - SLUMP_KEEP) * available * area)
            delta[v] -= volume / area
            delta[nb] += volume / vertex_area[nb]
            available -= volume / area
            height = rest_vertices[v, 2] + (thickness[v] + delta[v]) * nz
            gave = True
            if touched_mark[nb] != stamp:
                touched_mark[nb] = stamp
                touched[n_touched] = nb
                n_touched += 1
            if moves <= 0:
                break
        if gave:
            # the neighbours that took concrete, and those above this vertex, which now stand
            # steeper over it, look again
            for e in range(vv_ptr[v], vv_ptr[v + 1]):
                nb = vv_idx[e]
                if rest_normals[nb, 2] >= min_normal_z and queued[nb] != mark:
                    queued[nb] = mark
                    queue[size % n] = nb
                    size += 1
    for k in range(head, size):
        queued[queue[k % n]] = 0
    return n_touched


@njit(cache=True)
def apply_layer(touched, delta, thickness, fresh, fresh_time, now, set_time, rest_vertices,
                rest_normals, vertices, vertex_area, assessed, target, sag_wall, sag_overhead,
                sag_gain, residual, removed, fell):
    """Add the step's concrete to the touched vertices; drop fresh layers beyond the sag limit.

    touched (T,) int32; delta (n,) m of new concrete (reset to zero here); thickness (n,) m;
    fresh (n,) m of not-yet-set concrete and fresh_time (n,) s when it was last brought up to
    date (it sets exponentially with time constant ``set_time``, s); now, s; vertices (n, 3)
    updated to rest + thickness * rest normal; assessed (n,) bool; target m; sag limits (m)
    and gain as in model.sag_limit; residual: share of the limit left after a fall.
    removed (n,) out: m³ lost by each vertex that fell; fell (T,) int32 out: those vertices.
    Returns (fallout m³, change in overspray m³, vertices that fell).
    """
    fallout = 0.0
    overspray = 0.0
    n_fell = 0
    for k in range(touched.shape[0]):
        v = touched[k]
        add = delta[v]
        delta[v] = 0.0
        before = thickness[v]
        age = now - fresh_time[v]
        layer = fresh[v] * math.exp(-age / set_time) if age > 0.0 else fresh[v]
        layer += add
        after = before + add
        limit = sag_limit(rest_normals[v, 2], sag_wall, sag_overhead, sag_gain)
        if layer > limit:
            drop = min(layer - residual * limit, after)
            after -= drop
            layer -= drop
            removed[v] = drop * vertex_area[v]
            fallout += removed[v]
            fell[n_fell] = v
            n_fell += 1
        fresh[v] = layer
        fresh_time[v] = now
        thickness[v] = after
        if assessed[v]:
            overspray += vertex_area[v] * (max(after - target, 0.0) - max(before - target, 0.0))
        else:
            overspray += vertex_area[v] * (after - before)
        for a in range(3):
            vertices[v, a] = rest_vertices[v, a] + after * rest_normals[v, a]
    return fallout, overspray, n_fell


@njit(cache=True)
def refresh_geometry(touched, faces, vf_ptr, vf_idx, vertices, stale, stale_mark, stale_count, face_cluster,
                     cluster_vertex_ptr, cluster_vertex, cluster_lo, cluster_hi, cluster_block, block_cluster_ptr,
                     block_lo, block_hi, vertex_segment, seg_block_ptr, seg_loose_ptr, seg_loose,
                     seg_lo, seg_hi, seg_version, seg_cell, seg_grid_frame, vertex_mark, cluster_mark, segment_mark,
                     stamp):
    """Bring cluster and segment bounds and versions up to date after ``touched`` moved, and
    mark the normals that moved with them as stale.

    touched (T,) int32 vertices whose position changed; the Environment's arrays, with its list
    of vertices whose normals are stale (stale (n,) int32, the first ``stale_count[0]`` of them
    listed, stale_mark (n,) bool set for those; see ``Environment.normals``, which recomputes
    them when read); vertex_mark (n,), cluster_mark (c,), segment_mark (k,) int64 workspaces
    compared against ``stamp`` (use a new stamp per call). Every corner of a triangle with a
    touched corner (the one-ring) joins the stale list; those triangles' clusters and their
    blocks are refit; every segment holding a vertex of the one-ring gets its bounds recomputed exactly
    (its blocks, which hold the triangles it draws, and the vertices it owns that none of those
    triangles uses: ``seg_loose[seg_loose_ptr[s]:seg_loose_ptr[s + 1]]``, see
    :func:`loose_vertices`) and its version bumped, and seg_grid_frame[4] grows to cover how far
    it reaches beyond its grid cell (seg_cell). cluster_mark must be as long as the larger
    of the cluster and block counts.
    Returns (vertices of the one-ring, clusters refit, segments updated).
    """
    capacity = 0
    for k in range(touched.shape[0]):
        v = touched[k]
        capacity += vf_ptr[v + 1] - vf_ptr[v]
    ring = np.empty(3 * capacity, dtype=np.int32)
    clusters = np.empty(capacity, dtype=np.int32)
    n_ring = 0
    n_clusters = 0
    for k in range(touched.shape[0]):
        v = touched[k]
        for e in range(vf_ptr[v], vf_ptr[v + 1]):
            f = vf_idx[e]
            c = face_cluster[f]
            if cluster_mark[c] != stamp:
                cluster_mark[c] = stamp
                clusters[n_clusters] = c
                n_clusters += 1
            for j in range(3):
                w = faces[f, j]
                if vertex_mark[w] != stamp:
                    vertex_mark[w] = stamp
                    ring[n_ring] = w
                    n_ring += 1

    segments = np.empty(n_ring, dtype=np.int32)
    n_segments = 0
    for k in range(n_ring):
        w = ring[k]
        if not stale_mark[w]:
            stale_mark[w] = True
            stale[stale_count[0]] = w
            stale_count[0] += 1
        s = vertex_segment[w]
        if segment_mark[s] != stamp:
            segment_mark[s] = stamp
            segments[n_segments] = s
            n_segments += 1
            seg_version[s] += 1

    for k in range(n_clusters):
        c = clusters[k]
        # the cluster's vertices, each once (its triangles' corners, a vertex up to six times)
        lo0, lo1, lo2, hi0, hi1, hi2 = _box_over(vertices, cluster_vertex, cluster_vertex_ptr[c],
                                                 cluster_vertex_ptr[c + 1], np.inf, np.inf, np.inf,
                                                 -np.inf, -np.inf, -np.inf)
        cluster_lo[c, 0], cluster_lo[c, 1], cluster_lo[c, 2] = lo0, lo1, lo2
        cluster_hi[c, 0], cluster_hi[c, 1], cluster_hi[c, 2] = hi0, hi1, hi2

    n_blocks = 0
    for k in range(n_clusters):
        b = cluster_block[clusters[k]]
        if cluster_mark[b] != stamp + 1:
            cluster_mark[b] = stamp + 1
            clusters[n_blocks] = b
            n_blocks += 1
    for k in range(n_blocks):
        b = clusters[k]
        lo0, lo1, lo2, hi0, hi1, hi2 = _box_over_boxes(cluster_lo, cluster_hi, block_cluster_ptr[b],
                                                       block_cluster_ptr[b + 1], np.inf, np.inf, np.inf,
                                                       -np.inf, -np.inf, -np.inf)
        block_lo[b, 0], block_lo[b, 1], block_lo[b, 2] = lo0, lo1, lo2
        block_hi[b, 0], block_hi[b, 1], block_hi[b, 2] = hi0, hi1, hi2

    for k in range(n_segments):
        s = segments[k]
        lo0, lo1, lo2, hi0, hi1, hi2 = _box_over_boxes(block_lo, block_hi, seg_block_ptr[s], seg_block_ptr[s + 1],
                                                       np.inf, np.inf, np.inf, -np.inf, -np.inf, -np.inf)
        lo0, lo1, lo2, hi0, hi1, hi2 = _box_over(vertices, seg_loose, seg_loose_ptr[s], seg_loose_ptr[s + 1],
                                                 lo0, lo1, lo2, hi0, hi1, hi2)
        seg_lo[s, 0], seg_lo[s, 1], seg_lo[s, 2] = lo0, lo1, lo2
        seg_hi[s, 0], seg_hi[s, 1], seg_hi[s, 2] = hi0, hi1, hi2
        size = seg_grid_frame[3]
        reach = seg_grid_frame[4]
        for j in range(3):
            cell_lo = seg_grid_frame[j] + seg_cell[s, j] * size
            reach = max(reach, cell_lo - seg_lo[s, j], seg_hi[s, j] - (cell_lo + size))
        seg_grid_frame[4] = reach
    return n_ring, n_clusters, n_segments


@njit(cache=True, inline="always")
def _box_over(vertices, index, start, end, lo0, lo1, lo2, hi0, hi1, hi2):
    """The box (lo0, lo1, lo2, hi0, hi1, hi2) grown over the vertices ``index[start:end]``."""
    for e in range(start, end):
        w = index[e]
        lo0 = min(lo0, vertices[w, 0])
        lo1 = min(lo1, vertices[w, 1])
        lo2 = min(lo2, vertices[w, 2])
        hi0 = max(hi0, vertices[w, 0])
        hi1 = max(hi1, vertices[w, 1])
        hi2 = max(hi2, vertices[w, 2])
    return lo0, lo1, lo2, hi0, hi1, hi2


@njit(cache=True, inline="always")
def _box_over_boxes(lo, hi, start, end, lo0, lo1, lo2, hi0, hi1, hi2):
    """The box (lo0, lo1, lo2, hi0, hi1, hi2) grown over the boxes ``lo[start:end]``, ``hi[start:end]``."""
    for e in range(start, end):
        lo0 = min(lo0, lo[e, 0])
        lo1 = min(lo1, lo[e, 1])
        lo2 = min(lo2, lo[e, 2])
        hi0 = max(hi0, hi[e, 0])
        hi1 = max(hi1, hi[e, 1])
        hi2 = max(hi2, hi[e, 2])
    return lo0, lo1, lo2, hi0, hi1, hi2


def loose_vertices(faces: np.ndarray, vertex_segment: np.ndarray, face_segment: np.ndarray,
                   seg_vertex_ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices of each segment that none of the triangles it draws uses (on its border).

    A segment's bounds are those of its blocks (its triangles) and of these vertices, so a
    refit visits them rather than every vertex of the segment. Returns (ptr (k+1,) int64,
    vertices int32), the segment's in ``vertices[ptr[s]:ptr[s + 1]]``.
    """
    used = np.zeros(len(vertex_segment), dtype=bool)
    _mark_own_corners(faces, vertex_segment, face_segment, used)
    loose = np.flatnonzero(~used).astype(np.int32)
    return np.searchsorted(loose, seg_vertex_ptr).astype(np.int64), loose


@njit(cache=True)
def _mark_own_corners(faces, vertex_segment, face_segment, used):
    """Set ``used`` for every corner of a triangle drawn by the corner's own segment: one pass
    over the triangles, rather than numpy's gather, compare and masked scatter over the whole
    (m, 3), which measured about ten times slower (bench/RESULTS.md)."""
    for f in range(faces.shape[0]):
        s = face_segment[f]
        for j in range(3):
            v = faces[f, j]
            if vertex_segment[v] == s:
                used[v] = True


@njit(cache=True)
def fallout_patches(fell_vertices, vv_ptr, vv_idx, rest_vertices, vertex_area, removed, mark, stamp,
                    out_centre, out_volume, out_area, out_count):
    """Group the vertices that lost concrete this step into connected patches.

    fell_vertices (F,) int32; removed (n,) m³ each lost (read at fell_vertices only); mark (n,)
    int64 workspace: vertices in this step's list carry ``stamp``, visited ones ``stamp + 1``.
    Writes per patch the area-weighted centre (m), volume (m³), area (m²) and vertex count.
    Returns the number of patches.
    """
    for k in range(fell_vertices.shape[0]):
        mark[fell_vertices[k]] = stamp
    queue = np.empty(fell_vertices.shape[0], dtype=np.int32)
    n_patches = 0
    for k in range(fell_vertices.shape[0]):
        seed = fell_vertices[k]
        if mark[seed] != stamp:
            continue
        mark[seed] = stamp + 1
        queue[0] = seed
        head = 0
        size = 1
        cx = cy = cz = 0.0
        volume = area = 0.0
        while head < size:
            v = queue[head]
            head += 1
            a = vertex_area[v]
            cx += rest_vertices[v, 0] * a
            cy += rest_vertices[v, 1] * a
            cz += rest_vertices[v, 2] * a
            area += a
            volume += removed[v]
            for e in range(vv_ptr[v], vv_ptr[v + 1]):
                nb = vv_idx[e]
                if mark[nb] == stamp:
                    mark[nb] = stamp + 1
                    queue[size] = nb
                    size += 1
        out_centre[n_patches, 0] = cx / area
        out_centre[n_patches, 1] = cy / area
        out_centre[n_patches, 2] = cz / area
        out_volume[n_patches] = volume
        out_area[n_patches] = area
        out_count[n_patches] = size
        n_patches += 1
    return n_patches


@njit(cache=True, inline="always")
def _basis(axis):
    """(e1, e2) completing the unit ``axis`` to a right-handed basis: the arithmetic of
    :func:`simulator.concrete.jet.orthonormal_basis`, term for term."""
    x, y, z = axis[0], axis[1], axis[2]
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    return (1.0 + sign * x * x * a, sign * b, -sign * x), (b, sign + y * y * a, -y)


@njit(cache=True)
def _spray_jet(draws, sigma_ratio, tan_half, golden, direction, ray_uv, shares, basis):
    """The jet pattern (row N of ray_uv: the axis) and the jet's basis (e1, e2, unit axis)."""
    n = draws.shape[0] - 1
    jet_pattern(draws, sigma_ratio, tan_half, golden, ray_uv, shares)
    ray_uv[n, 0] = 0.0
    ray_uv[n, 1] = 0.0
    length = math.sqrt(direction[0] * direction[0] + direction[1] * direction[1] + direction[2] * direction[2])
    for j in range(3):
        basis[2, j] = direction[j] / length
    (b10, b11, b12), (b20, b21, b22) = _basis(basis[2])
    basis[0, 0], basis[0, 1], basis[0, 2] = b10, b11, b12
    basis[1, 0], basis[1, 1], basis[1, 2] = b20, b21, b22


@njit(cache=True)
def _spray_aim(origin, basis, ray_uv, vertices, faces, rest_normals, seg_lo, seg_hi, seg_grid, seg_grid_frame,
               seg_block_ptr,
               block_lo, block_hi, block_cluster_ptr, cluster_lo, cluster_hi, cluster_face_ptr,
               cluster_vertex_ptr, cluster_vertex, face_corner, cluster_buf, grid_scale, out_tri, out_t, out_u, out_v, out_side, out_dir, aim):
    """The axis (row N): cast alone without the range limit where the cone's cast missed it;
    writes aim (see :func:`spray_step`)."""
    n = ray_uv.shape[0] - 1
    axis, e1, e2 = basis[2], basis[0], basis[1]
    if out_side[n] == MISS:
        cast_cone(origin, axis, e1, e2, 1e-9, np.inf, ray_uv[n:], vertices, faces, seg_lo, seg_hi,
                  seg_grid, seg_grid_frame, seg_block_ptr, block_lo, block_hi, block_cluster_ptr, cluster_lo, cluster_hi,
                  cluster_face_ptr, cluster_vertex_ptr, cluster_vertex, face_corner, cluster_buf, grid_scale,
                  out_tri[n:], out_t[n:], out_u[n:],
                  out_v[n:], out_side[n:], out_dir[n:])
    aim[0] = out_side[n]
    aim[2] = out_tri[n]
    if out_side[n] == MISS:
        aim[1] = aim[3] = np.nan
        aim[4] = aim[5] = aim[6] = np.nan
        return
    f = out_tri[n]
    w1, w2 = out_u[n], out_v[n]
    w0 = 1.0 - w1 - w2
    a0, a1, a2 = faces[f, 0], faces[f, 1], faces[f, 2]
    nx = w0 * rest_normals[a0, 0] + w1 * rest_normals[a1, 0] + w2 * rest_normals[a2, 0]
    ny = w0 * rest_normals[a0, 1] + w1 * rest_normals[a1, 1] + w2 * rest_normals[a2, 1]
    nz = w0 * rest_normals[a0, 2] + w1 * rest_normals[a1, 2] + w2 * rest_normals[a2, 2]
    cos_inc = -(axis[0] * nx + axis[1] * ny + axis[2] * nz) / math.sqrt(nx * nx + ny * ny + nz * nz)
    aim[1] = out_t[n]
    aim[3] = math.degrees(math.acos(min(max(cos_inc, -1.0), 1.0)))
    for j in range(3):  # the point: the arithmetic of nozzle + distance * axis, element by element
        aim[4 + j] = origin[j] + out_t[n] * axis[j]


@njit(cache=True)
def _spray_layer(n_touched, side, touched, delta, thickness, fresh, fresh_time, now, set_time, rest_vertices,
                 rest_normals, vertices, vertex_area, assessed, target, sag_wall, sag_overhead, sag_gain,
                 residual, removed, fell, sums, faces, vf_ptr, vf_idx, stale, stale_mark, stale_count, face_cluster,
                 cluster_vertex_ptr, cluster_vertex, cluster_lo, cluster_hi, cluster_block, block_cluster_ptr, block_lo,
                 block_hi, vertex_segment, seg_block_ptr, seg_loose_ptr, seg_loose, seg_lo, seg_hi,
                 seg_version, seg_cell, seg_grid_frame, visit, cluster_mark, segment_mark, refresh_stamp, touched_log, touched_total, params,
                 vv_ptr, vv_idx, touched_mark, deposit_stamp):
    """The slump (:func:`slump_layer`, with params[RAY_PARAMS:] its slope and least normal z,
    ``fell`` as its queue and ``visit`` marked with refresh_stamp - 1), the new layer and sag
    (:func:`apply_layer`), sums[8:11], then, if anything moved, the touched vertices onto the
    Environment's log (``touched_log``, ``touched_total``) and :func:`refresh_geometry`.
    Returns (touched vertices, vertices that fell)."""
    n = side.shape[0] - 1
    n_touched = slump_layer(n_touched, touched, touched_mark, deposit_stamp, delta, thickness, fresh, fresh_time,
                            now, set_time, rest_vertices, rest_normals, vertex_area, vv_ptr, vv_idx,
                            params[RAY_PARAMS], params[RAY_PARAMS + 1], fell, visit, refresh_stamp - 1)
    blocked = 0
    for r in range(n):
        if side[r] == BACK:
            blocked += 1
    fallout, overspray, n_fell = apply_layer(
        touched[:n_touched], delta, thickness, fresh, fresh_time, now, set_time, rest_vertices,
        rest_normals, vertices, vertex_area, assessed, target, sag_wall, sag_overhead, sag_gain,
        residual, removed, fell)
    sums[8] = fallout
    sums[9] = overspray
    sums[10] = blocked
    if n_touched:
        size = touched_log.shape[0]
        total = touched_total[0]
        for k in range(n_touched):
            touched_log[(total + k) % size] = touched[k]
        touched_total[0] = total + n_touched
        refresh_geometry(touched[:n_touched], faces, vf_ptr, vf_idx, vertices, stale, stale_mark, stale_count,
                         face_cluster,
                         cluster_vertex_ptr, cluster_vertex, cluster_lo, cluster_hi, cluster_block, block_cluster_ptr,
                         block_lo, block_hi, vertex_segment, seg_block_ptr, seg_loose_ptr, seg_loose,
                         seg_lo, seg_hi, seg_version, seg_cell, seg_grid_frame, visit, cluster_mark, segment_mark,
                         refresh_stamp)
    return n_touched, n_fell


@njit(cache=True)
def spray_step(draws, sigma_ratio, tan_half, origin, direction, max_range, volume, now, stamp, assessed, target,
               params, set_time, sag_gain, radius, sag_wall, sag_overhead, residual, vertices, faces, rest_normals,
               stale, stale_mark, stale_count, touched_log, touched_total, rest_vertices, thickness, vertex_area,
               vv_ptr, vv_idx, vf_ptr, vf_idx, seg_lo, seg_hi, seg_block_ptr, block_lo, block_hi, block_cluster_ptr, cluster_lo, cluster_hi, cluster_face_ptr,
               cluster_vertex_ptr, cluster_vertex, face_corner, face_cluster, cluster_block, vertex_segment, seg_version,
               seg_grid, seg_cell, seg_grid_frame, golden, grid_scale, seg_loose_ptr, seg_loose,
               cluster_buf, fresh, fresh_time, ray_uv, shares, basis, out_tri, out_t, out_u, out_v, out_side, ray_dir, visit,
               face_mark, face_slot, pool_ptr, pool, pool_xyz, pool_volume, max_candidates, delta, touched_mark,
               touched, removed, fell, cluster_mark, segment_mark, ray_out, ray_slot, slot_ray_ptr, slot_rays, weight,
               stats, aim, sums, cand_start, cand_pool, cand_used):
    """One spray step in one call: the jet, the cast of the cone and its axis, adhesion and
    deposition (:func:`shade_deposit`, with the rest normals), the new layer and sag
    (:func:`apply_layer`) and the geometry refresh (:func:`refresh_geometry`).

    draws (N + 1,) uniform [0, 1) (see :func:`simulator.concrete.jet.jet_pattern`); sigma_ratio,
    tan_half, golden: the jet's profile, tangent of its half-angle and golden table; origin (3,)
    nozzle m, direction (3,) the jet's axis (any length > 0); max_range the jet's reach, m;
    volume this step's concrete, m³; the Environment's arrays; the adhesion params, deposit
    radius, set time and sag limits as for the kernels named above; the workspaces of
    :func:`cast_cone` and :func:`shade_deposit` (stamps ``stamp`` to ``stamp + N + 1`` for the
    deposit, ``stamp + N + 2`` and the next for the refresh).
    Writes ray_uv (N + 1, 2) and shares (N,) (row N of ray_uv is the axis, u = v = 0), basis
    (3, 3) the jet's e1, e2 and unit axis, out_tri ... out_side (N + 1,) and ray_dir (N + 1, 3)
    the cast of every row (row N: the axis, without a range limit where it misses within
    reach), stats (4,) int64 the
    cone cast's statistics, aim (7,) float64: the axis's side, distance m, triangle, angle off
    the rock's perpendicular (deg), and where it meets the surface (m; all nan on a miss but
    the side and triangle); sums (11,) float64: shade_deposit's eight
    totals, then fall-out m³, change in overspray m³ and back-face hits.
    The axis ray lies inside the cone, so where it hits within reach the cone's cast already
    holds its nearest hit (the nearest overall).
    Returns (touched vertices, vertices that fell); ``touched[:T]`` and ``fell[:F]`` hold them,
    and the touched ones are added to the Environment's log of moved vertices (touched_log,
    touched_total).
    """
    n = shares.shape[0]
    _spray_jet(draws, sigma_ratio, tan_half, golden, direction, ray_uv, shares, basis)
    axis, e1, e2 = basis[2], basis[0], basis[1]
    cone = cast_cone(origin, axis, e1, e2, tan_half, max_range, ray_uv, vertices, faces, seg_lo, seg_hi,
                     seg_grid, seg_grid_frame, seg_block_ptr, block_lo, block_hi, block_cluster_ptr, cluster_lo, cluster_hi,
                     cluster_face_ptr, cluster_vertex_ptr, cluster_vertex, face_corner, cluster_buf, grid_scale,
                     out_tri, out_t, out_u, out_v, out_side, ray_dir)
    for j in range(4):
        stats[j] = cone[j]
    _spray_aim(origin, basis, ray_uv, vertices, faces, rest_normals, seg_lo, seg_hi, seg_grid, seg_grid_frame,
               seg_block_ptr, block_lo,
               block_hi, block_cluster_ptr, cluster_lo, cluster_hi, cluster_face_ptr, cluster_vertex_ptr,
               cluster_vertex, face_corner, cluster_buf, grid_scale,
               out_tri, out_t, out_u, out_v, out_side, ray_dir, aim)
    n_touched = shade_deposit(
        origin, ray_dir[:n], shares, volume, out_tri[:n], out_t[:n], out_u[:n], out_v[:n],
        out_side[:n], faces, vertices, rest_normals, thickness, params, radius, visit, stamp, face_mark,
        face_slot, pool_ptr, pool, pool_xyz, pool_volume, max_candidates, vertex_area, vv_ptr, vv_idx, delta,
        touched_mark, touched, sums, ray_out, ray_slot, slot_ray_ptr, slot_rays, weight, cand_start, cand_pool,
        cand_used)
    n_touched, n_fell = _spray_layer(
        n_touched, out_side, touched, delta, thickness, fresh, fresh_time, now, set_time, rest_vertices,
        rest_normals, vertices, vertex_area, assessed, target, sag_wall, sag_overhead, sag_gain, residual,
        removed, fell, sums, faces, vf_ptr, vf_idx, stale, stale_mark, stale_count, face_cluster, cluster_vertex_ptr, cluster_vertex,
        cluster_lo,
        cluster_hi, cluster_block, block_cluster_ptr, block_lo, block_hi, vertex_segment, seg_block_ptr,
        seg_loose_ptr, seg_loose, seg_lo, seg_hi, seg_version, seg_cell, seg_grid_frame, visit, cluster_mark,
        segment_mark, stamp + n + 2, touched_log, touched_total, params, vv_ptr, vv_idx, touched_mark, stamp)
    return n_touched, n_fell


def _twin(kernel, name: str, parallel: bool, **callees):
    """``kernel`` compiled again as ``name``: with numba's ``parallel=True`` (its ``prange``
    loops shared among threads; compiled serially they are plain loops) and/or calling the
    twins ``callees`` (name: kernel) in place of the serial kernels of those names. Cached
    under its own name."""
    func = kernel.py_func
    scope = dict(func.__globals__)
    scope.update(callees)
    twin = types.FunctionType(func.__code__, scope, name, func.__defaults__, func.__closure__)
    twin.__qualname__ = name
    twin.__doc__ = f"The twin of :func:`{func.__name__}` that shares its work among numba's threads (same results)."
    return njit(cache=True, parallel=parallel)(twin)


# The threaded kernels: the same arithmetic in the same order, with the loops whose iterations
# write only their own rows shared among threads (numba.set_num_threads sets how many).
shade_deposit_parallel = _twin(shade_deposit, "shade_deposit_parallel", True)
spray_step_parallel = _twin(spray_step, "spray_step_parallel", False, shade_deposit=shade_deposit_parallel)
