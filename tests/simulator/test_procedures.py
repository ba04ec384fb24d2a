"""The start-up and shutdown sequence: air, accelerator, concrete on; concrete, accelerator,
air off. Out-of-order switches are counted; only clean cycles count as done."""

from __future__ import annotations

import pytest

from simulator import metrics
from simulator.procedures import AIR_ON_BAR, ProcedureMonitor

AIR, ACC, CON = "air", "accelerator", "concrete"
DT = 0.1


def run(sequence: list[set[str]], steps_each: int = 3) -> tuple[ProcedureMonitor, list[str]]:
    """Hold each set of systems on for ``steps_each`` steps, in turn."""
    monitor = ProcedureMonitor()
    messages: list[str] = []
    time_s = 0.0
    for systems in sequence:
        for _ in range(steps_each):
            time_s += DT
            errors = monitor.step(time_s=time_s, dt=DT, air_pressure_bar=7.0 if AIR in systems else 0.5,
                                  accelerator_pct=5.0 if ACC in systems else 0.0, pump_m3h=20.0,
                                  concrete=CON in systems)
            messages += [e.message for e in errors]
    return monitor, messages


GOOD = [set(), {AIR}, {AIR, ACC}, {AIR, ACC, CON}, {AIR, ACC}, {AIR}, set()]


@pytest.mark.parametrize(("sequence", "errors", "cycles", "words"), [
    (GOOD, 0, 1, None),
    (GOOD + GOOD[1:], 0, 2, None),
    ([set(), {AIR, ACC, CON}, set()], 0, 1, None),                    # all at once is not out of order
    ([set(), {ACC}, {AIR, ACC}, {AIR, ACC, CON}, {AIR}, set()], 1, 0, "accelerator was started before the air"),
    ([set(), {AIR}, {AIR, CON}, {AIR, ACC, CON}, {AIR, ACC}, {AIR}, set()], 1, 0, "concrete was started before the accelerator"),
    ([set(), {CON}, set()], 2, 0, "concrete was started without the air"),
    ([set(), {AIR}, {AIR, ACC}, {AIR, ACC, CON}, {AIR, CON}, {AIR}, set()], 1, 0, "accelerator was stopped while"),
    ([set(), {AIR}, {AIR, ACC}, {AIR, ACC, CON}, {ACC, CON}, set()], 1, 0, "air was stopped while"),
    ([set(), {AIR}, {AIR, ACC}, {AIR}, set()], 0, 0, None),            # no concrete: no cycle
    ([set(), {AIR}, {AIR, ACC}, {AIR, ACC, CON}, {AIR, ACC}], 0, 0, None),  # not shut down yet
])
def test_sequences(sequence, errors, cycles, words):
    monitor, messages = run(sequence)
    stats = monitor.stats()
    assert stats[metrics.SEQUENCE_ERRORS.name] == errors
    assert stats[metrics.PROCEDURE_CYCLES.name] == cycles
    if words:
        assert any(words in message for message in messages)


def test_air_below_working_pressure_counts_as_off():
    monitor = ProcedureMonitor()
    errors = monitor.step(time_s=DT, dt=DT, air_pressure_bar=AIR_ON_BAR - 0.5, accelerator_pct=5.0,
                          pump_m3h=20.0, concrete=True)
    assert "the concrete was started without the air" in [e.message for e in errors]
    assert monitor.step(time_s=2 * DT, dt=DT, air_pressure_bar=AIR_ON_BAR, accelerator_pct=5.0, pump_m3h=20.0,
                        concrete=True) == []


def test_mean_dosage_is_weighted_by_spray_time():
    monitor = ProcedureMonitor()
    for step, (pump, dose, concrete) in enumerate([(20, 4, True), (20, 4, True), (30, 8, True), (10, 0, False)]):
        monitor.step(time_s=(step + 1) * DT, dt=DT, air_pressure_bar=7, accelerator_pct=dose, pump_m3h=pump,
                     concrete=concrete)
    stats = monitor.stats()
    assert stats[metrics.PUMP_MEAN_M3H.name] == pytest.approx(70 / 3)
    assert stats[metrics.ACCELERATOR_MEAN_PCT.name] == pytest.approx(16 / 3)
    assert ProcedureMonitor().stats()[metrics.ACCELERATOR_MEAN_PCT.name] == 0.0


@pytest.mark.parametrize("sequence", [GOOD, GOOD + GOOD[1:], [set(), {CON}, set()],
                                      [set(), {AIR}, {AIR, ACC}, {AIR, ACC, CON}, {ACC, CON}, set()]])
def test_how_long_each_switch_is_held_changes_nothing_but_the_spray_time(sequence):
    brief, _ = run(sequence, steps_each=1)
    held, _ = run(sequence, steps_each=40)
    short, long = brief.stats(), held.stats()
    for name in (metrics.SEQUENCE_ERRORS.name, metrics.PROCEDURE_CYCLES.name,
                 metrics.PUMP_MEAN_M3H.name, metrics.ACCELERATOR_MEAN_PCT.name):
        assert long[name] == pytest.approx(short[name]), name
