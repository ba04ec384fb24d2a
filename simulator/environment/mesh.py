"""The segmented tunnel mesh every other part works on: :class:`Environment`.

An Environment is a :class:`~simulator.environment.surface.Surface` that has been validated,
repaired where that is safe, and cut into **segments**: the bounding box is divided into a grid
of boxes and each box that holds geometry becomes a segment. Vertices are reordered so each
segment owns one contiguous range of them; triangles are sorted so each segment draws one
contiguous range, and inside a segment they are grouped in Morton order into small
**clusters** (a shallow, refittable bounding hierarchy the spray's ray caster culls with).
Per vertex it holds the rest geometry, the Voronoi (mixed) area, the concrete thickness and the
current, displaced geometry (``rest + thickness * rest_normal``). Segment and cluster bounds and
``seg_version`` are kept current by whoever moves vertices (the concrete engine updates only
what it touched; :meth:`Environment.set_thickness` redoes everything). Files are one ``.npz``
with the arrays and a JSON header that carries the metadata and a sha256 content hash.

This module holds the class and :class:`MeshError`; what it is built with lives beside it:
the checks and repairs of a surface in :mod:`~simulator.environment.repair`, the geometry
kernels in :mod:`~simulator.environment.geometry`, the file format in
:mod:`~simulator.environment.npzfile` and the region-selector grammar in
:mod:`~simulator.environment.selectors`. Finding an environment by file, content hash or
built-in name is :mod:`~simulator.environment.resolve`.
"""

from __future__ import annotations

import copy as _copy
import functools
import hashlib
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from simulator.environment import corners as _corners
from simulator.environment import geometry, npzfile, selectors
from simulator.environment.geometry import (
    cluster_bounds,
    cluster_vertices,
    edge_lengths,
    mixed_vertex_areas,
    range_bounds,
    renormalise,
    segment_and_order,
    segment_touch,
    vertex_faces,
    vertex_neighbours,
    vertex_normals,
)
from simulator.environment.repair import SurfaceError, check_shapes, repair_surface
from simulator.environment.surface import Surface

DEFAULT_SEGMENT_SIZE_M = 2.0
"""Edge of the segment grid boxes, metres (a design choice: a few thousand to ~10,000 vertices
per segment at 1-3 cm spacing, so a jet touches a handful of segments)."""

CLUSTER_FACES = 16
"""Triangles per culling cluster inside a segment. The cone cast tests a cluster's box before
its triangles: smaller clusters have tighter boxes that cull more, larger ones need fewer box
tests; this size made the cone cast fastest on the million-vertex tunnel of bench/concrete.py."""

TOUCHED_LOG = 1 << 16
"""Entries of the log of vertices the concrete engine moved (Environment.touched_log): about
three hundred steps of a 1024-ray jet, for readers that look every step or so."""

BLOCK_CLUSTERS = 8
"""Clusters per block, the level between segments and clusters in the culling hierarchy."""


class MeshError(ValueError):
    """A mesh that cannot become an Environment; the message says what is wrong and where."""


