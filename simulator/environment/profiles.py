"""Tunnel cross-section profiles: horseshoe, D-shaped, circular, and surveyed polylines.

A :class:`Profile` is a closed loop in the cross-section plane, in the simulator frame seen
looking towards the face: the first coordinate is ``x`` across (left wall at negative x), the
second is ``z`` up with the invert (floor) at z = 0. The loop runs clockwise: from the left wall
foot up the left wall, over the crown, down the right wall, and back along the invert. Its arc
length from the start is the *girth* used for unwrapped maps. Profiles are stored densely (arcs
sampled every degree or two centimetres) and resampled by arc length by the builders.

Survey exports of a profile are often unordered, duplicated and noisy; :func:`from_points`
orders them around the profile centre, drops outliers, smooths and normalises them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

# Densification of arcs: at most this angle or this chord between stored loop points.
_ARC_STEP_RAD = math.radians(1.0)
_ARC_STEP_M = 0.02

# Plausible tunnel spans, metres. Outside this range the input is almost surely in the wrong
# units (millimetres, feet of a model, ...) or not a tunnel at all.
MIN_SPAN_M = 0.5
MAX_SPAN_M = 100.0


class ProfileError(ValueError):
    """A profile cannot be built from the given dimensions or points (message says why)."""


@dataclass(frozen=True)
class Profile:
    """A closed cross-section loop.

    points : (k, 2) float64, metres; (x across, z up), clockwise, starting at the left wall
             foot, first point not repeated at the end
    name   : the profile kind ("horseshoe", "d_shaped", "circular", "polyline")
    params : the dimensions it was made from (JSON-serialisable)
    """

    points: np.ndarray
    name: str
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def cumulative(self) -> np.ndarray:
        """(k + 1,) float64, metres: girth at each loop point, the last entry is the perimeter."""
        closed = np.vstack([self.points, self.points[:1]])
        steps = np.linalg.norm(np.diff(closed, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])

    @property
    def perimeter(self) -> float:
        """Length of the loop, metres."""
        return float(self.cumulative[-1])

    @property
    def width(self) -> float:
        """Largest span across, metres."""
        return float(np.ptp(self.points[:, 0]))

    @property
    def height(self) -> float:
        """Largest height, metres."""
        return float(np.ptp(self.points[:, 1]))

    def position(self, girth: np.ndarray) -> np.ndarray:
        """Points on the loop at the given girths.

        girth  : (n,) float64, metres (taken modulo the perimeter)
        returns: (n, 2) float64, metres
        """
        cum = self.cumulative
        g = np.mod(np.asarray(girth, dtype=np.float64), cum[-1])
        closed = np.vstack([self.points, self.points[:1]])
        x = np.interp(g, cum, closed[:, 0])
        z = np.interp(g, cum, closed[:, 1])
        return np.column_stack([x, z])

    def inward_normal(self, girth: np.ndarray, window: float = 0.05) -> np.ndarray:
        """Unit normals pointing into the tunnel air, from the chord over ``girth ± window``.

        At a corner this gives the bisector within ``window`` of it, which keeps the normals
        (and the regions derived from them) stable on noisy or polygonal profiles.

        girth  : (n,) float64, metres;  window : metres
        returns: (n, 2) float64, unit
        """
        girth = np.asarray(girth, dtype=np.float64)
        tangent = self.position(girth + window) - self.position(girth - window)
        # Clockwise loop: the air is to the right of the direction of travel.
        normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        return normal / np.maximum(length, 1e-12)


def _arc(cx: float, cz: float, radius: float, start: float, stop: float) -> np.ndarray:
    """Points on a circular arc from angle ``start`` to ``stop`` (radians), both included."""
    sweep = abs(stop - start)
    steps = max(2, int(math.ceil(max(sweep / _ARC_STEP_RAD, sweep * radius / _ARC_STEP_M))))
    angle = np.linspace(start, stop, steps + 1)
    return np.column_stack([cx + radius * np.cos(angle), cz + radius * np.sin(angle)])


def _finish(points: np.ndarray) -> np.ndarray:
    """Drop consecutive duplicate points and a repeated closing point."""
    closed = np.vstack([points, points[:1]])
    keep = np.linalg.norm(np.diff(closed, axis=0), axis=1) > 1e-9
    return np.ascontiguousarray(points[keep])


def _check_span(width: float, height: float) -> None:
    for label, value in (("width", width), ("height", height)):
        if not (math.isfinite(value) and MIN_SPAN_M <= value <= MAX_SPAN_M):
            raise ProfileError(
                f"profile {label} {value:g} m is outside the plausible {MIN_SPAN_M:g}-{MAX_SPAN_M:g} m "
                "(wrong units?)"
            )


def horseshoe(width: float = 6.0, height: float = 5.0) -> Profile:
    """The classic horseshoe: a semicircular crown of radius ``width / 2`` on gently curved walls.

    The walls are arcs of radius ``width`` centred at the opposite spring point (the usual
    horseshoe construction), so the invert is a little narrower than the span at the spring line.

    width  : span at the spring line, metres
    height : invert to crown, metres; between width / 2 and 1.5 * width
    """
    _check_span(width, height)
    radius = width / 2.0
    spring = height - radius
    wall_radius = width
    if spring < 0.0 or spring > wall_radius:
        raise ProfileError(
            f"a horseshoe of width {width:g} m needs a height between {width / 2:g} and "
            f"{1.5 * width:g} m, not {height:g} m (use the D-shaped or circular profile)"
        )
    drop = math.asin(spring / wall_radius)
    left_wall = _arc(radius, spring, wall_radius, math.pi + drop, math.pi)
    crown = _arc(0.0, spring, radius, math.pi, 0.0)
    right_wall = _arc(-radius, spring, wall_radius, 0.0, -drop)
    points = np.vstack([left_wall, crown[1:], right_wall[1:]])
    return Profile(_finish(points), "horseshoe", {"width": width, "height": height})


def d_shaped(width: float = 6.0, height: float = 5.0, arch_radius: float | None = None) -> Profile:
    """Vertical walls under a segmental arch (the common mining drift).

    width       : span, metres
    height      : invert to crown, metres
    arch_radius : radius of the arch, metres (default: equal to the width, a usual design);
                  at least width / 2
    """
    _check_span(width, height)
    radius = float(width if arch_radius is None else arch_radius)
    if not radius >= width / 2.0:
        raise ProfileError(f"the arch radius must be at least half the width ({width / 2:g} m)")
    rise = radius - math.sqrt(radius * radius - width * width / 4.0)
    wall = height - rise
    if wall < 0.0:
        raise ProfileError(
            f"an arch of radius {radius:g} m rises {rise:.2f} m, more than the height {height:g} m"
        )
    centre_z = height - radius
    start = math.atan2(wall - centre_z, -width / 2.0)
    stop = math.atan2(wall - centre_z, width / 2.0)
    arch = _arc(0.0, centre_z, radius, start, stop)
    points = np.vstack([[[-width / 2.0, 0.0]], arch, [[width / 2.0, 0.0]]])
    params = {"width": width, "height": height, "arch_radius": radius}
    return Profile(_finish(points), "d_shaped", params)


def circular(diameter: float = 6.0, height: float | None = None) -> Profile:
    """A circle (a bored tunnel), optionally cut by a flat invert.

    diameter : metres
    height   : invert to crown, metres (default: the full circle); a smaller height puts a flat
               roadway across the circle at z = 0
    """
    height = float(diameter if height is None else height)
    _check_span(diameter, height)
    radius = diameter / 2.0
    if height > diameter + 1e-9:
        raise ProfileError(f"a circular profile of diameter {diameter:g} m is at most that high")
    centre_z = height - radius
    if height >= diameter - 1e-9:
        # Full circle, starting where the normal turns from the invert to the left wall (45°).
        start = math.radians(225.0)
        points = _arc(0.0, radius, radius, start, start - 2.0 * math.pi)[:-1]
    else:
        half_chord = math.sqrt(radius * radius - centre_z * centre_z)
        start = math.atan2(-centre_z, -half_chord) % (2.0 * math.pi)
        stop = math.atan2(-centre_z, half_chord)
        points = _arc(0.0, centre_z, radius, start, stop)
    return Profile(_finish(points), "circular", {"diameter": diameter, "height": height})


def _circular_filter(values: np.ndarray, window: int, reducer: str) -> np.ndarray:
    """Running median or mean over a closed sequence; values (k,) or (k, c)."""
    half = window // 2
    padded = np.concatenate([values[-half:], values, values[:half]]) if half else values
    windows = np.lib.stride_tricks.sliding_window_view(padded, window, axis=0)
    return np.median(windows, axis=-1) if reducer == "median" else windows.mean(axis=-1)


def from_points(points: np.ndarray, smooth: int = 5) -> Profile:
    """Clean a surveyed profile: order, drop outliers, smooth, and put it in the tunnel frame.

    Survey exports list points in any order, with duplicates, noise of a centimetre or two and
    the odd stray shot (a pipe, a person). The points are ordered by angle around the centre of
    their bounding box (tunnel profiles are star-shaped seen from there), stray points are those
    far from the running median of the radius, and the rest are smoothed with a running mean of
    ``smooth`` points. The result is shifted so the invert lies at z = 0 and the span is centred
    on x = 0.

    points : (n, 2) float64, metres (x across, up); any order
    smooth : running-mean window, points (1 = no smoothing)
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise ProfileError("a profile needs two columns: x across and height, in metres")
    pts = pts[:, :2]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 8:
        raise ProfileError(f"a profile needs at least 8 valid points, got {len(pts)}")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    if span.max() > MAX_SPAN_M or span.min() < MIN_SPAN_M:
        hint = " (it looks like millimetres: divide by 1000)" if span.max() > 500 else ""
        raise ProfileError(
            f"the profile spans {span[0]:g} x {span[1]:g}; a tunnel profile is "
            f"{MIN_SPAN_M:g}-{MAX_SPAN_M:g} m across and high{hint}"
        )
    centre = (lo + hi) / 2.0
    offset = pts - centre
    order = np.argsort(np.arctan2(offset[:, 1], offset[:, 0]), kind="stable")
    pts, offset = pts[order], offset[order]
    radius = np.hypot(offset[:, 0], offset[:, 1])
    window = min(9, len(pts) // 2 * 2 - 1)
    residual = np.abs(radius - _circular_filter(radius, window, "median"))
    spread = 1.4826 * np.median(residual)
    keep = residual <= max(5.0 * spread, 0.02 * float(span.max()))
    pts = pts[keep]
    if len(pts) < 8:
        raise ProfileError("too few points remain after removing stray survey points")
    smooth = max(1, int(smooth)) | 1
    if smooth > 1 and len(pts) > 2 * smooth:
        pts = _circular_filter(pts, smooth, "mean")
    pts = _finish(pts)
    pts -= [(pts[:, 0].min() + pts[:, 0].max()) / 2.0, pts[:, 1].min()]
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    box = float(np.ptp(pts[:, 0]) * np.ptp(pts[:, 1]))
    if abs(area) < 0.3 * box:
        raise ProfileError("the points do not outline a tunnel profile (a closed loop around the air)")
    if area > 0:  # counter-clockwise: reverse to the clockwise convention
        pts = pts[::-1].copy()
    profile = Profile(np.ascontiguousarray(pts), "polyline", {})
    start = left_foot_index(profile)
    points_out = np.roll(profile.points, -start, axis=0)
    params = {"points": int(len(points_out))}
    return Profile(np.ascontiguousarray(points_out), "polyline", params)


def left_foot_index(profile: Profile) -> int:
    """Index of the loop point where the invert turns into the left wall (the girth origin)."""
    from simulator.environment import regions

    girth = profile.cumulative[:-1]
    labels = regions.classify_profile(profile.inward_normal(girth, window=0.1))
    previous = np.roll(labels, 1)
    starts = np.flatnonzero((previous == regions.INVERT) & (labels == regions.LEFT_WALL))
    if len(starts):
        return int(starts[0])
    # No invert facing up: start at the lowest point of the left half.
    left = np.flatnonzero(profile.points[:, 0] <= 0.0)
    return int(left[np.argmin(profile.points[left, 1])])


def load_polyline(path: str | Path, smooth: int = 5) -> Profile:
    """Read a profile polyline file and clean it with :func:`from_points`.

    The file is text: one point per line, x across and height in metres as the first two
    numbers, separated by commas, semicolons, tabs or spaces. Lines that are not numbers
    (headers, comments) are ignored.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as error:
        raise ProfileError(f"cannot read profile file {path}: {error.strerror}") from None
    rows = []
    for line in text.splitlines():
        fields = line.replace(",", " ").replace(";", " ").replace("\t", " ").split()
        if len(fields) < 2:
            continue
        try:
            rows.append((float(fields[0]), float(fields[1])))
        except ValueError:
            continue
    if not rows:
        raise ProfileError(f"{path} holds no x, height number pairs")
    return from_points(np.array(rows), smooth=smooth)


PROFILES = {"horseshoe": horseshoe, "d_shaped": d_shaped, "circular": circular}
