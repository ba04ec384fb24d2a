"""The start-up and shutdown drill's operator: bring the machine up, let another work, shut down.

The order of the switches, and when each system counts as on, are those the session's
:class:`~simulator.procedures.ProcedureMonitor` judges.
"""

from __future__ import annotations

from simulator.controls.state import ControlState
from simulator.operators import Operator
from simulator.procedures import ACCELERATOR_ON_PCT, AIR_ON_BAR


class SequencedOperator:
    """An operator that runs the start-up before another operator works and the shutdown after.

    inner      : the operator doing the work (reset with this one)
    working    : the settings to bring the machine to before spraying (``air_pressure_bar``,
                 ``accelerator_pct``, ``pump_m3h``; any may be left out)
    until_sprayed_m3 : end the work once this much concrete has been pumped (None: when
                 ``inner`` ends, presses ``end`` or returns None)
    careless   : the beginner's way: spray with the machine as found, and shut the air first

    The settings change one button press per two steps (press, release), as on the remote.
    After the shutdown it presses ``end``.
    """

    def __init__(self, inner: Operator, working: dict[str, float], *, until_sprayed_m3: float | None = None,
                 careless: bool = False) -> None:
        self.inner = inner
        self.working = dict(working)
        self.until_sprayed_m3 = until_sprayed_m3
        self.careless = careless
        self.phase = "work" if careless else "start"
        self._pressed = False

    def reset(self, session) -> None:
        self.inner.reset(session)
        self.phase = "work" if self.careless else "start"
        self._pressed = False

    def _press(self, button: str | None) -> ControlState:
        if button is None or self._pressed:
            self._pressed = False
            return ControlState()
        self._pressed = True
        return ControlState(buttons={button})

    def _start_button(self, settings) -> str | None:
        for name, up, down, tolerance in (("air_pressure_bar", "air_up", "air_down", 0.25),
                                          ("accelerator_pct", "accelerator_up", "accelerator_down", 0.25),
                                          ("pump_m3h", "pump_up", "pump_down", 0.5)):
            if name in self.working:
                error = self.working[name] - getattr(settings, name)
                if abs(error) > tolerance:
                    return up if error > 0 else down
        return None

    def _stop_button(self, settings) -> str | None:
        air_on = settings.air_pressure_bar >= AIR_ON_BAR
        accelerator_on = settings.accelerator_pct > ACCELERATOR_ON_PCT
        if self.careless:
            return "air_down" if air_on else ("accelerator_down" if accelerator_on else None)
        return "accelerator_down" if accelerator_on else ("air_down" if air_on else None)

    def controls(self, session) -> ControlState:
        if self.phase == "start":
            button = self._start_button(session.settings)
            if button is not None or self._pressed:
                return self._press(button)
            self.phase = "work"
        if self.phase == "work":
            controls = None if self._work_done(session) else self.inner.controls(session)
            if controls is not None and "end" not in controls.buttons:
                return controls
            self.phase = "stop"
        if self.phase == "stop":
            button = self._stop_button(session.settings)
            if button is not None or self._pressed:
                return self._press(button)
            self.phase = "done"
            return ControlState(buttons={"end"})
        return ControlState()

    def _work_done(self, session) -> bool:
        return (self.until_sprayed_m3 is not None
                and session.engine.totals.sprayed_m3 >= self.until_sprayed_m3)