def _segment_grid(rest_vertices: np.ndarray, seg_vertex_ptr: np.ndarray, segment_size: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid of boxes the segments are the cells of (see ``segment_and_order``), found again
    from the rest vertices: (grid (dy, dx, dz) int32, each cell's segment or -1; seg_cell (k, 3)
    int64, each segment's cell as (x, y, z); frame (5,) float64: the grid's lowest corner (m),
    the box edge (m), and the reach (filled in with the bounds)). Segments are numbered in the
    grid's (y, x, z) order, so reading the grid row by row visits them in ascending order."""
    k = len(seg_vertex_ptr) - 1
    frame = np.zeros(5)
    frame[3] = segment_size
    if k == 0:
        return np.full((0, 0, 0), -1, dtype=np.int32), np.zeros((0, 3), dtype=np.int64), frame
    lo = rest_vertices.min(axis=0)
    frame[:3] = lo
    # every vertex lies in its segment's cell, so one vertex per segment names the cells
    cell = np.floor((rest_vertices[seg_vertex_ptr[:-1]] - lo) / segment_size).astype(np.int64)
    dims = cell.max(axis=0) + 1
    grid = np.full((dims[1], dims[0], dims[2]), -1, dtype=np.int32)
    grid[cell[:, 1], cell[:, 0], cell[:, 2]] = np.arange(k, dtype=np.int32)
    key = (cell[:, 1] * dims[0] + cell[:, 0]) * dims[2] + cell[:, 2]
    if (np.diff(key) <= 0).any():
        raise MeshError("the segments are not the cells of a grid of segment_size boxes in (y, x, z) order")
    grid.flags.writeable = False
    cell.flags.writeable = False
    return grid, cell, frame


def _cluster_counts(seg_face_ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """How many clusters and how many blocks each segment has, (k,) int64 each."""
    clusters = -(-np.diff(seg_face_ptr) // CLUSTER_FACES)
    return clusters, -(-clusters // BLOCK_CLUSTERS)


@functools.cache
def derived_key() -> str:
    """sha256 of the file format and of the source of this module, of the geometry kernels'
    and of the corner strips', hex: what marks the derived structures a cache file carries, so
    a change to the code that builds them is never served structures built by the old code."""
    digest = hashlib.sha256(f"{npzfile.FILE_FORMAT}/{npzfile.FILE_VERSION}".encode())
    for module in (__file__, geometry.__file__, _corners.__file__):
        digest.update(Path(module).read_bytes())
    return digest.hexdigest()


class Environment:
    """A segmented tunnel surface with its concrete layer; see the module docstring.

    Per vertex (n), reordered so each segment's vertices are one contiguous range:

    rest_vertices : (n, 3) float64, m          rest_normals : (n, 3) float64, unit
    vertex_area   : (n,) float64, m²           thickness    : (n,) float64, m of concrete
    vertices      : (n, 3) float64, m, current = rest_vertices + thickness * rest_normals
    normals       : (n, 3) float64, current unit normals (recomputed when read for the vertices
                    listed stale: normal_stale[:normal_stale_count[0]], marked in normal_stale_mark)
    region_id     : (n,) int32 into region_names;   chainage, girth : (n,) float64, m
    vertex_segment: (n,) int32
    touched_log   : (TOUCHED_LOG,) int32 ring of the vertices the concrete engine moved, entry i
                    of touched_total[0] at i % TOUCHED_LOG; touched_epoch[0] changes when they
                    move otherwise (set_thickness)

    Per triangle (m): faces (m, 3) int32, sorted so each segment's drawn triangles are
    contiguous; face_segment, face_cluster (m,) int32.

    Per segment (k): seg_vertex_ptr, seg_face_ptr (k+1,) int64 ranges; seg_touch_ptr (k+1,)
    int64 and seg_touch_idx int32: the triangles touching the segment's vertices;
    seg_cluster_ptr (k+1,) int64; seg_lo, seg_hi (k, 3) float64 current bounds of the segment's
    vertices and drawn triangles; seg_version (k,) int64, bumped whenever a segment's vertex
    positions or normals change; seg_lod_faces: list of (faces, ptr) coarser levels (faces
    index the same vertex array, ptr (k+1,) per segment). The grid the segments are the cells
    of, found again from the rest vertices on construction (not saved, not hashed): seg_grid
    (dy, dx, dz) int32 each cell's segment or -1, seg_cell (k, 3) int64 each segment's cell
    (x, y, z), seg_grid_frame (5,) float64 the grid's lowest corner and box edge (m) and how far
    any segment's current bounds reach beyond its cell (m; grows as the concrete engine refits,
    exact again after set_thickness).

    Per cluster (c, up to CLUSTER_FACES consecutive triangles of one segment): cluster_face_ptr
    (c+1,) int64; cluster_block (c,) int32; cluster_lo, cluster_hi (c, 3) float64 current bounds.
    Per block (b, up to BLOCK_CLUSTERS consecutive clusters of one segment): seg_block_ptr
    (k+1,) int64; block_cluster_ptr (b+1,) int64; block_lo, block_hi (b, 3) float64.

    Adjacency: vf_ptr (n+1,) int64, vf_idx (3m,) int32 (triangles of each vertex);
    vv_ptr (n+1,) int64, vv_idx int32 (neighbouring vertices).
    """

    def __init__(
        self,
        surface: Surface,
        seg_vertex_ptr: np.ndarray,
        seg_face_ptr: np.ndarray,
        segment_size: float,
        thickness: np.ndarray | None = None,
        content_hash: str | None = None,
        derived: dict[str, Any] | None = None,
    ) -> None:
        """Build the derived structures of an already repaired and ordered surface.

        Use :meth:`from_surface` or :meth:`load`; this constructor trusts its input (and
        ``content_hash``, the geometry's hash when the caller has just checked it, and
        ``derived``, the normals, areas, adjacency and edge statistics :meth:`load` has read
        from a cache file and checked, instead of computing them).
        """
        self.segment_size = float(segment_size)
        self.region_names: tuple[str, ...] = tuple(surface.region_names)
        self.meta: dict[str, Any] = dict(surface.meta)
        self.rest_vertices = surface.vertices
        self.faces = surface.faces
        self.region_id = surface.region_id
        self.chainage = surface.chainage
        self.girth = surface.girth
        self.seg_vertex_ptr = np.ascontiguousarray(seg_vertex_ptr, dtype=np.int64)
        self.seg_face_ptr = np.ascontiguousarray(seg_face_ptr, dtype=np.int64)
        self.content_hash = content_hash if content_hash is not None else npzfile.hash_geometry(surface)
        n, m, k = self.n_vertices, self.n_faces, self.n_segments

        self.vertex_segment = np.repeat(np.arange(k, dtype=np.int32), np.diff(self.seg_vertex_ptr))
        self.face_segment = np.repeat(np.arange(k, dtype=np.int32), np.diff(self.seg_face_ptr))
        self.derived_from_file = derived is not None
        if derived is not None:
            for name in npzfile.DERIVED_ARRAYS:
                setattr(self, name, derived[name])
            self.edge_length = dict(derived["edge_length"])
            self._corners: np.ndarray | None = derived["corners"]
            self._corners.flags.writeable = False
        else:
            self._corners = None  # found on first use (see corners)
            self.rest_normals = vertex_normals(self.rest_vertices, self.faces)
            self.vertex_area = mixed_vertex_areas(self.rest_vertices, self.faces)
            self.vf_ptr, self.vf_idx = vertex_faces(self.faces, n)
            self.vv_ptr, self.vv_idx = vertex_neighbours(self.faces, self.vf_ptr, self.vf_idx)
            lengths = edge_lengths(self.rest_vertices, self.vv_ptr, self.vv_idx)
            self.edge_length = {
                "min": float(lengths.min()), "median": float(np.median(lengths)),
                "mean": float(lengths.mean()), "max": float(lengths.max()),
            }
            self.seg_touch_ptr, self.seg_touch_idx = segment_touch(self.vf_ptr, self.vf_idx,
                                                                    self.seg_vertex_ptr, m)

        clusters, blocks = _cluster_counts(self.seg_face_ptr)
        self.seg_cluster_ptr = np.r_[0, np.cumsum(clusters)].astype(np.int64)
        starts = [np.arange(self.seg_face_ptr[s], self.seg_face_ptr[s + 1], CLUSTER_FACES) for s in range(k)]
        self.cluster_face_ptr = np.r_[np.concatenate(starts) if starts else np.zeros(0), m].astype(np.int64)
        self.face_cluster = np.repeat(
            np.arange(len(self.cluster_face_ptr) - 1, dtype=np.int32), np.diff(self.cluster_face_ptr)
        )
        self.seg_block_ptr = np.r_[0, np.cumsum(blocks)].astype(np.int64)
        starts = [np.arange(self.seg_cluster_ptr[s], self.seg_cluster_ptr[s + 1], BLOCK_CLUSTERS) for s in range(k)]
        self.block_cluster_ptr = np.r_[np.concatenate(starts) if starts else np.zeros(0),
                                       self.n_clusters].astype(np.int64)
        self.cluster_block = np.repeat(
            np.arange(len(self.block_cluster_ptr) - 1, dtype=np.int32), np.diff(self.block_cluster_ptr)
        )
        self.cluster_vertex_ptr, self.cluster_vertex, self.face_corner = cluster_vertices(
            self.faces, self.cluster_face_ptr, n)
        self.seg_lod_faces: list[tuple[np.ndarray, np.ndarray]] = []

        for name in ("rest_vertices", "faces", "region_id", "chainage", "girth", "seg_vertex_ptr",
                     "seg_face_ptr", "vertex_segment", "face_segment", "rest_normals", "vertex_area",
                     "vf_ptr", "vf_idx", "vv_ptr", "vv_idx", "seg_touch_ptr", "seg_touch_idx",
                     "seg_cluster_ptr", "cluster_face_ptr", "face_cluster", "seg_block_ptr",
                     "block_cluster_ptr", "cluster_block", "cluster_vertex_ptr", "cluster_vertex", "face_corner"):
            getattr(self, name).flags.writeable = False

        self.seg_version = np.zeros(k, dtype=np.int64)
        self.thickness = np.zeros(n)
        # vertices whose current normal is stale: the first normal_stale_count[0] of
        # normal_stale, each with normal_stale_mark set (the concrete engine lists those it moved;
        # reading ``normals`` recomputes them)
        self.normal_stale = np.empty(n, dtype=np.int32)
        self.normal_stale_mark = np.zeros(n, dtype=bool)
        self.normal_stale_count = np.zeros(1, dtype=np.int64)
        # the vertices the concrete engine moved, in the order it did: entry i (of touched_total[0]
        # ever written) at touched_log[i % TOUCHED_LOG]; touched_epoch[0] changes when vertices move
        # otherwise (set_thickness), so a reader that last looked in another epoch, or more than
        # TOUCHED_LOG entries ago, must compare everything
        self.touched_log = np.zeros(TOUCHED_LOG, dtype=np.int32)
        self.touched_total = np.zeros(1, dtype=np.int64)
        self.touched_epoch = np.zeros(1, dtype=np.int64)
        self.seg_grid, self.seg_cell, self.seg_grid_frame = _segment_grid(
            self.rest_vertices, self.seg_vertex_ptr, self.segment_size)
        rest_bounds = None if derived is None else derived.get("rest_bounds")
        self._set_thickness(np.zeros(n) if thickness is None else thickness, rest_bounds)

    # --- construction ---------------------------------------------------------------------

    @classmethod
    def from_surface(cls, surface: Surface, segment_size: float = DEFAULT_SEGMENT_SIZE_M) -> Environment:
        """Validate, repair, segment and reorder ``surface``.

        segment_size : edge of the segment grid boxes, metres
        Raises MeshError for a mesh that cannot be used; what was repaired is listed in
        ``meta["repairs"]`` (an empty list when nothing was needed).
        """
        if not (isinstance(segment_size, (int, float)) and math.isfinite(segment_size) and segment_size > 0):
            raise MeshError(f"segment_size must be a positive number of metres, got {segment_size!r}")
        try:
            repaired, repairs = repair_surface(surface)
        except SurfaceError as error:
            raise MeshError(str(error)) from None
        ordered, seg_vertex_ptr, seg_face_ptr = segment_and_order(repaired, float(segment_size))
        ordered.meta = {**ordered.meta, "repairs": repairs}
        return cls(ordered, seg_vertex_ptr, seg_face_ptr, segment_size)

    def save(self, path: str | Path, compress: bool = True, derived: bool = False) -> Path:
        """Write the environment (geometry, regions, segments, current thickness) to ``path``,
        whole or not at all (a file beside it, renamed over it).

        One ``.npz`` (the suffix is added when missing) holding the arrays and a JSON header
        with the metadata and the content hash; ``compress`` False stores the arrays as they are
        (larger, but mapped on load instead of inflated: for caches that are loaded often).
        ``derived`` also stores the normals, areas, adjacency and corner strips built from the geometry and,
        when there is no concrete, the bounds of the bare rock's clusters, blocks and segments,
        marked with :func:`derived_key` (the code that builds them): :meth:`load` takes them
        instead of rebuilding them while that code is unchanged (for caches: rebuilding them is
        most of the work of a load, which every session start pays). Returns the path written.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        header = {
            "format": npzfile.FILE_FORMAT, "version": npzfile.FILE_VERSION, "content_hash": self.content_hash,
            "region_names": list(self.region_names), "segment_size": self.segment_size, "meta": self.meta,
        }
        extra = {}
        if derived:
            header["derived"] = {"key": derived_key(), "edge_length": self.edge_length}
            extra = {name: getattr(self, name) for name in npzfile.DERIVED_ARRAYS}
            extra["corners"] = self.corners
            if not self.thickness.any():  # the bounds set_thickness gives this thickness
                at = self.rest_vertices + self.thickness[:, None] * self.rest_normals
                bounds = zip(npzfile.BOUNDS, self._bounds_of(at), strict=True)
                extra.update({"rest_" + name: value for name, value in bounds})
        arrays = dict(
            header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
            rest_vertices=self.rest_vertices, faces=self.faces, region_id=self.region_id,
            chainage=self.chainage, girth=self.girth, seg_vertex_ptr=self.seg_vertex_ptr,
            seg_face_ptr=self.seg_face_ptr, thickness=self.thickness, **extra,
        )
        npzfile.write(path, arrays, compress)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Environment:
        """Read an environment written by :meth:`save`; MeshError if it is not one or is corrupt."""
        path = Path(path)
        try:
            arrays = npzfile.read_arrays(path)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise MeshError(f"{path}: not a readable environment file ({error})") from None
        needed = ("header", "rest_vertices", "faces", "region_id", "chainage", "girth",
                  "seg_vertex_ptr", "seg_face_ptr", "thickness")
        missing = [key for key in needed if key not in arrays]
        if missing:
            raise MeshError(f"{path}: not an environment file (missing {', '.join(missing)})")
        try:
            header = json.loads(arrays["header"].tobytes().decode())
            if header.get("format") != npzfile.FILE_FORMAT or header.get("version") != npzfile.FILE_VERSION:
                raise MeshError(
                    f"{path}: unsupported file format {header.get('format')!r} version {header.get('version')!r}"
                )
            surface = Surface(
                arrays["rest_vertices"], arrays["faces"], arrays["region_id"], header["region_names"],
                arrays["chainage"], arrays["girth"], header["meta"],
            )
            segment_size = float(header["segment_size"])
        except (KeyError, TypeError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise MeshError(f"{path}: damaged header ({error})") from None
        try:
            check_shapes(surface)
        except SurfaceError as error:
            raise MeshError(str(error)) from None
        if not np.isfinite(surface.vertices).all():
            raise MeshError(f"{path}: vertices contain NaN or infinite values")
        actual = npzfile.hash_geometry(surface)
        if actual != header.get("content_hash"):
            raise MeshError(
                f"{path}: content hash mismatch (header says {header.get('content_hash')}, the geometry "
                f"hashes to {actual}); the file is corrupt or was edited"
            )
        n, m = len(surface.vertices), len(surface.faces)
        vptr, fptr, thickness = arrays["seg_vertex_ptr"], arrays["seg_face_ptr"], arrays["thickness"]
        for name, ptr, total in (("seg_vertex_ptr", vptr, n), ("seg_face_ptr", fptr, m)):
            if ptr.ndim != 1 or len(ptr) < 2 or ptr[0] != 0 or ptr[-1] != total or (np.diff(ptr) < 0).any():
                raise MeshError(f"{path}: {name} does not describe contiguous segments")
        if len(vptr) != len(fptr):
            raise MeshError(f"{path}: seg_vertex_ptr and seg_face_ptr disagree on the segment count")
        if thickness.shape != (n,) or not np.isfinite(thickness).all():
            raise MeshError(f"{path}: thickness must be {n} finite values")
        clusters, blocks = _cluster_counts(fptr)
        derived = npzfile.checked_derived(header.get("derived"), arrays, derived_key(), n, m, len(fptr) - 1,
                                          int(clusters.sum()), int(blocks.sum()))
        return cls(surface, vptr, fptr, segment_size, thickness=thickness, content_hash=actual,
                   derived=derived)

    @property
    def corners(self) -> np.ndarray:
        """(n,) bool, read-only: the vertices of the corner strips, where the walls and the
        crown meet the face and the walls the invert
        (:func:`simulator.environment.corners.corner_mask`). They depend only on the rest
        geometry and the regions: found on first use, or read from a cache file, which carries
        them with its other derived structures (finding them is slow next to a cached load, so
        only an environment that uses them pays for it)."""
        if self._corners is None:
            mask = _corners.corner_mask(self.rest_vertices, self.region_id, self.region_names)
            mask.flags.writeable = False
            self._corners = mask
        return self._corners

    def copy(self) -> Environment:
        """An Environment sharing this one's (read-only) geometry with its own concrete state."""
        other = _copy.copy(self)
        other.meta = _copy.deepcopy(self.meta)
        for name in ("normal_stale", "normal_stale_mark", "normal_stale_count", "touched_log", "touched_total",
                     "touched_epoch", "thickness", "vertices",
                     "normals", "seg_lo", "seg_hi", "block_lo", "block_hi", "cluster_lo", "cluster_hi",
                     "seg_version", "seg_grid_frame"):
            setattr(other, name, getattr(self, name).copy())
        return other

    # --- concrete state -------------------------------------------------------------------

    @property
    def normals(self) -> np.ndarray:
        """(n, 3) float64 current unit normals (area-weighted). Those of vertices that moved
        since the last read are recomputed first, from the current positions: the concrete
        engine only lists them, since nothing in a spray step reads them."""
        count = int(self.normal_stale_count[0])
        if count:
            renormalise(self.vertices, self.faces, self.vf_ptr, self.vf_idx, self._normals, self.normal_stale,
                         self.normal_stale_mark, count)
            self.normal_stale_count[0] = 0
        return self._normals

    @normals.setter
    def normals(self, normals: np.ndarray) -> None:
        self._normals = normals
        self.normal_stale_mark[self.normal_stale[:int(self.normal_stale_count[0])]] = False
        self.normal_stale_count[0] = 0

    def set_thickness(self, thickness: np.ndarray | float) -> None:
        """Set the concrete thickness everywhere and bring positions, normals and bounds up to date.

        thickness : (n,) float64 or a scalar, metres, >= 0
        Every segment's version is bumped. (The concrete engine updates incrementally instead.)
        """
        self._set_thickness(thickness, None)

    def _set_thickness(self, thickness: np.ndarray | float, rest_bounds: tuple[np.ndarray, ...] | None) -> None:
        """:meth:`set_thickness`, taking the bounds from ``rest_bounds`` (the :data:`~simulator.environment.npzfile.BOUNDS`
        arrays, this Environment's own, checked) when the thickness is zero everywhere: the
        bounds :meth:`refresh_bounds` gives then, saved with a cache file."""
        values = np.broadcast_to(np.asarray(thickness, dtype=np.float64), (self.n_vertices,))
        if not np.isfinite(values).all() or (values < 0).any():
            raise ValueError("thickness must be finite and not negative")
        self.thickness = np.array(values, dtype=np.float64)
        self.vertices = self.rest_vertices + self.thickness[:, None] * self.rest_normals
        bare = not self.thickness.any()
        if not bare:
            self.normals = vertex_normals(self.vertices, self.faces)
        else:
            self.normals = self.rest_normals.copy()
        if bare and rest_bounds is not None:
            for name, value in zip(npzfile.BOUNDS, rest_bounds, strict=True):
                setattr(self, name, value)
            self._fit_grid_reach()
        else:
            self.refresh_bounds()
        self.seg_version += 1
        self.touched_epoch += 1

    def reset_concrete(self) -> None:
        """Remove all concrete: thickness zero, geometry back at rest."""
        self.set_thickness(0.0)

    def refresh_bounds(self) -> None:
        """Recompute every cluster's, block's and segment's bounds from the current vertices."""
        for name, value in zip(npzfile.BOUNDS, self._bounds_of(self.vertices), strict=True):
            setattr(self, name, value)
        self._fit_grid_reach()

    def _fit_grid_reach(self) -> None:
        """Set seg_grid_frame[4]: how far any segment's current bounds reach beyond its grid cell, m."""
        frame = self.seg_grid_frame
        cell_lo = frame[:3] + self.seg_cell * frame[3]
        over = np.maximum(cell_lo - self.seg_lo, self.seg_hi - (cell_lo + frame[3]))
        frame[4] = max(0.0, float(over.max())) if len(over) else 0.0

    def _bounds_of(self, vertices: np.ndarray) -> tuple[np.ndarray, ...]:
        """The :data:`~simulator.environment.npzfile.BOUNDS` arrays of this mesh with its vertices at ``vertices`` (n, 3), m."""
        cluster_lo, cluster_hi = cluster_bounds(vertices, self.faces, self.cluster_face_ptr)
        block_lo = np.minimum.reduceat(cluster_lo, self.block_cluster_ptr[:-1], axis=0)
        block_hi = np.maximum.reduceat(cluster_hi, self.block_cluster_ptr[:-1], axis=0)
        vlo, vhi = range_bounds(vertices, self.seg_vertex_ptr)
        blo, _ = range_bounds(block_lo, self.seg_block_ptr)
        _, bhi = range_bounds(block_hi, self.seg_block_ptr)
        return cluster_lo, cluster_hi, block_lo, block_hi, np.minimum(vlo, blo), np.maximum(vhi, bhi)

    # --- queries --------------------------------------------------------------------------

    @property
    def n_vertices(self) -> int:
        return len(self.rest_vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def n_segments(self) -> int:
        return len(self.seg_vertex_ptr) - 1

    @property
    def n_clusters(self) -> int:
        return len(self.cluster_face_ptr) - 1

    @property
    def n_blocks(self) -> int:
        return len(self.block_cluster_ptr) - 1

    @property
    def spacing(self) -> float:
        """Mean edge length of the rest mesh, metres."""
        return self.edge_length["mean"]

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo (3,), hi (3,)) of the current vertices, metres."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    @property
    def total_area(self) -> float:
        """Area of the rest surface, m²."""
        return float(self.vertex_area.sum())

    @property
    def repairs(self) -> list[str]:
        """What :meth:`from_surface` repaired, one sentence each (empty when nothing)."""
        return list(self.meta.get("repairs", []))

    def concrete_volume(self, mask: np.ndarray | None = None) -> float:
        """Concrete on the surface (thickness times Voronoi area), m³, optionally over ``mask``."""
        volume = self.thickness * self.vertex_area
        return float(volume.sum() if mask is None else volume[mask].sum())

    def region_mask(self, selector: str | None) -> np.ndarray:
        """Vertices selected by ``selector``, (n,) bool (the grammar of
        :mod:`simulator.environment.selectors`: e.g. ``"left_wall"``, ``"left_wall+crown"``,
        ``"left_wall&chainage:2-6"``; None or ``""`` selects everything). Raises
        :class:`~simulator.environment.selectors.SelectorError` naming the known regions."""
        return selectors.region_mask(selector, self.region_names, self.region_id, self.chainage)

    def summary(self) -> dict[str, Any]:
        """Sizes, spacing and bounds as a JSON-friendly dict (for CLI output and logs)."""
        lo, hi = self.bounds
        return {
            "vertices": self.n_vertices, "faces": self.n_faces, "segments": self.n_segments,
            "clusters": self.n_clusters, "area_m2": self.total_area, "edge_length_m": self.edge_length,
            "bounds_m": [lo.tolist(), hi.tolist()], "regions": list(self.region_names),
            "content_hash": self.content_hash, "repairs": self.repairs,
        }
