"""The concrete engine: one spray step on an Environment, and the running material balance.

Each step while spraying, the nozzle pumps ``Q * dt`` of concrete as a cone of rays
(:mod:`simulator.concrete.jet`); every ray is cast against the current surface, its adhesion is
evaluated (:mod:`simulator.concrete.model`) with the distance to the current surface, the
concrete already there and the angle and orientation of the rock beneath (the rest normal: the
angle an operator sets against the rock, not the centimetre-scale slope of the fresh heap the
jet itself builds, which the plastic concrete does not keep), what sticks is spread over the
vertices around the hit and what does not is rebound; on floors the fresh layer slumps to the
slump angle; fresh layers beyond the sag limit fall out; bounds and segment versions of what moved are updated, and its normals are recomputed
when next read (:mod:`simulator.concrete.kernels`, ``Environment.normals``). The jet's rays
reach as far as anything can stick (``AdhesionModel.reach_m``); beyond, the concrete falls
short and counts as missed, which also keeps a jet aimed down the tunnel as cheap as one aimed
at the wall. The jet's axis is cast without that limit, for the hit point, the nozzle distance
and angle and the nozzle-in-rock check.

The balance holds exactly on every step: ``sprayed = adhered + rebound + fallout`` where
adhered is what stuck and stayed (net of this step's fall-out; it can be negative on a step
where an earlier layer falls), and rays that hit nothing or hit the back of the surface (nozzle
inside the rock) count as rebound and are reported separately. Overspray is the part of the
adhered concrete lying outside the assessed region or above the target thickness; per step it
is the change of that amount, so a fall of over-target concrete gives it back.

Same environment, inputs and seed give bit-identical results, on any number of threads
(``ConcreteEngine(threads=...)``; see :mod:`simulator.concrete.kernels`).
"""

from __future__ import annotations

import math
import statistics
import time
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from simulator.checkpoint import CheckpointError, StateReader, StateWriter
from simulator.concrete import kernels
from simulator.concrete.jet import golden_table, orthonormal_basis
from simulator.concrete.model import AdhesionModel, SpraySettings
from simulator.environment.mesh import Environment

# Share of the jet's mass hitting the back of the surface above which the nozzle is reported
# as inside the rock.
BLOCKED_SHARE = 0.5
# Bins per square root of candidate triangles in the caster's gnomonic grid: on the replay of a
# 10-minute drift session 2.0 to 3.0 measured equally fast and coarser grids slower, so the
# coarsest of the fast ones (bench/RESULTS.md).
GRID_SCALE = 2.0
# Triangles whose deposit candidates the engine gathers before it flushes them onto the layer
# (a 1024-ray jet hits a few hundred; more only bounds the workspace for very large jets).
POOL_TRIANGLES = 4096
# Entries of the candidate lists an engine keeps from step to step (a count and the list, about
# 13 entries a triangle: some 320,000 triangles; a ten-minute drift session hits 117,000). Once
# full, the triangles not yet kept are gathered afresh each step, with the same result.
CANDIDATE_CACHE = 1 << 22
# The most threads an engine can use: numba's thread pool (NUMBA_NUM_THREADS, by default the
# machine's cores).
MAX_THREADS = numba.config.NUMBA_NUM_THREADS
# The cast's sides as the split's arithmetic compares them (floats, as the kernel's aim row has them).
FRONT_SIDE = float(kernels.FRONT)
BACK_SIDE = float(kernels.BACK)


@dataclass(frozen=True)
class FalloutEvent:
    """A patch of fresh concrete that sagged and fell off.

    time_s : engine time of the fall, s;  position : (3,) area-weighted centre at rest, m
    volume_m3 : concrete that fell;  area_m2 : patch area;  vertices : vertices in the patch
    """

    time_s: float
    position: tuple[float, float, float]
    volume_m3: float
    area_m2: float
    vertices: int


