"""The session: robot, controls, concrete and rules advanced together in fixed steps.

:class:`Session` is the one core interface of a spraying attempt, as ``Env.step`` is in
Gymnasium: ``step(controls) -> StepResult`` advances the simulation by ``dt`` (1/60 s by
default, whatever the frame rate), and the HUD, the recorder, the LMS stream and the grader
observe it without reaching inside. A session is a pure function of (scenario, seed, controls):
nothing reads a clock or a global random state, so a session log (:mod:`simulator.sessionlog`)
replays to bit-identical statistics. Each step drives the robot, pumps concrete through the
concrete engine, accumulates the technique metrics of :mod:`simulator.metrics`, pops targets
the nozzle tip touches and evaluates the rules of :mod:`simulator.rules`; what happened comes
back as events. The statistics snapshot is available at any time, overall and per region.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from simulator import __version__, metrics
from simulator.build import build_id
from simulator.checkpoint import CheckpointError, StateReader, StateWriter
from simulator.concrete.stats import FIELD_NAMES, ArrivalCorrelation, RegionGauge
from simulator.concrete.washing import WashingTracker
from simulator.controls.state import (
    AXES,
    BUTTONS,
    LAYOUT_VERSION,
    ControlState,
    button_bit,
    held_buttons,
)
from simulator.i18n import N_
from simulator.procedures import ProcedureMonitor
from simulator.rules import OPS, Evaluation, RequirementResult, RequirementState
from simulator.scenario import Scenario, ScenarioError, validate_scenario
from simulator.sessionlog import LogWriter

# The thickness field is summarised for live rule evaluation every this many seconds of
# simulated time (a design choice: the HUD panel refreshes at 2 Hz; the counters, which end
# most attempts, are evaluated every step). Final statistics are always computed fresh.
FIELD_REFRESH_S = 0.5
# A logged session writes its state into the log every this many seconds of simulated time,
# so that a verifier can replay the stretches between them side by side (simulator.replay): a
# trade between the log's size (a checkpoint holds the concrete on every vertex reached, as
# much as minutes of controls) and how many cores can share a replay (four stretches in ten
# minutes); a station writes one between two steps (bench/RESULTS.md has what it costs).
CHECKPOINT_EVERY_S = 150.0
# A live view (the station's stream to the LMS) sees the field summary over the assessed region
# at most this stale, in simulated seconds: a summary costs tens of milliseconds on a 1-2 M
# vertex tunnel, which at 10 live frames a second would take most of a station's time.
LIVE_FIELD_REFRESH_S = 1.0

# Metrics summarised from the thickness field, the costly part of a snapshot.
_FIELD_METRICS = frozenset(m.name for m in metrics.METRICS if m.per_region) | {metrics.BOTTOM_UP_SCORE.name}

# Spray settings the operator changes with the remote's buttons: (button, setting, step).
# Steps follow the usual detents of a Meyco-class remote: 1 m³/h of pump output, 0.5 % of
# accelerator, 0.5 bar of air (Normet Spraymec / Meyco Potenza operator manuals).
_NOTHING: frozenset[str] = frozenset()
_SETTING_BUTTONS = (
    ("pump_up", "pump_m3h", +1.0), ("pump_down", "pump_m3h", -1.0),
    ("accelerator_up", "accelerator_pct", +0.5), ("accelerator_down", "accelerator_pct", -0.5),
    ("air_up", "air_pressure_bar", +0.5), ("air_down", "air_pressure_bar", -0.5),
)

# the held buttons the session acts on every step, as bits of ControlState.button_bits
_SPRAY_BIT = button_bit("spray")
_WATER_BIT = button_bit("water")

# In English, as the session log and the LMS keep it; the results screen translates it.
OPERATOR_ENDED = N_("ended by the operator")


class SessionError(ValueError):
    """A session that cannot be built or continued (unknown environment, ended session, ...)."""


# --- events ---------------------------------------------------------------------------------

COLLISION = "collision"
NEAR_ROCK = "near_rock"
FALLOUT = "fallout"
SEQUENCE_ERROR = "sequence_error"
TARGET_POPPED = "target_popped"
SETTING_CHANGED = "setting_changed"
DEVICE_LOST = "device_lost"
REQUIREMENT_MET = "requirement_met"
REQUIREMENT_FAILED = "requirement_failed"
ENDED = "ended"


@dataclass(frozen=True)
class Event:
    """Something a student should hear about: ``kind`` (one of the names above), when, what."""

    kind: str
    time_s: float
    message: str
    data: dict[str, Any] = field(default_factory=dict)


class StepResult(NamedTuple):
    """What one step did (a named tuple: made on every step, where a frozen dataclass costs
    microseconds).

    step, time_s : steps taken and simulated time after this step, seconds
    events       : what happened during the step, in order
    ended        : the session is over (see ``evaluation.terminated`` / ``truncated``)
    evaluation   : the rules on the statistics after this step
    split        : the concrete engine's volumes for this step (StepSplit)
    robot        : the robot's report for this step (RobotStep)
    nozzle       : (3,) float64 nozzle position, metres;  jet_dir : (3,) unit jet direction
    """

    step: int
    time_s: float
    events: tuple[Event, ...]
    ended: bool
    evaluation: Evaluation
    split: Any
    robot: Any
    nozzle: np.ndarray
    jet_dir: np.ndarray


# --- the session ----------------------------------------------------------------------------


def _build_environment(scenario: Scenario, environment: Any) -> Any:
    """The scenario's environment, fresh (no concrete): the one given, or the one it names
    (from the station's store by content hash, or the built-in)."""
    if environment is not None:
        if scenario.environment_is_hash and environment.content_hash != scenario.environment:
            raise ScenarioError("environment", f"the scenario names environment {scenario.environment}, "
                                               f"the one given is {environment.content_hash}")
        env = environment.copy()
        env.reset_concrete()
        return env
    from simulator.environment.builtin import BuiltinError
    from simulator.environment.mesh import MeshError
    from simulator.environment.resolve import EnvironmentNotFound, resolve

    try:
        return resolve(scenario.environment)
    except (EnvironmentNotFound, BuiltinError) as error:
        raise ScenarioError("environment", str(error)) from None
    except MeshError as error:
        if not scenario.environment_is_hash:
            raise
        raise ScenarioError("environment", f"the stored file is unusable: {error}") from None


def _model_from_doc(cls: type, doc: dict[str, Any] | None) -> Any:
    """Rebuild a parameter dataclass from its logged dict (JSON lists back to tuples)."""
    if doc is None:
        return cls()
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(doc) - names)
    if unknown:
        raise SessionError(f"the log's {cls.__name__} has parameters this simulator does not know: "
                           f"{', '.join(unknown)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc.items()})


class Session:
    """One spraying attempt, advanced by :meth:`step`; see the module docstring.

    scenario       : the validated :class:`~simulator.scenario.Scenario`
    seed           : seeds the concrete engine's ray sampling (the only randomness)
    environment    : the Environment for a scenario that names a content hash (copied; its
                     concrete is removed); None builds the built-in environment by name
    model          : the concrete model's parameters (AdhesionModel; None: the defaults)
    spray_settings : the starting SpraySettings (None: the model defaults with the
                     scenario's concrete settings applied)
    rays           : rays per step of the spray cone (None: the engine's default)
    log_path       : record the session to this log file (see :mod:`simulator.sessionlog`)
    checkpoint_every_s : with a log, write the session's state into it this often (simulated
                     seconds; None: never), see :data:`CHECKPOINT_EVERY_S`
    threads        : the concrete engine's threads (results are bit-identical for any
                     count, so it is not logged): 1 on a station, where the renderer shares
                     the cores; headless replays and runs use the machine's cores

    Attributes: ``env``, ``robot``, ``engine``, ``dt`` (s), ``steps``, ``time_s``,
    ``settings`` (current SpraySettings), ``evaluation`` (latest), ``ended``.
    """

    def __init__(
        self,
        scenario: Scenario,
        seed: int = 0,
        *,
        environment: Any = None,
        model: Any = None,
        spray_settings: Any = None,
        rays: int | None = None,
        log_path: str | Path | None = None,
        log_fsync: bool = False,
        checkpoint_every_s: float | None = CHECKPOINT_EVERY_S,
        threads: int = 1,
    ) -> None:
        from simulator.concrete.engine import ConcreteEngine
        from simulator.concrete.model import AdhesionModel, SpraySettings
        from simulator.robot.robot import Robot
        from simulator.robot.spec import RobotSpecError, UnknownRobotError

        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SessionError(f"the seed must be a whole number >= 0, not {seed!r}")
        self.scenario = scenario
        self.seed = seed
        self.dt = scenario.dt
        self.env = _build_environment(scenario, environment)
        self.assessed = self._mask(scenario.assessed_region, "assessed_region")
        if not self.assessed.any():
            raise ScenarioError("assessed_region", f"{scenario.assessed_region!r} selects no part of "
                                                   f"environment {scenario.environment!r}")
        self.rules = scenario.session_rules()
        self._rule_regions: dict[str, np.ndarray] = {}
        for kind, items in (("requirements", scenario.rules.requirements),
                            ("ending_conditions", scenario.rules.ending_conditions)):
            for index, rule in enumerate(items):
                if rule.region is not None and rule.region not in self._rule_regions:
                    mask = self._mask(rule.region, f"{kind}[{index}].region")
                    if not mask.any():
                        raise ScenarioError(f"{kind}[{index}].region", f"{rule.region!r} selects no part "
                                                                       f"of environment {scenario.environment!r}")
                    self._rule_regions[rule.region] = mask

        self.model = model if model is not None else AdhesionModel()
        if spray_settings is None:
            try:
                spray_settings = SpraySettings(**scenario.concrete.overrides())
            except (TypeError, ValueError) as error:
                raise ScenarioError("concrete", str(error)) from None
        self.settings = spray_settings
        try:
            self.robot = Robot(scenario.robot, self.env)
        except (UnknownRobotError, RobotSpecError) as error:
            raise ScenarioError("robot", str(error.args[0] if error.args else error)) from None
        engine_args = {} if rays is None else {"rays": rays}
        try:
            self.engine = ConcreteEngine(self.env, self.model, seed=seed, threads=threads, **engine_args)
        except ValueError as error:
            raise SessionError(str(error)) from None
        self.rays = self.engine.rays
        self.procedure = ProcedureMonitor()
        self.washing = WashingTracker(self.env, self.engine.cast)

        self.steps = 0
        self.time_s = 0.0
        self.ended = False
        self._stopped: str | None = None
        self._held: frozenset[str] = frozenset()
        self._held_bits = 0
        self._lost = False
        self._colliding = False
        self._near = False
        self._good_time = 0.0
        self._path_length = 0.0
        self._collisions = 0
        self._fallout_events = 0
        self._targets = np.array([t.position for t in scenario.targets], dtype=np.float64).reshape(-1, 3)
        self._target_radius = np.array([t.radius_m for t in scenario.targets], dtype=np.float64)
        self._popped = np.zeros(len(scenario.targets), dtype=bool)
        self._popped_count = 0
        self._has_targets = bool(len(scenario.targets))
        self._target_m = scenario.target_thickness_m
        nozzle, _ = self.robot.nozzle_pose()
        self._nozzle: list[float] = np.asarray(nozzle, dtype=np.float64).tolist()
        self._path: list[tuple[float, float, float, bool]] = [(*self._nozzle, False)]
        # for bottom_up_score, by the assessed vertices' places in vertex order: each one's
        # height as its place among their distinct heights, against the step it first reached
        # the target
        self._assessed_index = assessed_index = np.flatnonzero(self.assessed)
        heights, height_group = np.unique(self.env.rest_vertices[assessed_index, 2], return_inverse=True)
        self._reach = ArrivalCorrelation(height_group, len(heights))
        self._seen_version = self.env.seg_version.copy()
        # per segment, the places of its assessed vertices that have not reached the target yet
        bounds = np.searchsorted(assessed_index, self.env.seg_vertex_ptr).tolist()
        self._waiting = [np.arange(lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
        self._refresh_steps = max(1, round(FIELD_REFRESH_S / self.dt))
        # what the rules read of the field: per region (None: the assessed one), the metrics
        self._gauges: dict[str | None, RegionGauge] = {}
        self._field_names: dict[str | None, set[str]] = {}
        self._reads_bottom_up = False
        for key in self.rules.keys():
            metric, region = metrics.split_qualified(key)
            if metric.name == metrics.BOTTOM_UP_SCORE.name:
                self._reads_bottom_up = True
            elif metric.name in _FIELD_METRICS and not (region is None and metric.name == metrics.ADHERED_M3.name):
                self._field_names.setdefault(region, set()).add(metric.name)
        self._field_cache: dict[str, float] = {}
        self._live_field: dict[str, float] | None = None
        self._live_field_key: tuple[int, int] | None = None
        self._live_field_time = -math.inf
        self._field_state: tuple[int, int] | None = None  # the field's state at the last summary
        self._checks = [(rule.key, OPS[rule.op], rule.value)
                        for rule in self.rules.requirements + self.rules.ending_conditions]
        counters = self._counter_values()
        self._counter_getters = counters
        self._rule_counters = [(key, counters[key]) for key in self.rules.keys() if key in counters]
        self._split_checks()
        self._refresh_field()
        self.evaluation = self.rules.evaluate(self._rule_stats())
        self._last_signature = (self._counter_signature(), self._field_signature)

        self.log: LogWriter | None = None
        if checkpoint_every_s is not None and not (math.isfinite(checkpoint_every_s) and checkpoint_every_s > 0):
            raise SessionError(f"checkpoint_every_s must be a positive number of seconds, not {checkpoint_every_s!r}")
        self._checkpoint_steps = 0 if checkpoint_every_s is None else max(1, round(checkpoint_every_s / self.dt))
        if log_path is not None:
            self.log = LogWriter(log_path, self.log_header(), fsync=log_fsync)

    # --- construction from a log ------------------------------------------------------------

    def log_header(self) -> dict[str, Any]:
        """Everything besides the controls that the session depends on, for its log."""
        import numba

        return {
            "scenario": self.scenario.to_dict(),
            "seed": self.seed,
            "dt": self.dt,
            "rays": self.rays,
            "environment_hash": self.env.content_hash,
            "model": asdict(self.model),
            "spray_settings": asdict(self.settings),
            "controls": {"layout": LAYOUT_VERSION, "axes": list(AXES), "buttons": list(BUTTONS)},
            "software": {"simulator": __version__, "build": build_id(), "python": platform.python_version(),
                         "numpy": np.__version__, "numba": numba.__version__},
        }

    @classmethod
    def from_log_header(cls, header: dict[str, Any], *, environment: Any = None, threads: int = 1) -> Session:
        """A fresh session set up exactly as the logged one was (for replays; ``threads`` as
        for the constructor)."""
        from simulator.concrete.model import AdhesionModel, SpraySettings

        controls = header.get("controls", {})
        if controls.get("axes") != list(AXES) or controls.get("buttons") != list(BUTTONS):
            raise SessionError("the log was recorded with a different control layout "
                               f"(layout {controls.get('layout')!r}, this simulator has {LAYOUT_VERSION})")
        try:
            scenario = validate_scenario(header["scenario"])
            seed = header["seed"]
        except KeyError as error:
            raise SessionError(f"the log header has no {error.args[0]!r}") from None
        session = cls(
            scenario, seed, environment=environment,
            model=_model_from_doc(AdhesionModel, header.get("model")),
            spray_settings=_model_from_doc(SpraySettings, header.get("spray_settings")),
            rays=header.get("rays"), threads=threads,
        )
        if abs(session.dt - header.get("dt", session.dt)) > 1e-15:
            raise SessionError(f"the log was recorded at dt {header.get('dt')!r} s, the scenario gives {session.dt!r}")
        logged_hash = header.get("environment_hash")
        if logged_hash is not None and logged_hash != session.env.content_hash:
            raise SessionError(f"the log was recorded on environment {logged_hash}; "
                               f"{scenario.environment!r} is now {session.env.content_hash}")
        return session

    # --- checkpoints ------------------------------------------------------------------------

    def checkpoint(self) -> bytes:
        """The session's state now, for :meth:`from_checkpoint` (see :mod:`simulator.checkpoint`).
        Reads only: the session goes on exactly as it would have."""
        out = StateWriter()
        out.value("session.steps", self.steps)
        out.value("session.time_s", self.time_s)
        out.value("session.ended", self.ended)
        out.value("session.stopped", self._stopped)
        out.value("session.held_bits", self._held_bits)
        out.value("session.flags", {"lost": self._lost, "colliding": self._colliding, "near": self._near})
        out.value("session.good_time_s", self._good_time)
        out.value("session.path_length_m", self._path_length)
        out.value("session.counts", {"collisions": self._collisions, "fallout_events": self._fallout_events,
                                     "popped": self._popped_count})
        out.value("session.popped", self._popped.tolist())
        out.value("session.nozzle", list(self._nozzle))
        out.value("session.settings", asdict(self.settings))
        out.value("session.field_cache", dict(self._field_cache))
        counter_part, field_part = self._last_signature
        out.value("session.last_signature", [[list(pair) for pair in counter_part],
                                             [None if pair is None else list(pair) for pair in field_part]])
        evaluation = self.evaluation
        reached = self.rules.ending_conditions
        out.value("session.evaluation", {
            "states": [result.state.value for result in evaluation.requirements],
            "values": [result.value for result in evaluation.requirements],
            "reached": [next(i for i, c in enumerate(reached) if c is condition) for condition in evaluation.reached],
            "terminated": evaluation.terminated, "truncated": evaluation.truncated, "reason": evaluation.reason,
            "score": evaluation.score, "passed": evaluation.passed,
        })
        out.sparse("session.arrived_at", self._reach.arrived_at, rest=-1)
        out.sparse("env.thickness", self.env.thickness)
        self.robot.save_state(out)
        self.engine.save_state(out)
        self.procedure.save_state(out)
        self.washing.save_state(out)
        return out.encode()

    @classmethod
    def from_checkpoint(cls, header: dict[str, Any], data: bytes, *, environment: Any = None,
                        threads: int = 1) -> Session:
        """The session of the log whose ``header`` this is, as it was when it wrote the
        checkpoint ``data``: its next :meth:`step` gives what the session's did, bit for bit.
        The path (:attr:`path`) starts at the checkpoint. A checkpoint that does not fit the
        header raises :class:`~simulator.checkpoint.CheckpointError` (naming the field)."""
        session = cls.from_log_header(header, environment=environment, threads=threads)
        session._load_state(StateReader(data))
        return session

    def _load_state(self, state: StateReader) -> None:
        """Take a checkpoint's state (on a session just set up: a field that fails its check
        raises, and the session is not handed out)."""
        from simulator.concrete.model import SpraySettings

        steps = state.whole("session.steps")
        time_s = state.number("session.time_s", low=0.0)
        if time_s != steps * self.dt:
            raise CheckpointError("session.time_s", f"{time_s!r} is not {steps} steps of {self.dt!r} s")
        ended = state.flag("session.ended")
        stopped = state.text("session.stopped", optional=True)
        held_bits = state.whole("session.held_bits", high=(1 << len(BUTTONS)) - 1)
        flags = state.raw("session.flags")
        if not (isinstance(flags, dict) and set(flags) == {"lost", "colliding", "near"}
                and all(isinstance(v, bool) for v in flags.values())):
            raise CheckpointError("session.flags", f"expected lost, colliding and near: {flags!r}")
        good_time = state.number("session.good_time_s", low=0.0, high=time_s)
        path_length = state.number("session.path_length_m", low=0.0)
        counts = state.raw("session.counts")
        if not (isinstance(counts, dict) and set(counts) == {"collisions", "fallout_events", "popped"}
                and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in counts.values())):
            raise CheckpointError("session.counts", f"expected three counts: {counts!r}")
        popped = state.raw("session.popped")
        if not (isinstance(popped, list) and len(popped) == len(self._popped)
                and all(isinstance(v, bool) for v in popped) and sum(popped) == counts["popped"]):
            raise CheckpointError("session.popped", f"expected {len(self._popped)} flags, as many set as popped")
        nozzle = state.numbers("session.nozzle", 3)
        try:
            settings = SpraySettings(**state.raw("session.settings"))
        except (TypeError, ValueError) as error:
            raise CheckpointError("session.settings", str(error)) from None
        cache = state.raw("session.field_cache")
        summarised = {metrics.qualified(name, region) for region, names in self._field_names.items() for name in names}
        if self._reads_bottom_up:
            summarised.add(metrics.BOTTOM_UP_SCORE.name)
        if not (isinstance(cache, dict) and set(cache) <= summarised and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in cache.values())):
            raise CheckpointError("session.field_cache", f"expected numbers for some of {sorted(summarised)}")
        arrived_at = state.sparse("session.arrived_at", np.int64, len(self._reach.arrived_at), rest=-1, low=0,
                                  high=steps)
        thickness = state.sparse("env.thickness", np.float64, self.env.n_vertices, low=0.0)
        evaluation = self._saved_evaluation(state)

        self.env.set_thickness(thickness)
        self.robot.load_state(state)
        self.engine.load_state(state)
        self.procedure.load_state(state)
        self.washing.load_state(state)
        self.steps, self.time_s, self.ended, self._stopped = steps, time_s, ended, stopped
        self._held_bits = held_bits
        self._held = held_buttons(held_bits)
        self._lost, self._colliding, self._near = flags["lost"], flags["colliding"], flags["near"]
        self._good_time, self._path_length = good_time, path_length
        self._collisions, self._fallout_events = counts["collisions"], counts["fallout_events"]
        self._popped[:] = popped
        self._popped_count = counts["popped"]
        self._nozzle = nozzle
        self._path = [(*nozzle, False)]
        self.settings = settings
        self._reach.restore(arrived_at)
        places = np.flatnonzero(arrived_at < 0)
        bounds = np.searchsorted(self._assessed_index, self.env.seg_vertex_ptr)
        self._waiting = [places[np.searchsorted(places, lo):np.searchsorted(places, hi)]
                         for lo, hi in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True)]
        # every segment is looked at again for arrivals at the next summary, which finds those
        # and only those the session would have found (a segment that did not change holds no
        # new one), and the summary is made afresh: the same figures from the same field
        self._seen_version[:] = self.env.seg_version - 1
        self._field_state = None
        self._field_cache = {key: float(value) for key, value in cache.items()}
        self._split_checks()
        self._last_signature = self._saved_signature(state)
        self.evaluation = evaluation

    def _saved_signature(self, state: StateReader) -> tuple[list[tuple[bool, bool]], tuple]:
        saved = state.raw("session.last_signature")

        def pairs(items: Any, count: int, optional: bool) -> bool:
            return isinstance(items, list) and len(items) == count and all(
                (item is None and optional) or (isinstance(item, list) and len(item) == 2
                                                and all(isinstance(v, bool) for v in item)) for item in items)

        if not (isinstance(saved, list) and len(saved) == 2 and pairs(saved[0], len(self._counter_checks), False)
                and pairs(saved[1], len(self._field_signature), True)):
            raise CheckpointError("session.last_signature", "does not fit the rules' checks")
        return ([tuple(pair) for pair in saved[0]], tuple(None if pair is None else tuple(pair) for pair in saved[1]))

    def _saved_evaluation(self, state: StateReader) -> Evaluation:
        saved = state.raw("session.evaluation")
        requirements, conditions = self.rules.requirements, self.rules.ending_conditions
        try:
            if set(saved) != {"states", "values", "reached", "terminated", "truncated", "reason", "score", "passed"}:
                raise ValueError("fields")
            states, values, reached = saved["states"], saved["values"], saved["reached"]
            if len(states) != len(requirements) or len(values) != len(requirements):
                raise ValueError("one state and value per requirement")
            if not all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values):
                raise ValueError("values")
            if not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(conditions) for i in reached):
                raise ValueError("reached")
            flags = (saved["terminated"], saved["truncated"], saved["passed"])
            score = saved["score"]
            if not all(isinstance(v, bool) for v in flags) or not isinstance(saved["reason"], str) \
                    or isinstance(score, bool) or not isinstance(score, (int, float)) or not 0 <= score <= 100:
                raise ValueError("flags, reason or score")
            results = tuple(RequirementResult(rule, RequirementState(state_), None if value is None else float(value))
                            for rule, state_, value in zip(requirements, states, values, strict=True))
        except (TypeError, ValueError, AttributeError) as error:
            raise CheckpointError("session.evaluation", f"does not fit the rules ({error})") from None
        return Evaluation(results, tuple(conditions[i] for i in reached), flags[0], flags[1], saved["reason"],
                          float(score), flags[2])

    # --- stepping ---------------------------------------------------------------------------

    def step(self, controls: ControlState) -> StepResult:
        """Advance the session by ``dt`` under ``controls``; see :class:`StepResult`."""
        if self.ended:
            raise SessionError("the session has ended; start a new one")
        if self.log is not None:
            self.log.append(controls)
        events: list[Event] = []
        time_s = (self.steps + 1) * self.dt
        bits = controls.button_bits
        if bits != self._held_bits:
            held = controls.buttons
            pressed = held - self._held
            self._held, self._held_bits = held, bits
        else:
            pressed = _NOTHING

        lost = controls.device_lost
        if lost and not self._lost:
            events.append(Event(DEVICE_LOST, time_s, "the control device was lost: spray stopped"))
        self._lost = lost
        if pressed:
            for button, name, step in _SETTING_BUTTONS:
                if button in pressed:
                    events.extend(self._adjust(name, step, time_s))

        dt = self.dt
        robot_step = self.robot.step(controls, dt)
        collision = robot_step.collision
        if collision and not self._colliding:
            self._collisions += 1
            events.append(Event(COLLISION, time_s, "the boom hit the rock",
                                {"min_clearance_m": robot_step.min_clearance_m}))
        self._colliding = collision
        near = robot_step.near_rock
        if near and not self._near and not collision:
            events.append(Event(NEAR_ROCK, time_s, "the boom is close to the rock",
                                {"min_clearance_m": robot_step.min_clearance_m}))
        self._near = near

        nozzle, jet_dir = self.robot.nozzle_pose()  # fresh (3,) float64 arrays
        point = nozzle.tolist()
        self._path_length += math.dist(point, self._nozzle)
        self._nozzle = point

        settings = self.settings
        split = self.engine.step(nozzle, jet_dir, settings, dt, bits & _SPRAY_BIT != 0, self._target_m,
                                 self.assessed)
        sprayed = split.sprayed_m3 > 0
        if sprayed:
            distance, angle = split.mean_distance_m, split.mean_angle_deg
            pose = self.scenario.good_pose
            # nan (the jet hit nothing) compares false: spraying into the void is not good technique
            if pose.distance_min_m <= distance <= pose.distance_max_m and angle <= pose.angle_max_deg:
                self._good_time += dt
        self._path.append((*point, sprayed))
        self.washing.step(nozzle, jet_dir, bits & _WATER_BIT != 0)
        for error in self.procedure.step(time_s=time_s, dt=dt, air_pressure_bar=settings.air_pressure_bar,
                                         accelerator_pct=settings.accelerator_pct, pump_m3h=settings.pump_m3h,
                                         concrete=sprayed):
            events.append(Event(SEQUENCE_ERROR, time_s, error.message))
        for fallout in split.fallout_events:
            self._fallout_events += 1
            events.append(Event(FALLOUT, time_s, "a patch of concrete sagged and fell off",
                                {"event": fallout}))
        if self._has_targets:
            inside = np.linalg.norm(self._targets - nozzle, axis=1) <= self._target_radius
            for index in np.flatnonzero(inside & ~self._popped):
                self._popped[index] = True
                self._popped_count += 1
                events.append(Event(TARGET_POPPED, time_s, f"target {index + 1} popped",
                                    {"target": int(index)}))

        self.steps = steps = self.steps + 1
        self.time_s = time_s
        if steps % self._refresh_steps == 0:
            self._refresh_field()
        judged = self._judge(OPERATOR_ENDED if "end" in pressed else None)
        if judged:
            events.extend(judged)
        if self.log is not None and self._checkpoint_steps and steps % self._checkpoint_steps == 0:
            self.log.checkpoint(self.checkpoint())
        return StepResult(steps, time_s, tuple(events), self.ended, self.evaluation,
                          split, robot_step, nozzle, jet_dir)

    def stop(self, reason: str = OPERATOR_ENDED) -> Evaluation:
        """End the session from outside (the instructor, the station closing); the final evaluation."""
        if not self.ended:
            self._stopped = reason
            self._judge(reason)
        return self.evaluation

    def close(self) -> None:
        """Finish the session's log (its END record carries the final statistics)."""
        if self.log is not None:
            self.log.close(stopped=self._stopped, stats=self.snapshot())
            self.log = None

    def __enter__(self) -> Session:
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is None:
            self.close()
        elif self.log is not None:
            self.log.abandon()
            self.log = None

    def _adjust(self, name: str, step: float, time_s: float) -> list[Event]:
        low, high = self.robot.spec.setting_range(name)
        old = getattr(self.settings, name)
        new = min(high, max(low, old + step))
        if new == old:
            return []
        self.settings = replace(self.settings, **{name: new})
        return [Event(SETTING_CHANGED, time_s, f"{name} {old:g} -> {new:g}",
                      {"setting": name, "old": old, "new": new})]

    def _split_checks(self) -> None:
        """Sort the rules' checks by what they read, after the field summary changed: a running
        total (``_counter_checks``, read afresh every step) or the field summary, whose part of
        the signature (``_field_signature``) only changes with it. A key the summary holds is
        read from it, as in :meth:`_rule_stats`."""
        getters, cache = self._counter_getters, self._field_cache
        self._counter_checks = [(getters[key], holds, threshold) for key, holds, threshold in self._checks
                                if key in getters and key not in cache]
        self._field_signature = tuple(
            None if (value := cache.get(key)) is None else (holds(value, threshold), value > threshold)
            for key, holds, threshold in self._checks if key not in getters or key in cache)

    def _counter_signature(self) -> list[tuple[bool, bool]]:
        """For each running-total check, whether it holds and whether its value is above the
        threshold. With ``_field_signature`` it decides every rule's state, so the full
        evaluation is redone only when one of the two changes."""
        return [(holds(value := get(), threshold), value > threshold) for get, holds, threshold in self._counter_checks]

    def _judge(self, stopped: str | None) -> list[Event]:
        """Evaluate the rules; on the step that ends the session, judge fresh statistics.

        The full :class:`Evaluation` (with its current values and score) is rebuilt when a
        rule changes state, when the session ends and every FIELD_REFRESH_S; in between only
        the states are checked, so nothing that changes a state is ever missed or late.
        """
        signature = (self._counter_signature(), self._field_signature)
        if stopped is None and signature == self._last_signature and self.steps % self._refresh_steps:
            return []
        before = self.evaluation
        stats = self._rule_stats()
        self._last_signature = signature
        evaluation = self.rules.evaluate(stats, stopped=stopped)
        if evaluation.ended:
            self._refresh_field()
            evaluation = self.rules.evaluate(self._rule_stats(), stopped=stopped)
        self.evaluation = evaluation
        events = []
        for old, new in zip(before.requirements, evaluation.requirements, strict=True):
            if new.state is not old.state and new.state is not RequirementState.NOT_YET:
                kind = REQUIREMENT_MET if new.state is RequirementState.MET else REQUIREMENT_FAILED
                events.append(Event(kind, self.time_s, f"{new.requirement.describe()}: {new.state.value}",
                                    {"key": new.requirement.key, "value": new.value}))
        if evaluation.ended:
            self.ended = True
            events.append(Event(ENDED, self.time_s, evaluation.reason,
                                {"terminated": evaluation.terminated, "truncated": evaluation.truncated,
                                 "score": evaluation.score, "passed": evaluation.passed}))
            self.close()
        return events

    # --- statistics -------------------------------------------------------------------------

    def _mask(self, selector: str | None, field_path: str) -> np.ndarray:
        from simulator.environment.selectors import SelectorError

        try:
            return self.env.region_mask(selector)
        except SelectorError as error:
            raise ScenarioError(field_path, str(error)) from None

    def _counters(self) -> dict[str, float]:
        """The running totals: cheap, exact at every step."""
        return {name: value() for name, value in self._counter_values().items()}

    def _counter_values(self) -> dict[str, Any]:
        """Each running total's name and a function giving its value now."""
        totals = self.engine.running_totals  # the engine keeps it current (a session never resets it)

        def ratio(part: float, whole: float) -> float:
            return min(1.0, part / whole) if whole > 0 else 0.0

        def finite(value: float) -> float:
            return value if math.isfinite(value) else 0.0

        procedure = self.procedure
        values = {
            metrics.TIME_S.name: lambda: self.time_s,
            metrics.SPRAY_TIME_S.name: lambda: totals.spray_time_s,
            metrics.SPRAYED_M3.name: lambda: totals.sprayed_m3,
            metrics.ADHERED_M3.name: lambda: totals.adhered_m3,
            metrics.REBOUND_M3.name: lambda: totals.rebound_m3,
            metrics.OVERSPRAY_M3.name: lambda: totals.overspray_m3,
            metrics.FALLOUT_M3.name: lambda: totals.fallout_m3,
            metrics.ADHESION_RATIO.name: lambda: (totals.adhered_m3 / totals.sprayed_m3
                                                  if totals.sprayed_m3 > 0 else 0.0),
            metrics.WASTE_RATIO.name: lambda: ratio(totals.rebound_m3 + totals.fallout_m3 + totals.overspray_m3,
                                                    totals.sprayed_m3),
            metrics.MEAN_DISTANCE_M.name: lambda: finite(totals.mean_distance_m),
            metrics.MEAN_ANGLE_DEG.name: lambda: finite(totals.mean_angle_deg),
            metrics.GOOD_POSE_RATIO.name: lambda: ratio(self._good_time, totals.spray_time_s),
            metrics.PATH_LENGTH_M.name: lambda: self._path_length,
            metrics.COLLISIONS.name: lambda: float(self._collisions),
            metrics.FALLOUT_EVENTS.name: lambda: float(self._fallout_events),
            metrics.BALLOONS_HIT.name: lambda: float(self._popped_count),
        }
        for name in procedure.stats():
            values[name] = lambda name=name: procedure.stats()[name]
        return values

    def _track_reach(self) -> None:
        """Note when each assessed vertex first reached the target (segments that changed only)."""
        version = self.env.seg_version
        changed = np.flatnonzero(version != self._seen_version)
        if not len(changed):
            return
        self._seen_version[:] = version
        thickness, target, waiting, index = self.env.thickness, self._target_m, self._waiting, self._assessed_index
        newly = []
        for segment in changed.tolist():
            left = waiting[segment]
            if not len(left):
                continue
            reached = thickness[index[left]] >= target
            if reached.any():
                newly.append(left[reached])
                waiting[segment] = left[~reached]
        if newly:
            self._reach.arrive(np.concatenate(newly), self.steps)

    def _bottom_up(self) -> float:
        """Rank correlation of height with the time each assessed vertex reached target, -1..1."""
        return self._reach.value()

    def _gauge(self, region: str | None) -> RegionGauge:
        """The gauge of ``region`` (a region name or selector; None: the assessed region). Those
        of the assessed region, the rules' regions and the environment's named ones are made
        once and kept (the regions are fixed for the session); any other selector's is made
        for the call."""
        gauge = self._gauges.get(region)
        if gauge is None:
            if region is None:
                mask = self.assessed
            else:
                mask = self._rule_regions.get(region)
                mask = self._mask(region, "region") if mask is None else mask
            gauge = RegionGauge(self.env, mask)
            if region is None or region in self._rule_regions or region in self.env.region_names:
                self._gauges[region] = gauge
        return gauge

    def _field(self, region: str | None, names: Iterable[str] | None = None) -> dict[str, float]:
        """The field metrics ``names`` (default: all of them) over ``region`` (None: the
        assessed region, keyed by bare names; there adhered_m3 is the engine's running total)."""
        wanted = set(FIELD_NAMES if names is None else names)
        if region is None:
            wanted.discard(metrics.ADHERED_M3.name)
        values = self._gauge(region).figures(self.scenario.target_thickness_m, wanted, washed=self.washing.washed)
        return {metrics.qualified(name, region): value for name, value in values.items()}

    def _refresh_field(self) -> None:
        """Bring the summary of the field the rules read up to date (every FIELD_REFRESH_S):
        only the metrics they name, over the regions they name."""
        self._track_reach()
        if not self._field_names and not self._reads_bottom_up:
            return
        # the field moves only with the concrete (every change bumps a segment's version) and
        # the water jet: where neither did since the last summary, it still holds
        state = (int(self.env.seg_version.sum()), self.washing.washed_count)
        if state == self._field_state:
            return
        self._field_state = state
        stats: dict[str, float] = {}
        for region, names in self._field_names.items():
            stats.update(self._field(region, names))
        if self._reads_bottom_up:
            stats[metrics.BOTTOM_UP_SCORE.name] = self._bottom_up()
        self._field_cache = stats
        self._split_checks()

    def _rule_stats(self) -> dict[str, float]:
        """What the rules read: the running totals they name and the field summary."""
        stats = {name: value() for name, value in self._rule_counters}
        stats.update(self._field_cache)
        return stats

    def stats(self, region: str | None = None) -> dict[str, float]:
        """A statistics snapshot keyed by :mod:`simulator.metrics` names, computed now.

        region : None for every metric (thickness ones over the assessed region); a region
                 name or selector for the per-region metrics over it, keyed ``metric@region``.
        """
        self._track_reach()
        if region is not None:
            return self._field(region)
        stats = self._counters()
        stats.update(self._field(None))
        stats[metrics.BOTTOM_UP_SCORE.name] = self._bottom_up()
        return stats

    def live_stats(self) -> dict[str, float]:
        """The statistics a live view shows, cheap enough for every frame: the running totals,
        exact now, and the field metrics over the assessed region as they were at most
        :data:`LIVE_FIELD_REFRESH_S` of simulated time ago (summarised again only when the
        concrete or the washing has changed since). Keyed like :meth:`stats`; final statistics
        come from :meth:`stats` or :meth:`snapshot`, never from here."""
        key = (int(self.env.seg_version.sum()), self.washing.washed_count)
        stale = self.time_s - self._live_field_time >= LIVE_FIELD_REFRESH_S
        if self._live_field is None or (key != self._live_field_key and stale):
            self._live_field = self._field(None)
            self._live_field_key = key
            self._live_field_time = self.time_s
        stats = self._counters()
        stats.update(self._live_field)
        return stats

    def snapshot(self) -> dict[str, float]:
        """Every statistic: the overall ones plus the per-region ones of every region of the
        environment and every region the rules name."""
        stats = self.stats()
        for region in dict.fromkeys((*self.env.region_names, *self._rule_regions)):
            if len(self._gauge(region).index):
                stats.update(self._field(region))
        return stats

    @property
    def path(self) -> np.ndarray:
        """(k, 3) float64 nozzle positions, metres: the start and after every step."""
        return np.array([p[:3] for p in self._path], dtype=np.float64)

    @property
    def path_spraying(self) -> np.ndarray:
        """(k,) bool: whether concrete left the nozzle on the step that ended at each path point."""
        return np.array([p[3] for p in self._path], dtype=bool)

    @property
    def targets_popped(self) -> np.ndarray:
        """(t,) bool per scenario target."""
        return self._popped.copy()
