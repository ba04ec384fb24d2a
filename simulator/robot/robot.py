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

The common step (motion, frames, contact check, nozzle pose, and taking the motion when
nothing is blocked) is one compiled call, :func:`robot_kernel`, working in place on the
robot's arrays; Python handles what is rare: a blocked motion (the joints tried one by one),
latched levers, button presses.

Frames: the tunnel frame of :mod:`simulator.environment.surface`; the carrier's heading is its
rotation about z, 0 facing +y (towards the face), positive to the left.
"""

from __future__ import annotations

import math
import os
import tempfile
import xml.etree.ElementTree as ElementTree
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from numba import njit

from simulator.checkpoint import CheckpointError, StateReader, StateWriter
from simulator.controls.state import BUTTONS, ControlState, axis_indices, held_buttons
from simulator.robot.contact import (
    LIST_CAP,
    SCAN_SLACK_M,
    ContactShapes,
    VertexChunks,
    cached_clearances,
    contact_margin,
    drop_read,
    refresh_groups,
)
from simulator.robot.kinematics import Chain, link_frames, matrices_to_quaternions, point_jacobian
from simulator.robot.spec import MODELS_DIR, RobotSpec, load_spec

DEFAULT_MODEL = "potenza"
LIMIT_SNAP = 1e-9  # a joint this close to its limit (rad or m) is at it
CLOSER_TOLERANCE_M = 1e-4  # a link in contact may move by this much closer (numerical noise)
FLOOR_CELL_M = 1.0  # floor height grid under the carrier, from the invert's vertices
FACE_CLEARANCE_M = 3.0  # default carrier position: the home nozzle this far from the far end
LOG_COMPACT_AT = 1 << 16  # entries of the moved-groups log kept before the part all shapes read is dropped

# rows of Robot._joints, Robot._carrier_state and Robot._nozzle, and slots of Robot._flags
Q, V, Q_NEXT, V_NEXT, POSED_Q, LATCHED = range(6)
CARRIER, CARRIER_NEXT, POSED_CARRIER, FLOOR_AT, MOTION = range(5)
ORIGIN, AXIS, SWIRL = range(3)
POSE_COUNT, REPOSED, POSED, FLOOR_SET, SCANNED, NEAREST_SHAPE, CARRIER_LATCHED = range(7)
FLAG_COUNT = 7
# what robot_kernel is asked to do, and what it answers
STEP, POSE, MEASURE, NOZZLE = range(4)
CLEAR, NEAR, VIOLATION, NEED_ROOM, DONE = range(5)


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
            with _physics_urdf(self.spec.urdf_path) as urdf:
                self._body = pybullet.loadURDF(urdf, useFixedBase=True, physicsClientId=self._client)
        names = {}
        self._link_names = [self.spec.base_link]
        for index in range(pybullet.getNumJoints(self._body, physicsClientId=self._client)):
            info = pybullet.getJointInfo(self._body, index, physicsClientId=self._client)
            names[info[1].decode()] = index
            self._link_names.append(info[12].decode())
        joints_ = self.spec.joints
        self._joint_index = [names[joint.name] for joint in joints_]
        self._chain = Chain(self.spec.urdf_path, self._link_names, [joint.name for joint in joints_])
        self._slots = {name: slot for slot, name in enumerate(self._link_names)}
        self._link_pos = np.zeros((len(self._link_names), 3))
        self._link_rot = np.zeros((len(self._link_names), 3, 3))
        self._joint_slot = {joint.name: i for i, joint in enumerate(joints_)}
        # the axes the step reads, in the order of _controls: drive, steer, then each joint's
        self._axes = axis_indices(["drive", "steer"] + [joint.control for joint in joints_])
        self._controls = np.zeros(len(self._axes))
        self._joint_table = np.array([[joint.speed for joint in joints_], [joint.accel for joint in joints_],
                                      [joint.lower for joint in joints_], [joint.upper for joint in joints_],
                                      [joint.kind == "continuous" for joint in joints_]], dtype=np.float64)
        # rows Q, V (the joints now), Q_NEXT, V_NEXT (a step's proposal), POSED_Q, LATCHED
        self._joints = np.zeros((6, len(joints_)))
        self._joints[Q] = [joint.home for joint in joints_]
        self._q, self._v = self._joints[Q], self._joints[V]
        carrier = self.spec.carrier
        self._carrier_table = np.array([carrier.max_speed_m_s, carrier.accel_m_s2, carrier.max_steer_rad,
                                        carrier.steer_rate_rad_s, carrier.wheelbase_m])
        # rows CARRIER, CARRIER_NEXT, POSED_CARRIER, FLOOR_AT (x, y, floor z), MOTION (speed, steer)
        self._carrier_state = np.zeros((5, 3))
        self._carrier = self._carrier_state[CARRIER]
        self._flags = np.zeros(FLAG_COUNT, dtype=np.int64)
        self._flags[REPOSED] = 1
        self._bullet_pose = -1  # the pose count the pybullet body was last posed at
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

        nozzle = self.spec.nozzle
        jet_axis = np.array(nozzle.axis, dtype=np.float64)
        helper = np.array([1.0, 0.0, 0.0]) if abs(jet_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        b1 = np.cross(jet_axis, helper)
        b1 /= np.linalg.norm(b1)
        # the jet in the nozzle link's frame: origin, axis, and the oscillation circle's plane
        self._jet = np.array([nozzle.origin, jet_axis, b1, np.cross(jet_axis, b1)], dtype=np.float64)
        self._swirls = nozzle.oscillation_rad > 0
        # rows ORIGIN, AXIS (the nozzle's own), SWIRL (with the oscillation at _nozzle_time)
        self._nozzle = np.zeros((3, 3))
        self._nozzle_time = math.nan

        self._shapes = ContactShapes(
            [s for s in self.spec.collisions if s.link in self.spec.contact_links], self._slots
        )
        n_shapes = len(self._shapes)
        self._distance = np.full(n_shapes, self.spec.warning_m)
        self._nearest = np.full(n_shapes, -1, dtype=np.int64)
        # the last scan of each shape, kept by cached_clearances; a shape that has not moved,
        # near a surface that has not changed, keeps its answer without a new scan
        self._memo_distance = np.full(n_shapes, self.spec.warning_m)
        self._memo_center = np.zeros((n_shapes, 3))
        self._memo_rot = np.zeros((n_shapes, 3, 3))
        self._memo_bound = np.zeros(n_shapes)
        self._memo_seen = np.zeros(n_shapes, dtype=np.int64)
        self._memo_valid = np.zeros(n_shapes, dtype=bool)
        # each shape's list of the chunks to look at first when it scans again (see cached_clearances)
        self._list_chunks = np.zeros((n_shapes, LIST_CAP), dtype=np.int64)
        self._list_pose = np.zeros((n_shapes, 13))
        self._list_ints = np.zeros((2, n_shapes), dtype=np.int64)
        self._list_ints[0] = -1
        self._chunks = VertexChunks(env) if env is not None else None
        self._memo_candidate = np.zeros((n_shapes, len(self._chunks.group_radius) if env is not None else 0),
                                        dtype=bool)
        self._clear_step = RobotStep(False, False, self.spec.warning_m, None, ())
        self._near_step = self._clear_step  # the last near-rock answer, given again while it holds
        self._floor = _FloorGrid(env)
        if env is not None:
            self.margin_m = contact_margin(self.spec.contact_margin_m, env.edge_length["median"])
        else:
            self.margin_m = self.spec.contact_margin_m
        self._surface = env if env is not None and n_shapes else _NO_SURFACE
        chunks = self._chunks if env is not None and n_shapes else _NoChunks()
        self._chunks_used = chunks
        chain, shapes = self._chain, self._shapes
        # everything the step kernel reads besides the surface, in its argument order
        self._kernel_args = (
            self._controls, self._joint_table, self._joints, self._carrier_table, self._carrier_state,
            self._flags, self._floor.cells, self._floor.low,
            chain.parent, chain.kind, chain.origin_xyz, chain.origin_rot, chain.axis, chain.q_index,
            self._link_pos, self._link_rot, self._jet, self._slots[nozzle.link], nozzle.oscillation_rad,
            nozzle.oscillation_hz, self._nozzle,
            shapes.link_slot, shapes.kind, shapes.local_pos, shapes.local_rot, shapes.dims,
            self.spec.warning_m, SCAN_SLACK_M, self.margin_m,
            chunks.version, chunks.seg_group_ptr, chunks.group_chunk_ptr, chunks.chunk_start, chunks.seen,
            chunks.center, chunks.radius, chunks.chunk_box, chunks.group_center, chunks.group_radius, chunks.count,
            chunks.chunk_group, chunks.mark, chunks.span, chunks.cursor, chunks.vertex_group, chunks.group_mark,
            chunks.candidates,
            self._memo_center, self._memo_rot, self._memo_bound, self._memo_seen, self._memo_candidate,
            self._memo_valid, self._memo_distance, self._nearest, self._distance,
            self._list_chunks, self._list_pose, self._list_ints,
        )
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
        return float(self._carrier_state[MOTION, 0])

    @property
    def last_scanned(self) -> int:
        """Shapes the last contact check scanned (the others kept their answer)."""
        return int(self._flags[SCANNED])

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
        self._carrier[:] = (x, y, heading)
        self._carrier_state[MOTION, 0] = 0.0
        self._pose_and_measure(self._q, self._carrier)

    # --- checkpoints --------------------------------------------------------------------

    def save_state(self, out: StateWriter) -> None:
        """Write what :meth:`load_state` needs to go on exactly as this robot would."""
        out.array("robot.joints", self._joints)
        out.array("robot.carrier", self._carrier_state)
        out.value("robot.flags", {"pose_count": int(self._flags[POSE_COUNT]), "posed": int(self._flags[POSED]),
                                  "floor_set": int(self._flags[FLOOR_SET]),
                                  "nearest_shape": int(self._flags[NEAREST_SHAPE])})
        out.array("robot.nozzle", self._nozzle)
        out.value("robot.nozzle_time", self._nozzle_time)
        out.array("robot.link_pos", self._link_pos)
        out.array("robot.link_rot", self._link_rot)
        out.array("robot.distance", self._distance)
        out.value("robot.time_s", self.time_s)
        out.value("robot.oscillating", self.oscillating)
        out.value("robot.lights_on", self.lights_on)
        out.value("robot.collisions", self.collisions)
        out.value("robot.held_bits", self._held_bits)
        out.value("robot.was_blocked", self._was_blocked)
        out.value("robot.latched", dict(self._latched))
        near = self._near_step
        out.value("robot.near_step", {"collision": near.collision, "near_rock": near.near_rock,
                                      "min_clearance_m": near.min_clearance_m, "nearest_link": near.nearest_link,
                                      "blocked": list(near.blocked)})

    def load_state(self, state: StateReader) -> None:
        """Take the state :meth:`save_state` wrote (checked in full before anything changes).
        The contact check's memo starts afresh, so the next step scans every shape: its
        answers are exact either way (see :func:`~simulator.robot.contact.cached_clearances`)."""
        joints = state.array("robot.joints", np.float64, self._joints.shape)
        carrier = state.array("robot.carrier", np.float64, self._carrier_state.shape)
        flags = state.raw("robot.flags")
        n_shapes = len(self._distance)
        if not (isinstance(flags, dict) and set(flags) == {"pose_count", "posed", "floor_set", "nearest_shape"}
                and all(isinstance(v, int) and not isinstance(v, bool) for v in flags.values())
                and flags["pose_count"] >= 0 and flags["posed"] in (0, 1) and flags["floor_set"] in (0, 1)
                and 0 <= flags["nearest_shape"] < max(n_shapes, 1)):
            raise CheckpointError("robot.flags", f"not this robot's flags: {flags!r}")
        nozzle = state.array("robot.nozzle", np.float64, self._nozzle.shape)
        nozzle_time = state.number("robot.nozzle_time", finite=False)
        link_pos = state.array("robot.link_pos", np.float64, self._link_pos.shape)
        link_rot = state.array("robot.link_rot", np.float64, self._link_rot.shape)
        distance = state.array("robot.distance", np.float64, self._distance.shape)
        time_s = state.number("robot.time_s", low=0.0)
        oscillating, lights_on = state.flag("robot.oscillating"), state.flag("robot.lights_on")
        collisions = state.whole("robot.collisions")
        held_bits = state.whole("robot.held_bits", high=(1 << len(BUTTONS)) - 1)
        was_blocked = state.flag("robot.was_blocked")
        latched = state.raw("robot.latched")
        movable = set(self._joint_slot) | {"carrier"}
        if not (isinstance(latched, dict) and set(latched) <= movable
                and all(v in (-1.0, 1.0) and not isinstance(v, bool) for v in latched.values())):
            raise CheckpointError("robot.latched", f"expected joints (or carrier) and a sign, got {latched!r}")
        near = state.raw("robot.near_step")
        shapes = set(self._shapes.names)
        if not (isinstance(near, dict) and set(near) == {"collision", "near_rock", "min_clearance_m",
                                                         "nearest_link", "blocked"}
                and isinstance(near["collision"], bool) and isinstance(near["near_rock"], bool)
                and isinstance(near["min_clearance_m"], (int, float)) and not isinstance(near["min_clearance_m"], bool)
                and (near["nearest_link"] is None or near["nearest_link"] in shapes)
                and isinstance(near["blocked"], list) and set(near["blocked"]) <= movable):
            raise CheckpointError("robot.near_step", f"not a step of this robot: {near!r}")

        self._joints[:] = joints
        self._carrier_state[:] = carrier
        self._flags[POSE_COUNT] = flags["pose_count"]
        self._flags[POSED] = flags["posed"]
        self._flags[FLOOR_SET] = flags["floor_set"]
        self._flags[NEAREST_SHAPE] = flags["nearest_shape"]
        self._flags[SCANNED] = 0
        self._nozzle[:] = nozzle
        self._nozzle_time = nozzle_time
        self._link_pos[:] = link_pos
        self._link_rot[:] = link_rot
        self._distance[:] = distance
        self.time_s = time_s
        self.oscillating, self.lights_on = oscillating, lights_on
        self.collisions = collisions
        self._held_bits = held_bits
        self._held = held_buttons(held_bits)
        self._was_blocked = was_blocked
        self._latched = {name: float(sign) for name, sign in latched.items()}
        self._mark_latches()
        step = RobotStep(near["collision"], near["near_rock"], float(near["min_clearance_m"]), near["nearest_link"],
                         tuple(near["blocked"]))
        self._near_step = self._clear_step if step == self._clear_step else step
        self._bullet_pose = -1
        self._forget_scans()
        self._flags[REPOSED] = 1

    # --- stepping -----------------------------------------------------------------------

    def step(self, controls: ControlState, dt: float) -> RobotStep:
        """Move the robot for ``dt`` seconds under ``controls``; see :class:`RobotStep`."""
        bits = controls.button_bits
        if bits != self._held_bits:
            held = controls.buttons
            pressed = held - self._held
            self._held, self._held_bits = held, bits
            if "oscillation" in pressed:
                self.oscillating = not self.oscillating
            if "lights" in pressed:
                self.lights_on = not self.lights_on
        self.time_s += dt
        latched = self._latched
        if latched:
            self._release_latches(controls)
        self._controls[:] = controls.axis_values(self._axes)
        status = self._run(STEP, dt)
        if status != VIOLATION and not latched:
            # the common step: nothing blocked, the proposal is taken (in the kernel)
            self._was_blocked = False
            if status == CLEAR:
                return self._clear_step
            return self._report(False, ())
        blocked = self._block(controls) if status == VIOLATION else []
        blocked += [name for name in self._latched if name not in blocked]
        collision = bool(blocked)
        if collision and not self._was_blocked:
            self.collisions += 1
        self._was_blocked = collision
        return self._report(collision, tuple(blocked))

    def _release_latches(self, controls: ControlState) -> None:
        """Drop the latches whose lever is no longer pushed the way that ran into the rock, and
        mark the joints still latched for the kernel."""
        for name, sign in list(self._latched.items()):
            if self._command(controls, name) * sign <= 0:
                del self._latched[name]
        self._mark_latches()

    def _mark_latches(self) -> None:
        latched = self._joints[LATCHED]
        latched[:] = 0.0
        for name in self._latched:
            if name != "carrier":
                latched[self._joint_slot[name]] = 1.0
        self._flags[CARRIER_LATCHED] = "carrier" in self._latched

    def _block(self, controls: ControlState) -> list[str]:
        """The step's proposal (rows Q_NEXT, V_NEXT, CARRIER_NEXT) would bring a link into
        contact while getting closer: take the joints (and the carrier) that can move alone
        without that, all together if that still holds, none otherwise; latch what was blocked
        while its lever is pushed. Returns the names of the blocked joints (and "carrier")."""
        q_old, carrier_old = self._q.copy(), self._carrier.copy()
        q_new, v_new = self._joints[Q_NEXT].copy(), self._joints[V_NEXT].copy()
        carrier_new = self._carrier_state[CARRIER_NEXT].copy()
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
        blocked = []
        for i in moving:
            if i not in accepted:
                q_new[i], v_new[i] = q_old[i], 0.0
                blocked.append(self.spec.joints[i].name)
        if carrier_moving and not carrier_ok:
            carrier_new = carrier_old
            self._carrier_state[MOTION, 0] = 0.0
            blocked.append("carrier")
        for name in blocked:
            sign = math.copysign(1.0, self._command(controls, name)) if self._command(controls, name) else 0.0
            if sign:
                self._latched[name] = sign
        self._mark_latches()
        self._q[:], self._v[:], self._carrier[:] = q_new, v_new, carrier_new
        self._distance[:] = distance
        return blocked

    def clearance(self) -> RobotStep:
        """Re-measure the clearance where the robot stands (after the surface changed); the
        contact check of a step without the motion."""
        self._run(MEASURE, 0.0)
        return self._report(False, ())

    def _report(self, collision: bool, blocked: tuple[str, ...]) -> RobotStep:
        warning = self.spec.warning_m
        if len(self._distance) == 0 or self.env is None:
            return RobotStep(collision, False, warning, None, blocked)
        s = self._flags.item(NEAREST_SHAPE)
        clearance = max(self._distance.item(s), 0.0)
        near = clearance < warning
        if not (near or collision or blocked):
            return self._clear_step  # the common answer, made once
        last = self._near_step
        name = self._shapes.names[s]
        if (not collision and not blocked and not last.collision and clearance == last.min_clearance_m
                and name == last.nearest_link):
            return last  # near the rock, as in the last answer
        step = RobotStep(collision, near, min(clearance, warning), name if near else None, blocked)
        if not collision:
            self._near_step = step
        return step

    def _violates(self, distance: np.ndarray) -> bool:
        """Whether a pose brings a link into contact while getting closer than it was."""
        if not len(distance) or distance.min() >= self.margin_m:
            return False
        return bool(((distance < self.margin_m) & (distance < self._distance - CLOSER_TOLERANCE_M)).any())

    def _command(self, controls: ControlState, name: str) -> float:
        """The control axis value driving joint ``name`` (or the carrier's drive)."""
        return controls.axis("drive" if name == "carrier" else self.spec.joint(name).control)

    def _forget_scans(self) -> None:
        """Drop every shape's last scan and list, so that the next check scans each in full."""
        self._memo_valid[:] = False
        self._list_ints[0] = -1

    def _run(self, mode: int, dt: float) -> int:
        """Call the step kernel in ``mode`` (growing the log of moved patches when it asks for
        room); its answer."""
        surface, chunks = self._surface, self._chunks_used
        while True:
            status = robot_kernel(mode, dt, self.time_s, LOG_COMPACT_AT, surface.seg_version, surface.seg_lo,
                                  surface.seg_hi, surface.vertices, surface.thickness, surface.touched_log,
                                  surface.touched_total, surface.touched_epoch, chunks.moved_log,
                                  *self._kernel_args)
            if status != NEED_ROOM:
                self._nozzle_time = self.time_s
                return status
            chunks.grow()

    def _pose_and_measure(self, q: np.ndarray, carrier: np.ndarray) -> np.ndarray:
        """Pose the robot's links for joints ``q`` and ``carrier``; return each checked shape's
        clearance (m; a new array)."""
        self._joints[Q_NEXT] = q
        self._carrier_state[CARRIER_NEXT] = carrier
        self._run(POSE, 0.0)
        return self._memo_distance.copy()

    def sync_pybullet(self) -> None:
        """Pose the pybullet body where the robot is (its link frames are computed without
        it; the Jacobian and comparisons against pybullet need the body in place)."""
        if self._bullet_pose == self._flags[POSE_COUNT]:
            return
        p, client, body = self._p, self._client, self._body
        heading = self._carrier_state[POSED_CARRIER, 2]
        base_quat = (0.0, 0.0, math.sin(heading / 2.0), math.cos(heading / 2.0))
        p.resetBasePositionAndOrientation(body, tuple(self._link_pos[0]), base_quat, physicsClientId=client)
        for index, value in zip(self._joint_index, self._joints[POSED_Q], strict=True):
            p.resetJointState(body, index, float(value), physicsClientId=client)
        self._bullet_pose = int(self._flags[POSE_COUNT])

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
        nozzle = self._nozzle
        if oscillation and self.oscillating and self._swirls:
            if self._nozzle_time != self.time_s:
                self._run(NOZZLE, 0.0)
            return nozzle[ORIGIN].copy(), nozzle[SWIRL].copy()
        return nozzle[ORIGIN].copy(), nozzle[AXIS].copy()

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

    def frame_jacobian(self, link: str, point: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
        """The same Jacobian as :meth:`jacobian`, from the robot's own link frames instead of
        pybullet's: for planners that solve many poses."""
        chain = self._chain
        linear = np.zeros((3, len(self.spec.joints)))
        angular = np.zeros((3, len(self.spec.joints)))
        point_jacobian(self._link_pos, self._link_rot, chain.parent, chain.kind, chain.axis, chain.q_index,
                       self._slots[link], np.asarray(point, dtype=np.float64), linear, angular)
        return linear, angular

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


@contextmanager
def _physics_urdf(path: Path):
    """The path of a temporary copy of the URDF at ``path`` without its ``<visual>`` elements,
    for pybullet: it simulates the collision shapes only, and cannot read the visual meshes
    (built at load by :mod:`simulator.robot.visual`, not files)."""
    root = ElementTree.parse(path).getroot()
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    handle, name = tempfile.mkstemp(suffix=".urdf", prefix=f"{path.stem}-")
    try:
        with os.fdopen(handle, "wb") as out:
            out.write(ElementTree.tostring(root, encoding="utf-8", xml_declaration=True))
        yield name
    finally:
        os.unlink(name)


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
    upper (j,) float64; continuous, latched (j,) float64, nonzero for yes.
    """
    for i in range(q.shape[0]):
        if latched[i] != 0.0:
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
        if continuous[i] != 0.0:
            turns = round(position / (2.0 * math.pi))  # IEEE remainder: the nearest whole turn
            position = position - turns * (2.0 * math.pi)
        q[i], v[i] = position, speed


@njit(cache=True)
def _carrier_motion(drive, steer, table, state, latched, dt):
    """Drive the carrier for ``dt`` s (bicycle model): the speed and steering angle (row
    MOTION of ``state``, updated) go towards ``drive`` and ``steer`` (-1..1) times their
    limits within their rates; the new pose goes into row CARRIER_NEXT. ``table``: top speed
    m/s, acceleration m/s², steering angle rad and rate rad/s, wheelbase m. A latched
    carrier stops."""
    speed, angle = state[MOTION, 0], state[MOTION, 1]
    target = drive * table[0]
    step = table[1] * dt
    speed += min(step, max(-step, target - speed))
    steer_target = steer * table[2]
    step = table[3] * dt
    angle += min(step, max(-step, steer_target - angle))
    if latched:
        speed = 0.0
    state[MOTION, 0], state[MOTION, 1] = speed, angle
    x, y, heading = state[CARRIER, 0], state[CARRIER, 1], state[CARRIER, 2]
    if speed != 0.0:
        heading += speed * math.tan(angle) / table[4] * dt
        x -= math.sin(heading) * speed * dt
        y += math.cos(heading) * speed * dt
    state[CARRIER_NEXT, 0], state[CARRIER_NEXT, 1], state[CARRIER_NEXT, 2] = x, y, heading


@njit(cache=True)
def floor_height(cells, low, x, y):
    """Floor z (m) at (x, y): the mean of the cells of ``cells`` (i, j) float64 (NaN: no
    invert there; cell (i, j) covers floor(x / FLOOR_CELL_M) = low[0] + i and likewise y)
    around it, in the order (-1, -1), (-1, 0) ... (1, 1); 0 where there is none."""
    ci, cj = math.floor(x / FLOOR_CELL_M) - low[0], math.floor(y / FLOOR_CELL_M) - low[1]
    total = 0.0
    count = 0
    for i in range(ci - 1, ci + 2):
        for j in range(cj - 1, cj + 2):
            if 0 <= i < cells.shape[0] and 0 <= j < cells.shape[1] and cells[i, j] == cells[i, j]:
                total += cells[i, j]
                count += 1
    return total / count if count else 0.0


@njit(cache=True)
def _matvec(rot, x0, x1, x2, out):
    for i in range(3):
        out[i] = rot[i, 0] * x0 + rot[i, 1] * x1 + rot[i, 2] * x2


@njit(cache=True)
def _place_nozzle(link_pos, link_rot, slot, jet, amplitude, hz, time_s, nozzle):
    """The jet in the world (rows ORIGIN, AXIS and SWIRL of ``nozzle``) from the nozzle link's
    frame and ``jet`` (4, 3) (origin, axis and the oscillation circle's plane b1, b2 in that
    frame); SWIRL is the axis turned ``amplitude`` rad towards the circle at its phase at
    ``time_s`` (``hz`` turns a second)."""
    rot = link_rot[slot]
    _matvec(rot, jet[0, 0], jet[0, 1], jet[0, 2], nozzle[ORIGIN])
    for i in range(3):
        nozzle[ORIGIN, i] += link_pos[slot, i]
    _matvec(rot, jet[1, 0], jet[1, 1], jet[1, 2], nozzle[AXIS])
    phase = 2.0 * math.pi * hz * time_s
    ca, sa, cp, sp = math.cos(amplitude), math.sin(amplitude), math.cos(phase), math.sin(phase)
    s0 = ca * jet[1, 0] + sa * (cp * jet[2, 0] + sp * jet[3, 0])
    s1 = ca * jet[1, 1] + sa * (cp * jet[2, 1] + sp * jet[3, 1])
    s2 = ca * jet[1, 2] + sa * (cp * jet[2, 2] + sp * jet[3, 2])
    _matvec(rot, s0, s1, s2, nozzle[SWIRL])


@njit(cache=True)
def robot_kernel(mode, dt, time_s, compact_at, seg_version, seg_lo, seg_hi, vertices, thickness, touched_log,
                 touched_total, touched_epoch, moved_log,
                 controls, joint_table, joints, carrier_table, carrier_state, flags, floor_cells, floor_low,
                 parent, kind, origin_xyz, origin_rot, axis, q_index, link_pos, link_rot,
                 jet, nozzle_slot, amplitude, hz, nozzle,
                 shape_slot, shape_kind, local_pos, local_rot, dims, warning, slack, margin,
                 version, seg_group_ptr, group_chunk_ptr, chunk_start, seen, center, radius, chunk_box, group_center,
                 group_radius, count, chunk_group, mark, span, cursor, vertex_group, group_mark, candidates,
                 memo_center, memo_rot, memo_bound, memo_seen, memo_candidate, memo_valid, memo_distance,
                 nearest, distance, list_chunks, list_pose, list_ints):
    """One call of the robot's work, in place on the arrays of :class:`Robot` (see there and
    :mod:`simulator.robot.contact` for what each holds), by ``mode``:

    * STEP: move the joints and the carrier for ``dt`` s under ``controls`` (drive, steer,
      then each joint's axis) into rows Q_NEXT, V_NEXT and CARRIER_NEXT, pose the links there
      and measure the checked shapes; a proposal that brings a link into contact while getting
      closer answers VIOLATION and is left for the caller to cut down, any other is taken (rows
      Q, V, CARRIER and ``distance``) and answers NEAR or CLEAR;
    * POSE: pose the links at rows Q_NEXT and CARRIER_NEXT and measure (``memo_distance``);
      answers DONE;
    * MEASURE: measure where the links are and take it (``distance``); NEAR or CLEAR;
    * NOZZLE: only place the jet (at ``time_s``); DONE.

    Every mode places the jet. Before anything changes, NEED_ROOM answers that the log of
    moved patches must grow first. The surface's groups are refreshed before measuring (a
    changed surface or moved links rescan the shapes that need it, :func:`cached_clearances`);
    the log drops the part every shape has read once it holds more than ``compact_at``.
    NEAR and CLEAR leave the nearest shape's index in flags[NEAREST_SHAPE].
    """
    if mode == NOZZLE:
        _place_nozzle(link_pos, link_rot, nozzle_slot, jet, amplitude, hz, time_s, nozzle)
        return DONE
    checked = shape_slot.shape[0] > 0 and seg_version.shape[0] > 0
    surface_moved = False
    if checked:
        before = count[0]
        after = refresh_groups(seg_version, version, seg_group_ptr, group_chunk_ptr, chunk_start, vertices,
                               thickness, seen, center, radius, chunk_box, group_center, group_radius, moved_log,
                               before,
                               touched_log, touched_total, touched_epoch, cursor, vertex_group, group_mark,
                               candidates)
        if after < 0:
            return NEED_ROOM
        surface_moved = after > before
        count[0] = after
    if mode == STEP:
        joints[Q_NEXT] = joints[Q]
        joints[V_NEXT] = joints[V]
        joint_motion(joints[Q_NEXT], joints[V_NEXT], controls[2:], joint_table[0], joint_table[1], joint_table[2],
                     joint_table[3], joint_table[4], joints[LATCHED], dt)
        _carrier_motion(controls[0], controls[1], carrier_table, carrier_state, flags[CARRIER_LATCHED] != 0, dt)
    if mode == STEP or mode == POSE:
        q, carrier = joints[Q_NEXT], carrier_state[CARRIER_NEXT]
        posed_q, posed_carrier = joints[POSED_Q], carrier_state[POSED_CARRIER]
        same = flags[POSED] != 0
        for i in range(q.shape[0]):
            same = same and q[i] == posed_q[i]
        for i in range(3):
            same = same and carrier[i] == posed_carrier[i]
        if not same:  # the frames would not change otherwise
            posed_q[:] = q
            posed_carrier[:] = carrier
            flags[POSED] = 1
            flags[REPOSED] = 1
            flags[POSE_COUNT] += 1
            floor_at = carrier_state[FLOOR_AT]
            if flags[FLOOR_SET] == 0 or floor_at[0] != carrier[0] or floor_at[1] != carrier[1]:
                floor_at[0], floor_at[1] = carrier[0], carrier[1]
                floor_at[2] = floor_height(floor_cells, floor_low, carrier[0], carrier[1])
                flags[FLOOR_SET] = 1
            link_frames(parent, kind, origin_xyz, origin_rot, axis, q_index, q, floor_at, carrier[2],
                        link_pos, link_rot)
    if checked:
        if surface_moved or flags[REPOSED] != 0:
            flags[REPOSED] = 0
            if count[0] > compact_at:
                drop_read(moved_log, count, memo_seen, list_ints)
            flags[SCANNED] = cached_clearances(
                link_pos, link_rot, shape_slot, shape_kind, local_pos, local_rot, dims, warning, slack,
                seg_lo, seg_hi, seg_group_ptr, group_chunk_ptr, group_center, group_radius, chunk_start,
                center, radius, vertices, moved_log, count[0],
                memo_center, memo_rot, memo_bound, memo_seen, memo_candidate, memo_valid, memo_distance, nearest,
                chunk_group, mark, span, list_chunks, list_pose, list_ints,
            )
        else:
            flags[SCANNED] = 0  # the same frames on the same surface
    _place_nozzle(link_pos, link_rot, nozzle_slot, jet, amplitude, hz, time_s, nozzle)
    if mode == STEP:
        if checked and memo_distance.min() < margin:
            for s in range(memo_distance.shape[0]):
                if memo_distance[s] < margin and memo_distance[s] < distance[s] - CLOSER_TOLERANCE_M:
                    return VIOLATION
        joints[Q] = joints[Q_NEXT]
        joints[V] = joints[V_NEXT]
        carrier_state[CARRIER] = carrier_state[CARRIER_NEXT]
    elif mode != MEASURE:
        return DONE
    distance[:] = memo_distance
    if distance.shape[0] == 0:
        return CLEAR
    nearest_shape = 0
    for s in range(1, distance.shape[0]):
        if distance[s] < distance[nearest_shape]:
            nearest_shape = s
    flags[NEAREST_SHAPE] = nearest_shape
    return NEAR if max(distance[nearest_shape], 0.0) < warning else CLEAR


class _FloorGrid:
    """Height of the invert under the carrier: mean z of the invert's vertices per cell.

    cells (i, j) float64 m (NaN where no invert vertex falls), low (2,) int64: the cell
    indices of cells[0, 0] (see :func:`floor_height`)
    """

    def __init__(self, env) -> None:
        self.cells = np.zeros((0, 0))
        self.low = np.zeros(2, dtype=np.int64)
        if env is None or "invert" not in env.region_names:
            return
        mask = env.region_id == env.region_names.index("invert")
        points = env.rest_vertices[mask]
        if not len(points):
            return
        cells = np.floor(points[:, :2] / FLOOR_CELL_M).astype(np.int64)
        self.low = cells.min(axis=0)
        shape = tuple(cells.max(axis=0) - self.low + 1)
        keys = np.ravel_multi_index(tuple((cells - self.low).T), shape)
        unique, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
        sums = np.bincount(inverse, weights=points[:, 2], minlength=len(unique))
        self.cells = np.full(shape, np.nan)
        self.cells.flat[unique] = sums / counts

    def height(self, x: float, y: float) -> float:
        """Floor z (m) at (x, y): the mean of the cells around it; 0 where there is no invert."""
        return float(floor_height(self.cells, self.low, float(x), float(y)))


_NO_SURFACE = SimpleNamespace(  # what the kernel reads in place of a surface where it checks nothing
    seg_version=np.zeros(0, dtype=np.int64), seg_lo=np.zeros((0, 3)), seg_hi=np.zeros((0, 3)),
    vertices=np.zeros((0, 3)), thickness=np.zeros(0), touched_log=np.zeros(1, dtype=np.int32),
    touched_total=np.zeros(1, dtype=np.int64), touched_epoch=np.zeros(1, dtype=np.int64),
)


class _NoChunks:
    """The patches of no surface (see :class:`~simulator.robot.contact.VertexChunks`)."""

    def __init__(self) -> None:
        self.version = np.zeros(0, dtype=np.int64)
        self.seg_group_ptr = np.zeros(1, dtype=np.int64)
        self.group_chunk_ptr = np.zeros(1, dtype=np.int64)
        self.chunk_start = np.zeros(1, dtype=np.int64)
        self.seen = np.zeros(0)
        self.center = np.zeros((0, 3))
        self.radius = np.zeros(0)
        self.chunk_box = np.zeros((0, 6))
        self.group_center = np.zeros((0, 3))
        self.group_radius = np.zeros(0)
        self.count = np.zeros(1, dtype=np.int64)
        self.moved_log = np.zeros(0, dtype=np.int64)
        self.chunk_group = np.zeros(0, dtype=np.int64)
        self.mark = np.zeros(0, dtype=np.int64)
        self.span = np.zeros((0, 2), dtype=np.int64)
        self.cursor = np.array([0, -1, 0], dtype=np.int64)
        self.vertex_group = np.zeros(0, dtype=np.int64)
        self.group_mark = np.zeros(0, dtype=np.int64)
        self.candidates = np.zeros(0, dtype=np.int64)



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
