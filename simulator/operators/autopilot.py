"""The autopilot: an operator that sprays like a skilled operator, or a sloppy one.

It drives the robot through the same :class:`ControlState` a student produces (so a session it
drives logs and replays like any other), deciding each step from what an operator sees: where
the nozzle is, the rock in front of it and how thick the concrete already is. The plan:

1. **Set the carrier up** where the boom reaches the work within its joint limits, inside the
   tunnel (:mod:`simulator.operators.reach`); a long region is cut into stations along the
   tunnel, and what no station reaches is said at the end (:data:`UNREACHABLE`).
2. **Passes**: the region's parts (walls first, then the crown, the face, the invert) are
   charted in their unwrapped coordinates (chainage along the tunnel, girth around the
   profile; across and up for the face) and covered with overlapping back-and-forth passes,
   lowest first: from the wall foot up to the crown.
3. **Technique**: the nozzle is held at the optimal distance from the current (sprayed)
   surface and perpendicular to it (the surface normal smoothed over the rock's roughness),
   the sweep speed is set so one layer of passes lays what the area lacked before it (plus a
   small overfill, and allowing for the rebound the adhesion model predicts there), each pass
   starts with a run-in so the jet opens only at that speed, and the spray is off where the
   concrete has reached the target.
4. **Touch-ups**: later rounds go over the thin stretches of the lines that have thin patches
   only, in short bursts with the pump turned down, until the region's coverage reaches the
   goal; then it sets the pump back and presses ``end``. Where the boom does not get to a
   pass's start, the start moves along the pass until it does; a pass stuck at its end ends
   there; one the boom cannot follow at all is given up after ``STALL_S``.

Joint speeds come from damped least squares on the nozzle's Jacobian (position and jet
direction, the target's motion and turn fed forward; links near the rock pushed away from it;
the redundant joints pulled towards the reach planner's solution for the target, solved from
the last one, else a low, compact boom posture), in shares of each joint's top speed and
scaled into the axes' [-1, 1]; a joint is slowed near a limit only while it moves towards it,
the pull gives way where the joints would pass their top speed, and where the task alone needs
more the pass is followed slower rather than let the nozzle fall off its line.
:class:`AutopilotParams` holds the technique and the deliberate faults (distance error, angle
error, erratic path, top-down order) that make the demo student who fails.
:class:`AutopilotOperator` is the autopilot as an :class:`~simulator.operators.Operator`,
registered as ``autopilot`` (:func:`skilled`) and ``sloppy`` (:func:`sloppy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from simulator.concrete.model import ray_adhesion
from simulator.controls.state import ControlState
from simulator.operators import OperatorError
from simulator.robot.robot import Robot

PART_ORDER = ("left_wall", "right_wall", "crown", "face", "invert")
CELL_M = 0.25  # chart cell: surface point, normal and thickness are sampled per cell
INTERPOLATION_POINTS = 8  # vertices of each cell its centre's rest point is interpolated from
NORMAL_SMOOTH_CELLS = 2  # normals averaged over (2 * 2 + 1)^2 cells: about 1.25 m, above the roughness
FLAT_CHAINAGE_M = 0.6  # a part spanning less chainage than this (the face) is charted across and up
TRACK_TOLERANCE_M = 0.15  # the sweep waits while the nozzle is farther than this from its target
TRACK_TOLERANCE_DEG = 8.0
ARRIVED_M = 0.1  # a transit ends this close to the start of the pass
SETTLE_S = 1.0  # or, this long after it could have arrived, within the sweep's tolerance
CREEP_AFTER_S = 2.0  # not there this long after it could have arrived: the start moves along
CREEP_M_S = 0.2  # at this speed
CREEP_END_M = 0.25  # and a pass stuck this near its end (or past it) ends there
TRANSIT_SPEED_M_S = 0.8  # nozzle speed between passes, spray off
POSITION_GAIN = 5.0  # 1/s, task-space feedback on the nozzle position
ORIENTATION_GAIN = 3.0  # 1/s, on the jet direction
DAMPING = 0.05  # damped least squares
POSTURE_GAIN = 1.0  # 1/s, null-space pull of the boom joints towards their posture
LIMIT_MARGIN = 0.15  # share of a joint's range near each limit where its use is faded out
STALL_S = 6.0  # a pass whose start (or next stretch) the boom cannot reach in this long is skipped
FACE_CLEAR_M = 0.1  # passes end this far short of the tunnel's ends (the face), run-in included
DRIVE_TOLERANCE_M = 0.05  # the carrier has arrived this close to its set-up position
LATERAL_TOLERANCE_M = 0.3  # and this close across it, or it backs off and comes again
APPROACH_M = 5.0  # how far it backs off along the set-up's line
MAX_APPROACHES = 3  # times at most; then it works from where it stands
DRIVE_STALL_S = 10.0  # as it does when it gets no nearer its set-up for this long
STOW_TOLERANCE = 0.05  # rad or m: the boom is folded this close to its transport posture
STOW_GAIN = 1.5  # 1/s
STOW_S = 20.0  # longest it folds before it drives anyway
LOOK_STEP_M = 0.05  # the thickness along a pass is noted at this spacing before it is sprayed
TOUCH_UP_BELOW = 1.0  # touch-ups spray where a cell's thin end is under this share of the target
# a cell's thin end: this quantile of its vertices' thickness, in the first touch-up round,
# then the next ones: each round looks closer, for the few thin vertices the last one left
THIN_QUANTILES = (0.2, 0.1, 0.0)
SWEEP_ACCEL_M_S2 = 2.0  # how fast the sweep picks up speed at the start of a pass
EDGE_OVERRUN_M = 0.05  # the spray runs this far past the region's edges (below the jet's spot radius:
#                       the edge gets most of a full layer, little lands beyond it)
RUN_IN_M = 0.2  # passes start and end this far beyond the sprayed stretch, spray off, so the nozzle
#                  is at sweep speed when it reaches the rock to spray (about v_max^2 / 2a)
KEEP_CLEAR_M = 0.45  # links (other than the nozzle) closer than this to the rock are pushed away
KEEP_CLEAR_GAIN = 1.5  # m/s at contact, through the joints left free by the nozzle's task
UNREACHABLE = "the autopilot finished; out of the boom's reach from every carrier position"
UNREACHED_M2 = 0.05  # less than this left out of reach is not worth a word
PLACEMENT_LEVELS = 12  # pass lines of each part probed when the carrier's set-up is chosen
LINE_SAMPLES = 7  # points of each pass line checked for reach from the chosen set-up
MAX_STATION_SPLITS = 1  # a stretch no one set-up reaches is halved this often at most
MIN_STATION_M = 1.0  # nor into stretches shorter than this
WRIST_AND_SLEW = ("boom_slew", "nozzle_rotate", "nozzle_tilt")  # no posture preference


@dataclass(frozen=True)
class AutopilotParams:
    """Technique of the autopilot; the defaults are a skilled operator.

    standoff_m        : nozzle-to-surface distance, m (None: the adhesion model's optimum)
    pass_spacing_m    : distance between neighbouring passes, m (overlapping: about half the
                        oscillating jet's spot at the optimum distance)
    min_sweep_m_s, max_sweep_m_s : nozzle speed along a pass, m/s
    max_touch_up_m_s  : top nozzle speed in the touch-up rounds, m/s
    touch_up_pump_share : the pump turned down to this share of the working rate for the
                        touch-up rounds (the passes lay thinner: at the top speed a full-rate
                        pass lays about three quarters of a 50 mm layer)
    overfill          : aim this share above the target so the thin spots reach it
    expected_adhesion : share of the concrete assumed to stick on a bare wall, for the sweep speed
    anticipates_rebound : the sweep speed allows for the rebound the adhesion model predicts
                        where the pass is (more on the upper wall, which faces down, less on a
                        layer already laid), relative to a bare wall; False: the same everywhere
    coverage_goal     : stop once this share of the region's area has the target thickness
    max_rounds        : rounds of passes at most
    min_nozzle_height_m : the nozzle stays this high above the floor (at the wall foot it sprays
                        slightly downwards rather than put the nozzle on the ground)
    preferred_reach   : horizontal distance from the slew pivot to the work, share of the boom's
                        reach, used to place the carrier
    station_length_m  : longest stretch of tunnel sprayed from one carrier position, m
    oscillate         : switch the nozzle oscillation on while spraying (off for the skilled
                        operator: at the sweep speed one layer needs, about 0.6 m/s at 20 m³/h,
                        the 1.5 Hz circle lays knots 0.4 m apart, a lumpy layer)
    distance_error_m  : sloppiness: added to the standoff, m
    angle_error_deg   : sloppiness: the jet tilted this far off perpendicular
    erratic           : sloppiness 0..1: the passes wander up and down and change speed
    top_down          : sloppiness: passes from the top down
    seed              : seeds the erratic wander
    """

    standoff_m: float | None = None
    pass_spacing_m: float = 0.15
    min_sweep_m_s: float = 0.15
    max_sweep_m_s: float = 0.9
    max_touch_up_m_s: float = 0.9
    touch_up_pump_share: float = 0.3
    overfill: float = 0.2
    expected_adhesion: float = 0.9
    anticipates_rebound: bool = True
    coverage_goal: float = 0.92
    max_rounds: int = 4
    min_nozzle_height_m: float = 0.45
    preferred_reach: float = 0.65
    station_length_m: float = 5.0
    oscillate: bool = False
    distance_error_m: float = 0.0
    angle_error_deg: float = 0.0
    erratic: float = 0.0
    top_down: bool = False
    seed: int = 0

    @classmethod
    def sloppy(cls, seed: int = 0) -> AutopilotParams:
        """A beginner: too far away, off perpendicular, wandering, spraying top-down, with the
        oscillation left on at any sweep speed, laying it on thick for fear of thin spots, and
        no going back over them."""
        return cls(distance_error_m=0.7, angle_error_deg=20.0, erratic=0.6, top_down=True, oscillate=True,
                   overfill=0.45, max_rounds=1, anticipates_rebound=False, seed=seed)


class _Chart:
    """One part of the region on a grid of its unwrapped coordinates (u along the passes,
    w across them), with each cell's rest point, smoothed rest normal and vertices."""

    def __init__(self, env, vertices: np.ndarray) -> None:
        from scipy.interpolate import LinearNDInterpolator
        from scipy.ndimage import distance_transform_edt, uniform_filter
        from scipy.spatial import QhullError

        rest = env.rest_vertices[vertices]
        chainage, girth = env.chainage[vertices], env.girth[vertices]
        self.along_tunnel = bool(np.ptp(chainage) >= FLAT_CHAINAGE_M)
        if self.along_tunnel:
            u, w = chainage, girth
        else:
            u, w = girth, rest[:, 2]
        self.u_lo, self.u_hi = float(u.min()), float(u.max())
        self.w_lo, self.w_hi = float(w.min()), float(w.max())
        # cell centres lie on the part's edges, so interpolation reaches every bit of it
        self.nu = int(round((self.u_hi - self.u_lo) / CELL_M)) + 1
        self.nw = int(round((self.w_hi - self.w_lo) / CELL_M)) + 1
        self.du = (self.u_hi - self.u_lo) / max(self.nu - 1, 1)
        self.dw = (self.w_hi - self.w_lo) / max(self.nw - 1, 1)
        iu = np.rint((u - self.u_lo) / max(self.du, 1e-9)).astype(np.int64)
        iw = np.rint((w - self.w_lo) / max(self.dw, 1e-9)).astype(np.int64)
        key = iu * self.nw + iw
        order = np.argsort(key, kind="stable")
        self.members = vertices[order]
        cells = self.nu * self.nw
        counts = np.bincount(key, minlength=cells)
        self.ptr = np.r_[0, np.cumsum(counts)].astype(np.int64)
        filled = (counts > 0).reshape(self.nu, self.nw)
        point = np.zeros((cells, 3))
        normal = np.zeros((cells, 3))
        for axis in range(3):
            point[:, axis] = np.bincount(key, weights=rest[:, axis], minlength=cells)
            normal[:, axis] = np.bincount(key, weights=env.rest_normals[vertices, axis], minlength=cells)
        point = point.reshape(self.nu, self.nw, 3) / np.maximum(counts.reshape(self.nu, self.nw, 1), 1)
        normal = normal.reshape(self.nu, self.nw, 3)
        # The pass follows the surface at the cells' centres: a member mean lies off its centre
        # by up to half the vertex spacing, and where the spacing and the cell size beat the
        # target's speed along the pass would beat with them (a lumpy layer). So the rest point
        # is interpolated linearly at each centre inside the part's vertices; the mean elsewhere.
        if len(vertices) >= 4 and np.ptp(u) > 0 and np.ptp(w) > 0:
            # a few of each cell's vertices, spread over its members, are enough to interpolate
            # from (a fine mesh has a hundred in a cell; the triangulation's cost grows with them)
            kept = np.minimum(counts, INTERPOLATION_POINTS)
            cell = np.repeat(np.arange(cells), kept)
            rank = np.arange(len(cell)) - np.repeat(np.cumsum(kept) - kept, kept)
            pick = order[self.ptr[cell] + rank * counts[cell] // kept[cell]]
            try:
                centre = LinearNDInterpolator(np.column_stack([u[pick], w[pick]]), rest[pick])(
                    *np.meshgrid(self.u_lo + self.du * np.arange(self.nu),
                                 self.w_lo + self.dw * np.arange(self.nw), indexing="ij"))
            except QhullError:
                centre = None
            if centre is not None:
                inside = filled & np.isfinite(centre).all(axis=-1)
                point[inside] = centre[inside]
        size = 2 * NORMAL_SMOOTH_CELLS + 1
        normal = np.stack([uniform_filter(normal[..., a], size=size, mode="nearest") for a in range(3)], axis=-1)
        # empty cells (holes in the chart) take their nearest filled cell's values
        _, (near_u, near_w) = distance_transform_edt(~filled, return_indices=True)
        self.point = point[near_u, near_w]
        normal = normal[near_u, near_w]
        self.normal = normal / np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
        self._cell_of = np.stack([near_u, near_w], axis=-1)
        self._u, self._w, self._z = u, w, rest[:, 2]

    def levels(self, spacing: float) -> list[tuple[float, float, float, float]]:
        """Pass lines: (w, u_lo, u_hi, mean height z m), the lowest first: the part's extent
        along the line at ``w``. The outer lines follow the part's edges."""
        lo, hi = self.w_lo, self.w_hi
        count = max(2, math.ceil((hi - lo) / spacing) + 1)
        levels = []
        for w in np.linspace(lo, hi, count):
            band = np.abs(self._w - min(max(w, self.w_lo), self.w_hi)) <= max(spacing / 2, CELL_M)
            if band.any():
                levels.append((float(w), float(self._u[band].min()), float(self._u[band].max()),
                               float(self._z[band].mean())))
        return sorted(levels, key=lambda level: level[3])

    def _bilinear(self, u: float, w: float) -> tuple[list[tuple[int, int]], list[float]]:
        fu = min(max((u - self.u_lo) / max(self.du, 1e-9), 0.0), self.nu - 1.0)
        fw = min(max((w - self.w_lo) / max(self.dw, 1e-9), 0.0), self.nw - 1.0)
        i0, j0 = int(fu), int(fw)
        i1, j1 = min(i0 + 1, self.nu - 1), min(j0 + 1, self.nw - 1)
        a, b = fu - i0, fw - j0
        return [(i0, j0), (i1, j0), (i0, j1), (i1, j1)], [(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b]

    def thin(self, thickness: np.ndarray, w: float, u_lo: float, u_hi: float,
             below_m: float, quantile: float) -> tuple[float, float] | None:
        """The stretch (u_lo, u_hi) of the pass line at ``w`` that holds its thin patches (a
        cell's ``quantile`` under ``below_m``), or None where it has none."""
        along = np.arange(u_lo, u_hi + CELL_M / 2, CELL_M / 2)
        thin = [u for u in along if self.thickness(thickness, u, w, low=quantile) < below_m]
        if not thin:
            return None
        return max(u_lo, thin[0] - CELL_M), min(u_hi, thin[-1] + CELL_M)

    def thickness(self, thickness: np.ndarray, u: float, w: float, low: float | None = None) -> float:
        """Concrete thickness around (u, w), m, from the per-vertex ``thickness`` (n,): bilinear
        over the cells' mean thickness, or with ``low`` over their thin end (that quantile of
        their vertices: where a patch falls short of the target)."""
        cells, weights = self._bilinear(u, w)
        total = 0.0
        for (i, j), weight in zip(cells, weights, strict=True):
            ci, cj = self._cell_of[i, j]
            c = ci * self.nw + cj
            values = thickness[self.members[self.ptr[c]:self.ptr[c + 1]]]
            total += weight * float(np.quantile(values, low) if low is not None else values.mean())
        return total

    def _rest(self, u: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        cells, weights = self._bilinear(u, w)
        point = sum(weight * self.point[i, j] for (i, j), weight in zip(cells, weights, strict=True))
        normal = sum(weight * self.normal[i, j] for (i, j), weight in zip(cells, weights, strict=True))
        return point, normal / np.linalg.norm(normal)

    def surface(self, env, u: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        """(current surface point (3,) m, smoothed unit normal (3,)) at (u, w); beyond the
        part's edges the surface is continued along its edge slope."""
        uc = min(max(u, self.u_lo), self.u_hi)
        wc = min(max(w, self.w_lo), self.w_hi)
        point, normal = self._rest(uc, wc)
        for beyond, step, delta in ((u - uc, self.du, (1.0, 0.0)), (w - wc, self.dw, (0.0, 1.0))):
            if beyond and step > 0:
                inner, _ = self._rest(uc - math.copysign(step, beyond) * delta[0],
                                      wc - math.copysign(step, beyond) * delta[1])
                point = point + (point - inner) * (abs(beyond) / step)
        return point + self.thickness(env.thickness, uc, wc) * normal, normal


@dataclass
class _Station:
    """A carrier set-up: its pose (x m, y m, heading rad), the region's parts sprayed from it
    with their charts, and for each chart's pass lines the stretch (u_lo, u_hi) the boom
    reaches from the pose (None: none of it), and the vertices within them."""

    pose: np.ndarray
    parts: list[np.ndarray]
    charts: list[_Chart]
    reach: list[list[tuple[float, float] | None]]
    sprayed: np.ndarray  # the parts' vertices within those stretches
    # for each line reached, how far beyond each end of its stretch the boom reaches too (the
    # room for the run-ins, RUN_IN_M at most; none where the stretch ends at the reach's limit)
    run_in: list[list[tuple[float, float]]]


def _longest_run(along: np.ndarray, ok: np.ndarray) -> tuple[float, float] | None:
    """The ends of the longest run of True in ``ok`` over the positions ``along``."""
    best, start = None, None
    for i, flag in enumerate(list(ok) + [False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if best is None or i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    if best is None or best[1] - best[0] < 2:
        return None
    return float(along[best[0]]), float(along[best[1] - 1])


def _edge(reached, inside: float, outside: float, steps: int = 3) -> float:
    """The last point from ``inside`` (reached) towards ``outside`` (not) that is reached,
    found by halving the gap ``steps`` times."""
    for _ in range(steps):
        middle = (inside + outside) / 2
        if reached(middle):
            inside = middle
        else:
            outside = middle
    return inside


@dataclass
class _Pass:
    """One pass along the line ``w`` of ``chart``, from ``u_from`` to ``u_to`` (run-ins included),
    spraying only between ``spray_lo`` and ``spray_hi``."""

    chart: _Chart
    w: float
    u_from: float
    u_to: float
    spray_lo: float
    spray_hi: float

    @property
    def forward(self) -> bool:
        """Whether the pass runs towards larger u."""
        return self.u_to >= self.u_from


class Autopilot:
    """Sprays ``region`` of ``env`` to ``target_thickness_m`` with ``robot``; poll it each step.

    robot    : the :class:`~simulator.robot.robot.Robot` it drives (it reads the robot's state)
    env      : the Environment being sprayed
    region   : region selector (``"left_wall"``, ``"left_wall&chainage:6-9"``, None = all)
    target_thickness_m : m
    pump_m3h : the pump rate the session sprays at (for the sweep speed), m³/h
    params   : technique and sloppiness
    model    : the adhesion model (its optimum distance is the standoff); the default model
    settings : the spray settings the session sprays with (mix, air, accelerator), for the
               rebound the sweeps allow for; None: the defaults
    dt       : the session's step, s

    ``phase`` says what it is doing ("drive", "transit", "sweep", "done"); ``done`` is True
    once it has finished and pressed ``end``.
    """

    def __init__(self, robot: Robot, env, region: str | None, target_thickness_m: float,
                 pump_m3h: float = 20.0, params: AutopilotParams | None = None, model=None,
                 dt: float = 1 / 60, settings=None) -> None:
        from simulator.concrete.model import AdhesionModel, SpraySettings

        self.robot = robot
        self.env = env
        self.params = params or AutopilotParams()
        self.target_m = float(target_thickness_m)
        # the pump: the working rate for the layer, turned down for touch-ups by the buttons (one
        # step of the remote's detent a press), so the pump's setting is known from the presses
        self.working_pump_m3h = float(pump_m3h)
        self._pump_m3h = float(pump_m3h)
        self._pump_range = robot.spec.pump_range_m3h
        self._pump_pressed = False
        self.dt = dt
        model = model or AdhesionModel()
        base = self.params.standoff_m if self.params.standoff_m is not None else model.optimum_distance_m
        self.standoff_m = base + self.params.distance_error_m
        # the adhesion formula's numbers for these settings, once: the sweep reads it every step
        self._ray_params = model.ray_params(settings or SpraySettings())
        self._bare_wall_adhesion = ray_adhesion(self._ray_params, self.standoff_m, 1.0, 0.0, 0.0, 0.0)
        self.mask = env.region_mask(region)
        if not self.mask.any():
            raise ValueError(f"region {region!r} selects no surface")
        self._rng = np.random.default_rng(self.params.seed)
        self._wander = self._rng.uniform(0, 2 * math.pi, size=(4,))
        # along the tunnel the passes keep inside it (the chart's u is the chainage on walls)
        self._u_min = float(env.chainage.min()) + FACE_CLEAR_M
        self._u_max = float(env.chainage.max()) - FACE_CLEAR_M
        self.unreachable: list[str] = []
        self._planner = None
        self._unreached: dict[str, tuple[float, float, float]] = {}
        self._stations = self._plan_stations()
        # what no set-up reaches, part by part: "left_wall: 2.3 m² at chainage 0.5-2.1 m"
        self.unreachable += [f"{part}: {area:.1f} m² at chainage {lo:.1f}-{hi:.1f} m"
                             for part, (area, lo, hi) in self._unreached.items() if area >= UNREACHED_M2]
        self._stuck_s = 0.0
        self._station = -1
        self._round = 0
        self._passes: list[_Pass] = []
        self._pass = 0
        self._u = 0.0
        self._time = 0.0
        self.phase = "drive"
        self.done = False
        self._ended = False
        self._transit_from: np.ndarray | None = None
        self._previous_target: np.ndarray | None = None
        self._previous_direction: np.ndarray | None = None
        self._toggle_oscillation = False
        self._posture_reference: np.ndarray | None = None
        self._thin_quantile: float | None = None
        self._ratio = 1.0  # how far the last step's joint rates were over the joints' top speeds
        self._next_station()

    @property
    def _touch_up_below(self) -> float:
        return TOUCH_UP_BELOW * self.target_m

    # --- planning -----------------------------------------------------------------------

    def _plan_stations(self) -> list[_Station]:
        """Carrier set-ups along the region, each with the parts sprayed from it and the
        stretch of each pass line the boom reaches from there."""
        from simulator.operators.reach import ReachPlanner

        env, params = self.env, self.params
        chainage = env.chainage[self.mask]
        lo, hi = float(chainage.min()), float(chainage.max())
        count = max(1, math.ceil((hi - lo) / params.station_length_m - 1e-9))
        edges = np.linspace(lo, hi, count + 1)
        planner = ReachPlanner(self.robot, env)
        stations: list[_Station] = []
        try:
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                stations += self._place(planner, a, b, splits=MAX_STATION_SPLITS)
        except BaseException:
            planner.close()
            raise
        # kept: the live tracker takes its posture from the planner's solutions (see _reference)
        self._planner = planner
        return stations

    def _parts(self, a: float, b: float) -> list[np.ndarray]:
        """The region's vertices between chainages ``a`` and ``b``, part by part in PART_ORDER."""
        env = self.env
        names = list(env.region_names)
        order = [names.index(n) for n in PART_ORDER if n in names] + [
            i for i, n in enumerate(names) if n not in PART_ORDER
        ]
        window = self.mask & (env.chainage >= a - 1e-9) & (env.chainage <= b + 1e-9)
        parts = [np.flatnonzero(window & (env.region_id == r)) for r in order]
        return [p for p in parts if len(p)]

    def _place(self, planner, a: float, b: float, splits: int) -> list[_Station]:
        """The set-up for the stretch ``a``-``b`` of the region: the carrier pose that reaches
        the most of it. A stretch that no one pose reaches all of is halved (``splits`` times
        at most); what no pose reaches is noted in ``unreachable`` and left out of the passes."""
        from simulator.operators.reach import Target

        parts = self._parts(a, b)
        if not parts:
            return []
        charts = [_Chart(self.env, vertices) for vertices in parts]
        samples: list[tuple[int, int, float]] = []  # (chart, level, u) probed for the placement
        lines = [chart.levels(self.params.pass_spacing_m) for chart in charts]
        for c, levels in enumerate(lines):
            picked = np.unique(np.linspace(0, len(levels) - 1, min(len(levels), PLACEMENT_LEVELS)).round())
            for i in picked.astype(int):
                _, u_lo, u_hi, _ = levels[i]
                samples += [(c, i, u) for u in np.linspace(*self._clip_u(charts[c], u_lo, u_hi), 3)]
        targets = [Target(*self._aim(charts[c], u, lines[c][i][0])) for c, i, u in samples]
        placement = planner.place((a + b) / 2, targets, preferred_back_m=self._preferred_back(parts))
        if placement is None or (not placement.complete and splits > 0 and b - a > 2 * MIN_STATION_M):
            if b - a > 2 * MIN_STATION_M and splits > 0:
                middle = (a + b) / 2
                return self._place(planner, a, middle, splits - 1) + self._place(planner, middle, b, splits - 1)
        if placement is None:  # the carrier fits nowhere inside the tunnel to reach it
            for vertices in parts:
                self._missed(self.env.region_names[self.env.region_id[vertices[0]]],
                             float(self.env.vertex_area[vertices].sum()), a, b)
            return []
        # each pass line is sprayed over the stretch the boom reaches from the set-up
        reach: list[list[tuple[float, float] | None]] = []
        run_in: list[list[tuple[float, float]]] = []
        for c, (chart, levels) in enumerate(zip(charts, lines, strict=True)):
            spans, rooms = [], []
            part = self.env.region_names[self.env.region_id[parts[c][0]]]
            for w, u_lo, u_hi, _ in levels:
                along = np.linspace(*self._clip_u(chart, u_lo, u_hi), LINE_SAMPLES)
                ok = planner.reached(placement.pose, [Target(*self._aim(chart, u, w)) for u in along])
                span = _longest_run(along, ok)
                if span is not None:
                    # the ends of the reach lie between samples: find them closer
                    step = along[1] - along[0]
                    def reached(u: float, chart: _Chart = chart, w: float = w) -> bool:
                        return bool(planner.reached(placement.pose, [Target(*self._aim(chart, u, w))])[0])

                    span = (_edge(reached, span[0], span[0] - step) if span[0] > along[0] else span[0],
                            _edge(reached, span[1], span[1] + step) if span[1] < along[-1] else span[1])
                    # the run-ins: where the stretch is the whole line, as far past its ends as
                    # the boom reaches (at a line's end the carrier's set-up may not reach on)
                    rooms.append(tuple(
                        self._run_in_room(chart, reached, end, sign) if end == line_end else 0.0
                        for end, line_end, sign in ((span[0], along[0], -1.0), (span[1], along[-1], 1.0))))
                else:
                    rooms.append((0.0, 0.0))
                spans.append(span)
                missing = float(along[-1] - along[0]) - (0.0 if span is None else span[1] - span[0])
                if missing > 1e-6 and chart.along_tunnel:
                    self._missed(part, missing * self.params.pass_spacing_m,
                                 along[0] if span is None or span[0] > along[0] else span[1],
                                 along[-1] if span is None or span[1] < along[-1] else span[0])
                elif missing > 1e-6:
                    self._missed(part, missing * self.params.pass_spacing_m, a, b)
            reach.append(spans)
            run_in.append(rooms)
        if all(span is None for spans in reach for span in spans):
            return []  # nothing of it within reach from here (noted above)
        # the vertices the passes spray: near a line, within the stretch of it reached (all of
        # them where every line is reached whole)
        sprayed = []
        for chart, levels, spans, vertices in zip(charts, lines, reach, parts, strict=True):
            whole = [self._clip_u(chart, u_lo, u_hi) for _, u_lo, u_hi, _ in levels]
            if all(span == ends for span, ends in zip(spans, whole, strict=True)):
                sprayed.append(vertices)
                continue
            ws = np.array([level[0] for level in levels])
            nearest = np.abs(chart._w[:, None] - ws[None, :]).argmin(axis=1)
            lo = np.array([span[0] if span else np.inf for span in spans])[nearest]
            hi = np.array([span[1] if span else -np.inf for span in spans])[nearest]
            sprayed.append(vertices[(chart._u >= lo - EDGE_OVERRUN_M) & (chart._u <= hi + EDGE_OVERRUN_M)])
        return [_Station(placement.pose, parts, charts, reach, np.concatenate(sprayed), run_in)]

    def _run_in_room(self, chart: _Chart, reached, end: float, sign: float) -> float:
        """How far past ``end`` of a line (towards ``sign``) the boom reaches, RUN_IN_M at most
        (and not beyond the tunnel's ends)."""
        far = end + sign * RUN_IN_M
        if chart.along_tunnel:
            far = min(max(far, self._u_min), self._u_max)
        if abs(far - end) < 1e-9 or reached(far):
            return abs(far - end)
        return abs(_edge(reached, end, far) - end)

    def _missed(self, part: str, area_m2: float, a: float, b: float) -> None:
        """Note ``area_m2`` of ``part`` between chainages ``a`` and ``b`` as out of reach."""
        area, lo, hi = self._unreached.get(part, (0.0, math.inf, -math.inf))
        self._unreached[part] = (area + area_m2, min(lo, a), max(hi, b))

    def _clip_u(self, chart: _Chart, u_lo: float, u_hi: float) -> tuple[float, float]:
        if chart.along_tunnel:
            return max(u_lo, self._u_min), min(u_hi, self._u_max)
        return u_lo, u_hi

    def _preferred_back(self, parts: list[np.ndarray]) -> float:
        from simulator.operators.reach import axis_frame

        """How far back from the work the slew pivot stands by preference, m: the boom working
        at ``preferred_reach`` of its reach towards the median of the work across the tunnel."""
        env = self.env
        work = np.concatenate([env.rest_vertices[p] for p in parts])
        centre, forward, _ = axis_frame(env, float(np.median(env.chainage[np.concatenate(parts)])))
        lateral = float(np.median(np.abs((work - centre)[:, :2] @ np.array([forward[1], -forward[0]]))))
        reach = self.params.preferred_reach * robot_reach(self.robot)
        return math.sqrt(max(reach**2 - max(lateral - self.standoff_m, 0.0) ** 2, 1.0))

    def _next_station(self) -> None:
        self._posture_reference = None
        self._approach: np.ndarray | None = None
        self._approaches = 0
        self._stowed = False
        self._stow_s = 0.0
        self._closest, self._drive_s = math.inf, 0.0
        self._station += 1
        self._round = 0
        if self._station >= len(self._stations):
            self.phase = "done"
            self.close()
            return
        self.phase = "drive"

    def _start_round(self) -> None:
        params = self.params
        station = self._stations[self._station]
        passes: list[_Pass] = []
        # touch-ups read a cell's thin end, closer each round (None: the first round, the mean)
        self._thin_quantile = (THIN_QUANTILES[min(self._round, len(THIN_QUANTILES)) - 1]
                               if self._round > 0 else None)
        for chart, spans, rooms in zip(station.charts, station.reach, station.run_in, strict=True):
            levels = [(w, *span, *room) for (w, _, _, _), span, room
                      in zip(chart.levels(params.pass_spacing_m), spans, rooms, strict=True) if span is not None]
            if params.top_down:
                levels = levels[::-1]
            for w, reach_lo, reach_hi, room_lo, room_hi in levels:
                u_lo, u_hi = reach_lo, reach_hi
                if self._round > 0:
                    # touch-ups go over the thin stretch of a line only, and skip the lines done
                    stretch = chart.thin(self.env.thickness, w, u_lo, u_hi, self._touch_up_below,
                                         self._thin_quantile)
                    if stretch is None:
                        continue
                    u_lo, u_hi = stretch
                # back and forth: each pass starts at the end where the last one finished; its
                # run-ins as long as the boom reaches past the stretch
                ends = (max(u_lo - RUN_IN_M, reach_lo - room_lo), min(u_hi + RUN_IN_M, reach_hi + room_hi))
                u_from, u_to = ends if len(passes) % 2 == 0 else ends[::-1]
                passes.append(_Pass(chart, w, u_from, u_to, u_lo - EDGE_OVERRUN_M, u_hi + EDGE_OVERRUN_M))
        self._passes = passes
        self._pass = 0
        self._round += 1
        # a layer is planned on what was there before it: its own passes' overlap is part of it
        self._before_round = self.env.thickness.copy()
        if passes:
            self._begin_transit()
        else:
            self._next_station()

    def _begin_transit(self) -> None:
        self.phase = "transit"
        self._speed = 0.0
        self._transit_from = self.robot.nozzle_pose(oscillation=False)[0]
        self._transit_s = 0.0
        self._settle_s = 0.0
        current = self._passes[self._pass]
        self._u = current.u_from

    # --- the device ---------------------------------------------------------------------

    def poll(self) -> ControlState:
        """The controls for this step."""
        self._time += self.dt
        if self.phase == "done":
            button = self._pump_button(self.working_pump_m3h)
            if button is not None or self._pump_pressed:
                # the pump back at its working rate before the session ends, a press every other step
                return ControlState(buttons=self._press_pump(button))
            if not self._ended:
                self._ended = True
                self.done = True
                return ControlState(buttons={"end"})
            return ControlState()
        if self.phase == "drive":
            return self._drive()
        buttons = set()
        if self.params.oscillate and not self.robot.oscillating and not self._toggle_oscillation:
            buttons.add("oscillation")
            self._toggle_oscillation = True
        else:
            self._toggle_oscillation = False
        current = self._passes[self._pass]
        spray = False
        pump = self._pump_button(self._round_pump_m3h)
        if self.phase == "transit" and (pump is not None or self._pump_pressed):
            buttons |= self._press_pump(pump)  # the pump set for the round between passes
        if self.phase == "transit":
            target_p, target_u, _ = self._pose_at(current, self._u)
            start = self._transit_from
            length = float(np.linalg.norm(target_p - start))
            self._transit_s = min(length, self._transit_s + TRANSIT_SPEED_M_S * self.dt)
            carrot = start + (target_p - start) * (self._transit_s / length if length > 1e-9 else 1.0)
            axes, error_m, error_deg = self._track(carrot, target_u)
            if self._transit_s >= length:
                self._settle_s += self.dt
            # where the boom closes in only slowly (near its limits) the start within the sweep's
            # tolerance will do: the run-in settles it before the jet opens
            close = error_m < (ARRIVED_M if self._settle_s < SETTLE_S else TRACK_TOLERANCE_M)
            if self._transit_s >= length and close and error_deg < TRACK_TOLERANCE_DEG and pump is None:
                self.phase = "sweep"
                self._stuck_s = 0.0
                self._look(current)
            elif self._settle_s >= CREEP_AFTER_S and self._creep(current):
                pass  # the start is out of the boom's way: try a little further along the pass
            elif self._stalled():
                return ControlState(axes, buttons)
        else:
            # first round: lay the layer; later rounds: touch up quickly where any of it is thin
            touch_up = self._round > 1
            inside = current.spray_lo <= self._u <= current.spray_hi
            # the run-in is paced for the first stretch sprayed, so the nozzle arrives at speed
            local = float(np.interp(min(max(self._u, current.spray_lo), current.spray_hi),
                                    self._seen_u, self._seen_thickness))
            wanted = self.target_m * (1.0 + self.params.overfill)
            fastest = self.params.max_touch_up_m_s if touch_up else self.params.max_sweep_m_s
            thin_here = local < (self._touch_up_below if touch_up else wanted)
            spray_here = inside and thin_here
            target_p, target_u, normal = self._pose_at(current, self._u)
            speed = fastest
            if thin_here:
                speed = self.flow_m3s * self._expected_adhesion(normal[2], local) / (
                    self.params.pass_spacing_m * max(wanted - local, 1e-6))
                speed = min(fastest, max(self.params.min_sweep_m_s, speed))
            speed *= self._erratic_speed()
            # the nozzle speeds up smoothly at the start of each pass, as the boom can
            self._speed = min(speed, self._speed + SWEEP_ACCEL_M_S2 * self.dt)
            axes, error_m, error_deg = self._track(target_p, target_u)
            on_track = error_m < TRACK_TOLERANCE_M and error_deg < TRACK_TOLERANCE_DEG
            # the jet opens only at the pace set: a slow nozzle lays a lump
            spray = on_track and spray_here and self._speed >= 0.9 * speed
            if on_track:
                self._stuck_s = 0.0
                # where the boom's joints are at their top speed the line is followed slower,
                # rather than let the nozzle fall behind and off it
                step = self._speed * self.dt / self._ratio
                self._u = min(current.u_to, self._u + step) if current.forward else max(current.u_to, self._u - step)
                if self._u == current.u_to:
                    self._finish_pass()
            else:
                self._speed = 0.0
                sprayed = (self._u > current.spray_hi - CREEP_END_M if current.forward
                           else self._u < current.spray_lo + CREEP_END_M)
                if sprayed and self._stuck_s + self.dt >= CREEP_AFTER_S:
                    # the run-out, or the very end, is out of the boom's way
                    self._stuck_s = 0.0
                    self._finish_pass()
                    return ControlState(axes, buttons)
                if self._stalled():
                    return ControlState(axes, buttons)
        if spray:
            buttons.add("spray")
        return ControlState(axes, buttons)

    def close(self) -> None:
        """Release the reach planner's model."""
        if self._planner is not None:
            self._planner.close()
            self._planner = None

    def _reference(self, target_p: np.ndarray, target_u: np.ndarray) -> np.ndarray | None:
        """The joint positions that put the nozzle at the target from this set-up, as the reach
        planner solves them starting from the last ones (so they change smoothly along a pass):
        the posture the tracker leans towards. Tracking the nozzle alone, the boom takes the
        shortest way at each step and can end with a telescope fully in at a point it reaches
        only with the telescope out and the boom folded further."""
        if self._planner is None:
            return None
        start = self._posture_reference
        if start is None:
            start = np.array(list(self.robot.joint_positions.values()), dtype=float)
        pose = self._stations[self._station].pose
        from simulator.operators.reach import Target

        ok, solution = self._planner.solve(pose, Target(target_p, target_u), start.copy())
        if ok:
            self._posture_reference = solution
        return self._posture_reference

    def _expected_adhesion(self, normal_z: float, layer_m: float) -> float:
        """Share of the concrete the sweep speed assumes to stick where the rock's normal has
        z ``normal_z`` and ``layer_m`` is laid already."""
        expected = self.params.expected_adhesion
        if not self.params.anticipates_rebound or self._bare_wall_adhesion <= 0.0:
            return expected
        here = ray_adhesion(self._ray_params, self.standoff_m, 1.0, normal_z, layer_m, 0.0)
        return expected * here / self._bare_wall_adhesion

    @property
    def flow_m3s(self) -> float:
        """Concrete out of the nozzle at the pump's setting, m³/s."""
        return self._pump_m3h / 3600.0

    @property
    def _round_pump_m3h(self) -> float:
        """The pump rate this round sprays at: the working rate for the layer, less for the
        touch-ups (thin patches want thinner passes than the fastest sweep lays at full rate)."""
        if self._round <= 1:
            return self.working_pump_m3h
        return max(self._pump_range[0], round(self.working_pump_m3h * self.params.touch_up_pump_share))

    def _press_pump(self, button: str | None) -> set[str]:
        """The buttons for this step: ``button`` pressed, or released where it was held in the
        last step (the session acts on a press, not on a held button); the pump's setting noted."""
        if self._pump_pressed or button is None:
            self._pump_pressed = False
            return set()
        self._pump_pressed = True
        step = 1.0 if button == "pump_up" else -1.0
        self._pump_m3h = min(max(self._pump_m3h + step, self._pump_range[0]), self._pump_range[1])
        return {button}

    def _pump_button(self, wanted: float) -> str | None:
        """The pump button that brings the pump nearer ``wanted``, m³/h (None: it is there)."""
        if abs(wanted - self._pump_m3h) < 0.5:
            return None
        return "pump_up" if wanted > self._pump_m3h else "pump_down"

    def _creep(self, current: _Pass) -> bool:
        """Move the start of ``current`` along it, towards its sprayed stretch, where the boom
        does not get to the planned one (its reach there is tighter than planned: the booms
        kept off the rock); False once it would pass the middle of the stretch."""
        middle = (current.spray_lo + current.spray_hi) / 2
        step = CREEP_M_S * self.dt
        u = self._u + step if current.forward else self._u - step
        if (u > middle) if current.forward else (u < middle):
            return False
        self._u = u
        return True

    def _stalled(self) -> bool:
        """Count a step without progress; past ``STALL_S`` of them the pass is given up (the boom
        cannot reach it from this set-up) and the next one started. Whether it was given up."""
        self._stuck_s += self.dt
        if self._stuck_s < STALL_S:
            return False
        self._stuck_s = 0.0
        self._finish_pass()
        return True

    def _look(self, current: _Pass) -> None:
        """Note the thickness along the pass before spraying it, as the operator sees it ahead
        of the jet: in the first round what was there before the layer, in touch-up rounds the
        concrete now. The sweep speed follows this, not the concrete it is laying."""
        seen = self.env.thickness if self._round > 1 else self._before_round
        self._seen_u = np.arange(current.spray_lo, current.spray_hi + LOOK_STEP_M, LOOK_STEP_M)
        self._seen_thickness = np.array([current.chart.thickness(seen, u, current.w, low=self._thin_quantile)
                                         for u in self._seen_u])

    def _finish_pass(self) -> None:
        self._pass += 1
        if self._pass < len(self._passes):
            self._begin_transit()
            return
        if self._round < self.params.max_rounds and self.station_coverage() < self.params.coverage_goal:
            self._start_round()
        else:
            self._next_station()

    def station_coverage(self) -> float:
        """Share of the current station's area within the boom's reach at or above the target
        thickness."""
        vertices = self._stations[self._station].sprayed
        if not len(vertices):
            return 1.0
        area = self.env.vertex_area[vertices]
        covered = self.env.thickness[vertices] >= self.target_m
        return float(area[covered].sum() / area.sum())

    # --- geometry and control -----------------------------------------------------------

    def _pose_at(self, current: _Pass, u: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nozzle target position (3,), jet direction (3,) and the rock's smoothed normal (3,)
        for the pass at ``u``."""
        return self._aim_at(current.chart, u, current.w + self._erratic_offset())

    def _aim(self, chart: _Chart, u: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        """Nozzle position (3,) and jet direction (3,) that spray the point (u, w) of ``chart``."""
        nozzle, jet, _ = self._aim_at(chart, u, w)
        return nozzle, jet

    def _aim_at(self, chart: _Chart, u: float, w: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_aim`, and the smoothed normal there."""
        params = self.params
        point, normal = chart.surface(self.env, u, w)
        nozzle = point + self.standoff_m * normal
        jet = -normal
        if params.angle_error_deg:
            ahead, _ = chart.surface(self.env, u + 0.1, w)
            tangent = ahead - point
            tangent -= (tangent @ normal) * normal
            norm = np.linalg.norm(tangent)
            if norm > 1e-9:
                jet = _rotate(jet, tangent / norm, math.radians(params.angle_error_deg))
                nozzle = point - self.standoff_m * jet
        floor = self.robot.floor_height(nozzle[0], nozzle[1]) + params.min_nozzle_height_m
        if nozzle[2] < floor:
            # at the wall foot: raise the nozzle and aim down at the same point
            nozzle = nozzle.copy()
            nozzle[2] = floor
            jet = point - nozzle
            jet /= np.linalg.norm(jet)
            nozzle = point - self.standoff_m * jet
            nozzle[2] = max(nozzle[2], floor)
        return nozzle, jet, normal

    def _erratic_offset(self) -> float:
        if not self.params.erratic:
            return 0.0
        t, phase = self._time, self._wander
        wave = 0.6 * math.sin(0.9 * t + phase[0]) + 0.4 * math.sin(2.3 * t + phase[1])
        return self.params.erratic * 2.0 * self.params.pass_spacing_m * wave

    def _erratic_speed(self) -> float:
        if not self.params.erratic:
            return 1.0
        t, phase = self._time, self._wander
        wave = 0.6 * math.sin(0.7 * t + phase[2]) + 0.4 * math.sin(1.9 * t + phase[3])
        return max(0.3, 1.0 + 0.7 * self.params.erratic * wave)

    def _track(self, target_p: np.ndarray, target_u: np.ndarray) -> tuple[dict[str, float], float, float]:
        """Axis values driving the nozzle towards the target pose; and the errors (m, deg)."""
        robot = self.robot
        reference = self._reference(target_p, target_u)
        nozzle = robot.spec.nozzle
        position, direction = robot.nozzle_pose(oscillation=False)
        # the target's own motion, fed forward: the feedback alone lets the nozzle lag, and the
        # jet's turn lag, by an amount that changes along the pass, so the jet's spot on the rock
        # would speed up and slow down (a lumpy layer)
        feedforward = np.zeros(3)
        turn = np.zeros(3)
        if self._previous_target is not None:
            feedforward = (target_p - self._previous_target) / self.dt
            turn = _cross(self._previous_direction, target_u) / self.dt
            if np.linalg.norm(feedforward) > 2.0 or np.linalg.norm(turn) > 2.0:  # a jump, not a motion
                feedforward = np.zeros(3)
                turn = np.zeros(3)
        self._previous_target = target_p.copy()
        self._previous_direction = target_u.copy()
        error_p = target_p - position
        error_u = _cross(direction, target_u)
        angle = math.degrees(math.atan2(np.linalg.norm(error_u), float(direction @ target_u)))
        velocity = feedforward + POSITION_GAIN * error_p
        speed = np.linalg.norm(velocity)
        if speed > 1.5:
            velocity *= 1.5 / speed
        omega = turn + ORIENTATION_GAIN * error_u
        if angle > 90.0:  # pointing away: turn at full rate about any perpendicular axis
            omega = ORIENTATION_GAIN * _perpendicular(direction)
        linear, angular = robot.jacobian(nozzle.link, nozzle.origin)
        project = np.eye(3) - np.outer(direction, direction)
        a = np.vstack([linear, project @ angular])
        b = np.concatenate([velocity, omega])
        joints = robot.spec.joints
        q = list(robot.joint_positions.values())
        fade = np.ones(len(joints))
        posture = np.zeros(len(joints))
        for i, joint in enumerate(joints):
            if not math.isfinite(joint.lower):
                continue
            span = joint.upper - joint.lower
            room = min(q[i] - joint.lower, joint.upper - q[i]) / (LIMIT_MARGIN * span)
            fade[i] = min(1.0, max(0.0, room))
            if reference is not None and joint.control not in WRIST_AND_SLEW:
                posture[i] = POSTURE_GAIN * (reference[i] - q[i])
            elif joint.control not in WRIST_AND_SLEW:
                # the boom keeps a compact, low posture: the transport pose, telescopes half out
                rest = (joint.lower + joint.upper) / 2 if joint.kind == "prismatic" else joint.home
                posture[i] = POSTURE_GAIN * (rest - q[i])
        for link, point, clearance, away in robot.near_contacts():
            if clearance < KEEP_CLEAR_M and link != nozzle.link:
                # one more task row: move this link out along the rock's normal
                link_linear, _ = robot.jacobian(link, point)
                push = KEEP_CLEAR_GAIN * (KEEP_CLEAR_M - clearance) / KEEP_CLEAR_M
                a = np.vstack([a, away @ link_linear])
                b = np.append(b, push)
        rows = len(b)
        # solved in shares of each joint's top speed: the motion goes to the joints with speed to
        # spare, not to the one that covers the most ground per radian (which then saturates and
        # slows them all, and the nozzle lags its line)
        speeds = np.array([joint.speed for joint in joints])

        def solve(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # the task's joint rates, and the posture's pull in the task's null space
            weights = weights * speeds
            scaled = a * weights
            inverse = scaled.T @ np.linalg.inv(scaled @ scaled.T + DAMPING**2 * np.eye(rows))
            return weights * (inverse @ b), weights * ((np.eye(len(joints)) - inverse @ scaled) @ (posture / speeds))

        # a joint is slowed near a limit only while it moves towards it: one at its limit moves
        # away freely when the task needs it (a telescope fully in extends again). Slowing one
        # shifts the work onto the others, which may then head for their own limits: again,
        # until none does (each joint is slowed once at most)
        lower_half = np.array([q[i] - j.lower < j.upper - q[i] for i, j in enumerate(joints)])
        weights = np.ones(len(joints))
        for _ in range(len(joints)):
            task, pull = solve(weights)
            rates = task + pull
            towards = ((rates < 0) == lower_half) & (fade < weights)
            if not towards.any():
                break
            weights = np.where(towards, fade, weights)
        rates = task + _pull_within(task, pull, speeds) * pull
        axes = {}
        ratio = max(1.0, max(abs(r) / j.speed for r, j in zip(rates, joints, strict=True)))
        self._ratio = ratio
        for rate, joint in zip(rates, joints, strict=True):
            axes[joint.control] = rate / joint.speed / ratio
        return axes, float(np.linalg.norm(error_p)), angle

    def _stow(self) -> ControlState | None:
        """The axes folding the boom into its transport posture before the carrier moves (a
        boom left reaching for the wall runs into it); None once it is folded, or after
        STOW_S of trying."""
        robot = self.robot
        self._stow_s += self.dt
        q = robot.joint_positions
        axes, folded = {}, True
        for joint in robot.spec.joints:
            error = joint.home - q[joint.name]
            if not math.isfinite(joint.lower):
                error = math.remainder(error, 2 * math.pi)
            folded &= abs(error) < STOW_TOLERANCE
            axes[joint.control] = max(-1.0, min(1.0, STOW_GAIN * error / joint.speed))
        return None if folded or self._stow_s > STOW_S else ControlState(axes)

    def _drive(self) -> ControlState:
        """Fold the boom, drive the carrier to the station's pose; then start the first round
        there. A carrier that makes no headway (run into the rock) works from where it is."""
        robot = self.robot
        if not self._stowed:
            stow = self._stow()
            if stow is not None:
                return stow
            self._stowed = True
        station = self._stations[self._station].pose
        target = station if self._approach is None else self._approach
        x, y, heading = robot.carrier_pose
        forward = np.array([-math.sin(heading), math.cos(heading)])
        offset = target[:2] - np.array([x, y])
        along = float(offset @ forward)
        lateral = float(offset @ np.array([-forward[1], forward[0]]))
        carrier = robot.spec.carrier
        # headway: the distance left, as it was a while ago
        self._drive_s += self.dt
        if abs(along) < self._closest - DRIVE_TOLERANCE_M:
            self._closest, self._drive_s = abs(along), 0.0
        if self._drive_s > DRIVE_STALL_S:
            self._approach = None
            self._approaches = MAX_APPROACHES
            along = 0.0
            lateral = 0.0
        if abs(along) < DRIVE_TOLERANCE_M and abs(robot.carrier_speed) < 0.05:
            self._closest, self._drive_s = math.inf, 0.0
            if self._approach is not None:
                self._approach = None  # lined up behind the set-up: now drive onto it
                return ControlState()
            if abs(lateral) > LATERAL_TOLERANCE_M and self._approaches < MAX_APPROACHES:
                # beside the set-up: back off along its line and come again, steering onto it
                self._approaches += 1
                ahead = np.array([-math.sin(station[2]), math.cos(station[2])])
                self._approach = np.array([*(station[:2] - APPROACH_M * ahead), station[2]])
                return ControlState()
            self._approaches = 0
            self._start_round()
            return ControlState()
        wanted = math.copysign(min(carrier.max_speed_m_s, math.sqrt(2 * carrier.accel_m_s2 * abs(along)) * 0.8),
                               along)
        drive = wanted / carrier.max_speed_m_s
        # the heading turns with the steering one way driving forward and the other reversing;
        # either way the lateral offset is closed by steering towards it
        backing = 1.0 if along >= 0 else -1.0
        heading_error = backing * math.remainder(target[2] - heading, 2 * math.pi) + math.atan(0.5 * lateral)
        steer = max(-1.0, min(1.0, 2.0 * heading_error / carrier.max_steer_rad))
        return ControlState({"drive": drive, "steer": steer})


def robot_reach(robot: Robot) -> float:
    """Horizontal reach of the boom from its slew pivot with every telescope out, m."""
    probe = Robot(robot.spec.name, models_dir=robot.spec.urdf_path.parent)
    try:
        positions = {j.name: (j.upper if j.kind == "prismatic" else 0.0) for j in probe.spec.joints}
        probe.set_joint_positions(positions)
        pivot = probe.link_pose(probe.pivot_link)[0]
        return float(np.linalg.norm((probe.nozzle_pose(oscillation=False)[0] - pivot)[:2]))
    finally:
        probe.close()


def _rotate(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation of ``vector`` about unit ``axis`` by ``angle`` rad."""
    return (vector * math.cos(angle) + _cross(axis, vector) * math.sin(angle)
            + axis * (axis @ vector) * (1 - math.cos(angle)))


def _perpendicular(direction: np.ndarray) -> np.ndarray:
    helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    axis = _cross(direction, helper)
    return axis / np.linalg.norm(axis)


def _pull_within(task: np.ndarray, pull: np.ndarray, speeds: np.ndarray) -> float:
    """The share, 0..1, of the posture's pull that keeps every joint within its top speed on top
    of ``task`` (0 where the task alone needs more: the pull gives way before the line is
    followed slower)."""
    if np.all(np.abs(task + pull) <= speeds):
        return 1.0
    lo, hi = 0.0, 1.0
    if not np.all(np.abs(task) <= speeds):
        return 0.0
    for _ in range(12):
        mid = (lo + hi) / 2
        if np.all(np.abs(task + mid * pull) <= speeds):
            lo = mid
        else:
            hi = mid
    return lo


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two (3,) vectors (numpy's is slow for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class AutopilotOperator:
    """The :class:`Autopilot` as an operator: planned on the session at :meth:`reset`.

    params   : technique and sloppiness (None: a skilled operator)
    pump_m3h : the pump rate its sweeps are paced for, m³/h (None: the session's setting at
               reset; give the working rate where another operator sets the pump first)
    """

    def __init__(self, params: AutopilotParams | None = None, *, pump_m3h: float | None = None) -> None:
        self.params = params or AutopilotParams()
        self.pump_m3h = pump_m3h
        self.pilot: Autopilot | None = None

    def reset(self, session) -> None:
        scenario = session.scenario
        pump = session.settings.pump_m3h if self.pump_m3h is None else self.pump_m3h
        try:
            self.pilot = Autopilot(session.robot, session.env, scenario.assessed_region,
                                   scenario.target_thickness_m, pump_m3h=pump, params=self.params,
                                   model=session.model, dt=session.dt, settings=session.settings)
        except ValueError as error:
            raise OperatorError(f"the autopilot cannot spray this scenario: {error}") from None

    def controls(self, session) -> ControlState | None:
        if self.pilot is None:
            raise OperatorError("the autopilot was not reset on a session")
        controls = self.pilot.poll()
        if self.pilot.done and self.pilot.unreachable:
            # rather than press end: the session's reason says what was left and why
            session.stop(f"{UNREACHABLE}: {', '.join(self.pilot.unreachable)}")
            return None
        return controls


def skilled(*, seed: int = 0, pump_m3h: float | None = None) -> AutopilotOperator:
    """The autopilot spraying as a skilled operator (``seed``: its wandering's seed)."""
    return AutopilotOperator(AutopilotParams(seed=seed), pump_m3h=pump_m3h)


def sloppy(*, seed: int = 0, pump_m3h: float | None = None) -> AutopilotOperator:
    """The autopilot spraying as a careless operator (:meth:`AutopilotParams.sloppy`)."""
    return AutopilotOperator(AutopilotParams.sloppy(seed), pump_m3h=pump_m3h)
