"""The manoeuvring drill's operator: touch each balloon with the nozzle tip.

:class:`BalloonPilot` visits a scenario's targets nearest first and drives the nozzle tip into
each: task-space control of the tip position only (the jet may point anywhere), with damped
least squares on the robot's Jacobian and the joints pulled towards mid-range, scaled into the
control axes. Its careless variant stops short of each balloon, as a beginner who cannot judge
depth from the cab does.
"""

from __future__ import annotations

import math

import numpy as np

from simulator.controls.state import ControlState

APPROACH_GAIN = 1.5        # 1/s: nozzle velocity per metre of error
MAX_TIP_SPEED_M_S = 0.8    # nozzle speed cap, m/s
DAMPING = 0.08             # damped least squares
POSTURE_GAIN = 0.2         # 1/s, null-space pull of the joints towards mid-range
CARELESS_SHORT_M = 0.45    # the careless pilot stops this far short of each balloon's centre, m
ARRIVED_M = 0.05           # close enough to where the pilot means to be, m
TARGET_TIMEOUT_S = 30.0    # a balloon not reached in this time is given up


class BalloonPilot:
    """Drives the nozzle tip to each of the session's targets in turn, then presses ``end``.

    careless : stop short of every balloon
    It reads the session's robot, its scenario's targets and ``targets_popped``.
    A target is left when it pops, when the careless pilot has arrived where it means to stop,
    or after TARGET_TIMEOUT_S.
    """

    def __init__(self, *, careless: bool = False) -> None:
        self.careless = careless
        self._robot = None
        self._targets: list[np.ndarray] = []
        self._visited: set[int] = set()
        self._current: int | None = None
        self._since = 0.0
        self.done = False

    def reset(self, session) -> None:
        self._robot = session.robot
        self._targets = [np.array(t.position, dtype=np.float64) for t in session.scenario.targets]
        self._visited = set()
        self._current = None
        self._since = 0.0
        self.done = False

    def _goal(self, tip: np.ndarray) -> np.ndarray:
        goal = self._targets[self._current]
        away = tip - goal
        distance = float(np.linalg.norm(away))
        if self.careless and distance > CARELESS_SHORT_M:
            return goal + away / distance * CARELESS_SHORT_M
        return goal

    def controls(self, session) -> ControlState:
        if self.done:
            return ControlState()
        tip, _ = self._robot.nozzle_pose(oscillation=False)
        if self._current is not None:
            arrived = float(np.linalg.norm(self._goal(tip) - tip)) < ARRIVED_M
            if (session.targets_popped[self._current] or self._since > TARGET_TIMEOUT_S
                    or (self.careless and arrived)):
                self._visited.add(self._current)
                self._current = None
        if self._current is None:
            left = [i for i, popped in enumerate(session.targets_popped) if not popped and i not in self._visited]
            if not left:
                self.done = True
                return ControlState(buttons={"end"})
            self._current = min(left, key=lambda i: float(np.linalg.norm(self._targets[i] - tip)))
            self._since = 0.0
        self._since += session.dt
        return ControlState(self._axes_towards(self._goal(tip)))

    def _axes_towards(self, goal: np.ndarray) -> dict[str, float]:
        robot = self._robot
        nozzle = robot.spec.nozzle
        tip, _ = robot.nozzle_pose(oscillation=False)
        velocity = APPROACH_GAIN * (goal - tip)
        speed = float(np.linalg.norm(velocity))
        if speed > MAX_TIP_SPEED_M_S:
            velocity *= MAX_TIP_SPEED_M_S / speed
        linear, _ = robot.jacobian(nozzle.link, nozzle.origin)
        joints = robot.spec.joints
        positions = robot.joint_positions
        posture = np.array([POSTURE_GAIN * ((j.lower + j.upper) / 2 - positions[j.name]) if math.isfinite(j.lower)
                            else 0.0 for j in joints])
        inverse = linear.T @ np.linalg.inv(linear @ linear.T + DAMPING**2 * np.eye(3))
        rates = inverse @ velocity + (np.eye(len(joints)) - inverse @ linear) @ posture
        ratio = max(1.0, max(abs(r) / j.speed for r, j in zip(rates, joints, strict=True)))
        return {j.control: float(r / j.speed / ratio) for r, j in zip(rates, joints, strict=True)}
