"""Where the carrier can stand to spray a stretch of rock: inverse kinematics on a probe robot.

An operator sets the carrier up where the boom reaches all of the work within its joint limits
(the slew's ±40 degrees on the Potenza, the lift, the telescopes) and where the carrier itself
fits: clear of the walls and inside the tunnel. :class:`ReachPlanner` answers that with the
robot's own model: for each candidate carrier pose (back from the work along the tunnel and
across it) it solves the nozzle pose of sample targets by damped least squares on the joint
positions, clamped inside the limits, on a probe robot in its own pybullet world (the session's
robot is never moved), and picks the pose that reaches the most of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from simulator.robot.kinematics import link_frames, point_jacobian
from simulator.robot.robot import Robot, axis_point

REACH_TOLERANCE_M = 0.08  # a target is reached when the nozzle is this close to it (the sweep: 0.15)
REACH_TOLERANCE_DEG = 6.0  # and the jet this close to its direction (the sweep: 8)
IK_ITERATIONS = 40  # damped least-squares steps per target at most
IK_PATIENCE = 6  # steps without a 3 % gain before a search is given up
IK_DAMPING = 0.1  # of the least squares (m, rad)
IK_MAX_STEP = 0.3  # rad or m, the largest joint change in one step
# a solution keeps this share of each joint's range inside its limits: the live tracker fades a
# joint's use near its limits, so a target reached only at a limit is not reachable
LIMIT_SHARE = 0.03
# a set-up is chosen, where one can, that reaches the work with every joint this share of its
# range inside its limits: there the live tracker moves each joint at full speed
COMFORT_SHARE = 0.12
CARRIER_CLEAR_M = 0.4  # the carrier's side keeps this far from the rock
PORTAL_CLEAR_M = 0.3  # and its tail this far inside the tunnel's near end
BACK_STEPS_M = (-1.5, -0.5, 0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5, 9.5)  # pivot back from the work, m
LATERAL_STEPS = 7  # offsets across the tunnel tried, from wall to wall
PATIENCE_POSES = 24  # carrier poses tried without reaching more before the search stops
# targets this much beyond the boom's horizontal reach or its slew are not searched for
ENVELOPE_SLACK_M = 0.6
SLEW_SLACK_DEG = 15.0  # the nozzle head reaches a little beside the boom's plane


@dataclass(frozen=True)
class Target:
    """A nozzle pose to reach: the jet's origin (3,) m and direction (3,) unit."""

    position: np.ndarray
    direction: np.ndarray


@dataclass
class Placement:
    """A carrier pose (x m, y m, heading rad) and which of the targets it reaches."""

    pose: np.ndarray
    reached: np.ndarray  # (n,) bool
    lateral_m: float
    back_m: float

    @property
    def complete(self) -> bool:
        return bool(self.reached.all())


