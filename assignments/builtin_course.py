"""The built-in course "Shotcrete nozzleman — basic": its assignments as scenario documents.

Pure data (no Django), installed into the LMS by ``manage.py install_builtin_course`` (and by
``manage.py demo_data``). The sequence mirrors what training centres teach a new nozzleman on a
robot (EFNARC nozzleman certification; Normet and Sika training programmes): the machine's
start-up and shutdown, driving the boom, distance and angle, adhesion and rebound, dosage,
washing the rock, a small and a large area, thickness control and waste, systematic bottom-up
spraying, spraying against the clock, corners, filling over-break, and a final test. Each
assignment is a scenario of :mod:`simulator.scenario` on the built-in ``drift`` (6 x 5 m, face
at chainage 20 m), with requirements a skilled operator meets and a sloppy one does not: the
slow test ``tests/assignments/test_builtin_course.py`` runs each one headless with the
autopilot (which must pass) and with the sloppy autopilot (which must fail).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from simulator import metrics, operators
from simulator.operators import Operator

COURSE_KEY = "nozzleman-basic"
COURSE_TITLE = "Shotcrete nozzleman — basic"
COURSE_DESCRIPTION = (
    "The basic course for robot nozzlemen: from starting the machine to spraying a full section to "
    "thickness with little waste. Pass every assignment once and the theory quiz with 75 % to "
    "complete it. The certificate is valid for 36 months."
)
CERTIFICATE_VALIDITY_MONTHS = 36

ENVIRONMENT = "drift"
# Training settings of a Potenza-class wet-mix robot: pump 20 m³/h, alkali-free accelerator 5 %
# of cement, nozzle air 7 bar [EFNARC 1996; Normet Potenza data sheet].
WORKING = {"mix": "wet", "pump_m3h": 20.0, "accelerator_pct": 5.0, "air_pressure_bar": 7.0}
# Simulation rate of the course's scenarios: 30 steps per second keeps the spray and the boom
# smooth at the joint speeds of the robot while halving the cost of verification replays.
STEP_HZ = 30

# A wall patch near the face where the carrier stands, and the areas built from it.
SMALL_WALL = "left_wall&chainage:15-16"
LARGE_WALL = "left_wall&chainage:14-16.5"


def rule(metric: metrics.Metric, op: str, value: float, region: str | None = None) -> dict[str, Any]:
    return {"metric": metric.name, "op": op, "value": value, "region": region}


@dataclass(frozen=True)
class BuiltinAssignment:
    """One assignment of the course: a stable key, what the student reads, and its scenario."""

    key: str
    title: str
    goal: str
    scenario: dict[str, Any]
    passes_required: int = 1
    required: bool = True
    tags: tuple[str, ...] = field(default=())
    burst_m3: float | None = None

    def document(self) -> dict[str, Any]:
        """The scenario document, with the title and goal as its name and description."""
        return {"name": self.title, "description": self.goal, "environment": ENVIRONMENT,
                "robot": "potenza", "step_hz": STEP_HZ, **self.scenario}


def _spray(region: str, *, target_mm: float = 50.0, time_limit_s: float, concrete: dict | None = None,
           requirements: list[dict], ending: list[dict]) -> dict[str, Any]:
    return {"concrete": {**WORKING, **(concrete or {})}, "target_thickness_mm": target_mm,
            "assessed_region": region, "time_limit_s": time_limit_s,
            "requirements": requirements, "ending_conditions": ending}


ASSIGNMENTS: tuple[BuiltinAssignment, ...] = (
    BuiltinAssignment(
        "startup-shutdown", "Start-up and shutdown",
        "Start the machine in the right order — nozzle air to working pressure, then the accelerator, "
        "then the concrete — spray a short burst on the wall, and shut down in reverse: concrete, "
        "accelerator, air. The air and the accelerator start off.",
        _spray(SMALL_WALL, time_limit_s=120,
               concrete={"air_pressure_bar": 0.5, "accelerator_pct": 0.0},
               requirements=[rule(metrics.PROCEDURE_CYCLES, ">=", 1), rule(metrics.SEQUENCE_ERRORS, "<=", 0)],
               ending=[rule(metrics.PROCEDURE_CYCLES, ">=", 1)]),
        tags=("procedure",), burst_m3=0.03,
    ),
    BuiltinAssignment(
        "manoeuvring", "Manoeuvring: pop the balloons",
        "Drive the boom and touch each of the four balloons with the nozzle tip, without touching the "
        "rock with the boom. No spraying.",
        {"time_limit_s": 240, "concrete": WORKING, "targets": [
            {"position": [-1.2, 17.0, 1.6]}, {"position": [-0.6, 17.5, 2.6]},
            {"position": [0.6, 17.5, 2.6]}, {"position": [1.2, 17.0, 1.6]}],
         "requirements": [rule(metrics.BALLOONS_HIT, ">=", 4), rule(metrics.COLLISIONS, "<=", 0)],
         "ending_conditions": [rule(metrics.BALLOONS_HIT, ">=", 4)]},
    ),
    BuiltinAssignment(
        "distance-angle", "Distance and angle",
        "Spray the wall patch holding the nozzle 1 to 2 m from the rock and within 20° of "
        "perpendicular for most of the time.",
        _spray(SMALL_WALL, time_limit_s=150,
               requirements=[rule(metrics.GOOD_POSE_RATIO, ">=", 0.8), rule(metrics.MEAN_ANGLE_DEG, "<=", 15),
                             rule(metrics.MEAN_DISTANCE_M, ">=", 1.0), rule(metrics.MEAN_DISTANCE_M, "<=", 2.0)],
               ending=[rule(metrics.SPRAYED_M3, ">=", 0.15)]),
    ),
    BuiltinAssignment(
        "adhesion-rebound", "Adhesion and rebound",
        "Spray the wall patch so that at least 85 % of the concrete stays on the rock.",
        _spray(SMALL_WALL, time_limit_s=150,
               requirements=[rule(metrics.ADHESION_RATIO, ">=", 0.85)],
               ending=[rule(metrics.SPRAYED_M3, ">=", 0.2)]),
    ),
    BuiltinAssignment(
        "dosage", "Pump and accelerator dosage",
        "The machine was left at a low pump output and almost no accelerator. Set the pump to about "
        "20 m³/h and the accelerator to 4–7 % before you spray the wall patch, and keep the layer "
        "from sagging off.",
        _spray(SMALL_WALL, time_limit_s=180, concrete={"pump_m3h": 8.0, "accelerator_pct": 0.5},
               requirements=[rule(metrics.ACCELERATOR_MEAN_PCT, ">=", 4.0), rule(metrics.ACCELERATOR_MEAN_PCT, "<=", 7.0),
                             rule(metrics.PUMP_MEAN_M3H, ">=", 15.0), rule(metrics.FALLOUT_EVENTS, "<=", 0)],
               ending=[rule(metrics.SPRAYED_M3, ">=", 0.2)]),
        tags=("procedure",),
    ),
    BuiltinAssignment(
        "washing", "Washing the rock",
        "Before any concrete, wash the wall patch with the water jet (the water button): cover at least "
        "90 % of it. Do not spray concrete.",
        {"concrete": WORKING, "assessed_region": SMALL_WALL, "time_limit_s": 150,
         "requirements": [rule(metrics.WASHED_RATIO, ">=", 0.9), rule(metrics.SPRAYED_M3, "<=", 0.0)],
         "ending_conditions": [rule(metrics.WASHED_RATIO, ">=", 0.97)]},
        tags=("washing",),
    ),
    BuiltinAssignment(
        "small-area", "A small area",
        "Spray the wall patch to 50 mm: 90 % of it at target, with at least 75 % of the concrete staying on.",
        _spray(SMALL_WALL, time_limit_s=300,
               requirements=[rule(metrics.COVERAGE_RATIO, ">=", 0.9), rule(metrics.ADHESION_RATIO, ">=", 0.75)],
               ending=[rule(metrics.COVERAGE_RATIO, ">=", 0.97), rule(metrics.SPRAYED_M3, ">=", 0.8)]),
    ),
    BuiltinAssignment(
        "large-area", "A large area",
        "Spray two and a half metres of the left wall to 50 mm: 90 % at target, at least 75 % of the "
        "concrete staying on.",
        _spray(LARGE_WALL, time_limit_s=420,
               requirements=[rule(metrics.COVERAGE_RATIO, ">=", 0.9), rule(metrics.ADHESION_RATIO, ">=", 0.75)],
               ending=[rule(metrics.COVERAGE_RATIO, ">=", 0.97), rule(metrics.SPRAYED_M3, ">=", 1.6)]),
    ),
    BuiltinAssignment(
        "thickness-waste", "Thickness control and waste",
        "Spray the wall patch to 50 mm with control: 90 % at target, no thin spots (nine tenths of the "
        "area at 40 mm or more), no more than 100 mm on average, and at most 0.12 m³ of rebound.",
        _spray(SMALL_WALL, time_limit_s=300,
               requirements=[rule(metrics.COVERAGE_RATIO, ">=", 0.9), rule(metrics.THICKNESS_P10_MM, ">=", 40),
                             rule(metrics.THICKNESS_MEAN_MM, "<=", 100), rule(metrics.REBOUND_M3, "<=", 0.12)],
               ending=[rule(metrics.COVERAGE_RATIO, ">=", 0.95), rule(metrics.SPRAYED_M3, ">=", 0.8)]),
    ),
    BuiltinAssignment(
        "bottom-up", "Systematic bottom-up spraying",
        "Spray the wall patch in overlapping passes rising from the wall foot: the patch must reach "
        "target from the bottom up.",
        _spray(SMALL_WALL, time_limit_s=300,
               requirements=[rule(metrics.BOTTOM_UP_SCORE, ">=", 0.4), rule(metrics.COVERAGE_RATIO, ">=", 0.85)],
               ending=[rule(metrics.COVERAGE_RATIO, ">=", 0.95), rule(metrics.SPRAYED_M3, ">=", 0.8)]),
    ),
    BuiltinAssignment(
        "time-limited", "Spraying against the clock",
        "Bring the wall patch to 50 mm (90 % at target) within 200 seconds, keeping at least 80 % of "
        "the concrete on the rock: hurrying is no excuse for rebound.",
        _spray(SMALL_WALL, time_limit_s=200,
               requirements=[rule(metrics.COVERAGE_RATIO, ">=", 0.9), rule(metrics.ADHESION_RATIO, ">=", 0.8)],
               ending=[rule(metrics.COVERAGE_RATIO, ">=", 0.9)]),
    ),
    BuiltinAssignment(
        "corners", "Corners",
        "Fill the corner at the wall foot, where the wall meets the invert, square into it: 90 % of the "
        "corner strip at 50 mm within three minutes.",
        _spray(SMALL_WALL, time_limit_s=180,
               requirements=[rule(metrics.CORNER_COVERAGE_RATIO, ">=", 0.9)],
               ending=[rule(metrics.CORNER_COVERAGE_RATIO, ">=", 0.95)]),
    ),
    BuiltinAssignment(
        "overbreak", "Filling over-break",
        "The patch ends a blast round, where the look-out leaves the rock deepest. Fill the hollows "
        "spraying square into them, so that the whole patch reaches 50 mm: 90 % at target, no thin "
        "spots (nine tenths at 45 mm or more), the jet within 15° of perpendicular on average and at "
        "least 75 % of the concrete staying on.",
        _spray(SMALL_WALL, time_limit_s=300,
               requirements=[rule(metrics.COVERAGE_RATIO, ">=", 0.9), rule(metrics.THICKNESS_P10_MM, ">=", 45),
                             rule(metrics.MEAN_ANGLE_DEG, "<=", 15), rule(metrics.ADHESION_RATIO, ">=", 0.75)],
               ending=[rule(metrics.COVERAGE_RATIO, ">=", 0.97), rule(metrics.SPRAYED_M3, ">=", 0.8)]),
    ),
    BuiltinAssignment(
        "final-test", "Final test",
        "Spray two and a half metres of the left wall to 50 mm as on the job: 90 % at target, adhesion at least "
        "75 %, good pose most of the time, bottom-up, no boom collision, no fall-out.",
        _spray(LARGE_WALL, time_limit_s=480,
               requirements=[rule(metrics.COVERAGE_RATIO, ">=", 0.9), rule(metrics.ADHESION_RATIO, ">=", 0.75),
                             rule(metrics.GOOD_POSE_RATIO, ">=", 0.75), rule(metrics.BOTTOM_UP_SCORE, ">=", 0.3),
                             rule(metrics.COLLISIONS, "<=", 0), rule(metrics.FALLOUT_EVENTS, "<=", 0)],
               ending=[rule(metrics.COVERAGE_RATIO, ">=", 0.97), rule(metrics.SPRAYED_M3, ">=", 1.6)]),
    ),
)


def demonstrator(spec: BuiltinAssignment, *, sloppy: bool = False, seed: int = 0) -> Operator:
    """The operator that shows ``spec`` done well (or, ``sloppy``, badly), from the simulator's
    registry (:mod:`simulator.operators`); reset it on the assignment's session.

    The autopilot sprays (the sloppy one for the bad demonstration); the drills add what the
    assignment asks beyond spraying: the balloon pilot for targets, the water jet for washing,
    the start-up and shutdown sequence with the working settings for the machine drills.
    """
    if spec.scenario.get("targets"):
        return operators.create("balloons", careless=sloppy)
    sequenced = "procedure" in spec.tags
    # The sequence sets the pump before the autopilot sprays: its sweeps are paced for that rate.
    pump = WORKING["pump_m3h"] if sequenced and not sloppy else None
    sprayer = operators.create("sloppy" if sloppy else "autopilot", seed=seed, pump_m3h=pump)
    if "washing" in spec.tags:
        return operators.create("washing", inner=sprayer, careless=sloppy)
    if sequenced:
        return operators.create("procedure", inner=sprayer, working=WORKING, until_sprayed_m3=spec.burst_m3,
                                careless=sloppy)
    return sprayer