class StepSplit(NamedTuple):
    """Where one step's concrete went (m³), and what the jet saw.

    sprayed_m3 = adhered_m3 + rebound_m3 + fallout_m3 (to rounding). overspray_m3 is part of
    adhered (see the module docstring). hit_point is where the jet's axis meets the surface
    (None when it hits nothing or the back of the surface), axis_distance_m and axis_angle_deg
    the nozzle's distance to it and the jet's angle off the rock's perpendicular there (nan
    likewise); mean_distance_m and mean_angle_deg are mass-weighted over the rays that hit the
    front of the surface within reach (nan when none did). missed_m3 (rays that hit nothing
    within reach) and blocked_m3 (rays that hit the back of the surface) are included in
    rebound_m3. nozzle_in_rock: the axis or most of the jet hit the back of the surface.

    A named tuple, made on every step: a frozen dataclass's constructor, which sets each of
    these fields through ``object.__setattr__``, cost several microseconds a step.
    """

    sprayed_m3: float = 0.0
    adhered_m3: float = 0.0
    rebound_m3: float = 0.0
    overspray_m3: float = 0.0
    fallout_m3: float = 0.0
    hit_rays: int = 0
    hit_point: np.ndarray | None = None
    mean_distance_m: float = math.nan
    mean_angle_deg: float = math.nan
    fallout_events: tuple[FalloutEvent, ...] = ()
    missed_rays: int = 0
    blocked_rays: int = 0
    missed_m3: float = 0.0
    blocked_m3: float = 0.0
    nozzle_in_rock: bool = False
    axis_distance_m: float = math.nan
    axis_angle_deg: float = math.nan


# the answer of every step that sprays nothing (the split is immutable, so one serves all)
NO_SPRAY = StepSplit()


@dataclass
class SprayTotals:
    """The cumulative balance of an engine (m³ unless named otherwise).

    distance_weight_m, angle_weight_deg and hit_weight accumulate the jet axis's distance and
    angle times the concrete sprayed, and that concrete, over the spraying steps whose axis
    met the front of the surface.
    """

    sprayed_m3: float = 0.0
    adhered_m3: float = 0.0
    rebound_m3: float = 0.0
    overspray_m3: float = 0.0
    fallout_m3: float = 0.0
    missed_m3: float = 0.0
    blocked_m3: float = 0.0
    steps: int = 0
    spray_steps: int = 0
    spray_time_s: float = 0.0
    hit_rays: int = 0
    missed_rays: int = 0
    blocked_rays: int = 0
    blocked_steps: int = 0
    fallout_events: int = 0
    distance_weight_m: float = 0.0
    angle_weight_deg: float = 0.0
    hit_weight: float = 0.0

    @property
    def mean_distance_m(self) -> float:
        """Mean nozzle-to-surface distance along the jet while spraying, weighted by volume, m."""
        return self.distance_weight_m / self.hit_weight if self.hit_weight > 0 else math.nan

    @property
    def mean_angle_deg(self) -> float:
        """Mean jet angle off the rock's perpendicular while spraying, weighted likewise, deg."""
        return self.angle_weight_deg / self.hit_weight if self.hit_weight > 0 else math.nan


def _floats(value: np.ndarray, name: str) -> tuple[np.ndarray, float, float, float]:
    """``value`` as a (3,) float64 array of finite numbers, and those numbers."""
    array = value if type(value) is np.ndarray and value.dtype == np.float64 else np.asarray(value, dtype=np.float64)
    if array.shape != (3,):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    x, y, z = array.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return array, x, y, z


def _vector(value: np.ndarray, name: str) -> np.ndarray:
    return _floats(value, name)[0]


def _checked_direction(value: np.ndarray) -> np.ndarray:
    """``value`` as a (3,) float64 array, checked to be a usable direction (not normalised)."""
    array, x, y, z = _floats(value, "jet_dir")
    if math.hypot(x, y, z) < 1e-12:
        raise ValueError("jet_dir must not be the zero vector")
    return array


def _direction(value: np.ndarray) -> np.ndarray:
    array = _checked_direction(value)
    return array / float(np.linalg.norm(array))


def _checked_threads(threads: int) -> int:
    if not isinstance(threads, int) or isinstance(threads, bool) or not 1 <= threads <= MAX_THREADS:
        raise ValueError(f"threads must be a whole number between 1 and {MAX_THREADS} (numba's thread "
                         f"count here), got {threads!r}")
    return threads


