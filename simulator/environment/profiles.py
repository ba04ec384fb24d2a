"""Tunnel cross-section profiles: horseshoe, D-shaped, circular, and surveyed polylines.

A :class:`Profile` is a closed loop in the cross-section plane, in the simulator frame seen
looking towards the face: the first coordinate is ``x`` across (left wall at negative x), the
second is ``z`` up with the invert (floor) at z = 0. The loop runs clockwise: from the left wall
foot up the left wall, over the crown, down the right wall, and back along the invert. Its arc
length from the start is the *girth* used for unwrapped maps. Profiles are stored densely (arcs
sampled every degree or two centimetres) and resampled by arc length by the builders.

Survey exports of a profile are often unordered, duplicated and noisy; :func:`from_points`
orders them around the profile centre, drops outliers, smooths and normalises them.
:func:`read_survey` reads the files surveyors export (separators, decimal commas, encodings,
headers, extra columns) and counts what it cannot use; :func:`load_survey` does both and
says what was dropped.
"""

from __future__ import annotations

import hashlib
import math
import re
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


# Far strays: a shot farther from the median of the points than this many times their median
# distance from it lies well outside any tunnel profile (a shot at a wall 50 m off, a lost
# prism); a profile's widest points are within about twice that distance. Dropped only while
# they are a small share of the points, else the whole file is at fault (units, columns).
FAR_STRAY_FACTOR = 4.0
FAR_STRAY_SHARE = 0.1
# A stretch of the loop longer than this share of the perimeter holds no points: the survey
# left it out (typically the invert of an arch surveyed from the floor).
GAP_SHARE = 0.15


@dataclass
class Cleaning:
    """What :func:`clean_points` did to a survey's points.

    far_strays : shots dropped far outside the profile (see FAR_STRAY_FACTOR)
    strays     : shots dropped off the running median of the radius (a pipe, a person)
    gap        : the longest stretch without points, or None: its length (m), the (x, z) of
                 each end in the final frame (m), and whether it lies along the invert
    """

    far_strays: int = 0
    strays: int = 0
    gap: tuple[float, tuple[float, float], tuple[float, float], bool] | None = None


def from_points(points: np.ndarray, smooth: int = 5) -> Profile:
    """Clean a surveyed profile: order, drop outliers, smooth, and put it in the tunnel frame.

    Survey exports list points in any order, with duplicates, noise of a centimetre or two and
    the odd stray shot (a pipe, a person). Shots far outside the profile (FAR_STRAY_FACTOR
    times the points' median distance from their median) are dropped first. The points are
    ordered by angle around the centre of their bounding box (tunnel profiles are star-shaped
    seen from there), stray points are those far from the running median of the radius, and
    the rest are smoothed with a running mean of ``smooth`` points. The result is shifted so
    the invert lies at z = 0 and the span is centred on x = 0.

    points : (n, 2) float64, metres (x across, up); any order
    smooth : running-mean window, points (1 = no smoothing)
    """
    return clean_points(points, smooth)[0]


