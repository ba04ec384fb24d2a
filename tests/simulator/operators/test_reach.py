"""Where the autopilot sets the carrier up: from the robot's reach and joint limits, inside the
tunnel, beside the wall in a wide one; and what no set-up reaches is said, not stalled on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.environment.mesh import Environment
from simulator.environment.procedural import horseshoe_tunnel
from simulator.operators.autopilot import UNREACHABLE, Autopilot
from simulator.operators.reach import ReachPlanner, Target
from simulator.robot.robot import Robot


@pytest.fixture(scope="module")
def road_tunnel() -> Environment:
    """A two-lane road tunnel: 16 m span, 10 m high, 24 m to the face (coarse mesh)."""
    return Environment.from_surface(horseshoe_tunnel(width=16.0, height=10.0, length=24.0, spacing=0.2, seed=5))


@pytest.fixture(scope="module")
def drift() -> Environment:
    return Environment.from_surface(horseshoe_tunnel(length=16.0, spacing=0.15, seed=2))


def _tail_chainage(env: Environment, robot: Robot, pose: np.ndarray) -> float:
    """Chainage of the carrier's rear end at ``pose`` (the tunnels here run along +y)."""
    boxes = [s for s in robot.spec.collisions if s.link == robot.spec.base_link and s.kind == "box"]
    tail = max(-(s.xyz[1] - s.size[1] / 2) for s in boxes)
    return float(pose[1] - tail * math.cos(pose[2]))


def test_the_probe_reaches_what_the_boom_can_and_refuses_what_it_cannot():
    robot = Robot("potenza", None, base_pose=(0.0, 0.0, 0.0))
    planner = ReachPlanner(robot, Environment.from_surface(horseshoe_tunnel(length=12.0, spacing=0.3, seed=1)))
    # a pose the boom really takes: its nozzle pose is found again from the working posture
    robot.set_joint_positions({"boom_slew": 0.3, "boom_lift": 0.5, "boom_telescope": 1.2, "boom2_fold": -0.6,
                               "boom2_telescope": 0.8, "nozzle_tilt": 0.4})
    position, direction = robot.nozzle_pose(oscillation=False)
    reached, q = planner.solve(np.zeros(3), Target(position, direction))
    assert reached
    planner.probe.set_joint_positions(dict(zip(planner._names, q, strict=True)))
    found, aim = planner.probe.nozzle_pose(oscillation=False)
    assert np.linalg.norm(found - position) < 0.08 and math.degrees(math.acos(min(1.0, aim @ direction))) < 6
    # 30 m away, and right behind the carrier (beyond the slew's 40 degrees), are out of reach
    far = Target(np.array([0.0, 30.0, 3.0]), np.array([0.0, 1.0, 0.0]))
    behind = Target(np.array([0.0, -6.0, 2.0]), np.array([0.0, -1.0, 0.0]))
    assert not planner.reached(np.zeros(3), [far, behind]).any()
    planner.close()
    robot.close()


def test_in_a_16_m_span_the_carrier_stands_beside_the_wall_and_reaches_all_of_it(road_tunnel):
    env = road_tunnel
    robot = Robot("potenza", env)
    pilot = Autopilot(robot, env, "left_wall&chainage:14-20", 0.05)
    assert pilot.unreachable == []
    left_x = float(env.rest_vertices[env.region_mask("left_wall"), 0].mean())
    for station in pilot._stations:
        # every pass line is reached whole from its set-up
        for chart, spans in zip(station.charts, station.reach, strict=True):
            for (_, u_lo, u_hi, _), span in zip(chart.levels(pilot.params.pass_spacing_m), spans, strict=True):
                lo, hi = pilot._clip_u(chart, u_lo, u_hi)
                assert span is not None and span[0] <= lo + 0.05 and span[1] >= hi - 0.05
        # off the axis, towards the wall being sprayed (the axis is x = 0 here)
        assert station.pose[0] * left_x > 0 and abs(station.pose[0]) > 1.0
        assert _tail_chainage(env, robot, station.pose) > float(env.chainage.min())
    # from the axis, where it used to stand, the boom would need more slew than it has
    planner = ReachPlanner(robot, env)
    station = pilot._stations[0]
    chart, levels = station.charts[0], station.charts[0].levels(pilot.params.pass_spacing_m)
    w, u_lo, u_hi, _ = levels[len(levels) // 2]
    targets = [Target(*pilot._aim(chart, u, w)) for u in np.linspace(u_lo, u_hi, 5)]
    assert planner.reached(station.pose, targets).all()
    assert not planner.reached(np.array([0.0, station.pose[1], station.pose[2]]), targets).all()
    planner.close()
    robot.close()


def test_near_the_portal_the_carrier_stays_inside_and_the_run_says_what_it_left(drift):
    env = drift
    robot = Robot("potenza", env)
    pilot = Autopilot(robot, env, "left_wall&chainage:0.5-6", 0.05)
    for station in pilot._stations:
        assert _tail_chainage(env, robot, station.pose) >= float(env.chainage.min())
    # the boom is long: work this near the portal is out of reach from inside the tunnel
    assert pilot.unreachable and pilot.unreachable[-1].startswith("left_wall: ")
    robot.close()


def test_a_run_that_could_not_reach_part_of_its_region_ends_saying_so(drift):
    from simulator import operators
    from simulator.session import Session
    from tests.simulator.session_helpers import scenario_on

    scenario = scenario_on(drift, assessed_region="left_wall&chainage:0.5-1.5", time_limit_s=60,
                           target_thickness_mm=50)
    session = Session(scenario, seed=0, environment=drift)
    evaluation = operators.drive(session, operators.create("autopilot"))
    assert evaluation.reason.startswith(UNREACHABLE)
    assert "left_wall" in evaluation.reason
    assert session.time_s < 60  # it did not wait for the time limit
