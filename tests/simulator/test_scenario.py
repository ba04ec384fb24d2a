"""Scenario documents: validation errors name the field; valid documents round-trip."""

import json

import pytest

from simulator import metrics
from simulator.scenario import (
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    validate_scenario,
)

GOOD = {
    "name": "Adhesion and coverage",
    "environment": "drift",
    "robot": "potenza",
    "concrete": {"mix": "wet", "pump_m3h": 20, "accelerator_pct": 5, "air_pressure_bar": 6},
    "target_thickness_mm": 50,
    "assessed_region": "left_wall&chainage:2-6",
    "time_limit_s": 900,
    "targets": [{"position": [1.0, 4.0, 3.0], "radius_m": 0.3}],
    "requirements": [
        {"metric": "adhesion_ratio", "op": ">=", "value": 0.7},
        {"metric": "coverage_ratio", "op": ">=", "value": 0.9, "region": "left_wall", "weight": 2},
    ],
    "ending_conditions": [{"metric": "sprayed_m3", "op": ">=", "value": 2}],
}


def _with(path: str, value):
    """GOOD with the field at dotted ``path`` (list indices as numbers) set to ``value``."""
    doc = json.loads(json.dumps(GOOD))
    *parents, last = [int(p) if p.isdigit() else p for p in path.split(".")]
    node = doc
    for part in parents:
        node = node[part]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value
    return doc


_DELETE = object()

# (field to change, bad value, the field path the error must name)
BAD_FIELDS = [
    ("environment", _DELETE, "environment"),
    ("environment", "", "environment"),
    ("environment", "Drift Tunnel!", "environment"),
    ("environment", 7, "environment"),
    ("environment", "nonesuch", "environment"),
    ("robot", "", "robot"),
    ("concrete.mix", "damp", "concrete.mix"),
    ("concrete.pump_m3h", -3, "concrete.pump_m3h"),
    ("concrete.pump_m3h", "20", "concrete.pump_m3h"),
    ("concrete.accelerator_pct", -1, "concrete.accelerator_pct"),
    ("concrete.nozzle", "big", "concrete.nozzle"),
    ("target_thickness_mm", 0, "target_thickness_mm"),
    ("target_thickness_mm", True, "target_thickness_mm"),
    ("time_limit_s", -5, "time_limit_s"),
    ("step_hz", 59.5, "step_hz"),
    ("targets.0.position", [1, 2], "targets[0].position"),
    ("targets.0.position", [1, "a", 2], "targets[0].position[1]"),
    ("targets.0.radius_m", 0, "targets[0].radius_m"),
    ("requirements.0.metric", "adhesion", "requirements[0].metric"),
    ("requirements.1.op", "=>", "requirements[1].op"),
    ("requirements.1.value", 1.2, "requirements[1].value"),
    ("requirements.0.region", "crown", "requirements[0].region"),
    ("requirements.1.weight", -1, "requirements[1].weight"),
    ("requirements.0", "adhesion_ratio >= 0.7", "requirements[0]"),
    ("requirements", {"metric": "adhesion_ratio"}, "requirements"),
    ("ending_conditions.0.value", -2, "ending_conditions[0].value"),
    ("ending_conditions.0.weight", 1, "ending_conditions[0].weight"),
    ("schema", 2, "schema"),
    ("colour", "red", "colour"),
]


@pytest.mark.parametrize(("path", "value", "field_path"), BAD_FIELDS)
def test_errors_name_the_field(path, value, field_path):
    with pytest.raises(ScenarioError) as caught:
        validate_scenario(_with(path, value))
    assert caught.value.field_path == field_path
    assert str(caught.value).startswith(f"{field_path}: ")


def test_a_valid_document_builds_and_round_trips():
    scenario = validate_scenario(GOOD)
    assert scenario.target_thickness_m == pytest.approx(0.05)
    assert scenario.dt == pytest.approx(1 / 60)
    assert scenario.concrete.overrides() == {"mix": "wet", "pump_m3h": 20.0, "accelerator_pct": 5.0,
                                             "air_pressure_bar": 6.0}
    assert [r.key for r in scenario.rules.requirements] == ["adhesion_ratio", "coverage_ratio@left_wall"]
    assert validate_scenario(json.loads(scenario.to_json())) == scenario


def test_the_time_limit_becomes_an_ending_condition():
    scenario = validate_scenario(GOOD)
    rules = scenario.session_rules()
    assert rules.evaluate({metrics.TIME_S.name: 899.0, metrics.SPRAYED_M3.name: 1.0}).ended is False
    assert rules.evaluate({metrics.TIME_S.name: 900.0, metrics.SPRAYED_M3.name: 1.0}).truncated


def test_a_content_hash_names_an_environment():
    scenario = validate_scenario(_with("environment", "ab" * 32))
    assert scenario.environment_is_hash


def test_bad_json_file_says_where(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"environment": "drift",\n "requirements": [}')
    with pytest.raises(ScenarioError, match="line 2"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.json")


def test_shipped_examples_are_valid():
    names = builtin_scenarios()
    assert names
    for name in names:
        assert load_scenario(name).environment


def test_a_shipped_name_is_found_beside_a_folder_of_that_name(tmp_path, monkeypatch):
    """``run --out balloons`` leaves a folder ``balloons``; ``--scenario balloons`` still means
    the shipped scenario."""
    (tmp_path / "balloons").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_scenario("balloons").name == "Manoeuvring: pop the balloons"
