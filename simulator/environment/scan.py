"""Laser-scan point clouds to simulation-ready tunnel surfaces, with no manual step.

Reading: PLY (trimesh), XYZ/CSV/TXT/PTS text (x y z first, extra columns ignored) and LAS/LAZ
(laspy, lazrs). Reconstruction is tunnel-aware:

1. **Axis**: the plan-view principal direction, then the centre of the tunnel's width in slices
   along it, fitted with a straight line or, when the slices bend, a smoothing spline (a curved
   tunnel); the centre height follows the grade. Scans are taken levelled (z up), as
   scanners and survey coordinates are.
2. **Unwrap**: every point gets its chainage along the axis and, in the vertical section there,
   its angle and radius around the section centre. The angle is turned into *girth* (arc length
   around the mean profile, 0 at the left wall foot) so that a grid even in girth is even on the
   rock. The tunnel surface is then a height field: radius over (chainage, girth).
3. **Filter**: points well inside the section (dust, people, a face) are set aside; in every grid
   cell the radius median is taken and points far from it are dropped as noise. Cells whose
   median is far inside the rock around them hold equipment (ducts, pipes): they are dropped.
4. **Fill**: empty cells (scanner shadows, the tripod's blind spot, dropped equipment) are
   filled by harmonic interpolation from the cells around them.
5. **Triangulate**: the cells are the vertices of staggered rings (as for a procedural tunnel),
   so the shell is watertight around the loop by construction, and evenly spaced. A scanned
   face is detected at either end (a dense plane of points across the section), rebuilt as a
   height field over a disc stitched to the last ring, and the tunnel oriented to face it.
6. **Frame**: the result is moved into the simulator frame (axis start at the origin, y along
   the tunnel, z up with the invert at 0); ``meta["to_source"]`` maps it back to the input.

A cloud is never held whole: a file (:func:`open_points`) is read twice, in chunks of
:data:`CHUNK` points, once for a random sample of :data:`SAMPLE` points (axis, profile, face and
the stretch to rebuild come from it) and once to reduce every point to its grid cell as it
streams; what is kept is one int64 for each rock point (its cell and its radius, sorted to
find each cell's statistics), not the points' coordinates. ``bench/environment.py`` measures
the time and peak memory of ten million points or more.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree

from simulator.environment import procedural, profiles, regions
from simulator.environment.surface import Surface

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "ft": 0.3048, "in": 0.0254}
SCAN_SUFFIXES = (".ply", ".xyz", ".csv", ".txt", ".pts", ".las", ".laz")
MIN_POINTS = 1000
# Points closer to the section centre than this share of the profile radius are not rock
# (the air: dust, people, a face, equipment); a design choice, checked on the synthetic scans.
INTERIOR_SHARE = 0.8
# In a cell, the rock is the far side of the points: dust and equipment come between the
# scanner and the rock, while returns from behind it (multipath) are rare. The cell's reference
# radius is this quantile of its points' radii (noise biases it by well under a millimetre).
ROCK_QUANTILE = 0.75
# A cell whose radius is this far inside the rock around it (over about 1 x 2.5 m) holds
# equipment, not rock, metres. Overbreak pockets go outwards, so they are never mistaken for
# it; a rock block standing out further than this would be filled over like equipment.
OCCLUDER_GAP_M = 0.2
# A cell this far from the median of the 5 x 5 cells around it is a spike (a stray return
# left alone in a sparsely scanned cell), metres. Larger than bolt plates (about 40 mm) and than
# the rock's relief over 5 cells at the usual spacings.
SPIKE_M = 0.1
# Widest deviation of the slice centres from a straight line for the axis to count as
# straight, metres.
STRAIGHT_TOLERANCE_M = 0.1
# Knot spacing of the cubic spline a curved axis is fitted with, metres: smooth at the scale
# of a few tunnel widths, stiff against the slice-to-slice scatter (centimetres).
AXIS_KNOT_SPACING_M = 10.0
# Axis sample step, metres.
AXIS_STEP_M = 0.1
# Largest share of the surface that may be filled rather than scanned.
MAX_FILLED_SHARE = 0.6
# Points read and processed per chunk: bounds the temporary memory of a scan of any size.
CHUNK = 1_000_000
# Points the axis, the mean profile, the face and the stretch to rebuild are found from (a
# uniform random sample of the cloud; a smaller cloud is used whole).
SAMPLE = 300_000

Progress = Callable[[str, float, float], None]


class ScanError(ValueError):
    """A point cloud that cannot become a tunnel surface (the message says why)."""


def _quiet(step: str, done: float, total: float) -> None:
    """Progress callback that reports nothing."""


@dataclass
class ScanReport:
    """What reconstruction did, for the build summary (counts are points unless named)."""

    points_in: int = 0
    points_invalid: int = 0
    points_noise: int = 0
    points_equipment: int = 0
    points_outside: int = 0
    points_face: int = 0
    holes: int = 0
    holes_area_m2: float = 0.0
    axis: str = "straight"
    radius_m: float | None = None
    face: bool = False
    length_m: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


# ------------------------------------------------------------------------------------------
# reading


def units_scale(units: str) -> float:
    """Metres per unit for a ``--units`` name (m, cm, mm, ft, in)."""
    try:
        return UNITS[units]
    except KeyError:
        raise ScanError(f"unknown units {units!r} (use one of: {', '.join(UNITS)})") from None


class PointSource:
    """A point cloud read chunk by chunk, as often as a reconstruction needs it.

    Iterating yields (m, 3) float64 arrays, metres, in the file's order (non-finite rows kept
    for the caller to count), at most :data:`CHUNK` rows each. A file is read again on every
    iteration rather than held: a scan's points outweigh everything made from them.
    """

    def __init__(self, chunks: Callable[[], Iterator[np.ndarray]], name: str) -> None:
        self._chunks = chunks
        self.name = name

    def __iter__(self) -> Iterator[np.ndarray]:
        return self._chunks()

    @classmethod
    def of_array(cls, points: np.ndarray) -> PointSource:
        """The rows of an (n, 3) array, in chunks (no copy)."""
        points = np.asarray(points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ScanError(f"points must be (n, 3) x, y, z, got shape {points.shape}")

        def chunks() -> Iterator[np.ndarray]:
            for start in range(0, len(points), CHUNK):
                yield points[start:start + CHUNK]

        return cls(chunks, "points")


def open_points(path: str | Path, units: str = "m", progress: Progress = _quiet) -> PointSource:
    """A point cloud file as a :class:`PointSource` (checked now, read when iterated).

    path  : .ply, .xyz, .csv, .txt, .pts, .las or .laz
    units : the unit of the file's coordinates (see :data:`UNITS`)
    """
    path = Path(path)
    scale = units_scale(units)
    suffix = path.suffix.lower()
    if suffix not in SCAN_SUFFIXES:
        raise ScanError(f"{path.name}: unknown point cloud type {suffix!r} (use {', '.join(SCAN_SUFFIXES)})")
    if not path.is_file():
        raise ScanError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise ScanError(f"{path}: the file is empty")
    if suffix in (".las", ".laz"):
        read = _las_reader(path)
    elif suffix == ".ply":
        read = _ply_reader(path)
    else:
        read = _text_reader(path)

    passes = [0]

    def chunks() -> Iterator[np.ndarray]:
        # Only the first pass reports reading: a reconstruction reports its second as "unwrap".
        passes[0] += 1
        count = 0
        for chunk, done, total in read():
            count += len(chunk)
            if passes[0] == 1:
                progress("read", done, total)
            yield chunk * scale if scale != 1.0 else chunk
        if count == 0:
            raise ScanError(f"{path}: the file holds no points")

    return PointSource(chunks, path.name)


def load_points(path: str | Path, units: str = "m", progress: Progress = _quiet) -> np.ndarray:
    """Read a whole point cloud file: (n, 3) float64, metres (see :func:`open_points`)."""
    chunks = list(open_points(path, units, progress))
    return np.concatenate(chunks) if len(chunks) > 1 else chunks[0]


_Reader = Callable[[], Iterator[tuple[np.ndarray, float, float]]]


def _las_reader(path: Path) -> _Reader:
    import laspy

    errors = (laspy.errors.LaspyException, OSError, ValueError, EOFError)
    try:
        with laspy.open(path) as reader:
            total = int(reader.header.point_count)
    except errors as error:
        raise ScanError(f"{path.name}: not a readable LAS/LAZ file ({error})") from None

    def read() -> Iterator[tuple[np.ndarray, float, float]]:
        done = 0
        try:
            with laspy.open(path) as reader:
                for chunk in reader.chunk_iterator(CHUNK):
                    out = np.empty((len(chunk), 3))
                    out[:, 0], out[:, 1], out[:, 2] = chunk.x, chunk.y, chunk.z
                    done += len(out)
                    yield out, done, total
        except errors as error:
            raise ScanError(f"{path.name}: not a readable LAS/LAZ file ({error})") from None

    return read


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _ply_reader(path: Path) -> _Reader:
    """Binary PLY vertices are mapped and read in chunks; other PLY files go through trimesh."""
    with open(path, "rb") as handle:
        head = handle.read(65536)
    end = head.find(b"end_header")
    layout = None
    if head.startswith(b"ply") and end > 0:
        lines = head[:end].decode("ascii", errors="replace").splitlines()
        body = end + len(b"end_header") + (2 if head[end + 10:end + 12] == b"\r\n" else 1)
        layout = _ply_vertex_layout(lines, body)
    if layout is None:
        return _ply_whole(path)
    dtype, offset, count = layout

    def read() -> Iterator[tuple[np.ndarray, float, float]]:
        if path.stat().st_size < offset + count * dtype.itemsize:
            raise ScanError(f"{path.name}: not a readable PLY file (it ends before its {count:,} vertices)")
        vertex = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=(count,))
        for start in range(0, count, CHUNK):
            part = vertex[start:start + CHUNK]
            out = np.empty((len(part), 3))
            out[:, 0], out[:, 1], out[:, 2] = part["x"], part["y"], part["z"]
            yield out, start + len(part), count
        del vertex

    return read


def _ply_vertex_layout(lines: list[str], body: int) -> tuple[np.dtype, int, int] | None:
    """(dtype, byte offset, count) of a binary PLY's vertex element, or None to read it whole."""
    fmt = next((line.split() for line in lines if line.startswith("format")), [])
    if len(fmt) < 2 or fmt[1] not in ("binary_little_endian", "binary_big_endian"):
        return None
    order = "<" if fmt[1] == "binary_little_endian" else ">"
    elements: list[tuple[str, int, list[tuple[str, str]] | None]] = []
    for line in lines:
        words = line.split()
        if words[:1] == ["element"] and len(words) == 3:
            elements.append((words[1], int(words[2]), []))
        elif words[:1] == ["property"] and elements:
            fields = elements[-1][2]
            if words[1] == "list" or len(words) != 3 or words[1] not in _PLY_TYPES or fields is None:
                elements[-1] = (elements[-1][0], elements[-1][1], None)  # variable size
            else:
                fields.append((words[2], order + _PLY_TYPES[words[1]]))
    offset = body
    for name, count, fields in elements:
        if fields is None:
            return None
        dtype = np.dtype(fields)
        if name == "vertex":
            return (dtype, offset, count) if {"x", "y", "z"} <= set(dtype.names or ()) else None
        offset += count * dtype.itemsize
    return None


