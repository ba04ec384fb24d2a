"""The simulated sprayer: a URDF model in pybullet (DIRECT), moved kinematically, stopped by the rock.

Each :meth:`Robot.step` turns the control axes into joint speed commands, moves every joint
towards its commanded speed within its acceleration, brakes in time for its limits and never
passes them (kinematic motion, no constraint solver: the original found a solved chain
unstable), drives the carrier with a bicycle model, and computes the link frames from the
URDF chain (:mod:`simulator.robot.kinematics`; the pybullet body, which answers the Jacobian,
is posed only when that is asked for). Then the checked links are measured against the **current** tunnel surface (``env.vertices``, which
move as concrete builds; :mod:`simulator.robot.contact`). A motion that would bring a link
into contact while getting closer is blocked: that joint (or the carrier) stays where it was
and stops, the step reports a collision, and the other joints keep moving. Coming within the
model's warning distance is reported as ``near_rock``.

Frames: the tunnel frame of :mod:`simulator.environment.surface`; the carrier's heading is its
rotation about z, 0 facing +y (towards the face), positive to the left.
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from simulator.controls.state import ControlState, axis_indices
from simulator.robot.contact import (
    SCAN_SLACK_M,
    ContactShapes,
    VertexChunks,
    cached_clearances,
    contact_margin,
)
from simulator.robot.kinematics import Chain, matrices_to_quaternions
from simulator.robot.spec import MODELS_DIR, RobotSpec, load_spec

DEFAULT_MODEL = "potenza"
LIMIT_SNAP = 1e-9  # a joint this close to its limit (rad or m) is at it
CLOSER_TOLERANCE_M = 1e-4  # a link in contact may move by this much closer (numerical noise)
FLOOR_CELL_M = 1.0  # floor height grid under the carrier, from the invert's vertices
FACE_CLEARANCE_M = 3.0  # default carrier position: the home nozzle this far from the far end
LOG_COMPACT_AT = 1 << 16  # entries of the moved-groups log kept before the part all shapes read is dropped


@dataclass(frozen=True)
class RobotStep:
    """What a step of the robot did.

    collision       : a motion into the rock was blocked in this step
    near_rock       : a checked link is closer to the surface than the warning distance
    min_clearance_m : the smallest clearance of a checked link to the surface, m; anything
                      beyond the warning distance reads as the warning distance
    nearest_link    : the link with that clearance (None when nothing is within warning)
    blocked         : the joints (and "carrier") whose motion was blocked
    """

    collision: bool
    near_rock: bool
    min_clearance_m: float
    nearest_link: str | None = None
    blocked: tuple[str, ...] = ()


@dataclass(frozen=True)
class LightPose:
    """A lamp as it is now: position (3,) m, direction (3,) unit, cone half-angle deg, lm."""

    name: str
    position: np.ndarray
    direction: np.ndarray
    cone_deg: float
    lumen: float
    on: bool


@contextmanager
def _quiet_stdout():
    """Silence pybullet's C-level prints while loading (it warns about missing inertia,
    which a kinematic robot does not use)."""
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class Robot:
    """A robot model in its own pybullet DIRECT world, optionally in an environment.

    model_name : a model in ``simulator/robot/models/`` ("potenza", "mamba")
    env        : the :class:`~simulator.environment.mesh.Environment` it works in (None: no
                 contact checks, no floor: the carrier stands at z = 0)
    base_pose  : (x m, y m, heading rad) of the carrier; None puts it on the tunnel axis near
                 the far end (see :func:`default_base_pose`)
    joints     : starting joint positions by name (rad or m); the model's home otherwise
    models_dir : where the model's two files are (the shipped models by default)
    """

    def __init__(
        self,
        model_name: str = DEFAULT_MODEL,
        env=None,
        base_pose: tuple[float, float, float] | None = None,
        joints: dict[str, float] | None = None,
        models_dir: Path = MODELS_DIR,
    ) -> None:
        import pybullet

        self.spec: RobotSpec = load_spec(model_name, models_dir)
        self.env = env
        self._p = pybullet
        with _quiet_stdout():
            self._client = pybullet.connect(pybullet.DIRECT)
            self._body = pybullet.loadURDF(
                str(self.spec.urdf_path), useFixedBase=True, physicsClientId=self._client
            )
        names = {}
        self._link_names = [self.spec.base_link]
        for index in range(pybullet.getNumJoints(self._body, physicsClientId=self._client)):
            info = pybullet.getJointInfo(self._body, index, physicsClientId=self._client)
            names[info[1].decode()] = index
            self._link_names.append(info[12].decode())
        self._joint_index = [names[joint.name] for joint in self.spec.joints]
        self._chain = Chain(self.spec.urdf_path, self._link_names, [joint.name for joint in self.spec.joints])
        self._link_pos = np.zeros((len(self._link_names), 3))
        self._link_rot = np.zeros((len(self._link_names), 3, 3))
        self._bullet_posed = False
        self._floor_at: tuple[float, float, np.ndarray] | None = None
        self._slots = {name: slot for slot, name in enumerate(self._link_names)}
        self._q = np.array([joint.home for joint in self.spec.joints])
        joints_ = self.spec.joints
        self._joint_slot = {joint.name: i for i, joint in enumerate(joints_)}
        self._joint_axes = axis_indices(joint.control for joint in joints_)
        self._joint_speed = np.array([joint.speed for joint in joints_], dtype=np.float64)
        self._joint_accel = np.array([joint.accel for joint in joints_], dtype=np.float64)
        self._joint_lower = np.array([joint.lower for joint in joints_], dtype=np.float64)
        self._joint_upper = np.array([joint.upper for joint in joints_], dtype=np.float64)
        self._joint_continuous = np.array([joint.kind == "continuous" for joint in joints_])
        self._latched_mask = np.zeros(len(joints_), dtype=bool)
        self._v = np.zeros(len(self.spec.joints))
        self._speed = 0.0
        self._steer = 0.0
        self.time_s = 0.0
        self.oscillating = False
        self.lights_on = True
        self.collisions = 0
        self._held: frozenset[str] = frozenset()
        self._held_bits = 0
        self._was_blocked = False
        # blocked motions stay blocked while the operator keeps pushing that way:
        # joint name (or "carrier") -> sign of the command that ran into the rock
        self._latched: dict[str, float] = {}

        self._jet_origin = np.array(self.spec.nozzle.origin)
        self._jet_axis = np.array(self.spec.nozzle.axis)
        helper = np.array([1.0, 0.0, 0.0]) if abs(self._jet_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        b1 = np.cross(self._jet_axis, helper)
        b1 /= np.linalg.norm(b1)
        self._jet_basis = (b1, np.cross(self._jet_axis, b1))  # the oscillation circle's plane

        self._shapes = ContactShapes(
            [s for s in self.spec.collisions if s.link in self.spec.contact_links], self._slots
        )
        self._distance = np.full(len(self._shapes), self.spec.warning_m)
        self._nearest = np.full(len(self._shapes), -1, dtype=np.int64)
        # the last scan of each shape, kept by cached_clearances; a shape that has not moved,
        # near a surface that has not changed, keeps its answer without a new scan
        n_shapes = len(self._shapes)
        self._memo_distance = np.full(n_shapes, self.spec.warning_m)
        self._memo_center = np.zeros((n_shapes, 3))
        self._memo_rot = np.zeros((n_shapes, 3, 3))
        self._chunks = VertexChunks(env) if env is not None else None
        n_groups = len(self._chunks.group_radius) if env is not None else 0
        self._memo_bound = np.zeros(n_shapes)
        self.last_scanned = 0  # shapes the last contact check scanned (the others kept their answer)
        self._clear_step = RobotStep(False, False, self.spec.warning_m, None, ())
        self._memo_seen = np.zeros(n_shapes, dtype=np.int64)
        self._memo_candidate = np.zeros((n_shapes, n_groups), dtype=bool)
        self._memo_valid = np.zeros(n_shapes, dtype=bool)
        self._posed: tuple[np.ndarray, np.ndarray] | None = None
        self._reposed = True  # the link frames changed since the last contact check
        self._pose_id = 0  # counts the times the link frames changed
        self._nozzle_memo: tuple[tuple, np.ndarray, np.ndarray] | None = None
        self._floor = _FloorGrid(env)
        if env is not None:
            self.margin_m = contact_margin(self.spec.contact_margin_m, env.edge_length["median"])
        else:
            self.margin_m = self.spec.contact_margin_m
        self._carrier = np.zeros(3)
        if joints:
            self.set_joint_positions(joints)
        self._pose_and_measure(self._q, self._carrier)
        if base_pose is None and env is not None:
            base_pose = default_base_pose(env, self.nozzle_pose()[0][1])
        if base_pose is not None:
            self.set_carrier_pose(*base_pose)

    # --- state --------------------------------------------------------------------------

    @property
    def joint_positions(self) -> dict[str, float]:
        """Joint positions by name, rad or m."""
        return {joint.name: float(q) for joint, q in zip(self.spec.joints, self._q, strict=True)}

    @property
    def joint_velocities(self) -> dict[str, float]:
        """Joint speeds by name, rad/s or m/s."""
        return {joint.name: float(v) for joint, v in zip(self.spec.joints, self._v, strict=True)}

    def floor_height(self, x: float, y: float) -> float:
        """Height of the floor (the invert) under (x, y), m; 0 without an environment."""
        return self._floor.height(x, y)

    @property
    def pivot_link(self) -> str:
        """The link the boom slews on (the base of the boom)."""
        for joint in self.spec.joints:
            if joint.control == "boom_slew":
                return joint.child
        return self.spec.joints[0].child

    @property
    def carrier_pose(self) -> tuple[float, float, float]:
        """(x m, y m, heading rad) of the carrier."""
        return tuple(float(c) for c in self._carrier)

    @property
    def carrier_speed(self) -> float:
        """Carrier speed along its heading, m/s (negative reversing)."""
        return self._speed

    def set_joint_positions(self, positions: dict[str, float]) -> None:
        """Place joints (rad or m, clamped to their limits) and stop them; for set-up, no checks."""
        for name, value in positions.items():
            joint = self.spec.joint(name)
            i = self.spec.joints.index(joint)
            self._q[i] = min(joint.upper, max(joint.lower, float(value)))
            self._v[i] = 0.0
        self._pose_and_measure(self._q, self._carrier)

    def set_carrier_pose(self, x: float, y: float, heading: float) -> None:
        """Place the carrier (m, m, rad) and stop it; for set-up, no checks."""
        self._carrier = np.array([x, y, heading], dtype=np.float64)
        self._speed = 0.0
        self._pose_and_measure(self._q, self._carrier)

    # --- stepping -----------------------------------------------------------------------

    def step(self, controls: ControlState, dt: float) -> RobotStep:
        """Move the robot for ``dt`` seconds under ``controls``; see :class:`RobotStep`."""
        if controls.button_bits != self._held_bits:
            held = controls.buttons
            pressed = held - self._held
            self._held, self._held_bits = held, controls.button_bits
            if "oscillation" in pressed:
                self.oscillating = not self.oscillating
            if "lights" in pressed:
                self.lights_on = not self.lights_on
        self.time_s += dt
        for name, sign in list(self._latched.items()):
            if self._command(controls, name) * sign <= 0:
                del self._latched[name]

        q_old, carrier_old = self._q.copy(), self._carrier.copy()
        q_new, v_new = self._advance_joints(controls, dt)
        carrier_new = self._advance_carrier(controls, dt)
        distance = self._pose_and_measure(q_new, carrier_new)
        blocked: list[str] = []
        if self.env is not None and self._violates(distance):
            moving = [i for i in range(len(q_new)) if q_new[i] != q_old[i]]
            carrier_moving = bool((carrier_new != carrier_old).any())
            accepted = []
            for i in moving:
                trial = q_old.copy()
                trial[i] = q_new[i]
                if not self._violates(self._pose_and_measure(trial, carrier_old)):
                    accepted.append(i)
            carrier_ok = carrier_moving and not self._violates(self._pose_and_measure(q_old, carrier_new))
            final_q = q_old.copy()
            final_q[accepted] = q_new[accepted]
            final_carrier = carrier_new if carrier_ok else carrier_old
            distance = self._pose_and_measure(final_q, final_carrier)
            if self._violates(distance):
                accepted, carrier_ok = [], False
                final_q, final_carrier = q_old, carrier_old
                distance = self._pose_and_measure(final_q, final_carrier)
            for i in moving:
                if i not in accepted:
                    q_new[i], v_new[i] = q_old[i], 0.0
                    blocked.append(self.spec.joints[i].name)
            if carrier_moving and not carrier_ok:
                carrier_new = carrier_old
                self._speed = 0.0
                blocked.append("carrier")
            for name in blocked:
                sign = math.copysign(1.0, self._command(controls, name)) if self._command(controls, name) else 0.0
                if sign:
                    self._latched[name] = sign
        blocked += [name for name in self._latched if name not in blocked]
        self._q, self._v, self._carrier = q_new, v_new, carrier_new
        self._distance = distance
        collision = bool(blocked)
        if collision and not self._was_blocked:
            self.collisions += 1
        self._was_blocked = collision
        return self._report(collision, tuple(blocked))

    def clearance(self) -> RobotStep:
        """Re-measure the clearance where the robot stands (after the surface changed); the
        contact check of a step without the motion."""
        self._distance = self._measure()
        return self._report(False, ())

    def _report(self, collision: bool, blocked: tuple[str, ...]) -> RobotStep:
        if len(self._distance) == 0 or self.env is None:
            return RobotStep(collision, False, self.spec.warning_m, None, blocked)
        s = int(self._distance.argmin())
        clearance = float(max(self._distance[s], 0.0))
        near = clearance < self.spec.warning_m
        if not (near or collision or blocked):
            return self._clear_step  # the common answer, made once
        return RobotStep(collision, near, min(clearance, self.spec.warning_m),
                         self._shapes.names[s] if near else None, blocked)

    def _violates(self, distance: np.ndarray) -> bool:
        """Whether a pose brings a link into contact while getting closer than it was."""
        if not len(distance) or distance.min() >= self.margin_m:
            return False
        return bool(((distance < self.margin_m) & (distance < self._distance - CLOSER_TOLERANCE_M)).any())

    def _command(self, controls: ControlState, name: str) -> float:
        """The control axis value driving joint ``name`` (or the carrier's drive)."""
        return controls.axis("drive" if name == "carrier" else self.spec.joint(name).control)

    def _advance_joints(self, controls: ControlState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and speeds after ``dt`` under ``controls`` (new arrays)."""
        latched = self._latched_mask
        latched[:] = False
        for name in self._latched:
            if name != "carrier":
                latched[self._joint_slot[name]] = True
        q, v = self._q.copy(), self._v.copy()
        joint_motion(q, v, np.array(controls.axis_values(self._joint_axes)), self._joint_speed,
                     self._joint_accel, self._joint_lower, self._joint_upper, self._joint_continuous,
                     latched, dt)
        return q, v

    def _advance_carrier(self, controls: ControlState, dt: float) -> np.ndarray:
        carrier = self.spec.carrier
        target = controls.axis("drive") * carrier.max_speed_m_s
        step = carrier.accel_m_s2 * dt
        self._speed += min(step, max(-step, target - self._speed))
        steer_target = controls.axis("steer") * carrier.max_steer_rad
        step = carrier.steer_rate_rad_s * dt
        self._steer += min(step, max(-step, steer_target - self._steer))
        if "carrier" in self._latched:
            self._speed = 0.0
        x, y, heading = self._carrier
        if self._speed == 0.0:
            return self._carrier.copy()
        heading += self._speed * math.tan(self._steer) / carrier.wheelbase_m * dt
        x -= math.sin(heading) * self._speed * dt
        y += math.cos(heading) * self._speed * dt
        return np.array([x, y, heading])

    def _pose_and_measure(self, q: np.ndarray, carrier: np.ndarray) -> np.ndarray:
        """Pose the robot's links; return each checked shape's clearance (m)."""
        self._pose(q, carrier)
        return self._measure()

    def _pose(self, q: np.ndarray, carrier: np.ndarray) -> None:
        """Compute every link's frame for joints ``q`` and ``carrier`` (nothing to do when they
        are where they were last posed: the frames would not change)."""
        if self._posed is not None and (q == self._posed[0]).all() and (carrier == self._posed[1]).all():
            return
        self._posed = (q.copy(), carrier.copy())
        self._reposed = True
        self._bullet_posed = False
        self._pose_id += 1
        x, y, heading = carrier
        if self._floor_at is None or self._floor_at[0] != x or self._floor_at[1] != y:
            self._floor_at = (x, y, np.array([x, y, self._floor.height(x, y)]))
        self._chain.pose(q, self._floor_at[2], heading, self._link_pos, self._link_rot)

    def sync_pybullet(self) -> None:
        """Pose the pybullet body where the robot is (its link frames are computed without
        it; the Jacobian and comparisons against pybullet need the body in place)."""
        if self._bullet_posed:
            return
        p, client, body = self._p, self._client, self._body
        x, y, heading = self._posed[1]
        base_quat = (0.0, 0.0, math.sin(heading / 2.0), math.cos(heading / 2.0))
        p.resetBasePositionAndOrientation(body, tuple(self._link_pos[0]), base_quat, physicsClientId=client)
        for index, value in zip(self._joint_index, self._posed[0], strict=True):
            p.resetJointState(body, index, float(value), physicsClientId=client)
        self._bullet_posed = True

    def _measure(self) -> np.ndarray:
        """Each checked shape's clearance (m) to the current surface, at the current pose."""
        if self.env is not None and len(self._shapes):
            env, chunks = self.env, self._chunks
            if not chunks.refresh(env) and not self._reposed:
                self.last_scanned = 0
                return self._memo_distance.copy()  # the same frames on the same surface
            self._reposed = False
            if chunks.moved_count > LOG_COMPACT_AT:
                # every shape has taken in the log up to its least memo_seen: drop that part
                done = int(self._memo_seen.min())
                chunks.drop_read(done)
                self._memo_seen -= done
            self.last_scanned = cached_clearances(
                self._link_pos, self._link_rot, self._shapes.link_slot, self._shapes.kind,
                self._shapes.local_pos, self._shapes.local_rot, self._shapes.dims, self.spec.warning_m,
                SCAN_SLACK_M, env.seg_lo, env.seg_hi, chunks.seg_group_ptr, chunks.group_chunk_ptr, chunks.group_center,
                chunks.group_radius, chunks.chunk_start, chunks.center, chunks.radius, env.vertices,
                chunks.moved_log, chunks.moved_count, self._memo_center, self._memo_rot, self._memo_bound,
                self._memo_seen,
                self._memo_candidate, self._memo_valid, self._memo_distance, self._nearest,
            )
        return self._memo_distance.copy()

    # --- poses --------------------------------------------------------------------------

    def link_pose(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) m, rotation (3, 3)) of a link's frame in the world."""
        slot = self._slots[link]
        return self._link_pos[slot].copy(), self._link_rot[slot].copy()

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Every link's (position (3,) m, quaternion (4,) x-y-z-w) in the world, for rendering
        (the shapes to draw are ``spec.visuals``, in link frames)."""
        quats = matrices_to_quaternions(self._link_rot)
        return {name: (self._link_pos[slot].copy(), quats[slot]) for name, slot in self._slots.items()}

    def nozzle_pose(self, oscillation: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(jet origin (3,) m, jet direction (3,) unit) in the world; with ``oscillation``
        False, the nozzle's own axis without the oscillation's swirl."""
        nozzle = self.spec.nozzle
        swirl = oscillation and self.oscillating and nozzle.oscillation_rad > 0
        key = (self._pose_id, swirl, self.time_s if swirl else 0.0)
        memo = self._nozzle_memo
        if memo is not None and memo[0] == key:
            return memo[1].copy(), memo[2].copy()
        position, rotation = self.link_pose(nozzle.link)
        axis = self._jet_axis
        if swirl:
            b1, b2 = self._jet_basis
            phase = 2.0 * math.pi * nozzle.oscillation_hz * self.time_s
            amplitude = nozzle.oscillation_rad
            axis = math.cos(amplitude) * axis + math.sin(amplitude) * (math.cos(phase) * b1 + math.sin(phase) * b2)
        origin, direction = position + rotation @ self._jet_origin, rotation @ axis
        self._nozzle_memo = (key, origin, direction)
        return origin.copy(), direction.copy()

    def light_poses(self) -> list[LightPose]:
        """The lamps where they are now, and whether they are switched on."""
        lights = []
        for light in self.spec.lights:
            position, rotation = self.link_pose(light.link)
            lights.append(LightPose(light.name, position + rotation @ np.array(light.origin),
                                    rotation @ np.array(light.direction), light.cone_deg, light.lumen,
                                    self.lights_on))
        return lights

    def near_contacts(self) -> list[tuple[str, tuple[float, float, float], float, np.ndarray]]:
        """The checked shapes within the warning distance, nearest first: (link, the shape's
        centre in the link frame (3,) m, clearance m, unit surface normal at the nearest
        vertex (3,), pointing out of the rock)."""
        contacts = []
        if self.env is None:
            return contacts
        for s in np.argsort(self._distance):
            if self._distance[s] >= self.spec.warning_m or self._nearest[s] < 0:
                break
            contacts.append((self._shapes.names[s], tuple(self._shapes.local_pos[s]), float(self._distance[s]),
                             self.env.normals[self._nearest[s]].copy()))
        return contacts

    def jacobian(self, link: str, point: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """(linear (3, j), angular (3, j)) Jacobian of a point fixed in ``link`` (link frame, m)
        with respect to the joints in ``spec.joints`` order, in the world frame, at the current
        pose (the carrier held still)."""
        # pybullet wants the moving joints in its own index order and answers in that order
        self.sync_pybullet()
        order = sorted(range(len(self._joint_index)), key=self._joint_index.__getitem__)
        q = [float(self._q[i]) for i in order]
        zeros = [0.0] * len(q)
        linear, angular = self._p.calculateJacobian(
            self._body, self._slots[link] - 1, list(point), q, zeros, zeros, physicsClientId=self._client
        )
        lin = np.empty((3, len(q)))
        ang = np.empty((3, len(q)))
        lin[:, order] = np.array(linear)
        ang[:, order] = np.array(angular)
        base = self._link_rot[0]
        return base @ lin, base @ ang

    def close(self) -> None:
        """Disconnect the pybullet world."""
        if self._client is not None:
            try:
                self._p.disconnect(physicsClientId=self._client)
            finally:
                self._client = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass


@njit(cache=True)
def _braking_speed(room: float, accel: float, dt: float) -> float:
    """The highest speed (per s) from which a joint ``room`` short of its limit can still stop
    there, braking at ``accel`` after moving for one more step of ``dt`` seconds."""
    if room <= 0.0:
        return 0.0
    if room <= accel * dt * dt:
        return room / dt
    return -accel * dt + math.sqrt((accel * dt) ** 2 + 2.0 * accel * room)


@njit(cache=True)
def joint_motion(q, v, command, top_speed, accel, lower, upper, continuous, latched, dt):
    """Move every joint for ``dt`` s, in place: each speed goes towards ``command`` (-1..1)
    times its top speed within its acceleration, brakes in time for its limits and never
    passes them; a latched joint stops; a continuous joint's angle stays in [-pi, pi].

    q, v (j,) float64 positions (rad or m) and speeds; command, top_speed, accel, lower,
    upper (j,) float64; continuous, latched (j,) bool.
    """
    for i in range(q.shape[0]):
        if latched[i]:
            v[i] = 0.0
            continue
        target = command[i] * top_speed[i]
        step = accel[i] * dt
        speed = v[i] + min(step, max(-step, target - v[i]))
        if speed > 0 and math.isfinite(upper[i]):
            speed = min(speed, _braking_speed(upper[i] - q[i], accel[i], dt))
        elif speed < 0 and math.isfinite(lower[i]):
            speed = max(speed, -_braking_speed(q[i] - lower[i], accel[i], dt))
        position = q[i] + speed * dt
        if position >= upper[i] - LIMIT_SNAP:
            position, speed = upper[i], (upper[i] - q[i]) / dt
        elif position <= lower[i] + LIMIT_SNAP:
            position, speed = lower[i], (lower[i] - q[i]) / dt
        if continuous[i]:
            turns = round(position / (2.0 * math.pi))  # IEEE remainder: the nearest whole turn
            position = position - turns * (2.0 * math.pi)
        q[i], v[i] = position, speed


class _FloorGrid:
    """Height of the invert under the carrier: mean z of the invert's vertices per cell."""

    def __init__(self, env) -> None:
        self._cells: dict[tuple[int, int], float] = {}
        if env is None or "invert" not in env.region_names:
            return
        mask = env.region_id == env.region_names.index("invert")
        points = env.rest_vertices[mask]
        if not len(points):
            return
        cells = np.floor(points[:, :2] / FLOOR_CELL_M).astype(np.int64)
        low = cells.min(axis=0)
        width = int(cells[:, 1].max() - low[1]) + 1
        # one integer per cell, in the same (i, j) order (a 1-D unique is far faster than rows)
        keys = (cells[:, 0] - low[0]) * width + (cells[:, 1] - low[1])
        unique, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
        sums = np.bincount(inverse, weights=points[:, 2], minlength=len(unique))
        self._cells = {(int(low[0] + key // width), int(low[1] + key % width)): float(s / c)
                       for key, s, c in zip(unique, sums, counts, strict=True)}

    def height(self, x: float, y: float) -> float:
        """Floor z (m) at (x, y): the mean of the cells around it; 0 where there is no invert."""
        if not self._cells:
            return 0.0
        ci, cj = math.floor(x / FLOOR_CELL_M), math.floor(y / FLOOR_CELL_M)
        near = [self._cells[key] for key in ((ci + a, cj + b) for a in (-1, 0, 1) for b in (-1, 0, 1))
                if key in self._cells]
        return sum(near) / len(near) if near else 0.0


def default_base_pose(env, reach_ahead_m: float) -> tuple[float, float, float]:
    """A working position in ``env``: on the tunnel axis, facing along increasing chainage,
    with the nozzle ``FACE_CLEARANCE_M`` short of the far end (the face).

    reach_ahead_m : how far ahead of the carrier's origin the nozzle is, m
    Returns (x m, y m, heading rad).
    """
    lo, hi = float(env.chainage.min()), float(env.chainage.max())
    station = max(lo, hi - reach_ahead_m - FACE_CLEARANCE_M)
    centre = axis_point(env, station)
    ahead = axis_point(env, min(hi, station + 1.0))
    behind = axis_point(env, max(lo, station - 1.0))
    direction = ahead - behind
    heading = math.atan2(-direction[0], direction[1]) if np.linalg.norm(direction[:2]) > 0 else 0.0
    return float(centre[0]), float(centre[1]), heading


def axis_point(env, chainage: float, band_m: float = 0.5) -> np.ndarray:
    """(3,) point of the tunnel axis at ``chainage`` (m): the middle of that cross-section's
    walls and crown (the invert and face left out), at floor level z = 0."""
    keep = np.ones(env.n_vertices, dtype=bool)
    for name in ("invert", "face"):
        if name in env.region_names:
            keep &= env.region_id != env.region_names.index(name)
    near = keep & (np.abs(env.chainage - chainage) <= band_m)
    if not near.any():
        near = keep if keep.any() else np.ones(env.n_vertices, dtype=bool)
    points = env.rest_vertices[near]
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    return np.array([centre[0], centre[1], 0.0])
