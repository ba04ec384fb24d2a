"""The tunnel surface on the GPU: vertex buffers kept in step with the concrete, culled draws.

An :class:`~simulator.environment.mesh.Environment` stores each segment's vertices as one
contiguous range and its triangles as one contiguous run of faces, and bumps
``seg_version[s]`` whenever segment ``s`` moves. :class:`SurfaceBuffers` keeps one interleaved
vertex buffer (position, normal, coat code: 7 float32) and writes only the ranges of segments
whose version changed since the last upload. The seventh float is the *coat code*: the
thickness (m) for a vertex inside the assessed region, ``-1 - thickness`` outside it, so the
overlay's region needs no vertex stream of its own. Drawing culls segments against a frustum with their
current bounds and picks a level of detail per segment by its distance from the eye; runs of
consecutive segments at the same level are merged into one draw call. When the environment
carries no coarser levels (``seg_lod_faces`` empty), two are made here by vertex clustering
(:func:`cluster_lod`): they index the same vertex buffer, so they follow the concrete too.
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from simulator.render.camera import boxes_visible

VERTEX_FORMAT = "3f 3f 1f"
VERTEX_ATTRIBUTES = ("in_position", "in_normal", "in_coat")
FLOATS_PER_VERTEX = 7


@dataclass(frozen=True)
class DrawStats:
    """What one culled draw of the surface did."""

    segments_drawn: int
    triangles: int
    calls: int


def cluster_lod(vertices: np.ndarray, faces: np.ndarray, face_ptr: np.ndarray, cell: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """A coarser level of detail by vertex clustering on a grid of ``cell`` metres.

    Every vertex is replaced by the first vertex of its grid cell; triangles that collapse are
    dropped. The grid is global, so neighbouring segments collapse their shared edges alike.
    vertices : (n, 3) float64 m; faces : (m, 3) int32 sorted by segment; face_ptr : (k+1,)
    Returns (faces (m', 3) int32, ptr (k+1,) int64), still sorted by segment.
    """
    cells = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    _, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
    representative = first[inverse.ravel()].astype(np.int32)
    coarse = representative[faces]
    keep = ((coarse[:, 0] != coarse[:, 1]) & (coarse[:, 1] != coarse[:, 2])
            & (coarse[:, 0] != coarse[:, 2]))
    segment = np.repeat(np.arange(len(face_ptr) - 1), np.diff(face_ptr))
    ptr = np.searchsorted(segment[keep], np.arange(len(face_ptr)), side="left").astype(np.int64)
    return np.ascontiguousarray(coarse[keep]), ptr


def runs(indices: np.ndarray) -> list[tuple[int, int]]:
    """Split sorted integer ``indices`` (k,) into runs of consecutive values: [(start, stop)]."""
    if indices.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(indices) != 1) + 1
    starts = np.concatenate(([indices[0]], indices[breaks]))
    stops = np.concatenate((indices[breaks - 1] + 1, [indices[-1] + 1]))
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


class SurfaceBuffers:
    """GPU copy of an environment's surface (see the module docstring).

    env      : the Environment (read: vertices, normals, thickness, faces, seg_* arrays)
    assessed : (n,) bool or None; vertices the thickness overlay colours when it is limited to
               the assessed region (None: all)
    lod_distances : metres from the eye beyond which a segment draws at LOD 1, LOD 2
    """

    LOD_CELLS = (2.0, 4.0)  # made levels: grid cells of this many times the median edge

    def __init__(self, ctx: moderngl.Context, env, assessed: np.ndarray | None = None,
                 lod_distances: tuple[float, float] = (8.0, 16.0)) -> None:
        self.ctx = ctx
        self.env = env
        self.lod_distances = lod_distances
        n = len(env.vertices)
        self.vertex_buffer = ctx.buffer(reserve=n * FLOATS_PER_VERTEX * 4, dynamic=True)
        mask = np.ones(n, dtype=np.float32) if assessed is None else np.asarray(assessed, np.float32)
        if mask.shape != (n,):
            raise ValueError(f"assessed mask has shape {mask.shape}, expected ({n},)")
        self.assessed = mask > 0.5
        self.vertex_ptr = np.asarray(env.seg_vertex_ptr, dtype=np.int64)
        self.levels: list[tuple[moderngl.Buffer, np.ndarray]] = [
            (ctx.buffer(np.ascontiguousarray(env.faces, dtype=np.int32).tobytes()),
             np.asarray(env.seg_face_ptr, dtype=np.int64))]
        levels = list(getattr(env, "seg_lod_faces", None) or [])[:2]
        if not levels:
            edge = float(np.median(np.linalg.norm(
                env.rest_vertices[env.faces[:, 0]] - env.rest_vertices[env.faces[:, 1]], axis=1)))
            levels = [cluster_lod(np.asarray(env.rest_vertices), np.asarray(env.faces),
                                  self.levels[0][1], edge * factor) for factor in self.LOD_CELLS]
        for faces, ptr in levels:
            self.levels.append((ctx.buffer(np.ascontiguousarray(faces, dtype=np.int32).tobytes()),
                                np.asarray(ptr, dtype=np.int64)))
        self.uploaded_version = np.full(len(self.vertex_ptr) - 1, -1, dtype=np.int64)
        self._arrays: dict[tuple[int, int], moderngl.VertexArray] = {}
        self.sync()

    @property
    def segment_count(self) -> int:
        return len(self.vertex_ptr) - 1

    def sync(self) -> int:
        """Upload the vertex ranges of segments changed since the last call; returns vertices sent."""
        version = np.asarray(self.env.seg_version, dtype=np.int64)
        changed = np.flatnonzero(version != self.uploaded_version)
        sent = 0
        for first, last in runs(changed):
            start, stop = int(self.vertex_ptr[first]), int(self.vertex_ptr[last])
            block = np.empty((stop - start, FLOATS_PER_VERTEX), dtype=np.float32)
            block[:, 0:3] = self.env.vertices[start:stop]
            block[:, 3:6] = self.env.normals[start:stop]
            thickness = self.env.thickness[start:stop]
            block[:, 6] = np.where(self.assessed[start:stop], thickness, -1.0 - thickness)
            self.vertex_buffer.write(block.tobytes(), offset=start * FLOATS_PER_VERTEX * 4)
            sent += stop - start
        self.uploaded_version[changed] = version[changed]
        return sent

    def vertex_array(self, prog: moderngl.Program, level: int = 0) -> moderngl.VertexArray:
        """A vertex array of ``prog`` over these buffers at one level of detail (cached)."""
        key = (prog.glo, level)
        if key not in self._arrays:
            names = [name for name in VERTEX_ATTRIBUTES if name in prog]
            # attributes the program does not read are skipped as padding ("3x4" = 12 bytes)
            layout = " ".join(fmt if name in prog else f"{fmt[:-1]}x4"
                              for name, fmt in zip(VERTEX_ATTRIBUTES, VERTEX_FORMAT.split(), strict=True))
            self._arrays[key] = self.ctx.vertex_array(
                prog, [(self.vertex_buffer, layout, *names)], self.levels[level][0])
        return self._arrays[key]

    def visible(self, planes: np.ndarray) -> np.ndarray:
        """Indices (k,) of the segments whose current bounds touch the frustum ``planes`` (6, 4)."""
        return np.flatnonzero(boxes_visible(planes, np.asarray(self.env.seg_lo),
                                            np.asarray(self.env.seg_hi)))

    def levels_for(self, segments: np.ndarray, eye: np.ndarray | None) -> np.ndarray:
        """Level of detail (k,) int for each segment: 0 near the eye, coarser further away."""
        level = np.zeros(len(segments), dtype=np.int64)
        if eye is None or len(self.levels) == 1:
            return level
        centre = (np.asarray(self.env.seg_lo)[segments] + np.asarray(self.env.seg_hi)[segments]) / 2
        distance = np.linalg.norm(centre - eye, axis=1)
        for i, limit in enumerate(self.lod_distances[: len(self.levels) - 1]):
            level[distance > limit] = i + 1
        return level

    def draw(self, prog: moderngl.Program, planes: np.ndarray, eye: np.ndarray | None = None,
             min_level: int = 0) -> DrawStats:
        """Draw the visible segments with ``prog`` (its uniforms already set).

        min_level : the finest level of detail to use (shadow maps draw at level 1 and coarser)
        """
        segments = self.visible(planes)
        levels = np.clip(self.levels_for(segments, eye), min(min_level, len(self.levels) - 1),
                         len(self.levels) - 1)
        triangles = calls = 0
        for level in np.unique(levels):
            array = self.vertex_array(prog, int(level))
            ptr = self.levels[level][1]
            for first, last in runs(segments[levels == level]):
                start, stop = int(ptr[first]), int(ptr[last])
                if stop > start:
                    array.render(moderngl.TRIANGLES, vertices=(stop - start) * 3, first=start * 3)
                    triangles += stop - start
                    calls += 1
        return DrawStats(len(segments), triangles, calls)

    def release(self) -> None:
        for array in self._arrays.values():
            array.release()
        for buffer, _ in self.levels:
            buffer.release()
        self.vertex_buffer.release()
