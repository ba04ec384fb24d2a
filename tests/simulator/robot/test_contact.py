"""Boom against rock: motion into the current (sprayed) surface is blocked and counted."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.controls.state import ControlState
from simulator.robot.robot import Robot

DT = 1 / 60
SLEW_LEFT = ControlState({"boom_slew": 1.0})
START = (0.0, 3.0, 0.0)  # carrier on the axis, the home nozzle about 14 m in, short of the face


def _slew_until_blocked(robot: Robot, seconds: float = 8.0):
    steps = []
    for _ in range(round(seconds / DT)):
        steps.append(robot.step(SLEW_LEFT, DT))
        if steps[-1].collision:
            break
    return steps


def _left_wall_x(env, point: np.ndarray) -> float:
    """x of the current left wall near ``point`` (the most negative x of nearby wall vertices)."""
    wall = env.region_id == env.region_names.index("left_wall")
    near = wall & (np.abs(env.vertices[:, 1] - point[1]) < 0.5) & (np.abs(env.vertices[:, 2] - point[2]) < 0.5)
    return float(env.vertices[near, 0].max())


def test_driving_the_boom_into_the_wall_is_warned_then_blocked_and_counted_once(fresh_tunnel):
    robot = Robot("potenza", fresh_tunnel, base_pose=START)
    steps = _slew_until_blocked(robot)
    assert steps[-1].collision and steps[-1].blocked == ("boom_slew",)
    first_warning = next(i for i, s in enumerate(steps) if s.near_rock)
    assert first_warning < len(steps) - 5  # warned well before the stop
    assert 0.0 <= steps[-1].min_clearance_m < robot.spec.warning_m
    nozzle = robot.nozzle_pose()[0]
    assert nozzle[0] > _left_wall_x(fresh_tunnel, nozzle)  # still on the air side of the wall
    held = robot.joint_positions["boom_slew"]
    for _ in range(60):  # the operator keeps pushing
        step = robot.step(SLEW_LEFT, DT)
        assert step.collision
    assert robot.joint_positions["boom_slew"] == held
    assert robot.collisions == 1
    for _ in range(30):  # backing out is allowed
        step = robot.step(ControlState({"boom_slew": -1.0}), DT)
        assert not step.collision
    assert robot.joint_positions["boom_slew"] < held
    robot.close()


def test_other_joints_keep_moving_while_one_is_blocked(fresh_tunnel):
    robot = Robot("potenza", fresh_tunnel, base_pose=START)
    _slew_until_blocked(robot)
    telescope = robot.joint_positions["boom_telescope"]
    for _ in range(30):
        robot.step(ControlState({"boom_slew": 1.0, "boom_telescope": -0.5}), DT)
    assert robot.joint_positions["boom_telescope"] == telescope  # already fully in: at its limit
    lift = robot.joint_positions["boom_lift"]
    for _ in range(10):
        step = robot.step(ControlState({"boom_slew": 1.0, "boom_lift": 0.5}), DT)
        assert "boom_slew" in step.blocked
    assert robot.joint_positions["boom_lift"] > lift
    robot.close()


def test_a_thick_sprayed_layer_blocks_the_boom_earlier(fresh_tunnel):
    env = fresh_tunnel
    robot = Robot("potenza", env, base_pose=START)
    _slew_until_blocked(robot)
    bare_angle = robot.joint_positions["boom_slew"]
    bare_x = robot.nozzle_pose()[0][0]
    robot.close()

    # same robot set-up first, then the concrete goes on: the check must see the new surface
    robot = Robot("potenza", env, base_pose=START)
    layer = 0.3
    thickness = np.where(env.region_id == env.region_names.index("left_wall"), layer, 0.0)
    env.set_thickness(thickness)
    _slew_until_blocked(robot)
    thick_angle = robot.joint_positions["boom_slew"]
    thick_x = robot.nozzle_pose()[0][0]
    assert thick_angle < bare_angle
    assert thick_x - bare_x == pytest.approx(layer, abs=0.12)  # stopped about a layer sooner
    robot.close()


def test_concrete_sprayed_while_standing_still_is_seen_at_once(fresh_tunnel):
    env = fresh_tunnel
    robot = Robot("potenza", env, base_pose=START)
    _slew_until_blocked(robot)
    robot.step(ControlState(), DT)
    before = robot.clearance().min_clearance_m
    env.set_thickness(np.where(env.region_id == env.region_names.index("left_wall"), 0.05, 0.0))
    after = robot.clearance().min_clearance_m
    assert after < before
    robot.close()


def test_driving_the_carrier_into_the_face_is_blocked(fresh_tunnel):
    robot = Robot("mamba", fresh_tunnel, base_pose=(0.0, 2.0, 0.0))
    for _ in range(round(20 / DT)):
        step = robot.step(ControlState({"drive": 1.0}), DT)
        if step.collision:
            break
    assert step.collision and "carrier" in step.blocked
    assert robot.carrier_speed == 0.0
    nozzle = robot.nozzle_pose()[0]
    assert nozzle[1] < fresh_tunnel.rest_vertices[:, 1].max()
    robot.close()


def _same_contacts(a: Robot, b: Robot) -> bool:
    ours, theirs = a.near_contacts(), b.near_contacts()
    return len(ours) == len(theirs) and all(
        x[0] == y[0] and x[1] == y[1] and x[2] == y[2] and np.array_equal(x[3], y[3])
        for x, y in zip(ours, theirs, strict=True))


def test_clearances_kept_between_steps_equal_a_fresh_check_while_concrete_builds(fresh_tunnel):
    """A still link keeps its last answer until the surface near it changes; whatever the
    boom and the concrete do, the robot reports exactly what a new robot measuring from
    scratch at the same pose reports."""
    from simulator.concrete.engine import ConcreteEngine
    from simulator.concrete.model import SpraySettings

    env = fresh_tunnel
    robot = Robot("potenza", env, base_pose=START)
    _slew_until_blocked(robot)
    engine = ConcreteEngine(env, rays=256)
    settings = SpraySettings()
    moves = [ControlState(), ControlState({"boom_lift": 0.3}), ControlState(), ControlState({"boom_slew": -0.5})]
    changed = 0
    for step in range(240):
        robot.step(moves[step // 60], DT)
        nozzle = robot.nozzle_pose()[0]
        before = robot.clearance()
        # spray the rock right beside the boom, where the nearest link is
        engine.step(nozzle, -robot.near_contacts()[0][3], settings, DT, True, 0.1)
        if step % 10 == 9:
            fresh = Robot("potenza", env, base_pose=robot.carrier_pose, joints=robot.joint_positions)
            reference = fresh.clearance()
            assert robot.clearance() == reference
            assert _same_contacts(robot, fresh)
            changed += reference != before
            fresh.close()
    assert changed  # the concrete did come closer to a link while it stood still
    robot.close()


def test_the_culled_check_finds_the_same_nearest_vertex_as_a_scan_of_every_vertex(fresh_tunnel):
    """Groups and runs of vertices are skipped by bounding spheres; whatever is skipped, each
    link's clearance and nearest vertex are those of a brute-force scan of the whole surface."""
    from simulator.robot.contact import _distance

    env = fresh_tunnel
    env.set_thickness(np.random.default_rng(5).uniform(0.0, 0.08, env.n_vertices))
    robot = Robot("potenza", env, base_pose=START)
    rng = np.random.default_rng(11)
    warning = robot.spec.warning_m
    compared = near = 0
    for _trial in range(12):
        joints = {joint.name: rng.uniform(max(joint.lower, -2.0), min(joint.upper, 2.0)) for joint in robot.spec.joints}
        robot.set_joint_positions(joints)
        robot.clearance()
        shapes, pos, rot = robot._shapes, robot._link_pos, robot._link_rot
        for s in range(len(shapes)):
            slot = shapes.link_slot[s]
            centre = pos[slot] + rot[slot] @ shapes.local_pos[s]
            frame = rot[slot] @ shapes.local_rot[s]
            d = np.array([_distance(shapes.kind[s], frame, *centre, *shapes.dims[s], *p) for p in env.vertices])
            best = int(np.argmin(d))
            if d[best] < warning:
                near += 1
                # (the shape is placed here with numpy, in the kernel without it: last-bit differences)
                assert robot._distance[s] == pytest.approx(d[best], abs=1e-12)
                assert d[robot._nearest[s]] == pytest.approx(d[best], abs=1e-12)
            else:
                assert robot._distance[s] == warning and robot._nearest[s] == -1
            compared += 1
    assert compared == 12 * len(robot._shapes) and near >= 5
    robot.close()


