"""Imported tunnel meshes (OBJ, PLY, STL, GLB/glTF, OFF) remeshed to an even vertex spacing.

Models from CAD, photogrammetry or earlier projects come with any triangle sizes (long slivers
along a CAD sweep, millions of tiny photogrammetry triangles), while the concrete needs an even
spacing. The mesh is read with trimesh, checked (empty, NaN, units, holes), sampled densely and
uniformly over its area, and the samples are rebuilt exactly like a laser scan
(:func:`simulator.environment.scan.reconstruct`): an evenly spaced, region-labelled surface on
the tunnel's own axis, closed around the profile and at a face if the model has one.

Holes in the model (missing triangles, not the open tunnel ends) are refused unless asked to
be filled, because a model with holes is usually a broken export the user should know about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simulator.environment import scan
from simulator.environment.surface import Surface

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")
# Surface samples per output vertex: with 12 on average, a cell is left empty (and filled) with
# a Poisson chance of e^-12, about one in 160,000.
SAMPLES_PER_VERTEX = 12
MAX_SAMPLES = 12_000_000
# A boundary loop that runs at least this share of the way round the axis is a tunnel end.
END_LOOP_COVERAGE = 0.9


class MeshImportError(ValueError):
    """A mesh file that cannot become a tunnel surface (the message says why)."""


@dataclass
class ImportReport:
    """What the import found and did."""

    triangles_in: int = 0
    vertices_in: int = 0
    holes_in: int = 0
    samples: int = 0


def load_mesh(path: str | Path, units: str = "m") -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh, in metres.

    returns: vertices (n, 3) float64 metres, faces (m, 3) int64 (duplicate vertices merged)
    """
    import trimesh

    path = Path(path)
    scale = scan.units_scale(units)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshImportError(f"{path.name}: unknown mesh type {path.suffix!r} (use {', '.join(MESH_SUFFIXES)})")
    if not path.is_file():
        raise MeshImportError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise MeshImportError(f"{path}: the file is empty")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many types for a damaged file
        raise MeshImportError(f"{path.name}: not a readable mesh ({error})") from None
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    if len(faces) == 0 or len(vertices) < 3:
        raise MeshImportError(
            f"{path.name}: the file holds no triangles (a point cloud? build it with --from scan)"
        )
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices).all(axis=1)).sum())
        raise MeshImportError(f"{path.name}: {bad} vertices have NaN or infinite coordinates")
    merged = trimesh.Trimesh(vertices * scale, faces, process=True, validate=False)
    return np.asarray(merged.vertices, dtype=np.float64), np.asarray(merged.faces, dtype=np.int64)


def boundary_loops(faces: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Vertex indices of each connected set of boundary edges (edges of one triangle only)."""
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = unique[counts == 1]
    if len(boundary) == 0:
        return []
    graph = sparse.coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])),
                              shape=(n_vertices, n_vertices))
    _, label = connected_components(graph, directed=False)
    on_boundary = np.unique(boundary)
    groups = label[on_boundary]
    order = np.argsort(groups, kind="stable")
    splits = np.flatnonzero(np.diff(groups[order])) + 1
    return np.split(on_boundary[order], splits)


def sample_surface(vertices: np.ndarray, faces: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """Area-uniform random points on a mesh: (count, 3) float64, metres."""
    rng = np.random.default_rng(seed)
    corner = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]), axis=1)
    per_triangle = rng.multinomial(count, area / area.sum())
    tri = np.repeat(np.arange(len(faces)), per_triangle)
    a, b = rng.random(len(tri)), rng.random(len(tri))
    flip = a + b > 1.0
    a[flip], b[flip] = 1.0 - a[flip], 1.0 - b[flip]
    v = corner[tri]
    return v[:, 0] + a[:, None] * (v[:, 1] - v[:, 0]) + b[:, None] * (v[:, 2] - v[:, 0])


def _holes(vertices: np.ndarray, faces: np.ndarray, sample: np.ndarray) -> list[tuple[float, float]]:
    """Holes of the model as (size across in metres, chainage in metres), biggest first.

    A boundary loop that goes (nearly) all the way round the tunnel axis is an open tunnel end;
    any other is a hole. The axis is fitted to ``sample`` (points on the model), which also
    refuses a model in the wrong units or one that is not a tunnel.
    """
    centre = np.median(sample, axis=0)
    axis = scan.estimate_axis(sample[:, :2] - centre[:2], sample[:, 2] - centre[2])
    loops = boundary_loops(faces, len(vertices))
    holes = []
    for loop in loops:
        p = vertices[loop]
        c, u, v = axis.project(p[:, :2] - centre[:2], p[:, 2] - centre[2])
        sector = np.floor((np.arctan2(v, u) + math.pi) / (2 * math.pi) * 36).astype(np.int64) % 36
        if len(np.unique(sector)) / 36.0 >= END_LOOP_COVERAGE:
            continue
        size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
        holes.append((size, float(np.median(c) - axis.chainage[0])))
    return sorted(holes, reverse=True)


def import_mesh(
    path: str | Path,
    spacing: float = 0.05,
    units: str = "m",
    fill_holes: bool = False,
    name: str | None = None,
    progress: scan.Progress = scan._quiet,
) -> tuple[Surface, scan.ScanReport, ImportReport]:
    """Read a tunnel mesh and remesh it to an even spacing (see the module docstring).

    path       : the mesh file;  spacing : vertex spacing of the result, metres
    units      : the unit of the file's coordinates (m, cm, mm, ft, in)
    fill_holes : fill holes in the model instead of refusing it
    returns    : the surface, the reconstruction report and the import report
    """
    path = Path(path)
    progress("read", 0, 1)
    vertices, faces = load_mesh(path, units)
    progress("read", 1, 1)
    report = ImportReport(triangles_in=len(faces), vertices_in=len(vertices))
    corner = vertices[faces]
    area = float(0.5 * np.linalg.norm(np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]), axis=1).sum())
    if not area > 0.0:
        raise MeshImportError(f"{path.name}: the triangles have no area")
    count = int(np.clip(SAMPLES_PER_VERTEX * area / (spacing * spacing * math.sqrt(3) / 2), 20_000, MAX_SAMPLES))
    try:
        # A light sample first: wrong units, a non-tunnel or holes are refused before the
        # dense sampling, which for a model in millimetres would be enormous.
        preview = sample_surface(vertices, faces, min(count, 200_000), seed=1)
        holes = _holes(vertices, faces, preview)
        report.holes_in = len(holes)
        if holes and not fill_holes:
            size, chainage = holes[0]
            raise MeshImportError(
                f"{path.name}: the mesh has {len(holes)} hole{'s' if len(holes) > 1 else ''} in the "
                f"tunnel surface (the largest {size:.2f} m across, {chainage:.1f} m along the "
                "tunnel); repair the model, or pass --fill-holes to fill them from the surface around"
            )
        progress("sample", 0, 1)
        points = sample_surface(vertices, faces, count)
        progress("sample", 1, 1)
        report.samples = count
        surface, scan_report = scan.reconstruct(points, spacing=spacing, name=name or path.stem,
                                                source="import", progress=progress)
    except scan.ScanError as error:
        raise MeshImportError(f"{path.name}: {error}") from None
    surface.meta["recipe"] = {"builder": "import", "file": path.name, "units": units,
                              "spacing": spacing, "fill_holes": fill_holes}
    return surface, scan_report, report
