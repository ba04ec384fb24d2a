"""The station speaks English or Swedish: the HUD and the results screen from the simulator's
catalogue (simulator/locale), the language from --language or the environment."""

from __future__ import annotations

import re

import pytest

from simulator import i18n, metrics
from simulator.cli import main
from simulator.render.cameras import MODES
from simulator.render.hud import Hud, HudState, RequirementLine
from simulator.render.scene import WARNING_TEXT
from simulator.rules import Requirement, evaluate
from simulator.station.results import results_lines

WORD = re.compile(r"[^\W\d]{2,}")  # a metric name such as coverage_ratio is one word
# Words the Swedish HUD shares with the English one by right: units, a Swedish word spelt as
# the English one (accelerator), a metric name (a key) and a key's name on the keyboard.
SAME_IN_BOTH = {"m³", "bar", "mm", "accelerator", "coverage_ratio", "Esc"}

STATE = HudState(
    time_s=119.0, time_limit_s=1800.0, sprayed_m3=1.234, adhered_m3=0.95, overspray_m3=0.12,
    rebound_m3=0.25, fallout_m3=0.034, pump_m3h=18.0, accelerator_pct=6.5, air_pressure_bar=7.0,
    spraying=True, potential_adhesion=0.72, distance_m=1.6, angle_deg=12.0,
    requirements=(RequirementLine("coverage_ratio >= 95 %", "pending", "40 %"),),
    warnings=(WARNING_TEXT["collision"], WARNING_TEXT["near_rock"]), camera="tracking")
STATES = [STATE, HudState(paused=True), HudState(spraying=False, potential_adhesion=None, camera="free")]


@pytest.fixture
def language():
    """Activates a language for one test and goes back to English after it."""
    yield i18n.activate
    i18n.activate("en")


def hud_text(state: HudState) -> str:
    return " | ".join(line.text for panel in Hud().layout(state, 1280, 720) for line in panel.lines)


def words(text: str) -> set[str]:
    return set(WORD.findall(text))


@pytest.mark.parametrize("state", STATES, ids=["spraying", "paused", "idle"])
def test_the_hud_has_no_english_word_left_in_swedish(language, state):
    language("en")
    english = hud_text(state)
    language("sv")
    swedish = hud_text(state)
    assert english != swedish
    assert words(english) & words(swedish) - SAME_IN_BOTH == set()


def test_the_hud_in_swedish_reads_as_swedish(language):
    language("sv")
    text = hud_text(STATE)
    assert "sprutat" in text and "krav" in text and "SPRUTAR" in text and "vidhäftning här: 72 %" in text
    assert "KOLLISION: bommen mot berget" in text and "kamera: följande" in text
    assert "PAUSAD" in hud_text(HudState(paused=True))


def test_every_camera_mode_has_a_swedish_name(language):
    language("sv")
    assert all(i18n.gettext(mode) != mode for mode in MODES)


def test_the_results_screen_is_in_swedish_and_the_metric_names_stay_keys(language):
    stats = {metrics.TIME_S.name: 120.0, metrics.SPRAYED_M3.name: 2.0, metrics.ADHESION_RATIO.name: 0.86,
             metrics.WASTE_RATIO.name: 0.2, metrics.COVERAGE_RATIO.name: 0.95,
             metrics.THICKNESS_MEAN_MM.name: 55.0, metrics.THICKNESS_MIN_MM.name: 20.0, metrics.COLLISIONS.name: 0.0}
    evaluation = evaluate(stats, [Requirement(metrics.COVERAGE_RATIO.name, ">=", 0.9)], stopped="ended by the operator")
    language("en")
    english = "\n".join(results_lines(stats, evaluation))
    language("sv")
    swedish = "\n".join(results_lines(stats, evaluation))
    assert "concrete used" in english and "betong använd" in swedish and "täckning" in swedish
    assert words(english) & words(swedish) - SAME_IN_BOTH == set()
    # the registry is the same in every language: its names are what the LMS stores
    assert metrics.get("coverage_ratio") is metrics.COVERAGE_RATIO


@pytest.mark.parametrize(("environ", "expected"), [
    ({"SOE_LANGUAGE": "sv", "LANG": "en_GB.UTF-8"}, "sv"),
    ({"LANG": "sv_SE.UTF-8"}, "sv"),
    ({"LANGUAGE": "sv:en", "LANG": "C.UTF-8"}, "sv"),
    ({"LC_ALL": "de_DE.UTF-8"}, "en"),  # not a language of SOE: English
    ({}, "en"),
])
def test_the_station_takes_its_language_from_the_environment(environ, expected):
    assert i18n.language_from_environment(environ) == expected


def test_an_unknown_language_on_the_command_line_is_refused(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["practice", "--language", "fi"])
    assert exited.value.code == 2
    assert "invalid choice: 'fi'" in capsys.readouterr().err