@pytest.mark.parametrize("compact_at", [None, 8])
def test_a_moving_link_that_skips_its_scan_reports_what_a_scan_would(fresh_tunnel, monkeypatch, compact_at):
    """A link moving a little per step keeps '(nothing within warning)' by the bound of its
    last, farther-reaching scan; at every step of a slow sweep past the wall, with concrete
    landing beside it, the answers equal those of a robot that scans everything afresh at the
    same pose, and most scans were in fact skipped (also when the log of moved patches is
    compacted all the time)."""
    from simulator.concrete.engine import ConcreteEngine
    from simulator.concrete.model import SpraySettings
    from simulator.robot import robot as robot_module

    if compact_at is not None:
        monkeypatch.setattr(robot_module, "LOG_COMPACT_AT", compact_at)
    env = fresh_tunnel
    robot = Robot("potenza", env, base_pose=START)
    _slew_until_blocked(robot)  # the boom against the left wall
    reference = Robot("potenza", env, base_pose=START)
    engine = ConcreteEngine(env, rays=128)
    settings = SpraySettings()
    sweep = [ControlState({"boom_slew": -0.15}), ControlState({"boom_lift": 0.2, "boom_slew": 0.1})]
    scanned = near = 0
    for step in range(360):
        robot.step(sweep[step // 180], DT)
        scanned += robot.last_scanned
        origin, direction = robot.nozzle_pose()
        engine.step(origin, direction, settings, DT, step % 3 == 0, 0.1)
        robot.clearance()
        scanned += robot.last_scanned
        reference.set_carrier_pose(*robot.carrier_pose)
        reference.set_joint_positions(robot.joint_positions)
        reference._forget_scans()  # every shape scans afresh, in full
        reference.clearance()
        np.testing.assert_array_equal(robot._distance, reference._distance)
        np.testing.assert_array_equal(robot._nearest, reference._nearest)
        near += int((robot._distance < robot.spec.warning_m).sum())
    assert near  # some links did come within warning of the rock
    assert scanned < 0.5 * 2 * 360 * len(robot._shapes)
    if compact_at is not None:
        assert robot._chunks.moved_count <= compact_at + len(robot._chunks.group_radius)
    robot.close()
    reference.close()
