"""Procedural tunnels: a profile swept along a straight or curved axis, with blasted rock.

The shell is a structured mesh: rings of vertices across the tunnel, evenly spaced by arc length
around the profile, every other ring shifted by half a step so that the triangles are close to
equilateral at the requested spacing. The rock surface lies beyond the design profile by the
*overbreak* of drill-and-blast excavation: fractal value noise (periodic around the girth so the
loop closes seamlessly) plus the *look-outs*, the saw-tooth steps left at every blast round
because the contour holes are drilled angled outwards. Rock-bolt plates stand proud of the rock
as small square bumps. The face, if present, is a disc of concentric rings stitched to the last
shell ring, relaxed to an even spacing, with its own blasted roughness.

Everything is vectorised numpy: a million-vertex tunnel builds in a couple of seconds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from simulator.environment import profiles as profile_shapes
from simulator.environment import regions
from simulator.environment.profiles import Profile
from simulator.environment.surface import Surface

# Invert roughness as a fraction of the wall overbreak: the floor is mucked out and levelled by
# the loader, so it is much smoother than the blasted walls (site observation; a setting).
INVERT_ROUGHNESS = 0.2
# Girth over which the rock roughness changes from the wall's to the floor's, metres.
INVERT_BLEND_M = 0.5
# Rock-bolt bearing plates: 150-200 mm square is the usual size and the plate with its nut
# stands about 40 mm proud of the rock (manufacturers' data, e.g. Sandvik/Epiroc plate sheets).
BOLT_PLATE_HALF_M = 0.1
BOLT_PLATE_HEIGHT_M = 0.04
# Bolts are installed from about a metre above the invert upwards.
BOLT_MIN_HEIGHT_M = 1.0
# Upper limit on the size of a generated mesh (memory guard).
MAX_VERTICES = 40_000_000


class ProceduralError(ValueError):
    """A procedural tunnel cannot be built with the given settings (message says why)."""


def _value_noise(a: np.ndarray, b: np.ndarray, cell: float, period: float | None,
                 rng: np.random.Generator) -> np.ndarray:
    """Smooth value noise in [-1, 1] on a square lattice of ``cell`` metres, periodic in ``b``."""
    fa = (a - a.min()) / cell
    if period is not None:
        nb = max(1, int(round(period / cell)))
        fb = np.mod(b, period) * (nb / period)
    else:
        fb = (b - b.min()) / cell
        nb = int(fb.max()) + 2
    na = int(fa.max()) + 2
    table = rng.uniform(-1.0, 1.0, size=(na, nb)).astype(np.float32)
    ia = np.minimum(fa.astype(np.int64), na - 2)
    ib = fb.astype(np.int64)
    ta = fa - ia
    tb = fb - ib
    ib = np.mod(ib, nb)
    ib1 = np.mod(ib + 1, nb) if period is not None else np.minimum(ib + 1, nb - 1)
    # Quintic fade: continuous slope and curvature across lattice cells.
    ta = ta * ta * ta * (ta * (ta * 6.0 - 15.0) + 10.0)
    tb = tb * tb * tb * (tb * (tb * 6.0 - 15.0) + 10.0)
    low = table[ia, ib] + (table[ia, ib1] - table[ia, ib]) * tb
    high = table[ia + 1, ib] + (table[ia + 1, ib1] - table[ia + 1, ib]) * tb
    return low + (high - low) * ta


def fractal_noise(a: np.ndarray, b: np.ndarray, scale: float, finest: float,
                  period: float | None, seed: int) -> np.ndarray:
    """Fractal (fBm) value noise: octaves from ``scale`` down to ``finest``, each half as strong.

    a, b   : (n,) float64, metres (chainage and girth, or two face coordinates)
    scale  : size of the largest features, metres;  finest : smallest feature size, metres
    period : period along ``b`` in metres (the perimeter, so the loop closes), or None
    returns: (n,) float64 in [-1, 1], mean about 0
    """
    rng = np.random.default_rng(seed)
    octaves = int(np.clip(math.floor(math.log2(max(scale / finest, 1.0))) + 1, 1, 8))
    total = np.zeros(len(a))
    weight_sum = 0.0
    for octave in range(octaves):
        weight = 0.5**octave
        total += weight * _value_noise(a, b, scale / 2.0**octave, period, rng)
        weight_sum += weight
    return total / weight_sum


def _circular_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Running mean over a closed loop of samples (window: odd number of samples)."""
    half = window // 2
    padded = np.concatenate([values[-half:], values, values[:half]]) if half else values
    return np.convolve(padded, np.ones(window) / window, mode="valid")


