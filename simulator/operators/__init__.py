"""Operators: whatever drives a session's controls in place of a person at the remote.

An operator implements :class:`Operator`: :meth:`~Operator.reset` binds it to a session (it
reads the robot, the environment and the scenario it will work on, and plans), then
:meth:`~Operator.controls` is asked once before every step for that step's
:class:`~simulator.controls.state.ControlState`, reading what an operator at the machine sees
of the session (the robot's pose, the settings, the targets, the concrete). It answers None
once it has nothing left to do. Operators produce exactly what a student's remote produces, so
a session they drive logs, replays and grades like any other.

The operators are registered by name (:data:`REGISTRY`): ``autopilot`` (a skilled operator),
``sloppy`` (a careless one), ``balloons`` (the manoeuvring drill's pilot), ``washing`` and
``procedure`` (wrapping another operator: wash with its passes; start up and shut down around
its work) and ``script`` (timed control holds from a file). :func:`create` makes one by name,
:func:`from_spec` from a command-line spec (``autopilot``, ``sloppy``, ``script:FILE``), and :func:`drive` runs a session with one to its end.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from simulator.controls.state import ControlState
    from simulator.rules import Evaluation
    from simulator.session import Session, StepResult

# Why a session that an operator drove to its end stops, when nothing else ended it first.
OPERATOR_FINISHED = "the operator finished"


class OperatorError(ValueError):
    """An operator that cannot be made or cannot work on this session (unknown name, bad
    script, a region the autopilot cannot spray); the message says why."""


@runtime_checkable
class Operator(Protocol):
    """What drives a session: bound with :meth:`reset`, then asked for each step's controls."""

    def reset(self, session: Session) -> None:
        """Bind to ``session`` (a fresh one, or one resumed) and plan; raises OperatorError."""

    def controls(self, session: Session) -> ControlState | None:
        """The controls for the session's next step, or None when there is nothing left to do."""


@dataclass(frozen=True)
class Registered:
    """One operator of the registry: where its factory lives and what it does, in words."""

    factory: str  # "module:attribute", imported when the operator is made
    summary: str
    spec: bool  # whether a command-line spec may name it


REGISTRY: dict[str, Registered] = {
    "autopilot": Registered("simulator.operators.autopilot:skilled",
                            "sprays the assessed region as a skilled operator does", True),
    "sloppy": Registered("simulator.operators.autopilot:sloppy",
                         "a careless operator: too far, off perpendicular, wandering, top-down", True),
    "balloons": Registered("simulator.operators.drills:BalloonPilot",
                           "touches each of the scenario's balloons with the nozzle tip", False),
    "washing": Registered("simulator.operators.washing:WaterOperator",
                          "washes the rock with another operator's passes", False),
    "procedure": Registered("simulator.operators.procedure:SequencedOperator",
                            "starts the machine up before another operator works, shuts it down after", False),
    "script": Registered("simulator.operators.script:ScriptOperator",
                         "plays a JSON file of timed control holds", True),
}


def factory(name: str) -> Callable[..., Operator]:
    """The constructor of the operator registered as ``name``; OperatorError for another name."""
    try:
        registered = REGISTRY[name]
    except KeyError:
        raise OperatorError(f"unknown operator {name!r}; the operators are {', '.join(REGISTRY)}") from None
    module, attribute = registered.factory.split(":")
    return getattr(importlib.import_module(module), attribute)


def create(name: str, /, **options: Any) -> Operator:
    """The operator registered as ``name``, made with ``options`` (see its factory)."""
    return factory(name)(**options)


def from_spec(spec: str) -> Operator:
    """The operator a command line names, with its defaults: ``autopilot``, ``sloppy`` or
    ``script:FILE``."""
    name, _, argument = spec.partition(":")
    registered = REGISTRY.get(name)
    if registered is None or not registered.spec or (name == "script") != bool(argument):
        usable = ", ".join("script:FILE" if n == "script" else n for n, r in REGISTRY.items() if r.spec)
        raise OperatorError(f"unknown operator {spec!r}; use {usable}")
    return create(name, path=argument) if name == "script" else create(name)


def drive(session: Session, operator: Operator, *, max_steps: int | None = None,
          limit_reason: str = "the step limit was reached", finished_reason: str = OPERATOR_FINISHED,
          each_step: Callable[[StepResult], None] | None = None) -> Evaluation:
    """Run ``session`` with ``operator`` until it ends; its final evaluation.

    The operator is reset on the session first. A session still running after ``max_steps``
    steps (None: no limit) is stopped with ``limit_reason``; one whose operator has nothing
    left to do, with ``finished_reason``. ``each_step`` is called with every step's result.
    """
    operator.reset(session)
    while not session.ended:
        if max_steps is not None and session.steps >= max_steps:
            return session.stop(limit_reason)
        controls = operator.controls(session)
        if controls is None:
            return session.stop(finished_reason)
        result = session.step(controls)
        if each_step is not None:
            each_step(result)
    return session.evaluation
