"""The robot's drawn shapes: meshes built at load from the dimensions a URDF visual gives.

A URDF ``<visual>`` may name one of these builders instead of a primitive::

    <geometry><mesh filename="soe:boom_section" scale="0.45 4.9 0.5"/></geometry>

``scale`` is then the part's overall size in its visual frame (x across, y along, z up for
the carrier and boom parts; wheels, the turret and the nozzle head are round about their
visual frame's z, like a URDF cylinder: ``scale`` = diameter, diameter, length). Nothing is
read from a file: each builder makes the shape from these three numbers with trimesh, so a
model's proportions follow its URDF and no mesh files are shipped. Meshes are for drawing
only: collisions, contact and kinematics use the URDF's ``<collision>`` primitives.

:func:`mesh_triangles` gives a builder's triangles (position and normal per corner) in the
visual frame; normals are smooth across the curved faces and split at the hard edges.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache

import numpy as np
import trimesh

MESH_SCHEME = "soe:"  # a URDF mesh filename naming a builder here (no file is read)
HARD_EDGE_DEG = 35.0  # faces meeting at more than this show a hard edge (split normals)
ROUND_SECTIONS = 24  # segments around a wheel, the turret or the nozzle head


def _hull(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64))


def _chamfered(size, chamfer: float) -> trimesh.Trimesh:
    """A box of ``size`` (3,) centred on the origin with every edge cut by ``chamfer`` m."""
    half = np.asarray(size, dtype=np.float64) / 2
    c = min(chamfer, *(half * 0.45))
    points = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                s = np.array([sx, sy, sz])
                for axis in range(3):  # the corner cut back along each axis in turn
                    p = half.copy()
                    p[[a for a in range(3) if a != axis]] -= c
                    points.append(s * p)
    return _hull(points)


def _box(size, centre=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=size, transform=trimesh.transformations.translation_matrix(centre))


def _cylinder(radius: float, length: float, axis: str = "z", centre=(0.0, 0.0, 0.0),
              sections: int = ROUND_SECTIONS) -> trimesh.Trimesh:
    turn = {"z": np.eye(4), "x": trimesh.transformations.rotation_matrix(math.pi / 2, (0, 1, 0)),
            "y": trimesh.transformations.rotation_matrix(-math.pi / 2, (1, 0, 0))}[axis]
    mesh = trimesh.creation.cylinder(radius=radius, height=length, sections=sections)
    mesh.apply_transform(trimesh.transformations.translation_matrix(centre) @ turn)
    return mesh


def _lathe(profile, axis: str = "z") -> trimesh.Trimesh:
    """A closed solid of revolution of ``profile`` ((radius, height) pairs from the axis out
    and back to it) about ``axis``."""
    mesh = trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=ROUND_SECTIONS)
    if axis == "y":
        mesh.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, (1, 0, 0)))
    return mesh


def _join(*meshes: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.util.concatenate(list(meshes))


# --- the builders: size = (x, y, z) extents of the visual, metres ------------------------------


def chassis(size) -> trimesh.Trimesh:
    """The carrier's frame: a long slab whose ends slope up underneath (approach angles), with
    chamfered corners."""
    w, length, h = size
    c = min(w, h) * 0.12
    top, bottom = length / 2, length / 2 - h * 0.55
    points = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            points += [(sx * (w / 2 - c), sy * top, h / 2), (sx * w / 2, sy * (top - c), h / 2 - c),
                       (sx * w / 2, sy * top, h * 0.05), (sx * w / 2, sy * bottom, -h / 2),
                       (sx * (w / 2 - c), sy * (bottom - c * 0.5), -h / 2)]
    return _hull(points)


def boom_section(size) -> trimesh.Trimesh:
    """An outer boom section: a welded box section with chamfered edges, the pivot boss across
    its root end."""
    w, length, h = size
    body = _chamfered(size, min(w, h) * 0.16)
    boss = _cylinder(h * 0.5, w * 1.2, "x", (0.0, -length / 2 + h * 0.5, 0.0))
    return _join(body, boss)


def tele_section(size) -> trimesh.Trimesh:
    """A telescopic (inner) section: a slimmer box section ending in the knuckle that carries
    the next joint."""
    w, length, h = size
    body = _chamfered((w, length - h * 0.3, h), min(w, h) * 0.12)
    body.apply_translation((0.0, -h * 0.15, 0.0))
    knuckle = _cylinder(h * 0.55, w * 1.25, "x", (0.0, length / 2 - h * 0.55, 0.0))
    head = _chamfered((w * 1.1, h * 0.9, h * 1.1), h * 0.12)
    head.apply_translation((0.0, length / 2 - h * 0.9, 0.0))
    return _join(body, knuckle, head)


def lift_ram(size) -> trimesh.Trimesh:
    """A hydraulic ram along y: the barrel over the first 60 %, the chromed rod beyond."""
    d, length, _ = size
    barrel = _cylinder(d / 2, length * 0.6, "y", (0.0, -length * 0.2, 0.0), 16)
    rod = _cylinder(d * 0.3, length * 0.4, "y", (0.0, length * 0.3, 0.0), 12)
    eye = _cylinder(d * 0.45, d * 0.9, "x", (0.0, length / 2 - d * 0.4, 0.0), 12)
    return _join(barrel, rod, eye)


def turret(size) -> trimesh.Trimesh:
    """The slewing turret (round about z): slew ring, housing and the two cheek plates that
    hold the boom's pivot above it."""
    d, _, h = size
    ring = _cylinder(d / 2, h * 0.35, "z", (0.0, 0.0, -h / 2 + h * 0.175))
    housing = _lathe([(0, -h / 2 + h * 0.35), (d * 0.44, -h / 2 + h * 0.35), (d * 0.36, h / 2), (0, h / 2)])
    cheeks = [_chamfered((d * 0.09, d * 0.55, h * 1.3), d * 0.03) for _ in range(2)]
    for side, cheek in zip((-1, 1), cheeks, strict=True):
        cheek.apply_translation((side * d * 0.3, 0.0, h / 2 + h * 0.15))
    pin = _cylinder(h * 0.14, d * 0.72, "x", (0.0, 0.0, h / 2))
    return _join(ring, housing, *cheeks, pin)


