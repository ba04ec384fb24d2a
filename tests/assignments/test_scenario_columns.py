"""The one table between an Assignment's columns and its scenario document: every scenario
column is in it, a document and its columns make each other again, blank settings are left to
the simulator's defaults, and the admin and the error placement follow it."""

from __future__ import annotations

from dataclasses import replace

import pytest

from assignments import scenario_columns
from assignments.admin import AssignmentAdmin
from assignments.models import Assignment
from assignments.scenario_columns import (
    SCENARIO_COLUMN_NAMES,
    SCENARIO_COLUMNS,
    assignment_columns_from_scenario,
    assignment_scenario_document,
    scenario_column_of_path,
)
from simulator.rules import Rules
from simulator.scenario import Scenario, load_scenario, validate_scenario
from tests.lms.factories import assignment

# Assignment columns that are not part of the scenario: who owns it, whether students see it,
# and its bookkeeping.
NOT_SCENARIO = {"id", "organisation", "published", "builtin_key", "created_by", "created_at", "updated_at"}


def _field(doc: dict, path: str):
    for key in path.split("."):
        doc = doc[key]
    return doc


def test_every_scenario_column_of_the_model_is_in_the_table_once():
    model_columns = {field.name for field in Assignment._meta.concrete_fields} - NOT_SCENARIO
    assert set(SCENARIO_COLUMN_NAMES) == model_columns
    assert len(SCENARIO_COLUMN_NAMES) == len(set(SCENARIO_COLUMN_NAMES))
    paths = [column.path for column in SCENARIO_COLUMNS]
    assert len(paths) == len(set(paths))


def test_every_path_is_a_field_of_the_document_form():
    doc = Scenario(environment="drift").to_dict()
    doc["concrete"] = {"mix": "wet", "pump_m3h": 1.0, "accelerator_pct": 1.0, "air_pressure_bar": 1.0}
    for column in SCENARIO_COLUMNS:
        _field(doc, column.path)  # a KeyError names a path the simulator does not write


@pytest.mark.parametrize("name", ["adhesion_coverage", "balloons", "practice"])
def test_a_document_and_its_columns_make_each_other_again(name):
    scenario = load_scenario(name)
    made = Assignment(**assignment_columns_from_scenario(scenario.to_dict()))
    # A document that leaves the mix to the simulator comes back with the column's wet mix.
    concrete = replace(scenario.concrete, mix=scenario.concrete.mix or "wet")
    assert validate_scenario(assignment_scenario_document(made, with_rules=False)) == replace(
        scenario, concrete=concrete, rules=Rules())


@pytest.mark.django_db
def test_blank_settings_are_left_to_the_simulators_defaults():
    made = assignment("Blank", None, pump_m3h=None, accelerator_pct=None, air_pressure_bar=7.0,
                      assessed_region="", targets=[])
    doc = assignment_scenario_document(made)
    assert doc["concrete"] == {"mix": "wet", "air_pressure_bar": 7.0}
    assert doc["assessed_region"] is None and doc["targets"] == []
    assert [r["metric"] for r in doc["requirements"]] == [r.metric for r in made.requirements.all()]
    columns = assignment_columns_from_scenario(validate_scenario(doc).to_dict())
    assert columns["pump_m3h"] is None and columns["assessed_region"] == "" and columns["targets"] == []
    assert columns["title"] == "Blank" and columns["goal"] == made.goal
    # The admin form checks an unsaved assignment whose blank targets field reads None.
    assert assignment_scenario_document(Assignment(targets=None), with_rules=False)["targets"] == []


def test_a_document_without_a_mix_fills_the_column_with_wet():
    columns = assignment_columns_from_scenario(validate_scenario({"environment": "drift"}).to_dict())
    assert columns["mix"] == "wet" and columns["time_limit_s"] is None


@pytest.mark.parametrize(("path", "column"), [
    ("concrete.pump_m3h", "pump_m3h"), ("targets[0].position", "targets"), ("targets", "targets"),
    ("good_pose.angle_max_deg", "good_angle_max_deg"), ("name", "title"),
    ("concrete.colour", None), ("requirements[1].op", None), ("", None),
])
def test_a_scenario_error_lands_on_its_column(path, column):
    assert scenario_column_of_path(path) == column


def test_the_admin_shows_every_scenario_column_once():
    shown = [name for _, options in AssignmentAdmin.fieldsets for name in options["fields"]]
    assert [name for name in shown if name in SCENARIO_COLUMN_NAMES] == [
        "title", "goal", *scenario_columns.SETTINGS_COLUMN_NAMES, *scenario_columns.GOOD_POSE_COLUMN_NAMES]
    assert sorted(name for name in shown if name in SCENARIO_COLUMN_NAMES) == sorted(SCENARIO_COLUMN_NAMES)