class ReachPlanner:
    """Reachability of nozzle targets from carrier poses in ``env`` for ``robot``'s model."""

    def __init__(self, robot: Robot, env) -> None:
        self.env = env
        self.probe = Robot(robot.spec.name, None, base_pose=(0.0, 0.0, 0.0),
                           models_dir=robot.spec.urdf_path.parent)
        spec = self.probe.spec
        self._names = [joint.name for joint in spec.joints]
        lower = np.array([joint.lower for joint in spec.joints])
        upper = np.array([joint.upper for joint in spec.joints])
        finite = np.isfinite(lower) & np.isfinite(upper)
        self._limits = {}
        for share in (COMFORT_SHARE, LIMIT_SHARE):
            margin = np.where(finite, share * (upper - lower), 0.0)
            self._limits[share] = (np.where(finite, lower + margin, -np.inf), np.where(finite, upper - margin, np.inf))
        self._lower, self._upper = self._limits[LIMIT_SHARE]
        # the search starts from a working posture: boom half lifted, telescopes half out
        start = np.array([joint.home for joint in spec.joints], dtype=float)
        for i, joint in enumerate(spec.joints):
            if finite[i] and joint.kind == "prismatic":
                start[i] = (lower[i] + upper[i]) / 2
            elif finite[i] and joint.control == "boom_lift":
                start[i] = lower[i] + 0.6 * (upper[i] - lower[i])
        self._start = np.clip(start, self._lower, self._upper)
        # and, where that ends in a local minimum (the head turned the wrong way, the second
        # boom folded the wrong side), from other postures of the boom's folding joints
        self._starts = [self._start]
        for i, joint in enumerate(spec.joints):
            if finite[i] and joint.control in ("boom2_fold", "nozzle_tilt", "boom_lift"):
                for share in (0.2, 0.8):
                    other = self._start.copy()
                    other[i] = lower[i] + share * (upper[i] - lower[i])
                    self._starts.append(np.clip(other, self._lower, self._upper))
        self._pivot = pivot_offset(self.probe)
        self._chain = self.probe._chain
        nozzle = spec.nozzle
        self._jet = np.array([nozzle.origin, nozzle.axis], dtype=np.float64)
        self._jet[1] /= np.linalg.norm(self._jet[1])
        self._nozzle_slot = self._chain.link_names.index(nozzle.link)
        self._pos = np.zeros((len(self._chain.link_names), 3))
        self._rot = np.zeros((len(self._chain.link_names), 3, 3))
        self._reach = _reach(self.probe, upper)
        slew = [j for j in spec.joints if j.control == "boom_slew" and math.isfinite(j.upper)]
        self._slew_deg = math.degrees(max(slew[0].upper, -slew[0].lower)) if slew else 180.0
        # the carrier's footprint in its own frame: across (half width) and along (tail, nose)
        boxes = [shape for shape in spec.collisions if shape.link == spec.base_link and shape.kind == "box"]
        self._half_width = max((abs(s.xyz[0]) + s.size[0] / 2 for s in boxes), default=1.25)
        self._tail = max((-(s.xyz[1] - s.size[1] / 2) for s in boxes), default=4.0)
        self._nose = max((s.xyz[1] + s.size[1] / 2 for s in boxes), default=3.0)

    def close(self) -> None:
        self.probe.close()

    # --- inverse kinematics -------------------------------------------------------------

    def solve(self, pose: np.ndarray, target: Target, start: np.ndarray | None = None
              ) -> tuple[bool, np.ndarray]:
        """Whether the nozzle reaches ``target`` from carrier ``pose`` within the joint limits
        (less their margin), and the joint positions found (to start the next search from)."""
        q = (self._start if start is None else start).copy()
        chain = self._chain
        ok = _solve(chain.parent, chain.kind, chain.origin_xyz, chain.origin_rot, chain.axis, chain.q_index,
                    np.array([pose[0], pose[1], 0.0]), float(pose[2]), self._jet, self._nozzle_slot,
                    target.position, target.direction, q, self._lower, self._upper, self._pos, self._rot)
        return bool(ok), q

    def reached(self, pose: np.ndarray, targets: list[Target], needed: int = 0, thorough: bool = True) -> np.ndarray:
        """(n,) bool: which ``targets`` the nozzle reaches from carrier ``pose``. The search
        gives up (the rest False) once fewer than ``needed`` could still be reached; not
        ``thorough``, it tries fewer starting postures (to compare carrier poses quickly)."""
        starts = self._starts if thorough else self._starts[:1]
        out = np.zeros(len(targets), dtype=bool)
        self.probe.set_carrier_pose(*pose)
        pivot, _ = self.probe.link_pose(self.probe.pivot_link)
        forward = np.array([-math.sin(pose[2]), math.cos(pose[2])])
        q = None
        for i, target in enumerate(targets):
            if out.sum() + len(targets) - i < needed:
                break
            # out of the boom's horizontal reach or its slew: no search needed
            offset = target.position[:2] - pivot[:2]
            distance = float(np.linalg.norm(offset))
            if distance > self._reach + ENVELOPE_SLACK_M:
                continue
            if distance > ENVELOPE_SLACK_M:
                slew = math.degrees(math.acos(min(1.0, max(-1.0, float(offset @ forward) / distance))))
                if slew > self._slew_deg + SLEW_SLACK_DEG:
                    continue
            for start in ([q] if q is not None else []) + starts:
                out[i], found = self.solve(pose, target, start)
                if out[i]:
                    q = found  # neighbouring targets start from here (fewer steps)
                    break
        return out

    # --- carrier placement --------------------------------------------------------------

    def place(self, chainage: float, targets: list[Target], preferred_back_m: float = 3.0) -> Placement | None:
        """The carrier pose that reaches the most of ``targets`` (around ``chainage``, the
        work's middle): the slew pivot some way back from the work and the carrier across the
        tunnel, clear of its walls and inside it. Of poses that reach as many, the one nearest
        the tunnel's axis (the easiest to drive to and to work from), then the one with its
        pivot nearest ``preferred_back_m`` back. None when the carrier fits nowhere there."""
        env = self.env
        lo = float(env.chainage.min())
        candidates = []
        # the preferred distance itself, or as near it as the tunnel's near end allows, first
        deepest = chainage - self._pivot - self._tail - lo - PORTAL_CLEAR_M
        backs = sorted({*BACK_STEPS_M, min(preferred_back_m, deepest)}, key=lambda b: abs(b - preferred_back_m))
        for back in backs:
            station = chainage - back - self._pivot
            if station - self._tail < lo + PORTAL_CLEAR_M:
                continue  # the carrier's tail would be outside the tunnel
            centre, forward, heading = axis_frame(env, station)
            right = np.array([forward[1], -forward[0], 0.0])
            room = self._room(station, centre, right)
            if room is None:
                continue
            laterals = np.linspace(room[0], room[1], LATERAL_STEPS)
            if room[0] <= 0.0 <= room[1]:
                laterals = np.append(laterals, 0.0)
            for lateral in laterals:
                position = centre + lateral * right
                candidates.append((round(abs(float(lateral)), 2), abs(back - preferred_back_m),
                                   np.array([position[0], position[1], heading]), float(lateral), back))
        candidates.sort(key=lambda c: (c[0], c[1]))
        # first a set-up that reaches all of it comfortably; else the one that reaches the most
        self._lower, self._upper = self._limits[COMFORT_SHARE]
        try:
            for _, _, pose, lateral, back in candidates:
                # the search stops at the first target missed, so each pose costs little
                reached = self.reached(pose, targets, len(targets))
                if reached.all():
                    return Placement(pose, reached, lateral, back)
        finally:
            self._lower, self._upper = self._limits[LIMIT_SHARE]
        best: Placement | None = None
        since = 0
        for _, _, pose, lateral, back in candidates:
            needed = 1 if best is None else int(best.reached.sum()) + 1
            reached = self.reached(pose, targets, needed, thorough=False)
            since += 1
            if best is None or reached.sum() > best.reached.sum():
                best, since = Placement(pose, reached, lateral, back), 0
                if best.complete:
                    break
            if since >= PATIENCE_POSES:
                break  # the poses are tried nearest first: farther ones seldom do better
        if best is not None:  # what the chosen pose reaches, searched thoroughly
            best.reached = self.reached(best.pose, targets)
        return best

    def _room(self, station: float, centre: np.ndarray, right: np.ndarray) -> tuple[float, float] | None:
        """The carrier origin's lateral range (m, to the right of the axis) at ``station`` with
        its sides clear of the rock along its length; None where it does not fit."""
        env = self.env
        keep = (env.chainage >= station - self._tail) & (env.chainage <= station + self._nose)
        # the rock beside the carrier: what stands up to the carrier's height off the floor
        keep &= (env.rest_vertices[:, 2] > 0.2) & (env.rest_vertices[:, 2] < 3.0)
        if "face" in env.region_names:
            keep &= env.region_id != env.region_names.index("face")
        if not keep.any():
            return None
        across = (env.rest_vertices[keep] - centre) @ right
        left_wall = across[across < 0]
        right_wall = across[across > 0]
        if not len(left_wall) or not len(right_wall):
            return None
        low = float(left_wall.max()) + self._half_width + CARRIER_CLEAR_M
        high = float(right_wall.min()) - self._half_width - CARRIER_CLEAR_M
        if low > high:
            return None
        return low, high


