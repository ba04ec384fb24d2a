"""Named regions of a tunnel surface (invert, walls, crown, face) and chainage ranges.

Regions are computed from geometry, the same way for every builder: each point of the tunnel
shell takes the region of the *design* (smoothed) profile at its girth, judged by the direction
of the profile's inward normal, so that rock roughness never makes a region ragged:

* ``invert``: the normal points up within 45° of vertical (the floor),
* ``crown``: the normal points down within 45° of vertical (overhead),
* ``left_wall`` / ``right_wall``: the rest, on the side whose normal points to +x / -x.

Each region is one contiguous run round every ring of the profile, in the order invert, left
wall, crown, right wall: four changes per ring whatever the profile. On a surveyed or scanned
profile the normals are noisy, and the 45° rule alone would cut a crown strip into a wall
wherever a shot or a rock face tilts the normal past 45°; :func:`classify_profile` therefore
takes, of all labellings with that order, the one that departs least from the 45° rule
(the angle by which each point's normal lies outside its region, summed round the ring).

The ``face`` is the end wall across the tunnel at the far chainage. Chainage ranges are not a
region id of their own (a vertex has one id, and chainage is stored per vertex); they combine
with regions in selectors such as ``"left_wall&chainage:2-6"``, which
:meth:`simulator.environment.mesh.Environment.region_mask` evaluates. :func:`region_summary`
lists each region's area and chainage extent, so users know which ranges to select.
"""

from __future__ import annotations

import math

import numpy as np

REGION_NAMES: tuple[str, ...] = ("invert", "left_wall", "crown", "right_wall", "face")
INVERT, LEFT_WALL, CROWN, RIGHT_WALL, FACE = range(len(REGION_NAMES))

# The floor / overhead limit: normals within 45° of vertical. A convention of SOE, not a
# physical constant: it splits the walls from the crown halfway between vertical and overhead.
_VERTICAL_COS = math.cos(math.radians(45.0))


def _pointwise(normals: np.ndarray) -> np.ndarray:
    """The 45° rule at each point on its own, (k,) int32."""
    labels = np.where(normals[:, 0] > 0.0, LEFT_WALL, RIGHT_WALL).astype(np.int32)
    labels[normals[:, 1] >= _VERTICAL_COS] = INVERT
    labels[normals[:, 1] <= -_VERTICAL_COS] = CROWN
    return labels


def classify_profile(normals: np.ndarray, per_ring: int | None = None) -> np.ndarray:
    """Region of each profile point from its inward (air-side) normal, contiguous per ring.

    normals  : (k, 2) float64, unit (x across, z up): one closed loop in girth order, or several
               loops of equal length one after the other (the rings of a shell, each starting
               at the same girth)
    per_ring : points per loop; None finds it from how often the normals turn round (k when
               they turn round once)
    returns  : (k,) int32 in {INVERT, LEFT_WALL, CROWN, RIGHT_WALL}; each label one run per
               loop, in loop order (invert, left wall, crown, right wall for a clockwise loop)
    """
    normals = np.asarray(normals, dtype=np.float64)
    labels = _pointwise(normals)
    if len(normals) < 8:
        return labels
    angle = np.arctan2(normals[:, 1], normals[:, 0])
    turns = _wrapped(np.diff(angle, append=angle[:1]))
    total = float(turns.sum())
    if abs(total) < math.pi:  # the normals do not turn round: not a closed loop
        return labels
    if per_ring is None:
        per_ring = _loop_length(angle, total)
        if per_ring is None:
            return labels
    per_ring = int(per_ring)
    if per_ring < 8 or len(normals) % per_ring:
        raise ValueError(f"{len(normals)} normals do not make loops of {per_ring} points")
    rings = len(normals) // per_ring
    if _already_contiguous(labels.reshape(rings, per_ring), clockwise=total < 0.0):
        return labels  # the usual case of a design profile, and much faster
    out = _contiguous(angle.reshape(rings, per_ring), labels.reshape(rings, per_ring),
                      normals[:, 1].reshape(rings, per_ring), clockwise=total < 0.0)
    return out.ravel()