class _ThreadGuard:
    """Chooses, phase by phase, between the threaded and the serial spray kernel by their recent
    step times (both give the same bits). Threads pay only while a core is free: a parallel
    region waits for every thread, and where another process holds the cores that is a time
    slice each step, many times the serial step (bench/RESULTS.md). Threaded and serial phases
    alternate, and at the end of each the means of the last TRIAL threaded and PROBE serial
    step times decide the next (means, not medians: what a run costs is the sum of its steps,
    and a threaded step stalled now and then by a busy core costs it whole): while threads
    win, RECHECK threaded steps between PROBE serial ones (the run cut short at any multiple of
    TRIAL steps where threads lose); while they lose, TRIAL threaded steps between serial
    stretches that double each time (from RECHECK to MAX_SERIAL). The choice changes only the
    time a step takes."""

    TRIAL = 16
    PROBE = 8
    RECHECK = 256
    MAX_SERIAL = 8192

    def __init__(self) -> None:
        self.threaded_s: deque[float] = deque(maxlen=self.TRIAL)
        self.serial_s: deque[float] = deque(maxlen=self.PROBE)
        self.use_threads = True
        self.left = self.TRIAL
        self.backoff = self.RECHECK

    def record(self, seconds: float) -> None:
        """The time of the step just run in the current mode; moves on to the next phase."""
        (self.threaded_s if self.use_threads else self.serial_s).append(seconds)
        self.left -= 1
        known = len(self.serial_s) == self.PROBE
        # a long threaded run is checked every TRIAL steps and cut short once threads lose
        if self.left > 0 and not (self.use_threads and known and self.left % self.TRIAL == 0):
            return
        threads_win = known and statistics.fmean(self.threaded_s) < statistics.fmean(self.serial_s)
        if self.left > 0 and threads_win:
            return
        if self.use_threads:
            # threads winning (or no serial time yet): a short serial probe; else a serial stretch
            self.use_threads = False
            self.left = self.PROBE if threads_win or not known else self.backoff
            if known and not threads_win:
                self.backoff = min(2 * self.backoff, self.MAX_SERIAL)
        else:
            # threads winning: a long threaded run; else a short threaded trial
            self.use_threads = True
            self.left = self.RECHECK if threads_win else self.TRIAL
            if threads_win:
                self.backoff = self.RECHECK


