"""Robot motion: speeds, accelerations and limits hold; the carrier drives; poses and toggles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.controls.state import ControlState
from simulator.robot.robot import Robot

DT = 1 / 60


def _run(robot: Robot, controls: ControlState, seconds: float) -> list[dict[str, float]]:
    history = []
    for _ in range(round(seconds / DT)):
        robot.step(controls, DT)
        history.append(robot.joint_velocities)
    return history


@pytest.mark.parametrize("model", ["potenza", "mamba"])
def test_joints_accelerate_smoothly_to_their_speed_and_stop_at_their_limits(model):
    robot = Robot(model)
    push = ControlState({joint.control: 1.0 for joint in robot.spec.joints})
    previous = robot.joint_velocities
    for _ in range(round(30 / DT)):
        robot.step(push, DT)
        now = robot.joint_velocities
        positions = robot.joint_positions
        for joint in robot.spec.joints:
            assert abs(now[joint.name]) <= joint.speed + 1e-9
            assert abs(now[joint.name] - previous[joint.name]) <= joint.accel * DT + 1e-9
            assert joint.lower <= positions[joint.name] <= joint.upper
        previous = now
    for joint in robot.spec.joints:
        if math.isfinite(joint.upper):
            assert robot.joint_positions[joint.name] == joint.upper
            assert robot.joint_velocities[joint.name] == 0.0
        else:  # the nozzle head turns round and round
            assert robot.joint_velocities[joint.name] == pytest.approx(joint.speed)
    robot.close()


def test_half_lever_gives_half_speed_and_release_decelerates():
    robot = Robot("potenza")
    lift = robot.spec.joint("boom_lift")
    robot.set_joint_positions({"boom_lift": lift.lower})
    _run(robot, ControlState({"boom_lift": 0.5}), 1.0)
    assert robot.joint_velocities["boom_lift"] == pytest.approx(0.5 * lift.speed, rel=1e-3)
    robot.step(ControlState(), DT)
    assert robot.joint_velocities["boom_lift"] == pytest.approx(0.5 * lift.speed - lift.accel * DT, rel=1e-3)
    _run(robot, ControlState(), 1.0)
    assert robot.joint_velocities["boom_lift"] == 0.0
    robot.close()


def test_lost_remote_state_brings_the_boom_to_a_stop():
    robot = Robot("potenza")
    _run(robot, ControlState({"boom_slew": 1.0}), 1.0)
    assert robot.joint_velocities["boom_slew"] > 0
    _run(robot, ControlState.lost(), 1.0)
    assert robot.joint_velocities["boom_slew"] == 0.0
    robot.close()


def test_carrier_drives_at_its_speed_and_steers_left_for_positive_steer():
    robot = Robot("potenza", base_pose=(0.0, 0.0, 0.0))
    _run(robot, ControlState({"drive": 1.0}), 6.0)
    x, y, heading = robot.carrier_pose
    assert robot.carrier_speed == pytest.approx(robot.spec.carrier.max_speed_m_s)
    assert 0 < y < 6.0 * robot.spec.carrier.max_speed_m_s and x == 0.0 and heading == 0.0
    _run(robot, ControlState({"drive": 1.0, "steer": 1.0}), 3.0)
    x, _, heading = robot.carrier_pose
    assert heading > 0.2 and x < 0  # turned towards the left wall
    base, _ = robot.link_pose("carrier")
    assert base[:2] == pytest.approx([x, robot.carrier_pose[1]])
    robot.close()


def test_nozzle_pose_follows_the_nozzle_link_and_oscillation_toggles():
    robot = Robot("potenza")
    position, direction = robot.nozzle_pose()
    link_position, rotation = robot.link_pose("nozzle")
    assert np.linalg.norm(direction) == pytest.approx(1.0)
    assert position == pytest.approx(link_position + rotation @ np.array(robot.spec.nozzle.origin))
    robot.step(ControlState(buttons={"oscillation"}), DT)
    assert robot.oscillating
    angles = []
    for _ in range(60):
        robot.step(ControlState(buttons={"oscillation"}), DT)  # held: no further toggle
        _, swirling = robot.nozzle_pose()
        angles.append(math.degrees(math.acos(np.clip(swirling @ direction, -1, 1))))
    assert robot.oscillating
    assert max(angles) == pytest.approx(math.degrees(robot.spec.nozzle.oscillation_rad), abs=0.01)
    robot.step(ControlState(), DT)
    robot.step(ControlState(buttons={"oscillation", "lights"}), DT)
    assert not robot.oscillating and not robot.lights_on
    assert all(not light.on for light in robot.light_poses())
    robot.close()


@pytest.mark.parametrize("kind", ["jacobian", "frame_jacobian"])
def test_jacobian_matches_the_motion_of_the_nozzle(kind):
    robot = Robot("potenza", base_pose=(1.0, 2.0, 0.6))
    start = {"boom_lift": 0.3, "boom2_fold": -0.5, "nozzle_tilt": 0.4, "nozzle_rotation": 0.8,
             "boom_slew": 0.2, "boom_telescope": 1.0}
    robot.set_joint_positions(start)
    linear, angular = getattr(robot, kind)("nozzle", robot.spec.nozzle.origin)
    if kind == "frame_jacobian":  # pybullet's, from the robot's own frames
        expected = robot.jacobian("nozzle", robot.spec.nozzle.origin)
        assert np.allclose(linear, expected[0], atol=1e-9) and np.allclose(angular, expected[1], atol=1e-9)
    before, _ = robot.nozzle_pose()
    for i, joint in enumerate(robot.spec.joints):
        moved = dict(robot.joint_positions)
        moved[joint.name] += 1e-3
        robot.set_joint_positions(moved)
        after, _ = robot.nozzle_pose()
        robot.set_joint_positions(start | {joint.name: moved[joint.name] - 1e-3})
        assert (after - before) / 1e-3 == pytest.approx(linear[:, i], abs=0.02)
    robot.close()