def pivot_offset(robot: Robot) -> float:
    """How far ahead of the carrier's origin the slew pivot is, m."""
    pivot, _ = robot.link_pose(robot.pivot_link)
    base, rotation = robot.link_pose(robot.spec.base_link)
    return float((rotation.T @ (pivot - base))[1])


def _reach(probe: Robot, upper: np.ndarray) -> float:
    """Horizontal distance from the slew pivot to the nozzle with every telescope out, m."""
    positions = {j.name: (upper[i] if j.kind == "prismatic" else 0.0) for i, j in enumerate(probe.spec.joints)}
    probe.set_carrier_pose(0.0, 0.0, 0.0)
    probe.set_joint_positions(positions)
    pivot = probe.link_pose(probe.pivot_link)[0]
    return float(np.linalg.norm((probe.nozzle_pose(oscillation=False)[0] - pivot)[:2]))


def axis_frame(env, chainage: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The tunnel axis at ``chainage``: its point (3,) at floor level, forward unit (3,) and
    the heading (rad) a carrier facing along it has."""
    centre = axis_point(env, chainage)
    ahead = axis_point(env, chainage + 0.5) - axis_point(env, chainage - 0.5)
    heading = math.atan2(-ahead[0], ahead[1]) if np.linalg.norm(ahead[:2]) > 1e-9 else 0.0
    forward = np.array([-math.sin(heading), math.cos(heading), 0.0])
    return centre, forward, heading


@njit(cache=True)
def _solve(parent, kind, origin_xyz, origin_rot, axis, q_index, base, heading, jet, slot, target_p, target_u,
           q, lower, upper, pos, rot):
    """Damped least squares on the joint positions ``q`` (changed in place) towards the jet
    origin ``target_p`` (3,) and direction ``target_u`` (3,), clamped to ``lower``-``upper``;
    whether it got within the reach tolerance. ``jet`` (2, 3): the jet's origin and axis in
    the nozzle link ``slot``'s frame; ``pos``, ``rot``: scratch link frames."""
    n = q.shape[0]
    linear = np.zeros((3, n))
    angular = np.zeros((3, n))
    a = np.zeros((6, n))
    b = np.zeros(6)
    normal = np.zeros((6, 6))
    best, since = np.inf, 0
    tolerance_rad = math.radians(REACH_TOLERANCE_DEG)
    for _ in range(IK_ITERATIONS):
        link_frames(parent, kind, origin_xyz, origin_rot, axis, q_index, q, base, heading, pos, rot)
        origin = pos[slot] + rot[slot] @ jet[0]
        direction = rot[slot] @ jet[1]
        error_p = target_p - origin
        error_u = np.cross(direction, target_u)
        angle = math.atan2(np.linalg.norm(error_u), direction @ target_u)
        distance = np.linalg.norm(error_p)
        if distance < REACH_TOLERANCE_M and angle < tolerance_rad:
            return True
        # a search pinned against the limits stops closing in: give it up
        error = distance + angle
        if error < 0.97 * best:
            since = 0
        else:
            since += 1
        best = min(best, error)
        if since >= IK_PATIENCE:
            return False
        if angle > 0.5 * math.pi:  # pointing away: turn about any axis across the jet
            helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
            error_u = np.cross(direction, helper)
            error_u /= np.linalg.norm(error_u)
        linear[:] = 0.0
        angular[:] = 0.0
        point_jacobian(pos, rot, parent, kind, axis, q_index, slot, jet[0], linear, angular)
        project = np.eye(3) - np.outer(direction, direction)
        a[:3] = linear
        a[3:] = project @ angular
        b[:3] = error_p
        b[3:] = error_u
        at = np.ascontiguousarray(a.T)
        normal[:] = a @ at
        for i in range(6):
            normal[i, i] += IK_DAMPING * IK_DAMPING
        step = at @ np.linalg.solve(normal, b)
        largest = np.max(np.abs(step))
        if largest > IK_MAX_STEP:
            step *= IK_MAX_STEP / largest
        for i in range(n):
            q[i] = min(upper[i], max(lower[i], q[i] + step[i]))
    return False