def clean_points(points: np.ndarray, smooth: int = 5) -> tuple[Profile, Cleaning]:
    """:func:`from_points`, also saying what was dropped and where the points leave a gap."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise ProfileError("a profile needs two columns: x across and height, in metres")
    pts = pts[:, :2]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 8:
        raise ProfileError(f"a profile needs at least 8 valid points, got {len(pts)}")
    cleaning = Cleaning()
    distance = np.hypot(*(pts - np.median(pts, axis=0)).T)
    far = distance > FAR_STRAY_FACTOR * float(np.median(distance))
    if 0 < far.sum() <= FAR_STRAY_SHARE * len(pts):
        cleaning.far_strays = int(far.sum())
        pts = pts[~far]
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
    cleaning.strays = int((~keep).sum())
    pts = pts[keep]
    if len(pts) < 8:
        raise ProfileError("too few points remain after removing stray survey points")
    step = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    widest = int(np.argmax(step))
    gap = float(step[widest]) if step[widest] > GAP_SHARE * step.sum() else None
    if gap is not None:  # start after the gap, so that smoothing does not bridge it
        pts = np.roll(pts, -(widest + 1), axis=0)
    smooth = max(1, int(smooth)) | 1
    if smooth > 1 and len(pts) > 2 * smooth:
        if gap is None:
            pts = _circular_filter(pts, smooth, "mean")
        else:
            half = smooth // 2
            padded = np.pad(pts, ((half, half), (0, 0)), mode="edge")
            pts = np.lib.stride_tricks.sliding_window_view(padded, smooth, axis=0).mean(axis=-1)
    pts = _finish(pts)
    pts -= [(pts[:, 0].min() + pts[:, 0].max()) / 2.0, pts[:, 1].min()]
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    box = float(np.ptp(pts[:, 0]) * np.ptp(pts[:, 1]))
    if abs(area) < 0.3 * box:
        raise ProfileError("the points do not outline a tunnel profile (a closed loop around the air)")
    if area > 0:  # counter-clockwise: reverse to the clockwise convention
        pts = pts[::-1].copy()
    if gap is not None:  # between the first and the last point
        a, b = sorted((pts[0], pts[-1]), key=lambda point: point[0])
        low = 0.25 * float(np.ptp(pts[:, 1]))
        cleaning.gap = (float(np.linalg.norm(b - a)), (float(a[0]), float(a[1])), (float(b[0]), float(b[1])),
                        bool(a[1] <= low and b[1] <= low))
    profile = Profile(np.ascontiguousarray(pts), "polyline", {})
    start = left_foot_index(profile)
    points_out = np.roll(profile.points, -start, axis=0)
    params = {"points": int(len(points_out))}
    return Profile(np.ascontiguousarray(points_out), "polyline", params), cleaning


def left_foot_index(profile: Profile) -> int:
    """Index of the loop point where the invert turns into the left wall (the girth origin)."""
    from simulator.environment import regions

    girth = profile.cumulative[:-1]
    labels = regions.classify_profile(profile.inward_normal(girth, window=0.1), per_ring=len(girth))
    previous = np.roll(labels, 1)
    starts = np.flatnonzero((previous == regions.INVERT) & (labels == regions.LEFT_WALL))
    if len(starts):
        return int(starts[0])
    # No invert facing up: start at the lowest point of the left half.
    left = np.flatnonzero(profile.points[:, 0] <= 0.0)
    return int(left[np.argmin(profile.points[left, 1])])


# A profile file is a few thousand shots at most; anything this big is a point cloud.
MAX_SURVEY_BYTES = 50 * 2**20
# More unusable lines of numbers than this share stops the build: the file is not what it seems.
MAX_UNUSABLE_SHARE = 0.1

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_DATA_START = re.compile(r"[+-]?(?:\d|[.,]\d|nan|inf)", re.IGNORECASE)
_ACROSS_NAMES = ("x", "offset", "across", "off", "dx")
_HEIGHT_NAMES = ("z", "height", "h", "elevation", "elev", "dz", "up", "level")
SEPARATOR_NAMES = {";": "semicolon", "\t": "tab", ",": "comma", None: "space"}


@dataclass
class SurveyFile:
    """What :func:`read_survey` read from a profile file, for the build's summary.

    sha256       : hex digest of the file's bytes (recorded in the recipe)
    encoding     : the text encoding it was read in
    separator    : "semicolon", "tab", "comma" or "space"
    decimal      : "point" or "comma"
    columns      : the 1-based columns taken as x across and height, of ``column_count``
    column_note  : why those columns (empty for a two-column file)
    text_lines   : header and comment lines skipped
    points_read  : lines of numbers
    not_finite   : of them, with NaN or infinity in a used column (dropped)
    unreadable   : of them, not two numbers in the used columns (dropped)
    first_bad    : (line number, text) of the first line dropped, or None
    points       : (n, 2) float64, the finite points in file order, metres
    """

    path: Path
    sha256: str
    encoding: str
    separator: str
    decimal: str
    columns: tuple[int, int]
    column_count: int
    column_note: str
    text_lines: int
    points_read: int
    not_finite: int
    unreadable: int
    first_bad: tuple[int, str] | None
    points: np.ndarray


@dataclass
class Survey:
    """A profile read from a survey file: the file, what cleaning dropped, and the profile."""

    file: SurveyFile
    cleaning: Cleaning
    profile: Profile

    @property
    def points_dropped(self) -> int:
        """Lines of numbers that did not make it into the profile."""
        f, c = self.file, self.cleaning
        return f.not_finite + f.unreadable + c.far_strays + c.strays


def _decode(raw: bytes, path: Path) -> tuple[str, str]:
    """The text of a file and the encoding it is in: from its byte-order mark, else UTF-16
    when every other byte is zero, else UTF-8, else Windows-1252, else Latin-1."""
    import codecs

    if raw.startswith(codecs.BOM_UTF8):
        candidates = ["utf-8-sig"]
    elif raw.startswith((codecs.BOM_UTF32_LE, codecs.BOM_UTF32_BE)):
        candidates = ["utf-32"]
    elif raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        candidates = ["utf-16"]
    elif len(raw) >= 4 and raw[1::2].count(0) > 0.4 * len(raw) / 2:
        candidates = ["utf-16-le"]
    elif len(raw) >= 4 and raw[0::2].count(0) > 0.4 * len(raw) / 2:
        candidates = ["utf-16-be"]
    else:
        candidates = ["utf-8", "cp1252", "latin-1"]
    for encoding in candidates:
        try:
            text = raw.decode(encoding)
        except UnicodeDecodeError:
            continue
        if "\x00" in text:
            break
        names = {"utf-8-sig": "UTF-8 with BOM", "utf-32": "UTF-32", "utf-16": "UTF-16",
                 "utf-16-le": "UTF-16 LE", "utf-16-be": "UTF-16 BE", "utf-8": "UTF-8",
                 "cp1252": "Windows-1252", "latin-1": "Latin-1"}
        return text, names[encoding]
    raise ProfileError(f"{path} is not a text file of x, height numbers")


def _separator(lines: list[str], path: Path) -> str | None:
    """The column separator of the data lines (None: spaces); refuses commas that could be
    decimal commas as well as separators."""
    if any(";" in line for line in lines):
        return ";"
    if any("\t" in line for line in lines):
        return "\t"
    if not any("," in line for line in lines):
        return None
    if any(re.search(r"\s,|,\s", line) for line in lines):
        return ","  # "2.83, 3.66": a decimal comma never has a space beside it
    if all(len(line.split()) >= 2 for line in lines):
        return None  # "2,83 3,66": columns apart by spaces, decimal commas within them
    if not any("." in line for line in lines) and max(line.count(",") for line in lines) >= 2:
        raise ProfileError(
            f"{path}: commas separate the numbers and no number has a decimal point, so the "
            "commas may be decimal commas; separate the columns with semicolons or tabs"
        )
    return ","


def _number(field: str, separator: str | None) -> float | None:
    """One field as a number, a decimal comma allowed unless commas separate the columns."""
    field = field.strip().strip('"').strip("'")
    if separator != "," and "," in field:
        if "." in field or field.count(",") > 1:
            return None  # thousands separators or a list: not one number
        field = field.replace(",", ".")
    if not _NUMBER.fullmatch(field):
        return None
    return float(field)


def _choose_columns(rows: list[list[float | None]], count: int, header: list[str] | None
                    ) -> tuple[tuple[int, int], str]:
    """The 0-based columns of x across and height, and why (empty for two columns in order)."""
    if header is not None and len(header) == count:
        names = [name.strip().strip('"').strip("'").lower() for name in header]
        across = next((i for i, n in enumerate(names) if n in _ACROSS_NAMES), None)
        height = next((i for i, n in enumerate(names) if n in _HEIGHT_NAMES), None)
        if height is None and "y" in names:
            height = names.index("y")
        if across is not None and height is not None and across != height and (across, height) != (0, 1):
            return (across, height), f"named {header[across].strip()!r} and {header[height].strip()!r} in the header"
    if count == 2:
        return (0, 1), ""
    values = np.array([[np.nan if v is None else v for v in row] for row in rows if len(row) == count])
    finite = np.where(np.isfinite(values), values, np.nan)
    notes, usable = [], []
    for column in range(count):
        data = finite[:, column][np.isfinite(finite[:, column])]
        spread = float(np.ptp(data)) if len(data) else 0.0
        if len(data) == 0:
            notes.append(f"column {column + 1} holds no numbers")
        elif column == 0 and np.all(data == np.round(data)) and len(np.unique(data)) == len(data) and count > 2:
            notes.append(f"column {column + 1} numbers the points")
        elif spread < MIN_SPAN_M:  # no profile is this thin: a chainage, a code
            notes.append(f"column {column + 1} is about constant ({np.median(data):g}: a chainage?)")
        else:
            usable.append(column)
    if len(usable) < 2:
        usable = list(range(count))
        notes = []
    chosen = (usable[0], usable[1])
    ignored = [c + 1 for c in range(count) if c not in chosen]
    if len(usable) > 2:
        notes.append(f"the first two varying columns are taken, column{'s' if len(ignored) > 1 else ''} "
                     f"{', '.join(map(str, ignored))} ignored")
    return chosen, "; ".join(notes)


def read_survey(path: str | Path) -> SurveyFile:
    """Read the points of a profile file as surveyors export them.

    One point per line; columns separated by semicolons, tabs, commas (a comma with a space
    beside it always separates) or spaces; decimal points, or decimal commas where the columns
    are not separated by commas (a file whose commas could be either is refused, and so is a
    thousands separator); header and comment lines (anything not starting with a number)
    skipped, in any encoding (a byte-order mark, UTF-16, UTF-8, Windows-1252). x across and
    height are the columns the header names (x, offset / z, height, ...), else the two
    columns in order, else those left once a point-number column and an about constant one
    (a chainage) are set aside. Lines with NaN or infinity, or without numbers in those columns,
    are dropped and counted; more than MAX_UNUSABLE_SHARE of them refuses the file.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_SURVEY_BYTES:
            raise ProfileError(
                f"{path} is {size / 2**20:.0f} MB, too big for a profile file (a point cloud? "
                "use --from scan)"
            )
        raw = path.read_bytes()
    except OSError as error:
        raise ProfileError(f"cannot read profile file {path}: {error.strerror}") from None
    text, encoding = _decode(raw, path)
    text = text.replace("\u2212", "-")  # the minus sign of typeset exports
    numbered = [(i + 1, line.strip()) for i, line in enumerate(text.splitlines())]
    data = [(i, line) for i, line in numbered if line and _DATA_START.match(line)]
    text_lines = [(i, line) for i, line in numbered if line and not _DATA_START.match(line)]
    if not data:
        named = [line for _, line in text_lines if len(_NUMBER.findall(line)) >= 2]
        if len(named) >= 8:
            raise ProfileError(
                f"{path} holds no x, height number pairs: its lines start with a name "
                f"({named[0][:40]!r}); export the points with x and height first"
            )
        raise ProfileError(f"{path} holds no x, height number pairs")
    separator = _separator([line for _, line in data], path)

    def split(line: str) -> list[str]:
        fields = line.split() if separator is None else line.split(separator)
        while fields and not fields[-1].strip():
            fields.pop()  # a trailing separator
        return fields

    if separator != ",":
        for number, line in data:
            both = next((f for f in split(line) if "." in f and "," in f), None)
            if both is not None:
                raise ProfileError(
                    f"{path}: line {number} has {both.strip()!r}, a number with both a decimal and a "
                    "thousands separator; export the numbers without thousands separators"
                )
    rows = [[_number(f, separator) for f in split(line)] for _, line in data]
    lengths = [len(row) for row in rows]
    count = max(set(lengths), key=lengths.count)
    if count < 2:
        raise ProfileError(f"{path} holds no x, height number pairs (one number a line)")
    first_data = data[0][0]
    header_line = next((line for i, line in reversed(text_lines) if i < first_data), None)
    header = split(header_line) if header_line is not None else None
    (a, b), note = _choose_columns(rows, count, header)
    points, not_finite, unreadable, first_bad = [], 0, 0, None
    for (number, line), row in zip(data, rows, strict=True):
        x = row[a] if len(row) > a else None
        z = row[b] if len(row) > b else None
        if x is None or z is None:
            unreadable += 1
        elif not (math.isfinite(x) and math.isfinite(z)):
            not_finite += 1
        else:
            points.append((x, z))
            continue
        if first_bad is None:
            first_bad = (number, line[:60])
    decimal = "comma" if separator != "," and any("," in line for _, line in data) else "point"
    found = SurveyFile(
        path=path, sha256=hashlib.sha256(raw).hexdigest(), encoding=encoding,
        separator=SEPARATOR_NAMES[separator], decimal=decimal, columns=(a + 1, b + 1),
        column_count=count, column_note=note, text_lines=len(text_lines), points_read=len(data),
        not_finite=not_finite, unreadable=unreadable, first_bad=first_bad,
        points=np.array(points, dtype=np.float64).reshape(-1, 2),
    )
    dropped = not_finite + unreadable
    if len(points) < 8:
        raise ProfileError(
            f"a profile needs at least 8 valid points, got {len(points)} of {len(data)} lines of numbers"
            + (f" ({not_finite} not finite, {unreadable} unreadable)" if dropped else "")
        )
    if dropped > MAX_UNUSABLE_SHARE * len(data):
        line_no, shown = first_bad
        raise ProfileError(
            f"{path}: {dropped} of {len(data)} lines of numbers are unusable ({not_finite} with NaN or "
            f"infinity, {unreadable} without two numbers in columns {a + 1} and {b + 1}; first: line "
            f"{line_no} {shown!r}); more than {MAX_UNUSABLE_SHARE:.0%} means the file is not read as "
            "it was written"
        )
    return found


def load_survey(path: str | Path, smooth: int = 5) -> Survey:
    """Read a profile file (:func:`read_survey`) and clean it (:func:`clean_points`); the
    profile's params record the file's name and sha256."""
    found = read_survey(path)
    profile, cleaning = clean_points(found.points, smooth=smooth)
    params = {**profile.params, "file": found.path.name, "sha256": found.sha256}
    return Survey(found, cleaning, Profile(profile.points, profile.name, params))


def load_polyline(path: str | Path, smooth: int = 5) -> Profile:
    """The profile of a survey file (see :func:`read_survey` and :func:`from_points`)."""
    return load_survey(path, smooth).profile


PROFILES = {"horseshoe": horseshoe, "d_shaped": d_shaped, "circular": circular}
