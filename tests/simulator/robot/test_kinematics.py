"""The link frames SOE computes itself agree with pybullet's for the same joints and carrier."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.robot.kinematics import matrices_to_quaternions
from simulator.robot.robot import Robot
from simulator.robot.spec import available_robots


@pytest.mark.parametrize("model", available_robots())
def test_link_frames_match_pybullet_at_random_poses(model):
    robot = Robot(model)
    p, client, body = robot._p, robot._client, robot._body
    rng = np.random.default_rng(3)
    for _trial in range(25):
        joints = {joint.name: rng.uniform(max(joint.lower, -3.0), min(joint.upper, 3.0)) for joint in robot.spec.joints}
        robot.set_joint_positions(joints)
        robot.set_carrier_pose(rng.uniform(-2, 2), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi))
        robot.sync_pybullet()
        states = p.getLinkStates(body, list(range(p.getNumJoints(body, physicsClientId=client))),
                                 computeForwardKinematics=1, physicsClientId=client)
        poses = robot.link_poses()
        for slot, state in enumerate(states, start=1):
            position, quat = poses[robot._link_names[slot]]
            np.testing.assert_allclose(position, state[4], atol=1e-9)
            theirs = np.array(state[5]) * (1 if state[5][3] >= 0 else -1)
            # the positions (1e-9 m, every parent's orientation feeds them) are the sharp check;
            # pybullet reports its orientations with up to a few 1e-7 of rounding
            np.testing.assert_allclose(quat, theirs, atol=1e-6)
    robot.close()


def test_quaternions_round_trip_through_matrices():
    rng = np.random.default_rng(8)
    quats = rng.normal(size=(200, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    quats[quats[:, 3] < 0] *= -1
    x, y, z, w = quats.T
    matrices = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1),
    ], axis=1)
    np.testing.assert_allclose(matrices_to_quaternions(matrices), quats, atol=1e-12)
