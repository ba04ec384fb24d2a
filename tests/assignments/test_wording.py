"""Rules read in plain words with the units a student knows."""

from __future__ import annotations

import pytest

from assignments.wording import (
    ended_sentence,
    ending_sentence,
    failed_for_good_sentence,
    format_value,
    requirement_sentence,
    stop_sentence,
)
from simulator import metrics


@pytest.mark.parametrize(("metric", "value", "text"), [
    (metrics.ADHESION_RATIO, 0.7, "70 %"),
    (metrics.SPRAYED_M3, 2, "2 m³"),
    (metrics.THICKNESS_MIN_MM, 45, "45 mm"),
    (metrics.MEAN_ANGLE_DEG, 15, "15°"),
    (metrics.COLLISIONS, 3, "3"),
    (metrics.ACCELERATOR_MEAN_PCT, 5, "5 %"),
    (metrics.PUMP_MEAN_M3H, 20, "20 m³/h"),
    (metrics.BOTTOM_UP_SCORE, 0.5, "0.5"),
])
def test_values_in_display_units(metric, value, text):
    assert format_value(metric.name, value) == text


def test_sentences():
    assert requirement_sentence(metrics.COVERAGE_RATIO.name, ">=", 0.9, "crown") == (
        "Share of the region's area at or above the target thickness on the crown: at least 90 %")
    assert requirement_sentence(metrics.COLLISIONS.name, "<=", 0) == "Times the boom ran into the rock: none"
    assert requirement_sentence(metrics.COLLISIONS.name, "<=", 2) == "Times the boom ran into the rock: at most 2"
    assert ending_sentence(metrics.TIME_S.name, ">=", 600) == "Ends when time since the session started reaches 600 s"


def test_how_it_ended_in_words():
    assert ended_sentence(metrics.SPRAYED_M3.name, ">=", 2) == "Concrete pumped out of the nozzle reached 2 m³"
    assert ended_sentence(metrics.TIME_S.name, ">=", 600) == "Time since the session started reached 600 s"
    assert failed_for_good_sentence(metrics.COLLISIONS.name, "<=", 0, None, 3) == (
        "Times the boom ran into the rock: none — could no longer be met (reached 3)")
    assert failed_for_good_sentence(metrics.FALLOUT_M3.name, "<=", 0.05, None, 0.2).endswith(
        "at most 0.05 m³ — could no longer be met (reached 0.2 m³)")
    assert stop_sentence("ended by the operator") == "Ended by the operator"