def wheel(size) -> trimesh.Trimesh:
    """A tyre (round about z): rounded shoulders, a grooved tread."""
    d, _, width = size
    r, half = d / 2, width / 2
    shoulder = width * 0.22
    profile = [(0.0, -half), (r - shoulder, -half)]
    for k in range(1, 5):  # the rounded shoulder
        a = k / 5 * math.pi / 2
        profile.append((r - shoulder + shoulder * math.sin(a), -half + shoulder * (1 - math.cos(a))))
    for k, z in enumerate(np.linspace(-half + shoulder, half - shoulder, 7)):
        profile.append((r - (0.025 * d if k % 2 else 0.0), z))  # circumferential grooves
    for k in range(4, 0, -1):
        a = k / 5 * math.pi / 2
        profile.append((r - shoulder + shoulder * math.sin(a), half - shoulder * (1 - math.cos(a))))
    profile += [(r - shoulder, half), (0.0, half)]
    return _lathe(profile)


def wheel_rim(size) -> trimesh.Trimesh:
    """The rim and hub inside a tyre (round about z), standing slightly proud of it."""
    d, _, width = size
    r, half = d / 2, width / 2
    return _lathe([(0, -half), (r * 0.55, -half), (r * 0.62, -half * 0.8), (r * 0.62, half * 0.8),
                   (r * 0.55, half), (r * 0.2, half * 1.08), (0, half * 1.08)])


def cab(size) -> trimesh.Trimesh:
    """The operator's cab: a shell narrowing to the roof, with a roof overhang."""
    w, length, h = size
    body = _hull([(sx * w / 2 * k, sy * length / 2 * k, z) for sx in (-1, 1) for sy in (-1, 1)
                  for z, k in ((-h / 2, 1.0), (h * 0.38, 0.93))])
    roof = _chamfered((w * 0.97, length * 0.96, h * 0.12), h * 0.03)
    roof.apply_translation((0.0, -length * 0.01, h * 0.44))
    return _join(body, roof)


def cab_glass(size) -> trimesh.Trimesh:
    """The cab's window band, just proud of the shell of :func:`cab` of the same size."""
    w, length, h = size
    z0, z1 = -h * 0.08, h * 0.36

    def k(z):  # the shell's taper at height z
        return 1.0 + (0.93 - 1.0) * (z + h / 2) / (h * 0.88)

    return _hull([(sx * (w / 2 * k(z) + 0.012), sy * (length / 2 * k(z) + 0.012), z)
                  for sx in (-1, 1) for sy in (-1, 1) for z in (z0, z1)])


def hood(size) -> trimesh.Trimesh:
    """The power pack's hood: a box with a sloped, chamfered top."""
    w, length, h = size
    return _hull([(sx * w / 2 * k, sy * length / 2 * k, z) for sx in (-1, 1) for sy in (-1, 1)
                  for z, k in ((-h / 2, 1.0), (h * 0.25, 1.0), (h / 2, 0.85))])