def _ply_whole(path: Path) -> _Reader:
    def read() -> Iterator[tuple[np.ndarray, float, float]]:
        import trimesh

        try:
            loaded = trimesh.load(path, file_type="ply", process=False)
            points = np.asarray(loaded.vertices, dtype=np.float64)
        except Exception as error:  # trimesh raises many types for a damaged file
            raise ScanError(f"{path.name}: not a readable PLY file ({error})") from None
        if points.ndim != 2 or points.shape[1] != 3:
            raise ScanError(f"{path.name}: the PLY file holds no x, y, z vertices")
        for start in range(0, len(points), CHUNK):
            yield points[start:start + CHUNK], start + len(points[start:start + CHUNK]), len(points)

    return read


def _parse_row(line: str) -> list[float] | None:
    fields = line.replace(",", " ").replace(";", " ").split()
    if len(fields) < 3:
        return None
    try:
        return [float(value) for value in fields[:3]]
    except ValueError:
        return None


def _text_reader(path: Path) -> _Reader:
    """x y z as the first three numbers of each line; header lines before the data are skipped."""
    total = path.stat().st_size
    with open(path, encoding="utf-8", errors="replace") as handle:
        header = 0
        first = None
        for line in handle:
            first = line
            if _parse_row(line) is not None:
                break
            header += 1
            if header > 100:
                break
    if first is None or _parse_row(first) is None:
        raise ScanError(f"{path.name}: no lines of x, y, z numbers found")
    delimiter = "," if "," in first else (";" if ";" in first else None)
    # Lines per block: about CHUNK points of a typical line (some 30 characters).
    block_bytes = 32 * CHUNK

    def read() -> Iterator[tuple[np.ndarray, float, float]]:
        with open(path, encoding="utf-8", errors="replace") as handle:
            for _ in range(header):
                handle.readline()
            line_number = header
            chars = 0  # characters, for the progress (tell() is not available while reading lines)
            while True:
                lines = handle.readlines(block_bytes)
                if not lines:
                    break
                chars += sum(map(len, lines))
                try:
                    block = np.loadtxt(lines, delimiter=delimiter, usecols=(0, 1, 2), ndmin=2,
                                       comments="#")
                except ValueError as error:
                    raise ScanError(
                        f"{path.name}: unreadable line after line {line_number} ({error})"
                    ) from None
                line_number += len(lines)
                for start in range(0, len(block), CHUNK):
                    yield block[start:start + CHUNK], min(chars, total), total

    return read


