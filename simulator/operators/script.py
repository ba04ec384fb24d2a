"""Script files: an operator that plays timed control holds, for tests, demos and drills.

A script is a JSON document of holds, played in order::

    {"steps": [{"for_s": 2.0, "axes": {"boom_lift": 0.4}},
               {"for_s": 30, "axes": {"boom_slew": 0.2}, "buttons": ["spray"]}]}

Axis and button names are those of :mod:`simulator.controls.state`. Once every hold has been
played the operator has nothing left to do.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from simulator.controls.state import ControlState
from simulator.operators import OperatorError


class ScriptOperator:
    """Plays the script at ``path`` (checked when made: OperatorError names the bad step)."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except OSError as error:
            raise OperatorError(f"cannot read script {path}: {error.strerror}") from None
        except json.JSONDecodeError as error:
            raise OperatorError(f"script {path} is not valid JSON: {error.msg} at line {error.lineno}") from None
        steps = doc.get("steps") if isinstance(doc, dict) else None
        if not isinstance(steps, list) or not steps:
            raise OperatorError(f"script {path}: expected {{\"steps\": [...]}} with at least one step")
        self.holds: list[tuple[float, ControlState]] = []
        for index, step in enumerate(steps):
            where = f"script {path}: steps[{index}]"
            if not isinstance(step, dict) or set(step) - {"for_s", "axes", "buttons"}:
                raise OperatorError(f"{where}: expected an object with for_s, axes, buttons")
            seconds = step.get("for_s")
            if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not (
                    math.isfinite(seconds) and seconds > 0):
                raise OperatorError(f"{where}.for_s: must be a positive number of seconds")
            axes, buttons = step.get("axes", {}), step.get("buttons", [])
            if not isinstance(axes, dict) or not isinstance(buttons, list):
                raise OperatorError(f"{where}: axes must be an object and buttons a list")
            try:
                state = ControlState(axes, buttons)
            except (TypeError, ValueError) as error:
                raise OperatorError(f"{where}: {error}") from None
            self.holds.append((float(seconds), state))
        self._steps: list[int] = []
        self._index = 0
        self._left = 0

    def reset(self, session) -> None:
        """Start from the first hold, each held for whole steps of the session (at least one)."""
        self._steps = [max(1, round(seconds / session.dt)) for seconds, _ in self.holds]
        self._index = 0
        self._left = self._steps[0]

    def controls(self, session) -> ControlState | None:
        if not self._steps:
            raise OperatorError("the script was not reset on a session")
        if self._left == 0:
            self._index += 1
            if self._index >= len(self.holds):
                return None
            self._left = self._steps[self._index]
        self._left -= 1
        return self.holds[self._index][1]
