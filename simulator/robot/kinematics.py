"""Forward kinematics of a URDF joint tree, in numba: every link's frame from the joint values.

A step of the robot poses the body once or more (a blocked motion is retried joint by joint),
so the link frames are computed here, in one compiled call, rather than by setting each joint
of the pybullet body and reading its link states back (through the Python API that was most of
a robot step; bench/RESULTS.md). pybullet still loads the model and answers the Jacobian; the
frames agree with its ``getLinkStates`` to rounding (tests/simulator/robot/test_kinematics.py).

Frames are the URDF link frames. For joint j with parent link frame (P, R): the child's frame
is ``R_c = R · R_origin · M(q)``, ``P_c = P + R · (xyz_origin + [prismatic] q · axis)``, with
``M`` the rotation about the joint axis by q for a revolute or continuous joint and the
identity otherwise.
"""

from __future__ import annotations

import math
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
from numba import njit

from simulator.robot.spec import RobotSpecError, rpy_matrix, urdf_floats

FIXED, REVOLUTE, PRISMATIC = 0, 1, 2
_KINDS = {"fixed": FIXED, "revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}


class Chain:
    """A URDF's joints in the order of the link slots of :class:`~simulator.robot.robot.Robot`.

    link_names : slot -> link name (slot 0 the base, slot i + 1 the child of joint i)
    joint_names : the names of the movable joints, in the order ``q`` is given to :func:`link_frames`
    parent (j,) int64 parent slot of joint i; kind (j,) int64; origin_xyz (j, 3),
    origin_rot (j, 3, 3), axis (j, 3) float64; q_index (j,) int64 (into q, -1 for fixed)
    """

    def __init__(self, urdf_path: Path, link_names: list[str], joint_names: list[str]) -> None:
        try:
            root = ElementTree.parse(urdf_path).getroot()
        except (OSError, ElementTree.ParseError) as error:
            raise RobotSpecError(f"{urdf_path}: {error}") from None
        by_child = {joint.find("child").get("link"): joint for joint in root.findall("joint")}
        slots = {name: slot for slot, name in enumerate(link_names)}
        count = len(link_names) - 1
        self.link_names = list(link_names)
        self.joint_names = list(joint_names)
        self.parent = np.empty(count, dtype=np.int64)
        self.kind = np.empty(count, dtype=np.int64)
        self.origin_xyz = np.zeros((count, 3))
        self.origin_rot = np.zeros((count, 3, 3))
        self.axis = np.zeros((count, 3))
        self.q_index = np.full(count, -1, dtype=np.int64)
        for i, child in enumerate(link_names[1:]):
            joint = by_child[child]
            where = f"{urdf_path}: joint {joint.get('name')!r}"
            self.parent[i] = slots[joint.find("parent").get("link")]
            if self.parent[i] > i:
                raise RobotSpecError(f"{where}: its parent comes after it in the link order")
            self.kind[i] = _KINDS[joint.get("type")]
            origin = joint.find("origin")
            self.origin_xyz[i] = urdf_floats(origin.get("xyz") if origin is not None else None, 3, where)
            self.origin_rot[i] = rpy_matrix(urdf_floats(origin.get("rpy") if origin is not None else None, 3, where))
            axis = joint.find("axis")
            direction = np.array(urdf_floats(axis.get("xyz") if axis is not None else "1 0 0", 3, where))
            self.axis[i] = direction / np.linalg.norm(direction)
            if self.kind[i] != FIXED:
                self.q_index[i] = joint_names.index(joint.get("name"))


@njit(cache=True)
def link_frames(parent, kind, origin_xyz, origin_rot, axis, q_index, q, base_position, heading, out_pos, out_rot):
    """Every link's frame for joint values ``q`` (in ``joint_names`` order, rad or m) with the
    base at ``base_position`` (3,) m turned ``heading`` rad about z; writes out_pos (L, 3) m
    and out_rot (L, 3, 3). The other arrays are those of a :class:`Chain`."""
    c, s = math.cos(heading), math.sin(heading)
    for i in range(3):
        out_pos[0, i] = base_position[i]
        for j in range(3):
            out_rot[0, i, j] = 0.0
    out_rot[0, 0, 0], out_rot[0, 0, 1], out_rot[0, 1, 0], out_rot[0, 1, 1], out_rot[0, 2, 2] = c, -s, s, c, 1.0
    fixed = np.empty((3, 3))
    motion = np.empty((3, 3))
    for joint in range(parent.shape[0]):
        p, child = parent[joint], joint + 1
        value = q[q_index[joint]] if q_index[joint] >= 0 else 0.0
        for i in range(3):  # parent rotation times the joint's fixed rotation
            for j in range(3):
                fixed[i, j] = (out_rot[p, i, 0] * origin_rot[joint, 0, j] + out_rot[p, i, 1] * origin_rot[joint, 1, j]
                               + out_rot[p, i, 2] * origin_rot[joint, 2, j])
        ox, oy, oz = origin_xyz[joint, 0], origin_xyz[joint, 1], origin_xyz[joint, 2]
        for i in range(3):
            out_pos[child, i] = out_pos[p, i] + out_rot[p, i, 0] * ox + out_rot[p, i, 1] * oy + out_rot[p, i, 2] * oz
        ax, ay, az = axis[joint, 0], axis[joint, 1], axis[joint, 2]
        if kind[joint] == PRISMATIC:
            for i in range(3):
                out_pos[child, i] += value * (fixed[i, 0] * ax + fixed[i, 1] * ay + fixed[i, 2] * az)
        if kind[joint] == REVOLUTE:
            cq, sq = math.cos(value), math.sin(value)
            t = 1.0 - cq
            motion[0, 0], motion[0, 1], motion[0, 2] = cq + ax * ax * t, ax * ay * t - az * sq, ax * az * t + ay * sq
            motion[1, 0], motion[1, 1], motion[1, 2] = ay * ax * t + az * sq, cq + ay * ay * t, ay * az * t - ax * sq
            motion[2, 0], motion[2, 1], motion[2, 2] = az * ax * t - ay * sq, az * ay * t + ax * sq, cq + az * az * t
            for i in range(3):
                for j in range(3):
                    out_rot[child, i, j] = fixed[i, 0] * motion[0, j] + fixed[i, 1] * motion[1, j] + fixed[i, 2] * motion[2, j]
        else:
            for i in range(3):
                for j in range(3):
                    out_rot[child, i, j] = fixed[i, j]


def matrices_to_quaternions(rot: np.ndarray) -> np.ndarray:
    """(L, 3, 3) rotation matrices -> (L, 4) unit quaternions (x, y, z, w), w >= 0."""
    out = np.empty((len(rot), 4))
    for i, m in enumerate(rot):
        trace = m[0, 0] + m[1, 1] + m[2, 2]
        if trace > 0.0:
            k = 2.0 * math.sqrt(1.0 + trace)
            quat = ((m[2, 1] - m[1, 2]) / k, (m[0, 2] - m[2, 0]) / k, (m[1, 0] - m[0, 1]) / k, k / 4.0)
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            k = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            quat = (k / 4.0, (m[0, 1] + m[1, 0]) / k, (m[0, 2] + m[2, 0]) / k, (m[2, 1] - m[1, 2]) / k)
        elif m[1, 1] > m[2, 2]:
            k = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            quat = ((m[0, 1] + m[1, 0]) / k, k / 4.0, (m[1, 2] + m[2, 1]) / k, (m[0, 2] - m[2, 0]) / k)
        else:
            k = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            quat = ((m[0, 2] + m[2, 0]) / k, (m[1, 2] + m[2, 1]) / k, k / 4.0, (m[1, 0] - m[0, 1]) / k)
        q = np.array(quat)
        out[i] = (-q if q[3] < 0.0 else q) / np.linalg.norm(q)
    return out


@njit(cache=True)
def point_jacobian(link_pos, link_rot, parent, kind, axis, q_index, slot, point, linear, angular):
    """Fill ``linear`` and ``angular`` (3, joints) with the world-frame Jacobian of ``point``
    (link frame, m) fixed in link ``slot``, from the link frames :func:`link_frames` made: a
    revolute joint turns the point about its axis through the joint's origin (its child's
    frame), a prismatic one moves it along its axis. Columns of joints off the chain stay 0."""
    at = np.empty(3)
    for i in range(3):
        at[i] = link_pos[slot, i] + link_rot[slot, i, 0] * point[0] + link_rot[slot, i, 1] * point[1] \
            + link_rot[slot, i, 2] * point[2]
    child = slot
    while child > 0:  # up the chain: slot j + 1 is joint j's child
        joint = child - 1
        column = q_index[joint]
        if column >= 0:
            a = np.empty(3)
            for i in range(3):
                a[i] = link_rot[child, i, 0] * axis[joint, 0] + link_rot[child, i, 1] * axis[joint, 1] \
                    + link_rot[child, i, 2] * axis[joint, 2]
            if kind[joint] == PRISMATIC:
                for i in range(3):
                    linear[i, column] = a[i]
            else:
                dx, dy, dz = at[0] - link_pos[child, 0], at[1] - link_pos[child, 1], at[2] - link_pos[child, 2]
                linear[0, column] = a[1] * dz - a[2] * dy
                linear[1, column] = a[2] * dx - a[0] * dz
                linear[2, column] = a[0] * dy - a[1] * dx
                for i in range(3):
                    angular[i, column] = a[i]
        child = parent[joint]