# ------------------------------------------------------------------------------------------
# axis


@dataclass
class Axis:
    """The tunnel axis in plan, sampled every AXIS_STEP_M of chainage.

    plan     : (k, 2) float64, metres (centred coordinates)
    chainage : (k,) float64, metres, uniform steps
    tangent, across : (k, 2) float64 unit (across = tangent x up, pointing right)
    centre_z : (k,) float64, metres, height of the section centre
    guide    : (2,) float64 unit, the principal plan direction (the axis is monotone along it)
    curved   : whether a curve fitted better than a straight line
    """

    plan: np.ndarray
    chainage: np.ndarray
    tangent: np.ndarray
    across: np.ndarray
    centre_z: np.ndarray
    guide: np.ndarray
    curved: bool

    @classmethod
    def through(cls, plan: np.ndarray, centre_z: np.ndarray, guide: np.ndarray, curved: bool) -> Axis:
        """Resample a plan polyline (and its centre heights) to uniform chainage steps."""
        step = np.linalg.norm(np.diff(plan, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(step)])
        count = max(2, int(round(arc[-1] / AXIS_STEP_M)) + 1)
        chainage = np.linspace(0.0, arc[-1], count)
        uniform = np.column_stack([np.interp(chainage, arc, plan[:, 0]), np.interp(chainage, arc, plan[:, 1])])
        z = np.interp(chainage, arc, centre_z)
        tangent = np.gradient(uniform, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        across = np.column_stack([tangent[:, 1], -tangent[:, 0]])
        return cls(uniform, chainage, tangent, across, z, guide, curved)

    def reversed(self) -> Axis:
        """The same axis run the other way (chainage from the other end)."""
        return Axis.through(self.plan[::-1], self.centre_z[::-1], -self.guide, self.curved)

    @property
    def length(self) -> float:
        return float(self.chainage[-1])

    @property
    def radius(self) -> float | None:
        """Mean horizontal radius, metres (positive turning right), None when straight."""
        if not self.curved:
            return None
        # Least-squares circle through the plan points (Kasa fit); sign from the turn.
        x, y = self.plan[:, 0], self.plan[:, 1]
        design = np.column_stack([x, y, np.ones_like(x)])
        (a, b, c), *_ = np.linalg.lstsq(design, x * x + y * y, rcond=None)
        radius = math.sqrt(max(c + a * a / 4.0 + b * b / 4.0, 0.0))
        start, end = self.tangent[0], self.tangent[-1]
        turn = start[0] * end[1] - start[1] * end[0]
        return float(radius if turn < 0 else -radius)

    def frame(self, chainage: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Axis point (m, 2), tangent (m, 2), across (m, 2) and centre height (m,) at chainages."""
        index = np.clip(np.round(chainage / AXIS_STEP_M).astype(np.int64), 0, len(self.chainage) - 1)
        shift = (chainage - self.chainage[index])[:, None]
        point = self.plan[index] + shift * self.tangent[index]
        return point, self.tangent[index], self.across[index], np.interp(chainage, self.chainage, self.centre_z)

    def project(self, xy: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Chainage, across offset and height above the section centre of points.

        xy : (n, 2) float64, metres (centred);  z : (n,) float64, metres
        returns: c, u, v (n,) float64, metres
        """
        if not self.curved:
            offset = xy - self.plan[0]
            c = offset @ self.tangent[0]
            u = offset @ self.across[0]
            return c, u, z - np.interp(c, self.chainage, self.centre_z)
        along = xy @ self.guide
        guide_along = self.plan @ self.guide
        index = np.clip(np.searchsorted(guide_along, along), 0, len(self.chainage) - 1)
        for _ in range(3):
            offset = xy - self.plan[index]
            c = self.chainage[index] + np.einsum("ij,ij->i", offset, self.tangent[index])
            index = np.clip(np.round(c / AXIS_STEP_M).astype(np.int64), 0, len(self.chainage) - 1)
        offset = xy - self.plan[index]
        c = self.chainage[index] + np.einsum("ij,ij->i", offset, self.tangent[index])
        u = np.einsum("ij,ij->i", offset, self.across[index])
        return c, u, z - np.interp(c, self.chainage, self.centre_z)


def _slice_centres(along: np.ndarray, value: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Mid-point of the 2nd..98th percentile range of ``value`` in slices of ``along``.

    The two end slices are left out: they are cut obliquely by the ends of a curved tunnel.
    """
    lo, hi = np.percentile(along, [0.2, 99.8])
    count = int(np.clip((hi - lo) / width, 5, 400))
    edges = np.linspace(lo, hi, count + 1)
    slot = np.clip(np.searchsorted(edges, along) - 1, 0, count - 1)
    order = np.argsort(slot, kind="stable")
    bounds = np.searchsorted(slot[order], np.arange(count + 1))
    mids, centres = [], []
    for i in range(1, count - 1):
        part = value[order[bounds[i]:bounds[i + 1]]]
        if len(part) >= 20:
            p2, p98 = np.percentile(part, [2, 98])
            mids.append(0.5 * (edges[i] + edges[i + 1]))
            centres.append(0.5 * (p2 + p98))
    return np.array(mids), np.array(centres)


def _smooth_fit(x: np.ndarray, y: np.ndarray, straight: bool) -> Callable[[np.ndarray], np.ndarray]:
    """A straight-line fit, or a smoothing spline through (x, y) continued straight beyond x.

    Slices far off the first fit (a slice spoilt by equipment or a side niche) are dropped
    and the fit repeated.
    """
    def fit(xs: np.ndarray, ys: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        if straight or len(xs) < 6:
            slope, intercept = np.polyfit(xs, ys, 1)
            return lambda t: slope * t + intercept
        from scipy.interpolate import LSQUnivariateSpline

        knots = max(0, int((xs[-1] - xs[0]) / AXIS_KNOT_SPACING_M) - 1)
        interior = np.linspace(xs[0], xs[-1], knots + 2)[1:-1]
        spline = LSQUnivariateSpline(xs, ys, interior, k=3)
        slope = spline.derivative()
        ends = (xs[0], xs[-1])

        def evaluate(t: np.ndarray) -> np.ndarray:
            t = np.asarray(t, dtype=np.float64)
            inside = np.clip(t, *ends)
            return spline(inside) + slope(inside) * (t - inside)

        return evaluate

    first = fit(x, y)
    residual = np.abs(y - first(x))
    keep = residual <= max(4.0 * 1.4826 * float(np.median(residual)), 0.02)
    return fit(x[keep], y[keep]) if keep.sum() >= 3 and not keep.all() else first


def estimate_axis(xy: np.ndarray, z: np.ndarray) -> Axis:
    """Fit the tunnel axis to a sample of points.

    xy : (m, 2) float64, metres (centred plan coordinates);  z : (m,) float64, metres
    """
    centred = xy - xy.mean(axis=0)
    eigenvalues, vectors = np.linalg.eigh(np.cov(centred.T))
    guide = vectors[:, int(np.argmax(eigenvalues))]
    if guide[np.argmax(np.abs(guide))] < 0:
        guide = -guide
    across = np.array([guide[1], -guide[0]])
    along = xy @ guide
    side = xy @ across
    length = float(np.subtract(*np.percentile(along, [99.8, 0.2])))
    width = float(np.subtract(*np.percentile(side, [99.5, 0.5])))
    height = float(np.subtract(*np.percentile(z, [99.5, 0.5])))
    for label, value in (("wide", width), ("high", height)):
        if value > profiles.MAX_SPAN_M:
            hint = " (the file looks like millimetres: use --units mm)" if value > 500 else " (wrong --units?)"
            raise ScanError(f"the points span {value:,.0f} m {label}, and no tunnel is that {label}{hint}")
        if value < profiles.MIN_SPAN_M:
            raise ScanError(f"the cloud is only {value:.2f} m {label}: not a tunnel scan (wrong --units?)")
    if length < width:
        raise ScanError(
            f"the cloud is {length:.1f} m long and {width:.1f} m wide: a tunnel scan must run "
            "further along the tunnel than across it"
        )
    slice_width = float(np.clip(length / 40.0, 0.5, 2.0))
    mids, centres = _slice_centres(along, side, slice_width)
    if len(mids) < 3:
        raise ScanError("too few points along the tunnel to find its axis")
    line = _smooth_fit(mids, centres, True)
    off_line = np.abs(centres - line(mids))
    # Straight when the slices lie on a line (a spoilt slice or two aside).
    curved = bool(np.percentile(off_line, 90) > STRAIGHT_TOLERANCE_M)
    lateral = _smooth_fit(mids, centres, not curved)
    t = np.arange(along.min(), along.max() + AXIS_STEP_M, AXIS_STEP_M)
    plan = t[:, None] * guide + lateral(t)[:, None] * across
    z_mids, z_centres = _slice_centres(along, z, slice_width)
    axis = Axis.through(plan, _smooth_fit(z_mids, z_centres, True)(t), guide, curved)
    # Refine once in the axis's own frame: the slices are now square to the tunnel.
    c, u, v = axis.project(xy, z)
    mids, centres = _slice_centres(c, u, slice_width)
    point, _, normal, centre = axis.frame(axis.chainage)
    correction = _smooth_fit(mids, centres, not curved)(axis.chainage)
    z_mids, z_centres = _slice_centres(c, v, slice_width)
    dz = _smooth_fit(z_mids, z_centres, True)(axis.chainage)
    return Axis.through(point + correction[:, None] * normal, centre + dz, guide, curved)


# ------------------------------------------------------------------------------------------
# the mean profile and girth


@dataclass
class Girth:
    """Maps section angle to girth along the scan's mean profile (0 at the left wall foot).

    phase : (K + 1,) float64, radians clockwise from the left-foot angle ``start``
    girth : (K + 1,) float64, metres at each phase (last = perimeter)
    radius: (K,) float64, metres, mean profile radius at each phase sample
    """

    start: float
    phase: np.ndarray
    girth: np.ndarray
    radius: np.ndarray

    @property
    def perimeter(self) -> float:
        return float(self.girth[-1])

    def of_angle(self, theta: np.ndarray) -> np.ndarray:
        """Girth (n,) of section angles (n,) radians (counter-clockwise from +across)."""
        return np.interp(np.mod(self.start - theta, 2.0 * np.pi), self.phase, self.girth)

    def angle(self, girth: np.ndarray) -> np.ndarray:
        """Section angle (n,) radians at girths (n,) metres."""
        return self.start - np.interp(np.mod(girth, self.perimeter), self.girth, self.phase)

    def reference_radius(self, theta: np.ndarray) -> np.ndarray:
        """Mean profile radius (n,) metres at section angles (n,) radians."""
        phase = np.mod(self.start - theta, 2.0 * np.pi)
        closed = np.concatenate([self.radius, self.radius[:1]])
        return np.interp(phase, self.phase, closed)


def _mean_profile(u: np.ndarray, v: np.ndarray, bins: int = 360) -> Girth:
    """The scan's mean cross-section (75th percentile radius per angle) and its girth map."""
    theta = np.arctan2(v, u)
    r = np.hypot(u, v)
    slot = np.clip(((np.pi - theta) / (2.0 * np.pi) * bins).astype(np.int64), 0, bins - 1)
    order = np.argsort(slot, kind="stable")
    bounds = np.searchsorted(slot[order], np.arange(bins + 1))
    radius = np.full(bins, np.nan)
    for i in range(bins):
        part = r[order[bounds[i]:bounds[i + 1]]]
        if len(part) >= 5:
            radius[i] = np.percentile(part, 75)
    covered = np.isfinite(radius)
    if covered.mean() < 0.75:
        raise ScanError(
            f"the points surround the axis only {covered.mean():.0%} of the way round: "
            "not a tunnel scan (a tunnel scan covers walls, crown and invert)"
        )
    angle = np.pi - (np.arange(bins) + 0.5) / bins * 2.0 * np.pi  # descending: clockwise
    radius = np.interp(np.arange(bins), np.flatnonzero(covered), radius[covered], period=bins)
    windows = np.lib.stride_tricks.sliding_window_view(np.r_[radius[-3:], radius, radius[:3]], 7)
    radius = np.median(windows, axis=1)
    radius = np.convolve(np.r_[radius[-2:], radius, radius[:2]], np.ones(5) / 5.0, mode="valid")
    loop = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    foot = profiles.left_foot_index(profiles.Profile(loop, "scan"))
    angle, radius, loop = np.roll(angle, -foot), np.roll(radius, -foot), np.roll(loop, -foot, axis=0)
    start = float(angle[0])
    closed = np.vstack([loop, loop[:1]])
    girth = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    phase = np.concatenate([np.mod(start - angle, 2.0 * np.pi), [2.0 * np.pi]])
    return Girth(start, phase, girth, radius)


# ------------------------------------------------------------------------------------------
# robust gridding and filling


def robust_cell_means(cell: np.ndarray, value: np.ndarray, cells: int, tolerance: float,
                      quantile: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Mean of each cell's values after dropping those far from the cell's reference value.

    cell      : (n,) int64 in [0, cells);  value : (n,) float64
    tolerance : smallest accepted distance from the reference (the noise floor); the accepted
                distance is the larger of it and four robust standard deviations of all
                points' distances from their cell's reference
    quantile  : the reference is this quantile of the cell's values (0.5: the median; higher
                trusts the far side, where rock lies behind stray returns and equipment)
    returns   : means (cells,) float64 (NaN where a cell has no accepted value), and
                accepted (n,) bool
    """
    n = len(cell)
    accepted = np.zeros(n, dtype=bool)
    means = np.full(cells, np.nan)
    if n == 0:
        return means, accepted
    lo = float(value.min())
    span = float(value.max()) - lo + 1.0
    order = np.argsort(cell.astype(np.float64) * span + (value - lo))
    sorted_cell = cell[order]
    sorted_value = value[order]
    starts = np.flatnonzero(np.r_[True, sorted_cell[1:] != sorted_cell[:-1]])
    counts = np.diff(np.r_[starts, n])
    median = sorted_value[starts + np.minimum((counts * quantile).astype(np.int64), counts - 1)]
    deviation = np.abs(sorted_value - np.repeat(median, counts))
    sample = deviation[:: max(1, n // 200_000)]
    limit = max(tolerance, 4.0 * 1.4826 * float(np.median(sample)))
    keep = deviation <= limit
    group = np.repeat(np.arange(len(starts)), counts)
    total = np.bincount(group[keep], weights=sorted_value[keep], minlength=len(starts))
    number = np.bincount(group[keep], minlength=len(starts))
    with np.errstate(invalid="ignore", divide="ignore"):
        means[sorted_cell[starts]] = np.where(number > 0, total / number, np.nan)
    accepted[order] = keep
    return means, accepted


def _radius_of(keys: np.ndarray) -> np.ndarray:
    """The float32 radius in the low half of cell keys, as float64."""
    return (keys & 0xFFFFFFFF).astype(np.uint32).view(np.float32).astype(np.float64)


def _sorted_cell_means(keys: np.ndarray, cells: int, tolerance: float, quantile: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`robust_cell_means` of sorted cell keys (cell << 32 | float32 bits of the value).

    The same rule (reference quantile, accepted distance the larger of ``tolerance`` and four
    robust standard deviations) on one int64 per point, visited in chunks.
    returns : means (cells,) float64 (NaN where none accepted), and each cell's number of
              points and of accepted points (cells,) int64
    """
    n = len(keys)
    means = np.full(cells, np.nan)
    bounds = np.searchsorted(keys, np.arange(cells + 1, dtype=np.int64) << 32)
    members = np.diff(bounds)
    number = np.zeros(cells, dtype=np.int64)
    if n == 0:
        return means, members, number
    reference = np.zeros(cells)
    held = np.flatnonzero(members)
    reference[held] = _radius_of(keys[bounds[held] + np.minimum((members[held] * quantile).astype(np.int64),
                                                                  members[held] - 1)])
    sample = keys[:: max(1, n // 200_000)]
    deviation = np.abs(_radius_of(sample) - reference[sample >> 32])
    limit = max(tolerance, 4.0 * 1.4826 * float(np.median(deviation)))
    total = np.zeros(cells)
    for start in range(0, n, CHUNK):
        part = keys[start:start + CHUNK]
        cell = part >> 32
        value = _radius_of(part)
        keep = np.abs(value - reference[cell]) <= limit
        total += np.bincount(cell[keep], weights=value[keep], minlength=cells)
        number += np.bincount(cell[keep], minlength=cells)
    with np.errstate(invalid="ignore", divide="ignore"):
        means[held] = np.where(number[held] > 0, total[held] / number[held], np.nan)
    return means, members, number


def _sample(cloud: PointSource, size: int, seed: int) -> tuple[np.ndarray, int, int]:
    """A uniform random sample of a cloud's finite points, read once in chunks.

    Every point draws a random key in file order and the ``size`` smallest keys are kept, so the
    sample (sorted by key) is the same whatever the chunks. Returns the sample (m, 3) float64,
    the number of points and the number of finite ones.
    """
    rng = np.random.default_rng(seed)
    pool_key = np.empty(0)
    pool = np.empty((0, 3))
    count = valid = 0
    for chunk in cloud:
        key = rng.random(len(chunk))
        count += len(chunk)
        finite = np.isfinite(chunk).all(axis=1)
        valid += int(np.count_nonzero(finite))
        if len(pool_key) == size:
            finite &= key < pool_key.max()
        key, chunk = key[finite], chunk[finite]
        pool_key = np.concatenate([pool_key, key])
        pool = np.concatenate([pool, chunk])
        if len(pool_key) > size:
            keep = np.argpartition(pool_key, size - 1)[:size]
            pool_key, pool = pool_key[keep], pool[keep]
    order = np.argsort(pool_key)
    return pool[order], count, valid


def adjacency(faces: np.ndarray, n: int) -> sparse.csr_matrix:
    """Symmetric 0/1 vertex adjacency of a triangle mesh, (n, n)."""
    rows = faces[:, [0, 1, 1, 2, 2, 0]].ravel()
    cols = faces[:, [1, 0, 2, 1, 0, 2]].ravel()
    graph = sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
    graph.data[:] = 1.0
    return graph


def harmonic_fill(values: np.ndarray, graph: sparse.csr_matrix) -> np.ndarray:
    """Fill NaN entries with the harmonic interpolation of the known ones over a graph.

    values : (n,) float64 with NaN where unknown;  graph : (n, n) adjacency
    returns: (n,) float64, known values unchanged
    """
    unknown = np.isnan(values)
    if not unknown.any():
        return values
    known = ~unknown
    degree = np.asarray(graph.sum(axis=1)).ravel()
    laplacian = (sparse.diags(degree) - graph).tocsr()
    uu = laplacian[unknown][:, unknown].tocsc()
    rhs = -(laplacian[unknown][:, known] @ values[known])
    out = values.copy()
    out[unknown] = spsolve(uu, rhs)
    return out


def _holes(unknown: np.ndarray, graph: sparse.csr_matrix) -> int:
    """Number of connected patches of unknown vertices."""
    index = np.flatnonzero(unknown)
    if len(index) == 0:
        return 0
    count, _ = connected_components(graph[index][:, index], directed=False)
    return int(count)


def _spikes(field: np.ndarray) -> np.ndarray:
    """Cells of a (rings, per_ring) field (NaN = empty) far from their neighbours' median."""
    from scipy.ndimage import distance_transform_edt, median_filter

    empty = np.isnan(field)
    if empty.all():
        return np.zeros_like(empty)
    nearest = distance_transform_edt(empty, return_distances=False, return_indices=True)
    dense = field[tuple(nearest)]
    wrapped = np.concatenate([dense[:, -2:], dense, dense[:, :2]], axis=1)  # the loop closes
    median = median_filter(wrapped, size=5, mode="nearest")[:, 2:-2]
    return ~empty & (np.abs(field - median) > SPIKE_M)


def _graph_spikes(values: np.ndarray, graph: sparse.csr_matrix) -> np.ndarray:
    """Vertices whose value is far from the median of their neighbours within two edges."""
    near = (graph @ graph + graph).tocsr()
    near.setdiag(0)
    near.eliminate_zeros()
    counts = np.diff(near.indptr)
    width = int(counts.max()) if len(counts) else 0
    table = np.full((len(values), max(width, 1)), np.nan)
    rows = np.repeat(np.arange(len(values)), counts)
    slots = np.arange(len(near.indices)) - np.repeat(near.indptr[:-1], counts)
    table[rows, slots] = values[near.indices]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(table, axis=1)
    return np.isfinite(values) & np.isfinite(median) & (np.abs(values - median) > SPIKE_M)


def _occluders(field: np.ndarray, spacing: float) -> np.ndarray:
    """Cells of a (rings, per_ring) radius field that lie well inside the rock around them."""
    rings, per_ring = field.shape
    block = max(1, int(round(0.25 / spacing)))
    pad_r = (-rings) % block
    pad_g = (-per_ring) % block
    padded = np.pad(field, ((0, pad_r), (0, pad_g)), constant_values=np.nan)
    coarse = padded.reshape(padded.shape[0] // block, block, padded.shape[1] // block, block)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks stay NaN
        coarse = np.nanmedian(coarse, axis=(1, 3))
        window_c = max(1, int(round(1.0 / (block * spacing * math.sqrt(3) / 2)))) | 1
        window_g = max(1, int(round(2.5 / (block * spacing)))) | 1
        padded_c = np.pad(coarse, ((window_c // 2, window_c // 2), (0, 0)), mode="edge")
        padded_c = np.pad(padded_c, ((0, 0), (window_g // 2, window_g // 2)), mode="wrap")
        windows = np.lib.stride_tricks.sliding_window_view(padded_c, (window_c, window_g))
        reference = np.nanmedian(windows.reshape(*windows.shape[:2], -1), axis=2)
    reference = np.repeat(np.repeat(reference, block, axis=0), block, axis=1)[:rings, :per_ring]
    inside = field < reference - OCCLUDER_GAP_M
    # One cell more all round: the rim of a duct is scanned at grazing incidence.
    grown = inside.copy()
    grown[1:] |= inside[:-1]
    grown[:-1] |= inside[1:]
    grown |= np.roll(inside, 1, axis=1) | np.roll(inside, -1, axis=1)
    return grown


# ------------------------------------------------------------------------------------------
# reconstruction


def _section(axis: Axis, points: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c, u, v = axis.project(points[:, :2] - centre[:2], points[:, 2] - centre[2])
    return c, u, v


def _detect_face(c: np.ndarray, u: np.ndarray, v: np.ndarray, girth: Girth, length: float
                 ) -> str | None:
    """Which end ("low"/"high") has a scanned face across the section, or None."""
    theta = np.arctan2(v, u)
    r = np.hypot(u, v)
    interior = r < 0.6 * girth.reference_radius(theta)
    shell = r > INTERIOR_SHARE * girth.reference_radius(theta)
    density = shell.sum() / max(girth.perimeter * length, 1e-9)
    inner_area = 0.36 * 0.5 * float(np.sum(girth.radius**2) * 2.0 * np.pi / len(girth.radius))
    lo, hi = np.percentile(c, [0.1, 99.9])
    best, best_cover = None, 0.0
    for end, band in (("low", (c < lo + 2.5)), ("high", (c > hi - 2.5))):
        pick = interior & band
        if pick.sum() < 0.1 * density * inner_area or pick.sum() < 50:
            continue
        spread = np.subtract(*np.percentile(c[pick], [75, 25]))
        cells = np.unique(np.floor(u[pick] / 0.25).astype(np.int64) * 100_000 + np.floor(v[pick] / 0.25).astype(np.int64))
        cover = len(cells) * 0.0625 / inner_area
        if spread < 0.6 and cover > 0.5 and cover > best_cover:
            best, best_cover = end, cover
    return best


def reconstruct(
    points: np.ndarray | PointSource,
    spacing: float = 0.05,
    name: str | None = None,
    source: str = "scan",
    progress: Progress = _quiet,
    sample_seed: int = 0,
) -> tuple[Surface, ScanReport]:
    """Turn a tunnel point cloud into an evenly spaced, watertight, region-labelled surface.

    points  : (n, 3) float64, metres, levelled (z up), any origin, or a :class:`PointSource`
              (a file from :func:`open_points`, read twice in chunks and never held whole);
              non-finite rows are dropped
    spacing : vertex spacing of the result, metres
    returns : the surface (simulator frame; ``meta["to_source"]`` maps back) and a report
    """
    if not (math.isfinite(spacing) and 0.005 <= spacing <= 1.0):
        raise ScanError(f"spacing {spacing:g} m is outside 0.005-1 m")
    cloud = points if isinstance(points, PointSource) else PointSource.of_array(points)
    report = ScanReport()
    sample, report.points_in, valid = _sample(cloud, SAMPLE, sample_seed)
    progress("check", 0, 1)
    report.points_invalid = report.points_in - valid
    if valid < MIN_POINTS:
        raise ScanError(
            f"only {valid} valid points (of {report.points_in}); a tunnel scan needs at least {MIN_POINTS}"
        )
    centre = np.median(sample, axis=0)
    progress("check", 1, 1)

    progress("axis", 0, 1)
    axis = estimate_axis(sample[:, :2] - centre[:2], sample[:, 2] - centre[2])
    c_s, u_s, v_s = _section(axis, sample, centre)
    girth = _mean_profile(u_s, v_s)
    _check_tunnel(u_s, v_s, girth)
    face_end = _detect_face(c_s, u_s, v_s, girth, axis.length)
    if face_end == "low":
        axis = axis.reversed()
        c_s, u_s, v_s = _section(axis, sample, centre)
        girth = _mean_profile(u_s, v_s)
    report.axis = "curved" if axis.curved else "straight"
    report.radius_m = axis.radius
    report.face = face_end is not None
    progress("axis", 1, 1)

    perimeter = girth.perimeter
    per_ring = max(12, int(round(perimeter / spacing)))
    step = perimeter / per_ring
    ring_step = spacing * math.sqrt(3.0) / 2.0

    # The stretch to rebuild, from the sample (all the points when there are fewer than
    # SAMPLE): where the rock's points start and end, or where the face begins.
    theta_s = np.arctan2(v_s, u_s)
    r_s = np.hypot(u_s, v_s)
    rock_s = r_s >= INTERIOR_SHARE * girth.reference_radius(theta_s)
    face_chainage = None
    if report.face:
        theta_f = girth.angle(girth.of_angle(theta_s))
        pick = ~rock_s & (c_s > np.percentile(c_s, 99.9) - 2.5) & (r_s < 0.6 * girth.reference_radius(theta_f))
        face_chainage = float(np.percentile(c_s[pick], 2))
    c_lo = float(np.percentile(c_s[rock_s], 0.05))
    c_hi = float(np.percentile(c_s[rock_s], 99.95)) if face_chainage is None else face_chainage - ring_step
    if c_hi - c_lo < 4 * ring_step:
        raise ScanError("the scanned stretch of tunnel is too short for the requested spacing")
    rings = int((c_hi - c_lo) / ring_step) + 1
    del sample, c_s, u_s, v_s, theta_s, r_s, rock_s

    # Second pass, chunk by chunk: every rock point in the stretch becomes one int64 (its cell
    # above, its radius's float32 bits below: sorting them sorts by cell, then radius); the
    # face's points are kept; the rest are only counted.
    keys = np.empty(valid, dtype=np.int64)
    filled = 0
    not_rock = outside = 0
    face_from = c_lo + (rings - 1) * ring_step + 0.5 * ring_step
    late: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    late_rock = late_other = 0
    done = 0
    for chunk in cloud:
        done += len(chunk)
        chunk = chunk[np.isfinite(chunk).all(axis=1)]
        c, u, v = _section(axis, chunk, centre)
        theta = np.arctan2(v, u)
        r = np.hypot(u, v)
        g = girth.of_angle(theta)
        rock = r >= INTERIOR_SHARE * girth.reference_radius(theta)
        not_rock += int(len(rock) - np.count_nonzero(rock))
        ring = np.round((c - c_lo) / ring_step).astype(np.int64)
        pick = np.flatnonzero(rock & (ring >= 0) & (ring < rings))
        outside += int(np.count_nonzero(rock)) - len(pick)
        if filled + len(pick) > len(keys):
            raise ScanError(f"{cloud.name}: the points changed while they were read")
        ring = ring[pick]
        node = np.mod(np.round(g[pick] / step - 0.5 * (ring % 2)).astype(np.int64), per_ring)
        bits = r[pick].astype(np.float32).view(np.uint32).astype(np.int64)
        keys[filled:filled + len(pick)] = ((ring * per_ring + node) << 32) | bits
        filled += len(pick)
        if face_chainage is not None:
            after = np.flatnonzero(c > face_from)
            theta_late = girth.angle(g[after])
            after = after[r[after] <= 1.05 * girth.reference_radius(theta_late)]
            late.append((c[after], r[after], g[after]))
            late_rock += int(np.count_nonzero(rock[after]))
            late_other += len(after) - int(np.count_nonzero(rock[after]))
        progress("unwrap", done, report.points_in)
    if done != report.points_in:
        raise ScanError(f"{cloud.name}: the points changed while they were read")
    keys = keys[:filled]

    progress("filter", 0, 1)
    keys.sort()
    field, members, accepted = _sorted_cell_means(keys, rings * per_ring, max(0.01, 0.5 * spacing),
                                                  ROCK_QUANTILE)
    del keys
    field = field.reshape(rings, per_ring)
    occluded = _occluders(field, spacing)
    field[occluded] = np.nan
    spiked = _spikes(field)
    field[spiked] = np.nan
    coverage = np.isfinite(field).mean(axis=1)
    good = np.flatnonzero(coverage >= 0.5)
    if len(good) < 4:
        raise ScanError("too little of the tunnel surface was scanned to rebuild it")
    first, last = int(good[0]), int(good[-1])
    if face_chainage is not None:
        last = rings - 1
    # What became of the points, counted cell by cell: rings outside first..last are outside
    # the rebuilt stretch; in it, a cell's accepted points are used (equipment where the cell
    # is occluded; none where it is a spike) and the rest are noise.
    members = members.reshape(rings, per_ring)
    accepted = np.where(spiked, 0, accepted.reshape(rings, per_ring))[first:last + 1]
    kept = occluded[first:last + 1]
    report.points_equipment = int(accepted[kept].sum())
    report.points_noise = not_rock - late_other + int(members[first:last + 1].sum() - accepted.sum())
    report.points_outside = outside - late_rock + int(members[:first].sum() + members[last + 1:].sum())
    report.points_face = late_rock + late_other
    field = field[first:last + 1]
    rings = last - first + 1
    c_lo += first * ring_step
    progress("filter", 1, 1)

    progress("fill", 0, 1)
    faces = procedural.shell_faces(rings, per_ring).astype(np.int64)
    graph = adjacency(faces, rings * per_ring)
    values = field.ravel()
    unknown = np.isnan(values)
    if unknown.mean() > MAX_FILLED_SHARE:
        raise ScanError(
            f"{unknown.mean():.0%} of the tunnel surface has no usable points; a scan must cover most of it"
        )
    report.holes = _holes(unknown, graph)
    report.holes_area_m2 = float(unknown.sum() * spacing * ring_step)
    values = harmonic_fill(values, graph)
    progress("fill", 1, 1)

    progress("triangulate", 0, 1)
    odd = (np.arange(rings) % 2).astype(np.float64)
    node_girth = (np.arange(per_ring)[None, :] + 0.5 * odd[:, None]) * step
    node_chainage = c_lo + np.arange(rings) * ring_step
    theta = girth.angle(node_girth.ravel()).reshape(rings, per_ring)
    radius = values.reshape(rings, per_ring)
    u = radius * np.cos(theta)
    v = radius * np.sin(theta)
    point, tangent, across, centre_z = axis.frame(node_chainage)
    plan = point[:, None, :] + u[:, :, None] * across[:, None, :]
    vertices = np.column_stack([plan.reshape(-1, 2), (centre_z[:, None] + v).ravel()])
    labels = _labels(radius, theta, spacing).ravel()
    chainage_out = np.repeat(node_chainage, per_ring)
    girth_out = node_girth.ravel()

    if face_chainage is not None:
        chain, rad, gir = (np.concatenate(column) for column in zip(*late, strict=True))
        fv, ff, fc, fg = _face(axis, chain, rad, girth.angle(gir),
                               u[-1], v[-1], node_girth[-1] / perimeter, node_chainage[-1],
                               (rings - 1) * per_ring, len(vertices), spacing)
        vertices = np.vstack([vertices, fv])
        faces = np.vstack([faces, ff])
        chainage_out = np.concatenate([chainage_out, fc])
        girth_out = np.concatenate([girth_out, fg])
        labels = np.concatenate([labels, np.full(len(fv), regions.FACE, np.int32)])
    progress("triangulate", 1, 1)

    # Simulator frame: axis start at the origin, y along its first tangent, invert at z = 0.
    x_axis = np.array([across[0, 0], across[0, 1], 0.0])
    y_axis = np.array([tangent[0, 0], tangent[0, 1], 0.0])
    rotation = np.vstack([x_axis, y_axis, [0.0, 0.0, 1.0]])
    first_ring = vertices[:per_ring]
    floor = float(first_ring[labels[:per_ring] == regions.INVERT, 2].min()) if np.any(
        labels[:per_ring] == regions.INVERT) else float(first_ring[:, 2].min())
    origin = np.array([point[0, 0], point[0, 1], floor])
    local = (vertices - origin) @ rotation.T
    to_source = np.eye(4)
    to_source[:3, :3] = rotation.T
    to_source[:3, 3] = origin + centre
    chainage_out = chainage_out - c_lo
    report.length_m = float(node_chainage[-1] - c_lo)
    meta = {
        "name": name or "scanned tunnel",
        "source": source,
        "units": "m",
        "recipe": {"builder": source, "spacing": spacing},
        "to_source": to_source.tolist(),
        "scan": report.as_dict(),
    }
    return Surface(local, faces, labels, regions.REGION_NAMES, chainage_out, girth_out, meta), report


def _check_tunnel(u: np.ndarray, v: np.ndarray, girth: Girth) -> None:
    """Refuse clouds whose points do not hug a closed profile around the axis."""
    theta = np.arctan2(v, u)
    reference = girth.reference_radius(theta)
    near = np.abs(np.hypot(u, v) - reference) < 0.15 * reference
    if near.mean() < 0.6:
        raise ScanError(
            f"only {near.mean():.0%} of the points lie on a surface around the tunnel axis: "
            "not a tunnel scan"
        )


def _labels(radius: np.ndarray, theta: np.ndarray, spacing: float) -> np.ndarray:
    """Regions of the shell nodes from the locally smoothed section (rings, per_ring) int32."""
    from scipy.ndimage import uniform_filter1d

    rings, per_ring = radius.shape
    along = max(1, int(round(2.0 / (spacing * math.sqrt(3) / 2))))
    around = max(1, int(round(0.3 / spacing)))
    smooth = uniform_filter1d(radius, size=min(along, rings), axis=0, mode="nearest")
    smooth = uniform_filter1d(smooth, size=around, axis=1, mode="wrap")
    u, v = smooth * np.cos(theta), smooth * np.sin(theta)
    w = max(1, around // 2)
    tu = np.roll(u, -w, axis=1) - np.roll(u, w, axis=1)
    tv = np.roll(v, -w, axis=1) - np.roll(v, w, axis=1)
    normal = np.column_stack([tv.ravel(), -tu.ravel()])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    return regions.classify_profile(normal, per_ring=per_ring).reshape(rings, per_ring)


def _face(axis: Axis, chain: np.ndarray, rad: np.ndarray, theta: np.ndarray,
          boundary_u: np.ndarray, boundary_v: np.ndarray, fraction: np.ndarray,
          boundary_chainage: float, boundary_start: int, base: int, spacing: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rebuild a scanned face as a height field (chainage) over a disc on the last ring.

    Returns the face's new vertices (m, 3) (centred coordinates), its triangles (indexing the
    whole mesh), and their chainage and girth (the across coordinate, metres).
    """
    boundary = np.column_stack([boundary_u, boundary_v])
    inner, disc = procedural.face_disc(boundary, fraction, spacing)
    nb = len(boundary)
    pu, pv = rad * np.cos(theta), rad * np.sin(theta)
    _, nearest = cKDTree(np.vstack([boundary, inner])).query(np.column_stack([pu, pv]), workers=-1)
    is_inner = nearest >= nb
    depth, _ = robust_cell_means((nearest[is_inner] - nb).astype(np.int64), chain[is_inner], len(inner),
                                 max(0.01, 0.5 * spacing))
    values = np.concatenate([np.full(nb, boundary_chainage), depth])
    graph = adjacency(disc.astype(np.int64), nb + len(inner))
    spikes = _graph_spikes(values, graph)
    spikes[:nb] = False
    values[spikes] = np.nan
    values = harmonic_fill(values, graph)[nb:]
    values = np.maximum(values, boundary_chainage)
    point, tangent, across, centre_z = axis.frame(values)
    plan = point + inner[:, :1] * across
    vertices = np.column_stack([plan, centre_z + inner[:, 1]])
    faces = np.where(disc < nb, disc + boundary_start, disc - nb + base)
    return vertices, faces, values, inner[:, 0]