def _lookout(chainage: np.ndarray, round_length: float, depth: float, ramp: float,
             phase: float) -> np.ndarray:
    """Saw-tooth overbreak of blast rounds: 0 at the start of a round, ``depth`` at its end.

    The step back to the design line at the next round is spread over ``ramp`` metres.
    """
    t = np.mod(chainage + phase, round_length)
    q = min(ramp, 0.5 * round_length)
    rising = t / (round_length - q)
    falling = (round_length - t) / q
    return depth * np.minimum(rising, falling).clip(0.0, 1.0)


def _bolt_bumps(chainage: np.ndarray, girth: np.ndarray, height: np.ndarray, label: np.ndarray,
                bolt_spacing: float, length: float, spacing: float) -> np.ndarray:
    """Height of rock-bolt plates above the rock at each vertex, metres (0 away from plates).

    Bolts sit in rings ``bolt_spacing`` apart along the tunnel and around the profile, every
    other ring staggered by half a spacing, on the walls and crown above BOLT_MIN_HEIGHT_M.
    """
    row = np.round((chainage - bolt_spacing / 2.0) / bolt_spacing)
    row_chainage = bolt_spacing / 2.0 + row * bolt_spacing
    offset = np.mod(row, 2.0) * bolt_spacing / 2.0
    bolt_girth = offset + np.round((girth - offset) / bolt_spacing) * bolt_spacing
    distance = np.maximum(np.abs(chainage - row_chainage), np.abs(girth - bolt_girth))
    half = max(BOLT_PLATE_HALF_M, 0.75 * spacing)
    bump = BOLT_PLATE_HEIGHT_M * np.clip((half + spacing / 2.0 - distance) / spacing, 0.0, 1.0)
    allowed = (
        (label != regions.INVERT)
        & (height >= BOLT_MIN_HEIGHT_M)
        & (row_chainage >= 0.0)
        & (row_chainage <= length - bolt_spacing / 2.0)
    )
    return np.where(allowed, bump, 0.0)


