"""The spraying systems' start-up and shutdown sequence, and the dosage the operator ran.

Wet-mix spraying switches three systems: the nozzle air, the accelerator dosing and the concrete
pump. They start in that order and stop in the reverse one (EFNARC, *European Specification for
Sprayed Concrete*, 1996, §8 "Application"; Normet / MEYCO wet-mix operator manuals): concrete
without air blocks the hose and falls from the nozzle, concrete without accelerator sags from the
crown, and accelerator without air dribbles unatomised onto the rock. :class:`ProcedureMonitor`
watches the settings and the concrete flow at every session step, counts each switch made out of
order (``sequence_errors``) and each full start-to-stop cycle made in order
(``procedure_cycles``), and keeps the spray-time-weighted mean pump output and accelerator dosage.
"""

from __future__ import annotations

from dataclasses import dataclass

from simulator import metrics
from simulator.checkpoint import CheckpointError, StateReader, StateWriter

# The air counts as on from 3 bar: below about half the 6-7 bar working pressure of wet-mix
# nozzles [NORMET] the air cannot open up the jet or carry the accelerator (a design choice of
# SOE, so that a machine whose air is turned down counts as having its air off).
AIR_ON_BAR = 3.0
# The accelerator counts as on at any dosage above zero, % of cement mass.
ACCELERATOR_ON_PCT = 0.0


@dataclass(frozen=True)
class SequenceError:
    """One switch out of order: when (s) and what, in words."""

    time_s: float
    message: str


class ProcedureMonitor:
    """Counts out-of-order switches and complete cycles of air, accelerator and concrete.

    A cycle begins when the first system starts and is complete when all three are off again
    after concrete has flowed; it counts in ``procedure_cycles`` only if no switch within it was
    out of order.
    """

    def __init__(self) -> None:
        self.sequence_errors = 0
        self.procedure_cycles = 0
        self._air = self._accelerator = self._concrete = False
        self._cycle_open = False
        self._cycle_clean = True
        self._cycle_sprayed = False
        self._spray_time = 0.0
        self._pump_time = 0.0
        self._accelerator_time = 0.0

    def save_state(self, out: StateWriter) -> None:
        """Write the monitor's counters, clocks and latches (all plain numbers and flags)."""
        out.value("procedure", dict(vars(self)))

    def load_state(self, state: StateReader) -> None:
        """Take what :meth:`save_state` wrote: the same fields, each of the same type."""
        saved = state.raw("procedure")
        mine = vars(self)
        if not (isinstance(saved, dict) and set(saved) == set(mine) and all(
                type(saved[name]) is type(value) or (type(value) is float and type(saved[name]) is int)
                for name, value in mine.items())):
            raise CheckpointError("procedure", f"expected the fields {sorted(mine)} with their types")
        for name, value in saved.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and (value < 0 or value != value):
                raise CheckpointError(f"procedure.{name}", f"{value!r} is out of range")
            setattr(self, name, type(mine[name])(value))

    def step(self, *, time_s: float, dt: float, air_pressure_bar: float, accelerator_pct: float,
             pump_m3h: float, concrete: bool) -> list[SequenceError]:
        """Observe one step: the settings after it and whether concrete left the nozzle.

        time_s : s after the step;  dt : s;  air_pressure_bar : bar;  accelerator_pct : %;
        pump_m3h : m³/h. Returns the switches made out of order on this step.
        """
        air = air_pressure_bar >= AIR_ON_BAR
        accelerator = accelerator_pct > ACCELERATOR_ON_PCT
        if air is self._air and accelerator is self._accelerator and concrete is self._concrete:
            # nothing switched: no switch out of order, and a cycle is open exactly while
            # something runs (it opened when that started)
            if concrete:
                self._spray_time += dt
                self._pump_time += pump_m3h * dt
                self._accelerator_time += accelerator_pct * dt
            return []
        errors: list[str] = []
        if accelerator and not self._accelerator and not air:
            errors.append("the accelerator was started before the air")
        if concrete and not self._concrete:
            if not air:
                errors.append("the concrete was started without the air")
            if not accelerator:
                errors.append("the concrete was started before the accelerator")
        if self._accelerator and not accelerator and concrete:
            errors.append("the accelerator was stopped while the concrete still ran")
        if self._air and not air and (concrete or accelerator):
            errors.append("the air was stopped while the concrete or accelerator still ran")

        if (air or accelerator or concrete) and not self._cycle_open:
            self._cycle_open, self._cycle_clean, self._cycle_sprayed = True, True, False
        if errors:
            self.sequence_errors += len(errors)
            self._cycle_clean = False
        if concrete:
            self._cycle_sprayed = True
            self._spray_time += dt
            self._pump_time += pump_m3h * dt
            self._accelerator_time += accelerator_pct * dt
        if self._cycle_open and not (air or accelerator or concrete):
            if self._cycle_sprayed and self._cycle_clean:
                self.procedure_cycles += 1
            self._cycle_open = False
        self._air, self._accelerator, self._concrete = air, accelerator, concrete
        return [SequenceError(time_s, message) for message in errors]

    def stats(self) -> dict[str, float]:
        """The procedure metrics, keyed by :mod:`simulator.metrics` names."""
        spray = self._spray_time
        return {
            metrics.SEQUENCE_ERRORS.name: float(self.sequence_errors),
            metrics.PROCEDURE_CYCLES.name: float(self.procedure_cycles),
            metrics.PUMP_MEAN_M3H.name: self._pump_time / spray if spray > 0 else 0.0,
            metrics.ACCELERATOR_MEAN_PCT.name: self._accelerator_time / spray if spray > 0 else 0.0,
        }
