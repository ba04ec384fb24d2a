"""Assignment rules: requirements, ending conditions, and their evaluation on a statistics snapshot.

Pure Python (no Django import): the station evaluates the rules live on every step of a session,
and the LMS evaluates the very same rules on the final statistics when it grades an attempt.
A requirement compares one metric of :mod:`simulator.metrics` (optionally over a region) with a
threshold; its state is *met*, *not yet* or *failed for good*. A "stay below" requirement on a
metric that only ever grows (``collisions <= 0``, ``time_s <= 300``) fails for good the moment it
is broken; a ratio can still change, so it stays *not yet* until the attempt ends. As in
Gymnasium, an attempt that ends because a requirement can no longer be met is *terminated*;
one that ends because an ending condition was reached ("2 m³ used", "600 s") is *truncated*.
The score is the weighted share of requirements met, 0 to 100.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from simulator import metrics

OPS: dict[str, Callable[[float, float], bool]] = {
    ">=": operator.ge,
    ">": operator.gt,
    "<=": operator.le,
    "<": operator.lt,
    "==": operator.eq,
}


class RuleError(ValueError):
    """A requirement or ending condition that cannot be built; ``field`` names the bad field."""

    def __init__(self, field_name: str | None, message: str) -> None:
        super().__init__(f"{field_name}: {message}" if field_name else message)
        self.field = field_name
        self.message = message


class RequirementState(StrEnum):
    """Where a requirement stands."""

    MET = "met"
    NOT_YET = "not_yet"
    FAILED = "failed"


def _check_comparison(metric_name: str, op: str, value: Any, region: str | None) -> metrics.Metric:
    """Validate one ``metric op value`` comparison; raise RuleError naming the bad field."""
    if not isinstance(metric_name, str):
        raise RuleError("metric", f"must be a metric name, not {metric_name!r}")
    try:
        metric = metrics.get(metric_name)
    except KeyError as error:
        raise RuleError("metric", error.args[0]) from None
    if op not in OPS:
        raise RuleError("op", f"{op!r} is not a comparison; use one of {', '.join(OPS)}")
    try:
        metric.check_value(value)
    except ValueError as error:
        raise RuleError("value", str(error)) from None
    if (op == "<" and metric.minimum is not None and value <= metric.minimum) or (
        op == ">" and metric.maximum is not None and value >= metric.maximum
    ):
        raise RuleError("value", f"{metric_name} {op} {value:g} can never hold")
    if region is not None:
        if not isinstance(region, str):
            raise RuleError("region", f"must be a region name or null, not {region!r}")
        try:
            metrics.qualified(metric_name, region)
        except ValueError as error:
            raise RuleError("region", str(error)) from None
    return metric


@dataclass(frozen=True)
class Requirement:
    """``metric op value`` that the attempt must satisfy, e.g. ``adhesion_ratio >= 0.7``.

    metric : a name from :mod:`simulator.metrics`
    op     : one of ``>=``, ``>``, ``<=``, ``<``, ``==``
    value  : the threshold, in the metric's unit (a ratio 0..1, millimetres, m³, ...)
    region : a region name for a per-region metric (``coverage_ratio@crown``); None is the
             scenario's assessed region for thickness metrics and the whole session otherwise
    weight : its share of the score, > 0
    """

    metric: str
    op: str
    value: float
    region: str | None = None
    weight: float = 1.0

    def __post_init__(self) -> None:
        _check_comparison(self.metric, self.op, self.value, self.region)
        weight = self.weight
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not (
            math.isfinite(weight) and weight > 0
        ):
            raise RuleError("weight", f"must be a positive number, not {weight!r}")

    @property
    def key(self) -> str:
        """The statistics key this requirement reads."""
        return metrics.qualified(self.metric, self.region)

    def describe(self) -> str:
        """``"coverage_ratio@crown >= 0.9"``."""
        return f"{self.key} {self.op} {self.value:g}"

    def state(self, value: float | None, *, ended: bool) -> RequirementState:
        """The state given the metric's current ``value`` (None when not yet computed)."""
        if value is not None and OPS[self.op](value, self.value):
            return RequirementState.MET
        if ended:
            return RequirementState.FAILED
        if (
            value is not None
            and metrics.get(self.metric).monotone
            and (self.op in ("<=", "<") or (self.op == "==" and value > self.value))
        ):
            # The value only grows and is already past an upper bound: no later step can help.
            return RequirementState.FAILED
        return RequirementState.NOT_YET

    def to_dict(self) -> dict[str, Any]:
        return {"metric": self.metric, "op": self.op, "value": self.value,
                "region": self.region, "weight": self.weight}

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> Requirement:
        """Build from ``{"metric", "op", "value", "region"?, "weight"?}``; RuleError names the field."""
        _require_keys(doc, ("metric", "op", "value"), ("region", "weight"))
        return cls(doc["metric"], doc["op"], doc["value"], doc.get("region"), doc.get("weight", 1.0))