def _axis(chainage: np.ndarray, radius: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axis points, tangents and across (left-to-right) directions at each chainage.

    A positive radius curves towards +x (to the right looking at the face), negative to the left.
    returns: three (k, 3) float64 arrays (metres, unit, unit)
    """
    k = len(chainage)
    if radius is None:
        point = np.column_stack([np.zeros(k), chainage, np.zeros(k)])
        tangent = np.tile([0.0, 1.0, 0.0], (k, 1))
    else:
        phi = chainage / radius
        point = np.column_stack([radius * (1.0 - np.cos(phi)), radius * np.sin(phi), np.zeros(k)])
        tangent = np.column_stack([np.sin(phi), np.cos(phi), np.zeros(k)])
    across = np.column_stack([tangent[:, 1], -tangent[:, 0], np.zeros(k)])  # tangent x up
    return point, tangent, across


def shell_faces(rings: int, per_ring: int) -> np.ndarray:
    """Triangles between consecutive staggered rings, normals towards the air. (m, 3) int64."""
    i = np.arange(per_ring)
    i1 = (i + 1) % per_ring
    tris = []
    for j in range(rings - 1):
        a, b = j * per_ring, (j + 1) * per_ring
        if j % 2 == 0:  # ring j unshifted, ring j + 1 shifted by half a step
            tris.append(np.column_stack([a + i, b + i, a + i1]))
            tris.append(np.column_stack([a + i1, b + i, b + i1]))
        else:
            tris.append(np.column_stack([a + i, b + i, b + i1]))
            tris.append(np.column_stack([a + i, b + i1, a + i1]))
    return np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)


def zip_loops(a: np.ndarray, fa: np.ndarray, b: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """Triangulate the band between two closed loops parametrised by a common fraction.

    a, b   : (na,), (nb,) int vertex indices of the outer and inner loop, in loop order
    fa, fb : (na,), (nb,) float64 fractions in [0, 1), ascending, same parametrisation
    returns: (na + nb, 3) int64 triangles (one per loop edge), or a fan when nb == 1
    """
    na, nb = len(a), len(b)
    if nb == 1:
        i = np.arange(na)
        return np.column_stack([a[i], a[(i + 1) % na], np.full(na, b[0])])
    events = np.concatenate([fa[1:], fa[:1] + 1.0, fb[1:], fb[:1] + 1.0])
    is_a = np.concatenate([np.ones(na, bool), np.zeros(nb, bool)])
    order = np.argsort(events, kind="stable")
    is_a = is_a[order]
    ia = (np.cumsum(is_a) - is_a) % na
    ib = (np.cumsum(~is_a) - ~is_a) % nb
    third = np.where(is_a, b[ib], b[(ib + 1) % nb])
    second = np.where(is_a, a[(ia + 1) % na], b[ib])
    first = a[ia]
    return np.column_stack([first, second, third])


def relax(points: np.ndarray, faces: np.ndarray, fixed: np.ndarray, iterations: int) -> np.ndarray:
    """Uniform Laplacian smoothing of the free vertices of a 2D triangulation.

    points : (n, 2) float64;  faces : (m, 3) int;  fixed : (n,) bool (kept in place)
    returns: (n, 2) float64
    """
    n = len(points)
    rows = faces[:, [0, 1, 1, 2, 2, 0]].ravel()
    cols = faces[:, [1, 0, 2, 1, 0, 2]].ravel()
    adjacency = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
    adjacency.data[:] = 1.0
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    free = ~fixed & (degree > 0)
    out = points.copy()
    for _ in range(iterations):
        averaged = (adjacency @ out) / np.maximum(degree, 1.0)[:, None]
        out[free] = averaged[free]
    return out


def face_disc(boundary: np.ndarray, fraction: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """An evenly spaced disc filling a closed star-shaped loop in its plane.

    boundary : (nb, 2) float64, metres, loop points in order;  fraction : (nb,) ascending in
               [0, 1), their position along the loop
    returns  : interior points (m, 2) and triangles (t, 3) indexing [boundary; interior],
               counter-clockwise in the plane
    """
    nb = len(boundary)
    x, y = boundary[:, 0], boundary[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = 0.5 * cross.sum()
    centre = np.array([
        ((x + np.roll(x, -1)) * cross).sum() / (6.0 * area),
        ((y + np.roll(y, -1)) * cross).sum() / (6.0 * area),
    ])
    mean_radius = float(np.linalg.norm(boundary - centre, axis=1).mean())
    levels = max(1, int(round(mean_radius / (spacing * math.sqrt(3.0) / 2.0))))
    wrap_f = np.concatenate([fraction - 1.0, fraction, fraction + 1.0])
    wrap_p = np.vstack([boundary, boundary, boundary])
    points = [boundary]
    tris = []
    outer = np.arange(nb)
    outer_f = fraction
    count = nb
    for level in range(1, levels + 1):
        scale = 1.0 - level / levels
        n = 1 if level == levels else max(6, int(round(nb * scale)))
        f = (np.arange(n) + 0.5 * (level % 2)) / n if n > 1 else np.zeros(1)
        loop = np.column_stack([np.interp(f, wrap_f, wrap_p[:, 0]), np.interp(f, wrap_f, wrap_p[:, 1])])
        points.append(centre + scale * (loop - centre))
        inner = np.arange(count, count + n)
        tris.append(zip_loops(outer, outer_f, inner, f))
        outer, outer_f, count = inner, f, count + n
    points = np.vstack(points)
    tris = np.concatenate(tris)
    fixed = np.zeros(len(points), bool)
    fixed[:nb] = True
    points = relax(points, tris, fixed, iterations=30)
    p = points[tris]
    signed = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
        p[:, 2, 0] - p[:, 0, 0]) * (p[:, 1, 1] - p[:, 0, 1])
    flip = signed < 0.0
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return points[nb:], tris


def _grid(profile: Profile, length: float, spacing: float) -> tuple[int, int]:
    """Rings and vertices per ring of the shell of a tunnel."""
    per_ring = max(12, int(round(profile.perimeter / spacing)))
    rings = max(2, int(round(length / (spacing * math.sqrt(3.0) / 2.0))) + 1)
    return rings, per_ring


def vertex_count(profile: Profile, length: float, spacing: float, face: bool = True) -> int:
    """About how many vertices :func:`tunnel` makes for these settings, without building it
    (0 for settings it would refuse anyway): the shell exactly, the face from its area."""
    if not (math.isfinite(length) and math.isfinite(spacing) and spacing > 0.0 and length > 0.0):
        return 0
    rings, per_ring = _grid(profile, length, spacing)
    count = rings * per_ring
    if face:
        x, z = profile.points[:, 0], profile.points[:, 1]
        area = 0.5 * abs(float(np.sum(x * np.roll(z, -1) - np.roll(x, -1) * z)))
        count += int(area / (spacing * spacing * math.sqrt(3.0) / 2.0))
    return count


def tunnel(
    profile: Profile,
    length: float = 20.0,
    spacing: float = 0.1,
    radius: float | None = None,
    face: bool = True,
    overbreak: float = 0.15,
    overbreak_scale: float = 1.5,
    round_length: float = 4.0,
    lookout: float = 0.1,
    bolt_spacing: float | None = None,
    seed: int = 0,
    name: str | None = None,
) -> Surface:
    """Sweep a profile along the tunnel axis into a rough, drill-and-blast tunnel surface.

    profile         : the design cross-section (see :mod:`simulator.environment.profiles`)
    length          : chainage of the face (or the far open end), metres; the near end is at 0
    spacing         : target vertex spacing (triangle edge length), metres
    radius          : horizontal curve radius of the axis, metres (None = straight; positive
                      curves to the right looking at the face)
    face            : close the far end with a blasted face; otherwise both ends are open
    overbreak       : depth of the fractal rock roughness beyond the design line, metres
                      (0 to ``overbreak``, about half of it on average); 0 = smooth
    overbreak_scale : size of the largest rock features, metres
    round_length    : blast round advance, metres (the look-out period)
    lookout         : extra overbreak at the end of each round from the angled contour
                      holes, metres (0 = none)
    bolt_spacing    : rock-bolt pattern spacing, metres (None = no bolts)
    seed            : roughness seed (same seed, same tunnel)
    returns         : a :class:`Surface` with regions invert, left_wall, crown, right_wall, face;
                      on the face, chainage is the face's and girth is the across coordinate
                      (metres from the axis, negative towards the left wall)
    """
    length, spacing = float(length), float(spacing)
    _check_settings(profile, length, spacing, radius, overbreak, overbreak_scale, round_length,
                    lookout, bolt_spacing)
    perimeter = profile.perimeter
    rings, per_ring = _grid(profile, length, spacing)
    step = perimeter / per_ring
    if rings * per_ring > MAX_VERTICES:
        raise ProceduralError(
            f"{rings * per_ring:,} vertices is too many (limit {MAX_VERTICES:,}); use a larger spacing"
        )
    normal_window = float(np.clip(spacing / 2.0, 0.01, 0.25))
    parity_girth = [np.arange(per_ring) * step, (np.arange(per_ring) + 0.5) * step]
    parity_pos = [profile.position(g) for g in parity_girth]
    parity_normal = [profile.inward_normal(g, normal_window) for g in parity_girth]
    parity_label = [regions.classify_profile(n, per_ring=len(n)) for n in parity_normal]
    # Share of "floor" in the rock's roughness, blended over INVERT_BLEND_M around the wall
    # foot so the wall's overbreak fades out instead of tearing the corner open.
    blend = max(1, int(round(INVERT_BLEND_M / step))) | 1
    parity_floor = [_circular_mean((label == regions.INVERT).astype(np.float64), blend)
                    for label in parity_label]

    chainage_ring = np.linspace(0.0, length, rings)
    odd = (np.arange(rings) % 2).astype(bool)

    def per_vertex(pair: list[np.ndarray]) -> np.ndarray:
        return np.where(odd[:, None, None] if pair[0].ndim == 2 else odd[:, None],
                        pair[1][None], pair[0][None])

    girth = per_vertex(parity_girth).ravel()
    pos = per_vertex(parity_pos).reshape(-1, 2)
    normal = per_vertex(parity_normal).reshape(-1, 2)
    label = per_vertex(parity_label).ravel().astype(np.int32)
    floor = per_vertex(parity_floor).ravel()
    chainage = np.repeat(chainage_ring, per_ring)

    depth = np.zeros(len(girth))
    if overbreak > 0.0:
        noise = fractal_noise(chainage, girth, overbreak_scale, 2.0 * spacing, perimeter, seed)
        rough = overbreak * np.clip(0.5 + noise, 0.0, 1.0)
        depth += rough * (1.0 - (1.0 - INVERT_ROUGHNESS) * floor)
    if lookout > 0.0:
        phase = float(np.random.default_rng(seed + 1).uniform(0.0, round_length))
        steps = _lookout(chainage, round_length, lookout, max(0.3, 2.0 * spacing), phase)
        depth += steps * (1.0 - floor)
    if bolt_spacing is not None:
        depth -= _bolt_bumps(chainage, girth, pos[:, 1], label, bolt_spacing, length, spacing)
    across = pos[:, 0] - depth * normal[:, 0]
    up = pos[:, 1] - depth * normal[:, 1]

    axis_point, axis_tangent, axis_across = _axis(chainage_ring, radius)
    ring_index = np.repeat(np.arange(rings), per_ring)
    vertices = axis_point[ring_index] + across[:, None] * axis_across[ring_index]
    vertices[:, 2] += up
    faces = shell_faces(rings, per_ring)

    if face:
        last = slice((rings - 1) * per_ring, rings * per_ring)
        boundary = np.column_stack([across[last], up[last]])
        fraction = girth[last] / perimeter
        inner, disc = face_disc(boundary, fraction, spacing)
        rock = np.zeros(len(inner))
        if overbreak > 0.0:
            noise = fractal_noise(inner[:, 0], inner[:, 1], overbreak_scale, 2.0 * spacing, None,
                                  seed + 2)
            edge, _ = cKDTree(boundary).query(inner)
            taper = np.clip(edge / max(0.5, 3.0 * spacing), 0.0, 1.0)
            rock = overbreak * np.clip(0.5 + noise, 0.0, 1.0) * taper
        end = rings - 1
        face_vertices = (axis_point[end] + inner[:, :1] * axis_across[end]
                         + rock[:, None] * axis_tangent[end])
        face_vertices[:, 2] += inner[:, 1]
        base = len(vertices)
        local = np.where(disc < len(boundary), disc + last.start, disc - len(boundary) + base)
        vertices = np.vstack([vertices, face_vertices])
        faces = np.vstack([faces, local])
        chainage = np.concatenate([chainage, np.full(len(inner), length)])
        girth = np.concatenate([girth, inner[:, 0]])
        label = np.concatenate([label, np.full(len(inner), regions.FACE, np.int32)])

    recipe: dict[str, Any] = {
        "builder": "procedural",
        "profile": profile.name,
        "profile_params": profile.params,
        "length": length,
        "spacing": spacing,
        "radius": radius,
        "face": face,
        "overbreak": overbreak,
        "overbreak_scale": overbreak_scale,
        "round_length": round_length,
        "lookout": lookout,
        "bolt_spacing": bolt_spacing,
        "seed": seed,
    }
    meta = {
        "name": name or f"{profile.name} {profile.width:g} x {profile.height:g} m, {length:g} m",
        "source": "procedural",
        "units": "m",
        "recipe": recipe,
    }
    return Surface(vertices, faces, label, regions.REGION_NAMES, chainage, girth, meta)


def _check_settings(profile: Profile, length: float, spacing: float, radius: float | None,
                    overbreak: float, overbreak_scale: float, round_length: float,
                    lookout: float, bolt_spacing: float | None) -> None:
    def bad(value: float | None) -> bool:
        return value is not None and not math.isfinite(value)

    values = (length, spacing, radius, overbreak, overbreak_scale, round_length, lookout, bolt_spacing)
    if any(bad(v) for v in values):
        raise ProceduralError("tunnel settings must be finite numbers")
    if not 0.005 <= spacing <= 1.0:
        raise ProceduralError(f"spacing {spacing:g} m is outside 0.005-1 m")
    if not 2.0 * spacing <= length <= 5000.0:
        raise ProceduralError(f"length {length:g} m is outside {2 * spacing:g}-5000 m")
    if radius is not None and abs(radius) < 2.0 * profile.width:
        raise ProceduralError(
            f"curve radius {radius:g} m is too tight for a {profile.width:g} m wide tunnel "
            f"(at least {2 * profile.width:g} m)"
        )
    if not 0.0 <= overbreak <= 0.25 * min(profile.width, profile.height):
        raise ProceduralError(f"overbreak {overbreak:g} m must be between 0 and a quarter of the span")
    if overbreak_scale <= 0.0 or round_length <= 0.0:
        raise ProceduralError("overbreak scale and round length must be positive")
    if not 0.0 <= lookout <= 0.1 * round_length:
        raise ProceduralError(f"look-out {lookout:g} m must be between 0 and a tenth of the round")
    if bolt_spacing is not None and not 0.5 <= bolt_spacing <= 5.0:
        raise ProceduralError(f"bolt spacing {bolt_spacing:g} m is outside 0.5-5 m")


def horseshoe_tunnel(width: float = 6.0, height: float = 5.0, **settings: Any) -> Surface:
    """A horseshoe tunnel (see :func:`profiles.horseshoe` and :func:`tunnel` for settings)."""
    return tunnel(profile_shapes.horseshoe(width, height), **settings)


def d_shaped_tunnel(width: float = 6.0, height: float = 5.0, arch_radius: float | None = None,
                    **settings: Any) -> Surface:
    """A D-shaped tunnel: vertical walls under a segmental arch (see :func:`tunnel`)."""
    return tunnel(profile_shapes.d_shaped(width, height, arch_radius), **settings)


def circular_tunnel(diameter: float = 6.0, height: float | None = None, **settings: Any) -> Surface:
    """A circular tunnel, optionally with a flat invert (see :func:`tunnel`)."""
    return tunnel(profile_shapes.circular(diameter, height), **settings)
