"""Synthetic laser scans of a known tunnel surface, for tests, benchmarks and demonstrations.

A scan is simulated the way a terrestrial scanner sees a heading: setups on tripods along the
tunnel, each recording the rock nearest to it with a density that falls with the square of the
range and with the incidence angle, range noise along the beam, a hole under each tripod,
the shadow of a ventilation duct hung under the crown (and the duct's own points), stray
returns from dust in the air and a few multipath returns behind the rock. The points are then
moved into survey-like coordinates (a bearing and a large easting/northing offset), so a
reconstruction cannot rely on the simulator frame. The true surface and the transform are
returned with the points, so tests can measure the reconstruction against the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simulator.environment import regions
from simulator.environment.surface import Surface

# Range noise of the simulated scanner, metres: sigma = NOISE_M + NOISE_PER_M * range. Chosen
# noisier than a tripod scanner (data sheets quote about a millimetre at 10 m) and close to a
# handheld SLAM scanner (a few millimetres to a centimetre), so the filters are exercised.
NOISE_M = 0.003
NOISE_PER_M = 0.0002
# Range at which the density is the nominal one; it falls as (REFERENCE_RANGE / range)².
REFERENCE_RANGE_M = 4.0
# Scanner head height above the invert and the radius of the tripod's blind spot below it, m.
SCANNER_HEIGHT_M = 1.6
TRIPOD_SHADOW_M = 0.8
# Ventilation duct: radius and its centre below the crown and off the tunnel centre line, m.
DUCT_RADIUS_M = 0.35
DUCT_BELOW_CROWN_M = 0.7
DUCT_OFFSET_M = 1.3


@dataclass
class SyntheticScan:
    """Points of a simulated scan and what they were made from.

    points         : (n, 3) float64, metres, survey-like coordinates
    truth          : the true rock surface (simulator frame)
    truth_to_scan  : (4, 4) float64 rigid transform from the simulator frame to ``points``
    setups         : (k, 3) float64, scanner positions in the simulator frame, metres
    """

    points: np.ndarray
    truth: Surface
    truth_to_scan: np.ndarray
    setups: np.ndarray

    def to_truth(self, points: np.ndarray) -> np.ndarray:
        """Map (n, 3) points in scan coordinates back to the simulator frame of the truth."""
        inverse = np.linalg.inv(self.truth_to_scan)
        return points @ inverse[:3, :3].T + inverse[:3, 3]


def _transform(bearing_deg: float, offset: tuple[float, float, float]) -> np.ndarray:
    angle = math.radians(bearing_deg)
    matrix = np.eye(4)
    matrix[:2, :2] = [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
    matrix[:3, 3] = offset
    return matrix


def _setups(truth: Surface, every: float) -> np.ndarray:
    """Scanner positions above the invert centre, every ``every`` metres of chainage."""
    shell = truth.region_id != regions.FACE
    length = float(truth.chainage[shell].max())
    count = max(1, int(round(length / every)))
    stations = (np.arange(count) + 0.5) * length / count
    invert = np.flatnonzero(truth.region_id == regions.INVERT)
    out = []
    for chainage in stations:
        near = invert[np.abs(truth.chainage[invert] - chainage) < 0.3]
        floor = truth.vertices[near].mean(axis=0)
        out.append(floor + [0.0, 0.0, SCANNER_HEIGHT_M])
    return np.array(out)


def _sample_in(vertices: np.ndarray, faces: np.ndarray, tri: np.ndarray,
               rng: np.random.Generator) -> np.ndarray:
    """One area-uniform random point in each listed triangle: (len(tri), 3)."""
    count = len(tri)
    a, b = rng.random(count), rng.random(count)
    flip = a + b > 1.0
    a[flip], b[flip] = 1.0 - a[flip], 1.0 - b[flip]
    v = vertices[faces[tri]]
    return v[:, 0] + a[:, None] * (v[:, 1] - v[:, 0]) + b[:, None] * (v[:, 2] - v[:, 0])


def _duct_blocks(origin: np.ndarray, target: np.ndarray, centre_xz: np.ndarray,
                 y_range: tuple[float, float]) -> np.ndarray:
    """Whether the beam origin -> target passes through the duct (a y-aligned cylinder)."""
    o = origin[:, [0, 2]]
    d = target[:, [0, 2]] - o
    t = np.clip(np.einsum("ij,ij->i", centre_xz - o, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12),
                0.0, 1.0)
    closest = o + t[:, None] * d
    y = origin[:, 1] + t * (target[:, 1] - origin[:, 1])
    hit = np.linalg.norm(closest - centre_xz, axis=1) < DUCT_RADIUS_M
    return hit & (t < 0.999) & (y >= y_range[0]) & (y <= y_range[1])


class _Scanner:
    """What every batch of a simulated scan is drawn from: the setups and per-triangle weights."""

    def __init__(self, truth: Surface, setup_every: float, duct: bool, outliers: float) -> None:
        self.setups = _setups(truth, setup_every)
        v, f = truth.vertices, truth.faces
        corner = v[f]
        normal = np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0])
        area = 0.5 * np.linalg.norm(normal, axis=1)
        normal /= np.maximum(2.0 * area, 1e-300)[:, None]
        centre = corner.mean(axis=1)
        station = np.clip(np.round(truth.chainage[f].mean(axis=1) / setup_every - 0.5), 0, len(self.setups) - 1)
        self.station = station.astype(np.int64)
        ray = centre - self.setups[self.station]
        distance = np.linalg.norm(ray, axis=1)
        cosine = np.abs(np.einsum("ij,ij->i", normal, ray)) / np.maximum(distance, 1e-9)
        # Expected returns per triangle: area x range falloff x incidence.
        weight = area * np.minimum(1.0, (REFERENCE_RANGE_M / distance) ** 2) * cosine
        self.share = weight / weight.sum()
        self.rock_area = float(area.sum())
        self.is_invert = (truth.region_id[f] == regions.INVERT).all(axis=1)
        shell = truth.region_id != regions.FACE
        crown = float(v[shell, 2].max())
        self.duct_centre = np.array([DUCT_OFFSET_M, crown - DUCT_BELOW_CROWN_M])
        self.duct_range = (float(v[:, 1].min()), float(v[:, 1].max()) - 5.0)
        self.truth, self.duct, self.outliers = truth, duct, outliers

    def batch(self, wanted: int, rng: np.random.Generator) -> np.ndarray:
        """About ``wanted`` returns (fewer: some fall in shadows), simulator frame, (k, 3)."""
        v, f = self.truth.vertices, self.truth.faces
        counts = rng.multinomial(wanted, self.share)
        tri = np.repeat(np.arange(len(f)), counts)
        p = _sample_in(v, f, tri, rng)
        origin = self.setups[self.station[tri]]
        horizontal = np.hypot(p[:, 0] - origin[:, 0], p[:, 1] - origin[:, 1])
        keep = ~(self.is_invert[tri] & (horizontal < TRIPOD_SHADOW_M))
        if self.duct:
            keep &= ~_duct_blocks(origin, p, self.duct_centre, self.duct_range)
        p, origin = p[keep], origin[keep]
        ray = p - origin
        distance = np.linalg.norm(ray, axis=1)
        if self.duct:
            p, origin, ray, distance = _with_duct_points(p, origin, ray, distance, self.duct_centre,
                                                         self.duct_range, self.rock_area, rng)
        sigma = NOISE_M + NOISE_PER_M * distance
        direction = ray / distance[:, None]
        p = p + (sigma * rng.standard_normal(len(p)))[:, None] * direction
        stray = rng.random(len(p))
        dust = stray < self.outliers
        behind = (stray >= self.outliers) & (stray < 1.2 * self.outliers)
        p[dust] = origin[dust] + ray[dust] * rng.uniform(0.15, 0.9, int(dust.sum()))[:, None]
        p[behind] += direction[behind] * rng.uniform(0.2, 1.0, int(behind.sum()))[:, None]
        return p


def synthetic_scan(
    truth: Surface,
    points: int = 200_000,
    setup_every: float = 10.0,
    duct: bool = True,
    outliers: float = 0.005,
    seed: int = 0,
    bearing_deg: float = 37.0,
    offset: tuple[float, float, float] = (512_000.0, 6_810_000.0, 312.0),
) -> SyntheticScan:
    """Simulate a terrestrial laser scan of ``truth``.

    truth       : a straight procedural tunnel (the duct is modelled along +y)
    points      : number of points to return
    setup_every : distance between scanner setups, metres
    duct        : hang a ventilation duct under the crown (shadow plus its own points)
    outliers    : share of stray returns (dust in the air; a fifth as many behind the rock)
    seed        : random seed (same seed, same points)
    bearing_deg, offset : the rigid move into survey-like coordinates (degrees, metres)
    """
    rng = np.random.default_rng(seed)
    scanner = _Scanner(truth, setup_every, duct, outliers)
    kept: list[np.ndarray] = []
    total = 0
    while total < points:
        p = scanner.batch(int(1.2 * (points - total)) + 1000, rng)
        kept.append(p)
        total += len(p)
    cloud = np.concatenate(kept)
    if len(cloud) > points:
        cloud = cloud[np.sort(rng.choice(len(cloud), points, replace=False))]
    matrix = _transform(bearing_deg, offset)
    return SyntheticScan(cloud @ matrix[:3, :3].T + matrix[:3, 3], truth, matrix, scanner.setups)


def write_scan(
    truth: Surface,
    path: str | Path,
    points: int,
    setup_every: float = 10.0,
    duct: bool = True,
    outliers: float = 0.005,
    seed: int = 0,
    bearing_deg: float = 37.0,
    offset: tuple[float, float, float] = (512_000.0, 6_810_000.0, 312.0),
    batch: int = 1_000_000,
) -> SyntheticScan:
    """Simulate a scan as :func:`synthetic_scan` does and write it to a LAS/LAZ file as it goes.

    The points are drawn ``batch`` at a time and written at once, so a scan of any size needs
    only one batch's memory. Coordinates are stored in millimetres (LAS scale 0.001). The
    returned scan holds no points (``points`` is empty): they are in the file.
    """
    import laspy

    path = Path(path)
    if path.suffix.lower() not in (".las", ".laz"):
        raise ValueError(f"{path.name}: a synthetic scan is written as .las or .laz")
    rng = np.random.default_rng(seed)
    scanner = _Scanner(truth, setup_every, duct, outliers)
    matrix = _transform(bearing_deg, offset)
    # Offsets below every point: the truth's bounds, less a margin for multipath returns.
    lo, hi = truth.vertices.min(axis=0), truth.vertices.max(axis=0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.offsets = np.floor((corners @ matrix[:3, :3].T + matrix[:3, 3]).min(axis=0)) - 10.0
    header.scales = np.array([0.001, 0.001, 0.001])
    written = 0
    with laspy.open(path, mode="w", header=header) as writer:
        while written < points:
            p = scanner.batch(batch, rng)
            if written + len(p) > points:
                p = p[np.sort(rng.choice(len(p), points - written, replace=False))]
            p = p @ matrix[:3, :3].T + matrix[:3, 3]
            record = laspy.ScaleAwarePointRecord.zeros(len(p), header=header)
            record.x, record.y, record.z = p[:, 0], p[:, 1], p[:, 2]
            writer.write_points(record)
            written += len(p)
    return SyntheticScan(np.zeros((0, 3)), truth, matrix, scanner.setups)


def _with_duct_points(p: np.ndarray, origin: np.ndarray, ray: np.ndarray, distance: np.ndarray,
                      centre: np.ndarray, y_range: tuple[float, float], rock_area: float,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Add returns from the duct's visible side, at about the density the rock points have."""
    length = y_range[1] - y_range[0]
    if length <= 0.0 or len(p) == 0:
        return p, origin, ray, distance
    # Candidates at twice the rock's mean density: half of the duct faces away from the scanner.
    duct_area = 2.0 * math.pi * DUCT_RADIUS_M * length
    count = int(2.0 * len(p) * duct_area / rock_area)
    angle = rng.uniform(0.0, 2.0 * math.pi, count)
    y = rng.uniform(y_range[0], y_range[1], count)
    outward = np.column_stack([np.cos(angle), np.zeros(count), np.sin(angle)])
    q = np.column_stack([centre[0] + DUCT_RADIUS_M * outward[:, 0], y,
                         centre[1] + DUCT_RADIUS_M * outward[:, 2]])
    pick = rng.integers(0, len(p), count)
    o = origin[pick]
    r = q - o
    d = np.linalg.norm(r, axis=1)
    facing = np.einsum("ij,ij->i", outward, -r) > 0.0
    keep = facing & (rng.random(count) < np.minimum(1.0, (REFERENCE_RANGE_M / d) ** 2))
    return (np.vstack([p, q[keep]]), np.vstack([origin, o[keep]]), np.vstack([ray, r[keep]]),
            np.concatenate([distance, d[keep]]))