class ConcreteEngine:
    """Sprays concrete onto ``env`` (which it updates in place) and keeps the balance.

    env     : the Environment to spray on (its thickness, vertices, normals, bounds and segment
              versions change as concrete builds up)
    model   : the adhesion and sag model;  rays : rays per step;  seed : seeds the ray jitter
    threads : threads the kernel of a spraying step may use, 1 to
              ``MAX_THREADS``; also the attribute ``threads``, which may be changed between
              steps. Any count gives bit-identical results. 1 (the default) runs the serial
              kernels: right for the station, where the renderer has the other core; more pays
              where the engine has a core to spare (a headless replay, grading). With more
              than one, the engine times its steps and falls back to the serial kernel while
              threads are slower (another process holding the cores); ``threaded_steps``
              counts the spraying steps that ran on threads.
    ``last_jet`` holds the last spraying step's (nozzle (3,), unit axis (3,), tan of the
    half-angle, ray_uv (N, 2), reach m): what :meth:`cast` takes to repeat that cast;
    ``last_cast_stats`` the cone cast's candidate segments, clusters, triangles and the (ray,
    triangle) pairs it gave the exact test.
    """

    def __init__(self, env: Environment, model: AdhesionModel | None = None, rays: int = 1024,
                 seed: int = 0, threads: int = 1) -> None:
        if not isinstance(rays, int) or not 1 <= rays <= 1_000_000:
            raise ValueError(f"rays must be a whole number between 1 and 1,000,000, got {rays!r}")
        self._threads = _checked_threads(threads)
        self._guard = _ThreadGuard()
        self.threaded_steps = 0
        self.env = env
        self.model = model if model is not None else AdhesionModel()
        self.rays = rays
        self.seed = seed
        n = env.n_vertices
        self.deposit_radius_m = max(self.model.deposit_radius_m, env.edge_length["mean"])
        # deposit candidates of the triangles hit in a step: each one's corners and their
        # one-ring, for up to POOL_TRIANGLES triangles at a time
        valence = int(np.diff(env.vv_ptr).max()) if n else 0
        self._max_candidates = 3 + 3 * valence
        slots = min(rays, POOL_TRIANGLES)
        self._pool = np.empty(max(slots * 16, self._max_candidates), dtype=np.int32)
        self._pool_ptr = np.zeros(slots + 1, dtype=np.int64)
        self._pool_xyz = np.zeros((7, len(self._pool)))
        self._pool_volume = np.zeros(len(self._pool))
        self._weight = np.zeros(len(self._pool))
        self._face_mark = np.zeros(env.n_faces, dtype=np.int64)
        # each hit triangle's candidates, kept from step to step (the jet hits mostly the same
        # triangles as the step before): where each triangle's list starts, -1 until it is hit
        self._cand_start = np.full(env.n_faces, -1, dtype=np.int32)
        self._cand_pool = np.zeros(CANDIDATE_CACHE, dtype=np.int32)
        self._cand_used = np.zeros(1, dtype=np.int64)
        self._face_slot = np.zeros(env.n_faces, dtype=np.int32)
        self._loose_ptr, self._loose = kernels.loose_vertices(env.faces, env.vertex_segment, env.face_segment,
                                                              env.seg_vertex_ptr)
        self._cluster_buf = np.empty(env.n_clusters, dtype=np.int32)
        self._everything = np.ones(n, dtype=bool)
        self._vertex_shape = (n,)
        self._visit = np.zeros(n, dtype=np.int64)
        self._touched_mark = np.zeros(n, dtype=np.int64)
        self._touched = np.empty(n, dtype=np.int32)
        self._delta = np.zeros(n)
        self._removed = np.zeros(n)
        self._cluster_mark = np.zeros(max(env.n_clusters, env.n_blocks), dtype=np.int64)
        self._segment_mark = np.zeros(env.n_segments, dtype=np.int64)
        self._tri = np.empty(rays + 1, dtype=np.int32)
        self._t = np.empty(rays + 1)
        self._bu = np.empty(rays + 1)
        self._bv = np.empty(rays + 1)
        self._side = np.empty(rays + 1, dtype=np.int8)
        self._ray_dir = np.empty((rays + 1, 3))
        # the deposit's per-ray rows and the rays of each hit triangle
        self._ray_out = np.empty((rays, kernels.RAY_COLUMNS))
        self._ray_slot = np.empty(rays, dtype=np.int32)
        self._slot_ray_ptr = np.zeros(slots + 2, dtype=np.int64)
        self._slot_rays = np.empty(rays, dtype=np.int32)
        # marks in the workspaces above compare against ever-growing stamps, never reset
        self._stamp = 1
        # one row more than the jet: the cast phase casts the jet's axis as row ``rays``
        self._ray_uv = np.zeros((rays + 1, 2))
        self._shares = np.zeros(rays)
        self._golden = golden_table(rays)
        self._draws = np.empty(rays + 1)
        self._basis = np.zeros((3, 3))
        self._aim_out = np.zeros(7)
        self._sums = np.zeros(11)
        self._stats = np.zeros(4, dtype=np.int64)
        self._fell = np.empty(n, dtype=np.int32)
        self._settings: SpraySettings | None = None
        self._params = np.zeros(14)
        self._set_time = self._sag_gain = 0.0
        self._axis_uv = np.zeros((1, 2))
        self._axis_dir = np.empty((1, 3))
        self._axis_out = (np.empty(1, dtype=np.int32), np.empty(1), np.empty(1), np.empty(1),
                          np.empty(1, dtype=np.int8))
        # the spray kernel's trailing arguments that never change, around fresh and fresh_time
        self._work_head = (self._golden, GRID_SCALE, self._loose_ptr, self._loose, self._cluster_buf)
        self._work_tail = (
            self._ray_uv, self._shares, self._basis, self._tri, self._t, self._bu, self._bv, self._side,
            self._ray_dir, self._visit, self._face_mark, self._face_slot, self._pool_ptr, self._pool, self._pool_xyz,
            self._pool_volume, self._max_candidates, self._delta, self._touched_mark, self._touched,
            self._removed, self._fell, self._cluster_mark, self._segment_mark, self._ray_out, self._ray_slot,
            self._slot_ray_ptr, self._slot_rays, self._weight, self._stats, self._aim_out, self._sums,
            self._cand_start, self._cand_pool, self._cand_used,
        )
        self.reset()

    def reset(self) -> None:
        """Forget the balance, the fresh-layer state and the clock (not the concrete on env)."""
        self._rng = np.random.default_rng(self.seed)
        self.time_s = 0.0
        self.fresh = np.zeros(self.env.n_vertices)
        self.fresh_time = np.zeros(self.env.n_vertices)
        self._totals = SprayTotals()
        self._last_stats = np.zeros(4, dtype=np.int64)
        self._last_nozzle: np.ndarray | None = None
        self._last_jet_shape: tuple[float, float] = (0.0, 0.0)

    def save_state(self, out: StateWriter) -> None:
        """Write what :meth:`load_state` needs to go on exactly as this engine would (the
        concrete itself is the Environment's)."""
        # the vertices concrete ever reached (each then has a time it was brought up to date,
        # one of the steps' times), their fresh layer, and that time as a place in a table
        touched = np.flatnonzero(self.fresh_time)
        times, codes = np.unique(self.fresh_time[touched], return_inverse=True)
        out.array("engine.touched", touched.astype(np.int32))
        out.array("engine.fresh", self.fresh[touched])
        out.array("engine.fresh_times", times)
        out.array("engine.fresh_time_code", codes.astype(np.int32))
        out.value("engine.rng", self._rng.bit_generator.state)
        out.value("engine.time_s", self.time_s)
        out.value("engine.stamp", self._stamp)
        out.value("engine.totals", dict(self._totals.__dict__))
        out.array("engine.last_stats", self._last_stats)
        out.value("engine.last_nozzle", None if self._last_nozzle is None else self._last_nozzle.tolist())
        out.value("engine.last_jet_shape", list(self._last_jet_shape))
        out.array("engine.basis", self._basis)
        out.array("engine.ray_uv", self._ray_uv)

    def load_state(self, state: StateReader) -> None:
        """Take the state :meth:`save_state` wrote (checked in full before anything changes).
        The workspaces and the kept candidate lists start afresh: they change no result."""
        n = self.env.n_vertices
        touched = state.index("engine.touched", n)
        fresh_values = state.array("engine.fresh", np.float64, touched.shape)
        times = state.array("engine.fresh_times", np.float64)
        codes = state.array("engine.fresh_time_code", np.int32, touched.shape)
        if len(fresh_values) and fresh_values.min() < 0.0:
            raise CheckpointError("engine.fresh", "a fresh layer below zero")
        if len(codes) and (codes.min() < 0 or codes.max() >= len(times)):
            raise CheckpointError("engine.fresh_time_code", f"places must lie within 0 .. {len(times) - 1}")
        fresh, fresh_time = np.zeros(n), np.zeros(n)
        fresh[touched] = fresh_values
        fresh_time[touched] = times[codes]
        rng = np.random.default_rng()
        try:
            rng.bit_generator.state = state.raw("engine.rng")
        except (TypeError, ValueError, KeyError) as error:
            raise CheckpointError("engine.rng", f"not this engine's generator state ({error})") from None
        time_s = state.number("engine.time_s", low=0.0)
        stamp = state.whole("engine.stamp", low=1, high=2 ** 60)
        totals = state.raw("engine.totals")
        fields = SprayTotals.__dataclass_fields__
        if not isinstance(totals, dict) or set(totals) != set(fields) or not all(
                isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
                and isinstance(value, int) == (fields[name].type == "int") for name, value in totals.items()):
            raise CheckpointError("engine.totals", f"expected the numbers {sorted(fields)}")
        last_stats = state.array("engine.last_stats", np.int64, (4,))
        nozzle = None if state.raw("engine.last_nozzle") is None else np.array(state.numbers("engine.last_nozzle", 3))
        shape = state.numbers("engine.last_jet_shape", 2, finite=False)
        basis = state.array("engine.basis", np.float64, self._basis.shape)
        ray_uv = state.array("engine.ray_uv", np.float64, self._ray_uv.shape)

        self.fresh, self.fresh_time = fresh, fresh_time
        self._rng = rng
        self.time_s = time_s
        self._stamp = stamp
        # in place: a session reads the running totals through the object it was handed
        self._totals.__dict__.update(totals)
        self._last_stats = last_stats
        self._last_nozzle = nozzle
        self._last_jet_shape = (shape[0], shape[1])
        self._basis[:] = basis
        self._ray_uv[:] = ray_uv
        self._settings = None

    @property
    def threads(self) -> int:
        """Threads the spraying step's kernels use (1: the serial kernels); settable."""
        return self._threads

    @threads.setter
    def threads(self, threads: int) -> None:
        self._threads = _checked_threads(threads)
        self._guard = _ThreadGuard()

    @property
    def last_cast_stats(self) -> np.ndarray:
        """(4,) int64: the last cone cast's candidate segments, clusters, triangles, and (ray,
        triangle) pairs given the exact test."""
        return self._last_stats.copy()

    @property
    def last_jet(self) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, float] | None:
        """The last spraying step's (nozzle (3,), unit axis (3,), tan of the half-angle,
        ray_uv (N, 2), reach m), copies of its own; None before the first."""
        if self._last_nozzle is None:
            return None
        tan_half, reach = self._last_jet_shape
        return self._last_nozzle, self._basis[2].copy(), tan_half, self._ray_uv[:self.rays].copy(), reach

    @property
    def totals(self) -> SprayTotals:
        """A snapshot of the cumulative balance."""
        return SprayTotals(**self._totals.__dict__)

    @property
    def running_totals(self) -> SprayTotals:
        """The cumulative balance itself, kept current by :meth:`step` (read it, never change
        it; :attr:`totals` gives a copy to keep)."""
        return self._totals

    def _next_stamp(self, count: int) -> int:
        stamp = self._stamp
        self._stamp += count
        return stamp

    def cast(self, nozzle: np.ndarray, axis: np.ndarray, tan_half: float, ray_uv: np.ndarray,
             max_range: float = math.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Cast rays from ``nozzle`` (3,) m around ``axis`` (3,) against the current surface.

        ray_uv : (N, 2) gnomonic coordinates within ``tan_half`` (the cone's tangent);
        max_range : hits farther than this are misses, m.
        Returns (tri (N,) int32 or -1, t (N,) m, u (N,), v (N,) barycentrics, side (N,) int8:
        0 miss, 1 front, 2 back), arrays owned by the caller.
        """
        env = self.env
        e1, e2, axis = orthonormal_basis(_direction(axis))
        nozzle = _vector(nozzle, "nozzle")
        count = len(ray_uv)
        out = (np.empty(count, dtype=np.int32), np.empty(count), np.empty(count), np.empty(count),
               np.empty(count, dtype=np.int8))
        self._last_stats = kernels.cast_cone(
            nozzle, axis, e1, e2, tan_half, float(max_range), np.ascontiguousarray(ray_uv, dtype=np.float64),
            env.vertices, env.faces, env.seg_lo, env.seg_hi, env.seg_grid, env.seg_grid_frame, env.seg_block_ptr,
            env.block_lo,
            env.block_hi, env.block_cluster_ptr, env.cluster_lo, env.cluster_hi, env.cluster_face_ptr,
            env.cluster_vertex_ptr, env.cluster_vertex, env.face_corner, self._cluster_buf, GRID_SCALE, *out,
            np.empty((count, 3)),
        )
        return out

    def _aim(self, nozzle: np.ndarray, axis: np.ndarray) -> tuple[int, float, np.ndarray, float, int, np.ndarray]:
        """Cast the jet's axis, unit ``axis`` (3,), without a range limit.

        Returns (side, distance m, hit point (3,), angle off the rock's perpendicular in
        degrees, hit triangle, barycentric weights (3,)); nan and -1 where it misses.
        """
        env = self.env
        e1, e2, axis = orthonormal_basis(axis)
        tri, t, bu, bv, side = self._axis_out
        kernels.cast_cone(
            nozzle, axis, e1, e2, 1e-9, math.inf, self._axis_uv, env.vertices, env.faces, env.seg_lo,
            env.seg_hi, env.seg_grid, env.seg_grid_frame, env.seg_block_ptr, env.block_lo, env.block_hi, env.block_cluster_ptr,
            env.cluster_lo, env.cluster_hi, env.cluster_face_ptr, env.cluster_vertex_ptr, env.cluster_vertex,
            env.face_corner, self._cluster_buf, GRID_SCALE,
            tri, t, bu, bv, side, self._axis_dir,
        )
        weights = np.array([1.0 - bu[0] - bv[0], bu[0], bv[0]])
        if side[0] == kernels.MISS:
            return int(side[0]), math.nan, np.full(3, np.nan), math.nan, -1, weights
        normal = weights @ env.rest_normals[env.faces[tri[0]]]
        cos_inc = float(-(axis @ normal) / np.linalg.norm(normal))
        angle = math.degrees(math.acos(min(max(cos_inc, -1.0), 1.0)))
        return int(side[0]), float(t[0]), nozzle + t[0] * axis, angle, int(tri[0]), weights

    def potential_adhesion(self, nozzle: np.ndarray, jet_dir: np.ndarray, settings: SpraySettings
                           ) -> tuple[float, float, float]:
        """The adhesion the jet's centre would get now, without spraying (the HUD gauge).

        Returns (adhesion 0..1, distance m, angle off perpendicular in degrees); (0, nan, nan)
        when the jet hits nothing or the back of the surface.
        """
        nozzle = _vector(nozzle, "nozzle")
        axis = _direction(jet_dir)
        side, distance, _, angle, tri, weights = self._aim(nozzle, axis)
        if side != kernels.FRONT:
            return 0.0, math.nan, math.nan
        corners = self.env.faces[tri]
        normal = weights @ self.env.rest_normals[corners]
        layer = float(weights @ self.env.thickness[corners])
        normal_z = float(normal[2] / np.linalg.norm(normal))
        adhesion = self.model.adhesion(distance, math.cos(math.radians(angle)), normal_z, layer, settings)
        return adhesion, distance, angle

    def step(self, nozzle: np.ndarray, jet_dir: np.ndarray, settings: SpraySettings, dt: float,
             spraying: bool, target_thickness_m: float, assessed: np.ndarray | None = None) -> StepSplit:
        """Advance ``dt`` seconds, spraying if ``spraying`` and the pump runs.

        nozzle : (3,) m;  jet_dir : (3,) any length > 0;  settings : SpraySettings
        dt : s;  target_thickness_m : m;  assessed : (n,) bool or None (everything assessed)
        Bad arguments raise ValueError and change nothing.
        """
        nozzle = _vector(nozzle, "nozzle")
        direction = _checked_direction(jet_dir)
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt must be a finite, non-negative number of seconds, got {dt!r}")
        if not (math.isfinite(target_thickness_m) and target_thickness_m >= 0.0):
            raise ValueError(f"target_thickness_m must be finite and not negative, got {target_thickness_m!r}")
        env = self.env
        if assessed is None:
            assessed = self._everything
        elif assessed.shape != self._vertex_shape or assessed.dtype != np.bool_:
            raise ValueError(f"assessed must be a ({env.n_vertices},) bool array")

        self.time_s += dt
        totals = self._totals
        totals.steps += 1
        volume = settings.flow_m3s * dt if spraying else 0.0
        if volume <= 0.0:
            return NO_SPRAY

        n_rays = self.rays
        tan_half = math.tan(math.radians(settings.half_angle_deg))
        model = self.model
        reach = model.reach_m
        if settings is not self._settings:
            self._settings = settings
            self._params = model.ray_params(settings)
            self._set_time = model.set_time(settings)
            self._sag_gain = model.sag_gain(settings)
        self._rng.random(out=self._draws)
        stamp = self._stamp
        args = (
            self._draws, settings.jet_sigma_ratio, tan_half, nozzle, direction, reach, volume, self.time_s,
            stamp, assessed, float(target_thickness_m), self._params, self._set_time, self._sag_gain,
            self.deposit_radius_m, model.sag_limit_wall_m, model.sag_limit_overhead_m, model.fallout_residual,
            env.vertices, env.faces, env.rest_normals, env.normal_stale, env.normal_stale_mark,
            env.normal_stale_count, env.touched_log, env.touched_total, env.rest_vertices, env.thickness,
            env.vertex_area, env.vv_ptr, env.vv_idx, env.vf_ptr, env.vf_idx, env.seg_lo, env.seg_hi,
            env.seg_block_ptr, env.block_lo, env.block_hi, env.block_cluster_ptr, env.cluster_lo,
            env.cluster_hi, env.cluster_face_ptr, env.cluster_vertex_ptr, env.cluster_vertex, env.face_corner,
            env.face_cluster, env.cluster_block, env.vertex_segment,
            env.seg_version, env.seg_grid, env.seg_cell, env.seg_grid_frame, *self._work_head, self.fresh, self.fresh_time, *self._work_tail,
        )
        if self._threads == 1:
            n_touched, n_fell = kernels.spray_step(*args)
        else:
            n_touched, n_fell = self._spray_guarded(args)
        # the deposit's stamps, then the refresh's where anything moved
        self._stamp = stamp + n_rays + (4 if n_touched else 2)
        self._last_stats = self._stats
        self._last_nozzle = nozzle
        self._last_jet_shape = (tan_half, reach)
        events = self._fallout_events(self._fell[:n_fell]) if n_fell else ()

        stuck, rebound, missed, blocked, distance_sum, angle_sum, hit_share, hit_rays, fallout, overspray, \
            blocked_rays = self._sums.tolist()
        hit_rays, blocked_rays = int(hit_rays), int(blocked_rays)
        missed_rays = n_rays - hit_rays - blocked_rays
        axis_side, axis_distance, _, axis_angle, hx, hy, hz = self._aim_out.tolist()
        front = axis_side == FRONT_SIDE
        in_rock = axis_side == BACK_SIDE or blocked > BLOCKED_SHARE * volume
        adhered = stuck - fallout
        split = StepSplit(
            sprayed_m3=volume, adhered_m3=adhered, rebound_m3=rebound,
            overspray_m3=overspray, fallout_m3=fallout, hit_rays=hit_rays,
            hit_point=np.array((hx, hy, hz)) if front else None,
            mean_distance_m=distance_sum / hit_share if hit_share > 0 else math.nan,
            mean_angle_deg=angle_sum / hit_share if hit_share > 0 else math.nan,
            fallout_events=events, missed_rays=missed_rays, blocked_rays=blocked_rays,
            missed_m3=missed, blocked_m3=blocked, nozzle_in_rock=in_rock,
            axis_distance_m=axis_distance if front else math.nan,
            axis_angle_deg=axis_angle if front else math.nan,
        )
        totals.spray_steps += 1
        totals.spray_time_s += dt
        totals.sprayed_m3 += volume
        totals.adhered_m3 += adhered
        totals.rebound_m3 += rebound
        totals.overspray_m3 += overspray
        totals.fallout_m3 += fallout
        totals.missed_m3 += missed
        totals.blocked_m3 += blocked
        totals.hit_rays += hit_rays
        totals.missed_rays += missed_rays
        totals.blocked_rays += blocked_rays
        totals.blocked_steps += int(in_rock)
        totals.fallout_events += len(events)
        if front:
            totals.distance_weight_m += axis_distance * volume
            totals.angle_weight_deg += axis_angle * volume
            totals.hit_weight += volume
        return split

    def _spray_guarded(self, args: tuple) -> tuple[int, int]:
        """The spray kernel on threads or serially, as the guard says; timed for it."""
        guard = self._guard
        if not guard.use_threads:
            begin = time.perf_counter()
            result = kernels.spray_step(*args)
            guard.record(time.perf_counter() - begin)
            return result
        before = numba.get_num_threads()
        numba.set_num_threads(self._threads)
        try:
            begin = time.perf_counter()
            result = kernels.spray_step_parallel(*args)
            guard.record(time.perf_counter() - begin)
        finally:
            numba.set_num_threads(before)
        self.threaded_steps += 1
        return result

    def _fallout_events(self, fell: np.ndarray) -> tuple[FalloutEvent, ...]:
        env = self.env
        count = len(fell)
        centre, volume = np.empty((count, 3)), np.empty(count)
        area, size = np.empty(count), np.empty(count, dtype=np.int64)
        n_patches = kernels.fallout_patches(
            fell, env.vv_ptr, env.vv_idx, env.rest_vertices, env.vertex_area, self._removed,
            self._visit, self._next_stamp(2), centre, volume, area, size,
        )
        return tuple(
            FalloutEvent(self.time_s, tuple(float(x) for x in centre[i]), float(volume[i]),
                         float(area[i]), int(size[i]))
            for i in range(n_patches)
        )
