"""The scenario: the JSON document that says what a session is — its schema, in this one module.

A scenario names the environment (a built-in name or an environment's content hash), the robot,
the concrete settings, the target thickness and the region assessed against it, a time limit,
targets to pop (manoeuvring drills), the band of good nozzle poses, and the rules (requirements
and ending conditions of :mod:`simulator.rules`). :func:`validate_scenario` is the one
validator, used by the station, the LMS and the tests; every error names the field path
(``requirements[1].op``) and what was wrong with it. Example documents live in
``simulator/scenarios/``; docs/session.md lists every field.

A minimal document::

    {"environment": "drift", "target_thickness_mm": 50,
     "requirements": [{"metric": "adhesion_ratio", "op": ">=", "value": 0.7}],
     "ending_conditions": [{"metric": "sprayed_m3", "op": ">=", "value": 2}]}
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from simulator import metrics
from simulator.rules import EndingCondition, Requirement, RuleError, Rules

SCHEMA_VERSION = 1

SCENARIO_DIR = Path(__file__).parent / "scenarios"

_HASH = re.compile(r"^[0-9a-f]{64}$")
_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")

# Good technique (DESIGN §1): the nozzle 1-2 m from the rock and near perpendicular to it;
# rebound is "clearly higher" beyond 20 degrees off perpendicular (DESIGN §4.2, after EFNARC).
GOOD_DISTANCE_MIN_M = 1.0
GOOD_DISTANCE_MAX_M = 2.0
GOOD_ANGLE_MAX_DEG = 20.0
# Radius of a manoeuvring-drill balloon, metres: a training-centre balloon is about 0.5 m across.
TARGET_RADIUS_M = 0.25


class ScenarioError(ValueError):
    """A scenario that cannot be used: ``field_path`` says where, ``message`` what was wrong."""

    def __init__(self, field_path: str, message: str) -> None:
        super().__init__(f"{field_path}: {message}" if field_path else message)
        self.field_path = field_path
        self.message = message


@dataclass(frozen=True)
class ConcreteSettings:
    """The spray settings a session starts with; None leaves the concrete model's default.

    mix              : "wet" or "dry"
    pump_m3h         : pump output, m³/h
    accelerator_pct  : set accelerator dosage, % of cement mass
    air_pressure_bar : nozzle air pressure, bar
    """

    mix: str | None = None
    pump_m3h: float | None = None
    accelerator_pct: float | None = None
    air_pressure_bar: float | None = None

    def overrides(self) -> dict[str, Any]:
        """The settings given, as keyword arguments for the concrete model's SpraySettings."""
        return {name: value for name, value in self.__dict__.items() if value is not None}


@dataclass(frozen=True)
class Target:
    """A balloon to pop by touching it with the nozzle tip: centre (3,) metres, radius metres."""

    position: tuple[float, float, float]
    radius_m: float = TARGET_RADIUS_M


@dataclass(frozen=True)
class GoodPose:
    """The nozzle distance band (metres) and angle limit (degrees off the normal) of good technique."""

    distance_min_m: float = GOOD_DISTANCE_MIN_M
    distance_max_m: float = GOOD_DISTANCE_MAX_M
    angle_max_deg: float = GOOD_ANGLE_MAX_DEG