@dataclass(frozen=True)
class EndingCondition:
    """``metric op value`` that ends the attempt when it holds, e.g. ``sprayed_m3 >= 2``."""

    metric: str
    op: str
    value: float
    region: str | None = None

    def __post_init__(self) -> None:
        _check_comparison(self.metric, self.op, self.value, self.region)

    @property
    def key(self) -> str:
        """The statistics key this condition reads."""
        return metrics.qualified(self.metric, self.region)

    def describe(self) -> str:
        return f"{self.key} {self.op} {self.value:g}"

    def reached(self, value: float | None) -> bool:
        return value is not None and OPS[self.op](value, self.value)

    def to_dict(self) -> dict[str, Any]:
        return {"metric": self.metric, "op": self.op, "value": self.value, "region": self.region}

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> EndingCondition:
        """Build from ``{"metric", "op", "value", "region"?}``; RuleError names the field."""
        _require_keys(doc, ("metric", "op", "value"), ("region",))
        return cls(doc["metric"], doc["op"], doc["value"], doc.get("region"))


def _require_keys(doc: Mapping[str, Any], required: tuple[str, ...], optional: tuple[str, ...]) -> None:
    if not isinstance(doc, Mapping):
        raise RuleError(None, f"must be an object, not {type(doc).__name__}")
    for name in required:
        if name not in doc:
            raise RuleError(name, "is missing")
    for name in doc:
        if name not in required and name not in optional:
            raise RuleError(name, f"unknown field; expected {', '.join(required + optional)}")


@dataclass(frozen=True)
class RequirementResult:
    """One requirement's outcome: its state and the value it was judged on (None if absent)."""

    requirement: Requirement
    state: RequirementState
    value: float | None

    def to_dict(self) -> dict[str, Any]:
        return {**self.requirement.to_dict(), "key": self.requirement.key,
                "state": self.state.value, "current": self.value}


@dataclass(frozen=True)
class Evaluation:
    """The rules judged on one statistics snapshot.

    requirements : one result per requirement, in order
    reached      : the ending conditions that hold
    terminated   : a requirement failed for good (the attempt cannot pass any more)
    truncated    : an ending condition was reached, or the attempt was stopped from outside
    reason       : why it ended, in words; "" while it goes on
    score        : weighted share of requirements met, 0..100
    passed       : every requirement met (only meaningful once ended)
    """

    requirements: tuple[RequirementResult, ...]
    reached: tuple[EndingCondition, ...] = ()
    terminated: bool = False
    truncated: bool = False
    reason: str = ""
    score: float = 0.0
    passed: bool = False

    @property
    def ended(self) -> bool:
        return self.terminated or self.truncated

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (for the HUD, the LMS stream and stats files)."""
        return {
            "requirements": [result.to_dict() for result in self.requirements],
            "reached": [condition.describe() for condition in self.reached],
            "terminated": self.terminated,
            "truncated": self.truncated,
            "ended": self.ended,
            "reason": self.reason,
            "score": self.score,
            "passed": self.passed,
        }


def evaluate(
    stats: Mapping[str, float],
    requirements: Iterable[Requirement],
    ending_conditions: Iterable[EndingCondition] = (),
    *,
    stopped: str | None = None,
) -> Evaluation:
    """Judge ``requirements`` and ``ending_conditions`` on a statistics snapshot.

    stats   : flat snapshot keyed by metric names and qualified per-region keys
    stopped : why the attempt was stopped from outside ("ended by the operator"), or None;
              a stopped attempt is truncated and judged as final
    Once the attempt has ended (terminated, truncated or stopped) every requirement not met is
    failed, so ``passed`` and ``score`` are the final grade.
    """
    requirements = tuple(requirements)
    conditions = tuple(ending_conditions)
    reached = tuple(c for c in conditions if c.reached(stats.get(c.key)))
    truncated = bool(reached) or stopped is not None
    live = tuple(RequirementResult(r, r.state(stats.get(r.key), ended=False), stats.get(r.key))
                 for r in requirements)
    failed = tuple(result for result in live if result.state is RequirementState.FAILED)
    terminated = bool(failed)
    ended = terminated or truncated
    results = tuple(
        RequirementResult(r.requirement, r.requirement.state(r.value, ended=True), r.value)
        if ended else r
        for r in live
    )
    reasons = [f"{r.requirement.describe()} can no longer be met ({r.requirement.key} = {r.value:g})"
               for r in failed]
    reasons += [f"{c.describe()} reached" for c in reached]
    if stopped is not None:
        reasons.append(stopped)
    total = sum(r.weight for r in requirements)
    met = sum(r.requirement.weight for r in results if r.state is RequirementState.MET)
    score = 100.0 * met / total if total else 100.0
    return Evaluation(
        requirements=results,
        reached=reached,
        terminated=terminated,
        truncated=truncated,
        reason="; ".join(reasons),
        score=score,
        passed=all(r.state is RequirementState.MET for r in results),
    )


@dataclass(frozen=True)
class Rules:
    """An assignment's requirements and ending conditions, evaluated together."""

    requirements: tuple[Requirement, ...] = ()
    ending_conditions: tuple[EndingCondition, ...] = ()

    def evaluate(self, stats: Mapping[str, float], *, stopped: str | None = None) -> Evaluation:
        """See :func:`evaluate`."""
        return evaluate(stats, self.requirements, self.ending_conditions, stopped=stopped)

    def keys(self) -> tuple[str, ...]:
        """Every statistics key the rules read, without duplicates, in order."""
        seen = dict.fromkeys(r.key for r in self.requirements + self.ending_conditions)
        return tuple(seen)

    def regions(self) -> tuple[str, ...]:
        """Every region the rules name."""
        seen = dict.fromkeys(r.region for r in self.requirements + self.ending_conditions
                             if r.region is not None)
        return tuple(seen)