def _wrapped(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return np.mod(angle + math.pi, 2.0 * math.pi) - math.pi


def _loop_length(angle: np.ndarray, total: float) -> int | None:
    """Points per loop of a sequence of equal loops one after the other; None when it does
    not split into such loops.

    The normals turn round about once per loop (a rough ring may add or lose a turn), so the
    loop count is near the turns counted; of the lengths that divide the sequence near there,
    the loop length is the one at which the normals best repeat (a ring looks like the next).
    """
    count = len(angle)
    # Turns counted on normals averaged over a few neighbours, so that a rock face turning a
    # normal right round does not add or take away a turn.
    window = 9
    unit = np.column_stack([np.cos(angle), np.sin(angle)])
    padded = np.concatenate([unit[-(window // 2):], unit, unit[: window // 2]])
    summed = np.cumsum(np.vstack([np.zeros((1, 2)), padded]), axis=0)
    mean = summed[window:] - summed[:-window]
    smooth = np.arctan2(mean[:, 1], mean[:, 0])
    rounds = int(round(abs(float(_wrapped(np.diff(smooth, append=smooth[:1])).sum())) / (2.0 * math.pi)))
    if rounds <= 1:
        return count
    best, best_score = None, 0.5
    # Not as far as half or twice the turns: a loop length doubled or halved also repeats.
    for loops in range(max(2, int(0.8 * rounds)), int(math.ceil(1.25 * rounds)) + 1):
        if count % loops or count // loops < 8:
            continue
        length = count // loops
        score = float(np.mean(np.cos(angle[length:] - angle[:-length])))
        if score > best_score:
            best, best_score = length, score
    return best


def _already_contiguous(labels: np.ndarray, clockwise: bool) -> bool:
    """Whether every loop (rings, n) of 45° labels already has its four runs in order."""
    following = np.empty(4, dtype=np.int32)
    order = (INVERT, LEFT_WALL, CROWN, RIGHT_WALL) if clockwise else (INVERT, RIGHT_WALL, CROWN, LEFT_WALL)
    for i, region in enumerate(order):
        following[region] = order[(i + 1) % 4]
    previous = np.roll(labels, 1, axis=1)
    change = previous != labels
    if not np.all(np.count_nonzero(change, axis=1) == 4):
        return False
    return bool(np.all(following[previous[change]] == labels[change]))


# Direction of the inward normal in the middle of each region, radians from +x (atan2(z, x)).
_CENTRE = np.array([math.pi / 2.0, 0.0, -math.pi / 2.0, math.pi])  # invert, left, crown, right
# A small price on leaving the 45° rule where it costs no angle (a point exactly on a limit),
# so a profile whose 45° labels are already contiguous keeps them exactly.
_TIE = 1e-9


def _contiguous(angle: np.ndarray, labels: np.ndarray, up: np.ndarray, clockwise: bool) -> np.ndarray:
    """Contiguous labels for loops (rings, n): a dynamic programme over each loop from the
    middle of its crown, through the four regions in order, back into the crown.

    angle : (rings, n) normal directions, radians;  labels : (rings, n) 45° labels;
    up    : (rings, n) the normals' z;  returns (rings, n) int32
    """
    rings, n = angle.shape
    # Start in the middle of the crown: the most downward normal once smoothed round the loop.
    window = max(1, n // 16) | 1
    half = window // 2
    padded = np.concatenate([up[:, -half:], up, up[:, :half]], axis=1) if half else up
    smooth = np.cumsum(np.pad(padded, ((0, 0), (1, 0))), axis=1)
    smooth = smooth[:, window:] - smooth[:, :-window]
    start = np.argmin(smooth, axis=1)
    index = (start[:, None] + np.arange(n)[None, :]) % n
    angle = np.take_along_axis(angle, index, axis=1)
    labels = np.take_along_axis(labels, index, axis=1)
    sides = (RIGHT_WALL, INVERT, LEFT_WALL) if clockwise else (LEFT_WALL, INVERT, RIGHT_WALL)
    states = np.array((CROWN, *sides, CROWN), dtype=np.int32)
    centre = _CENTRE[states]

    def cost(i: int) -> np.ndarray:
        away = np.abs(_wrapped(angle[:, i, None] - centre[None, :]))
        return np.maximum(away - math.pi / 4.0, 0.0) + _TIE * (labels[:, i, None] != states[None, :])

    best = np.full((rings, len(states)), np.inf)
    best[:, 0] = cost(0)[:, 0]  # the start is in the crown
    back = np.zeros((n, rings, len(states)), dtype=np.int8)
    for i in range(1, n):
        reach = best[:, 0].copy()
        came = np.zeros(rings, dtype=np.int8)
        step = np.empty_like(best)
        step[:, 0] = reach
        for s in range(1, len(states)):
            better = best[:, s] < reach
            reach = np.where(better, best[:, s], reach)
            came = np.where(better, np.int8(s), came)
            step[:, s] = reach
            back[i, :, s] = came
        best = step + cost(i)
    state = np.argmin(best, axis=1).astype(np.int8)
    path = np.empty((rings, n), dtype=np.int8)
    ring = np.arange(rings)
    for i in range(n - 1, -1, -1):
        path[:, i] = state
        if i:
            state = back[i, ring, state]
    out = np.empty((rings, n), dtype=np.int32)
    np.put_along_axis(out, index, states[path], axis=1)
    return out


def changes_per_ring(labels: np.ndarray) -> np.ndarray:
    """How often the region changes going once round each ring (rings, n) of labels, the step
    from the last point back to the first included; (rings,) int. 4 for a sound shell."""
    labels = np.atleast_2d(labels)
    return np.count_nonzero(labels != np.roll(labels, 1, axis=1), axis=1)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A third of the area of every triangle around each vertex (barycentric areas).

    vertices : (n, 3) float64, metres;  faces : (m, 3) int
    returns  : (n,) float64, m²
    """
    v = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    out = np.zeros(len(vertices))
    for column in range(3):
        out += np.bincount(faces[:, column], weights=area / 3.0, minlength=len(vertices))
    return out


def region_areas(
    vertices: np.ndarray, faces: np.ndarray, region_id: np.ndarray, region_names: tuple[str, ...]
) -> dict[str, float]:
    """Surface area of each named region, m² (barycentric split of the triangles)."""
    area = vertex_areas(vertices, faces)
    sums = np.bincount(region_id, weights=area, minlength=len(region_names))
    return {name: float(sums[i]) for i, name in enumerate(region_names)}


def region_summary(
    area: np.ndarray, region_id: np.ndarray, region_names: tuple[str, ...], chainage: np.ndarray
) -> list[dict[str, float | int | str]]:
    """Per region: vertex count, area (m²) and chainage extent (m), in region order.

    area : (n,) float64, m² per vertex;  region_id : (n,) int;  chainage : (n,) float64, metres
    """
    rows = []
    for index, name in enumerate(region_names):
        mask = region_id == index
        count = int(mask.sum())
        rows.append({
            "region": name,
            "vertices": count,
            "area_m2": float(area[mask].sum()),
            "chainage_from_m": float(chainage[mask].min()) if count else float("nan"),
            "chainage_to_m": float(chainage[mask].max()) if count else float("nan"),
        })
    return rows