@dataclass(frozen=True)
class Scenario:
    """A validated scenario document; build one with :func:`validate_scenario`.

    environment         : built-in environment name ("drift") or a 64-hex content hash
    robot               : robot model name (a URDF + spec pair in simulator/robot/models/)
    target_thickness_mm : target concrete thickness, millimetres
    assessed_region     : region selector ("left_wall+crown", "chainage:2-6"); None is the
                          whole surface
    time_limit_s        : the session ends (truncated) at this time; None for no limit
    step_hz             : fixed simulation rate, steps per second (dt = 1 / step_hz)
    """

    environment: str
    name: str = ""
    description: str = ""
    robot: str = "potenza"
    concrete: ConcreteSettings = field(default_factory=ConcreteSettings)
    target_thickness_mm: float = 50.0
    assessed_region: str | None = None
    time_limit_s: float | None = None
    step_hz: int = 60
    targets: tuple[Target, ...] = ()
    good_pose: GoodPose = field(default_factory=GoodPose)
    rules: Rules = field(default_factory=Rules)

    @property
    def dt(self) -> float:
        """The fixed step, seconds."""
        return 1.0 / self.step_hz

    @property
    def target_thickness_m(self) -> float:
        return self.target_thickness_mm / 1000.0

    @property
    def environment_is_hash(self) -> bool:
        return bool(_HASH.match(self.environment))

    def session_rules(self) -> Rules:
        """The rules a session evaluates: the scenario's, plus its time limit as an ending condition."""
        if self.time_limit_s is None:
            return self.rules
        limit = EndingCondition(metrics.TIME_S.name, ">=", self.time_limit_s)
        return Rules(self.rules.requirements, self.rules.ending_conditions + (limit,))

    def to_dict(self) -> dict[str, Any]:
        """The document form; ``validate_scenario(s.to_dict()) == s``."""
        doc: dict[str, Any] = {
            "schema": SCHEMA_VERSION,
            "name": self.name,
            "description": self.description,
            "environment": self.environment,
            "robot": self.robot,
            "concrete": self.concrete.overrides(),
            "target_thickness_mm": self.target_thickness_mm,
            "assessed_region": self.assessed_region,
            "time_limit_s": self.time_limit_s,
            "step_hz": self.step_hz,
            "targets": [{"position": list(t.position), "radius_m": t.radius_m} for t in self.targets],
            "good_pose": dict(self.good_pose.__dict__),
            "requirements": [r.to_dict() for r in self.rules.requirements],
            "ending_conditions": [c.to_dict() for c in self.rules.ending_conditions],
        }
        return doc

    def to_json(self) -> str:
        """Canonical JSON text (sorted keys), stable for hashing and logs."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))


# --- the validator -------------------------------------------------------------------------

_FIELDS = ("schema", "name", "description", "environment", "robot", "concrete",
           "target_thickness_mm", "assessed_region", "time_limit_s", "step_hz", "targets",
           "good_pose", "requirements", "ending_conditions")
_CONCRETE_FIELDS = ("mix", "pump_m3h", "accelerator_pct", "air_pressure_bar")
_MIXES = ("wet", "dry")


def _number(value: Any, path: str, *, positive: bool = False, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(path, f"must be a number, not {json.dumps(value)}")
    if not math.isfinite(value):
        raise ScenarioError(path, "must be a finite number")
    if positive and value <= 0:
        raise ScenarioError(path, f"must be greater than 0, not {value:g}")
    if minimum is not None and value < minimum:
        raise ScenarioError(path, f"must be at least {minimum:g}, not {value:g}")
    return float(value)


def _string(value: Any, path: str, *, allow_empty: bool = True) -> str:
    if not isinstance(value, str):
        raise ScenarioError(path, f"must be a string, not {json.dumps(value)}")
    if not allow_empty and not value.strip():
        raise ScenarioError(path, "must not be empty")
    return value


def _object(value: Any, path: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioError(path, f"must be an object, not {type(value).__name__}")
    for key in value:
        if key not in allowed:
            prefix = f"{path}." if path else ""
            raise ScenarioError(f"{prefix}{key}", f"unknown field; expected one of {', '.join(allowed)}")
    return value


def _list(value: Any, path: str) -> list[Any]:
    if not isinstance(value, list):
        raise ScenarioError(path, f"must be a list, not {type(value).__name__}")
    return value


def _concrete(doc: Any) -> ConcreteSettings:
    doc = _object(doc, "concrete", _CONCRETE_FIELDS)
    mix = doc.get("mix")
    if mix is not None and mix not in _MIXES:
        raise ScenarioError("concrete.mix", f"must be one of {', '.join(_MIXES)}, not {json.dumps(mix)}")
    values: dict[str, Any] = {"mix": mix}
    for name, kwargs in (("pump_m3h", {"positive": True}), ("accelerator_pct", {"minimum": 0.0}),
                         ("air_pressure_bar", {"positive": True})):
        if doc.get(name) is not None:
            values[name] = _number(doc[name], f"concrete.{name}", **kwargs)
    return ConcreteSettings(**values)


def _targets(doc: Any) -> tuple[Target, ...]:
    targets = []
    for index, item in enumerate(_list(doc, "targets")):
        path = f"targets[{index}]"
        item = _object(item, path, ("position", "radius_m"))
        if "position" not in item:
            raise ScenarioError(f"{path}.position", "is missing")
        position = _list(item["position"], f"{path}.position")
        if len(position) != 3:
            raise ScenarioError(f"{path}.position", f"must be [x, y, z] in metres, not {len(position)} numbers")
        xyz = tuple(_number(v, f"{path}.position[{i}]") for i, v in enumerate(position))
        radius = _number(item.get("radius_m", TARGET_RADIUS_M), f"{path}.radius_m", positive=True)
        targets.append(Target(xyz, radius))
    return tuple(targets)


def _good_pose(doc: Any) -> GoodPose:
    doc = _object(doc, "good_pose", ("distance_min_m", "distance_max_m", "angle_max_deg"))
    low = _number(doc.get("distance_min_m", GOOD_DISTANCE_MIN_M), "good_pose.distance_min_m", minimum=0.0)
    high = _number(doc.get("distance_max_m", GOOD_DISTANCE_MAX_M), "good_pose.distance_max_m", positive=True)
    if high <= low:
        raise ScenarioError("good_pose.distance_max_m", f"must be above distance_min_m ({low:g} m)")
    angle = _number(doc.get("angle_max_deg", GOOD_ANGLE_MAX_DEG), "good_pose.angle_max_deg", positive=True)
    if angle > 90.0:
        raise ScenarioError("good_pose.angle_max_deg", f"must be at most 90 degrees, not {angle:g}")
    return GoodPose(low, high, angle)


def _rules(doc: Mapping[str, Any]) -> Rules:
    built: dict[str, list[Any]] = {"requirements": [], "ending_conditions": []}
    for name, kind in (("requirements", Requirement), ("ending_conditions", EndingCondition)):
        for index, item in enumerate(_list(doc.get(name, []), name)):
            try:
                built[name].append(kind.from_dict(item))
            except RuleError as error:
                path = f"{name}[{index}]" + (f".{error.field}" if error.field else "")
                raise ScenarioError(path, error.message) from None
    return Rules(tuple(built["requirements"]), tuple(built["ending_conditions"]))


def validate_scenario(doc: Any) -> Scenario:
    """Check a scenario document and build the :class:`Scenario`.

    doc : the parsed JSON (a dict). Raises :class:`ScenarioError` naming the first bad field.
    Region names and the environment's existence are checked when a session is built, where
    the environment is at hand.
    """
    if not isinstance(doc, Mapping):
        raise ScenarioError("", f"a scenario must be a JSON object, not {type(doc).__name__}")
    doc = _object(doc, "", _FIELDS)
    schema = doc.get("schema", SCHEMA_VERSION)
    if schema != SCHEMA_VERSION:
        raise ScenarioError("schema", f"this simulator reads schema {SCHEMA_VERSION}, not {json.dumps(schema)}")
    if "environment" not in doc:
        raise ScenarioError("environment", "is missing; name a built-in environment or give a content hash")
    environment = _string(doc["environment"], "environment", allow_empty=False)
    if not (_HASH.match(environment) or _NAME.match(environment)):
        raise ScenarioError(
            "environment",
            f"{json.dumps(environment)} is neither a built-in name (lower case) nor a 64-hex content hash",
        )
    if not _HASH.match(environment):
        from simulator.environment import builtin

        if environment not in builtin.names():
            raise ScenarioError("environment", f"no built-in environment {json.dumps(environment)} "
                                               f"(built-ins: {', '.join(builtin.names())}); or give a content hash")
    robot = _string(doc.get("robot", "potenza"), "robot", allow_empty=False)
    if not _NAME.match(robot):
        raise ScenarioError("robot", f"{json.dumps(robot)} is not a robot model name")
    assessed = doc.get("assessed_region")
    if assessed is not None:
        assessed = _string(assessed, "assessed_region", allow_empty=False)
    time_limit = doc.get("time_limit_s")
    if time_limit is not None:
        time_limit = _number(time_limit, "time_limit_s", positive=True)
    step_hz = doc.get("step_hz", 60)
    if isinstance(step_hz, bool) or not isinstance(step_hz, int) or not 10 <= step_hz <= 1000:
        raise ScenarioError("step_hz", f"must be a whole number of steps per second, 10 to 1000, not {json.dumps(step_hz)}")
    return Scenario(
        environment=environment,
        name=_string(doc.get("name", ""), "name"),
        description=_string(doc.get("description", ""), "description"),
        robot=robot,
        concrete=_concrete(doc.get("concrete", {})),
        target_thickness_mm=_number(doc.get("target_thickness_mm", 50.0), "target_thickness_mm", positive=True),
        assessed_region=assessed,
        time_limit_s=time_limit,
        step_hz=step_hz,
        targets=_targets(doc.get("targets", [])),
        good_pose=_good_pose(doc.get("good_pose", {})),
        rules=_rules(doc),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario JSON file; a bare name loads ``simulator/scenarios/NAME.json``.

    Raises :class:`ScenarioError` for a missing file, bad JSON (with line and column) or a bad field.
    """
    path = Path(path)
    if not path.suffix and not path.is_file():
        path = SCENARIO_DIR / f"{path.name}.json"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ScenarioError("", f"cannot read scenario {path}: {error.strerror}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as error:
        raise ScenarioError("", f"{path} is not valid JSON: {error.msg} at line {error.lineno}, "
                                f"column {error.colno}") from None
    return validate_scenario(doc)


def builtin_scenarios() -> tuple[str, ...]:
    """Names of the example scenarios shipped in ``simulator/scenarios/``."""
    return tuple(sorted(p.stem for p in SCENARIO_DIR.glob("*.json")))