def hopper(size) -> trimesh.Trimesh:
    """The concrete pump's hopper: wide at the top, narrow at the bottom, with a rim."""
    w, length, h = size
    bowl = _hull([(sx * w / 2 * k, sy * length / 2 * k, z) for sx in (-1, 1) for sy in (-1, 1)
                  for z, k in ((-h / 2, 0.55), (h * 0.4, 1.0))])
    rim = _chamfered((w * 1.04, length * 1.04, h * 0.12), h * 0.03)
    rim.apply_translation((0.0, 0.0, h * 0.44))
    return _join(bowl, rim)


def rotator(size) -> trimesh.Trimesh:
    """The nozzle head (round about z, its rotation axis): the rotator drum with a flange at
    each end and the drive motor at its side."""
    d, _, length = size
    r = d / 2
    drum = _lathe([(0, -length / 2), (r, -length / 2), (r, -length * 0.35), (r * 0.85, -length * 0.3),
                   (r * 0.85, length * 0.3), (r, length * 0.35), (r, length / 2), (0, length / 2)])
    motor = _cylinder(r * 0.35, length * 0.7, "z", (r * 1.05, 0.0, 0.0), 12)
    return _join(drum, motor)


def nozzle(size) -> trimesh.Trimesh:
    """The spray nozzle along y: a flanged pipe narrowing to the mouth."""
    d, length, _ = size
    r, half = d / 2, length / 2
    return _lathe([(0, -half), (r, -half), (r, -half + length * 0.1), (r * 0.6, -half + length * 0.14),
                   (r * 0.6, half - length * 0.35), (r * 0.42, half - length * 0.05),
                   (r * 0.5, half - length * 0.05), (r * 0.5, half), (0, half)], axis="y")


BUILDERS: dict[str, Callable[[tuple[float, float, float]], trimesh.Trimesh]] = {
    f.__name__: f for f in (chassis, boom_section, tele_section, lift_ram, turret, wheel, wheel_rim,
                            cab, cab_glass, hood, hopper, rotator, nozzle)
}


def builder_name(filename: str) -> str | None:
    """The builder a URDF mesh ``filename`` names (``soe:NAME``), or None if it names none."""
    if not filename.startswith(MESH_SCHEME):
        return None
    name = filename[len(MESH_SCHEME):]
    return name if name in BUILDERS else None


def _corner_normals(mesh: trimesh.Trimesh, hard_edge_deg: float) -> np.ndarray:
    """(faces, 3, 3) normal of each triangle corner: the area-weighted mean of the faces at
    that vertex within ``hard_edge_deg`` of the triangle's own face (hard edges stay sharp)."""
    faces = mesh.faces
    normals = mesh.face_normals
    areas = mesh.area_faces
    around = mesh.vertex_faces[faces.ravel()]  # (3m, k) faces at each corner's vertex, -1 padded
    own = np.repeat(np.arange(len(faces)), 3)
    neighbour = normals[np.maximum(around, 0)]  # (3m, k, 3)
    close = np.einsum("ckj,cj->ck", neighbour, normals[own]) >= math.cos(math.radians(hard_edge_deg))
    weight = np.where((around >= 0) & close, areas[np.maximum(around, 0)], 0.0)
    summed = np.einsum("ck,ckj->cj", weight, neighbour) + normals[own] * 1e-12
    summed /= np.linalg.norm(summed, axis=1, keepdims=True)
    return summed.reshape(-1, 3, 3)


@cache
def mesh_triangles(name: str, size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(positions (t, 3), normals (t, 3)) of builder ``name`` at ``size`` (3,) m: three rows
    per triangle, wound counter-clockwise seen from outside, in the visual frame."""
    if name not in BUILDERS:
        raise KeyError(f"no visual mesh {name!r}; meshes: {', '.join(sorted(BUILDERS))}")
    if len(size) != 3 or not all(math.isfinite(s) and s > 0 for s in size):
        raise ValueError(f"visual mesh {name!r}: size must be three positive lengths, not {size}")
    mesh = BUILDERS[name](tuple(float(s) for s in size))
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.fix_normals(multibody=True)
    corners = _corner_normals(mesh, HARD_EDGE_DEG)
    positions = mesh.vertices[mesh.faces]
    return positions.reshape(-1, 3).copy(), corners.reshape(-1, 3).copy()
