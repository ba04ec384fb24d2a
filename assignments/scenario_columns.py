"""Where each field of a scenario document (:mod:`simulator.scenario`) lives on an Assignment.

An :class:`~assignments.models.Assignment` keeps the scenario's settings as columns, so that
instructors edit them in the admin, and its rules as rows. :data:`SCENARIO_COLUMNS` is the one
table between the two: each column, in the order the admin shows them, with the dotted path of
its field in the document. From it come the document an assignment makes
(:func:`assignment_scenario_document`, which :func:`simulator.scenario.validate_scenario`
checks and freezes), the columns a document fills (:func:`assignment_columns_from_scenario`),
the columns a copy takes over, the admin's fieldsets and where a scenario error lands in the
admin form.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from assignments.models import Assignment, Mix

OMITTED = object()
"""A document value meaning "leave the field out" (the simulator then uses its own default)."""


def _same(value: Any) -> Any:
    return value


def _omitted_if_none(value: Any) -> Any:
    return OMITTED if value is None else value


@dataclass(frozen=True)
class ScenarioColumn:
    """One Assignment column and the scenario document field it holds.

    name        : the column (a field of the Assignment model)
    path        : the document field, dotted inside a nested object ("concrete.pump_m3h")
    to_document : the document's value for the column's value (OMITTED leaves the field out)
    to_column   : the column's value for the document's value (None where the field is absent)
    """

    name: str
    path: str
    to_document: Callable[[Any], Any] = _same
    to_column: Callable[[Any], Any] = _same


SCENARIO_COLUMNS: tuple[ScenarioColumn, ...] = (
    ScenarioColumn("title", "name"),
    ScenarioColumn("goal", "description"),
    ScenarioColumn("environment", "environment"),
    ScenarioColumn("robot", "robot"),
    # A mix is always written: the simulator's default and the column's may differ.
    ScenarioColumn("mix", "concrete.mix", to_column=lambda value: value or Mix.WET),
    # Blank concrete settings are left out, so the robot's and the concrete model's defaults apply.
    ScenarioColumn("pump_m3h", "concrete.pump_m3h", to_document=_omitted_if_none),
    ScenarioColumn("accelerator_pct", "concrete.accelerator_pct", to_document=_omitted_if_none),
    ScenarioColumn("air_pressure_bar", "concrete.air_pressure_bar", to_document=_omitted_if_none),
    ScenarioColumn("target_thickness_mm", "target_thickness_mm"),
    # The column stores "everything" as blank text; the document as null.
    ScenarioColumn("assessed_region", "assessed_region", to_document=lambda value: value or None,
                   to_column=lambda value: value or ""),
    ScenarioColumn("time_limit_s", "time_limit_s"),
    ScenarioColumn("step_hz", "step_hz"),
    ScenarioColumn("targets", "targets", to_document=lambda value: value or []),
    ScenarioColumn("good_distance_min_m", "good_pose.distance_min_m"),
    ScenarioColumn("good_distance_max_m", "good_pose.distance_max_m"),
    ScenarioColumn("good_angle_max_deg", "good_pose.angle_max_deg"),
)

SCENARIO_COLUMN_NAMES: tuple[str, ...] = tuple(column.name for column in SCENARIO_COLUMNS)
"""The Assignment columns that hold the scenario, in order."""

DESCRIPTION_COLUMN_NAMES: tuple[str, ...] = ("title", "goal")
"""The columns that name and describe the scenario (the rest are its settings)."""

GOOD_POSE_COLUMN_NAMES: tuple[str, ...] = tuple(
    column.name for column in SCENARIO_COLUMNS if column.path.startswith("good_pose."))
"""The columns of good technique: the nozzle's distance band and angle limit."""

SETTINGS_COLUMN_NAMES: tuple[str, ...] = tuple(
    name for name in SCENARIO_COLUMN_NAMES if name not in DESCRIPTION_COLUMN_NAMES + GOOD_POSE_COLUMN_NAMES)
"""The columns of where and with what the student sprays."""


def _rule_rows(assignment: Assignment) -> dict[str, list[dict[str, Any]]]:
    return {
        "requirements": [
            {"metric": r.metric, "op": r.op, "value": r.value, "region": r.region or None, "weight": r.weight}
            for r in assignment.requirements.all()
        ],
        "ending_conditions": [
            {"metric": c.metric, "op": c.op, "value": c.value, "region": c.region or None}
            for c in assignment.ending_conditions.all()
        ],
    }


def assignment_scenario_document(assignment: Assignment, *, with_rules: bool = True) -> dict[str, Any]:
    """The scenario document (:mod:`simulator.scenario`) the assignment's columns and rows make.

    with_rules : False leaves the requirements and ending conditions empty (an unsaved
                 assignment has no rows yet)
    """
    doc: dict[str, Any] = {}
    for column in SCENARIO_COLUMNS:
        value = column.to_document(getattr(assignment, column.name))
        *parents, key = column.path.split(".")
        place = doc
        for parent in parents:
            place = place.setdefault(parent, {})
        if value is not OMITTED:
            place[key] = value
    doc.update(_rule_rows(assignment) if with_rules else {"requirements": [], "ending_conditions": []})
    return doc


def assignment_columns_from_scenario(doc: Mapping[str, Any]) -> dict[str, Any]:
    """The Assignment columns that hold a scenario document's settings, by column name.

    doc : a validated document in the form of :meth:`simulator.scenario.Scenario.to_dict`
          (every field present but the concrete settings left to the defaults); its rules are
          not columns and are not read here
    """
    columns: dict[str, Any] = {}
    for column in SCENARIO_COLUMNS:
        value: Any = doc
        for key in column.path.split("."):
            value = value.get(key) if isinstance(value, Mapping) else None
        columns[column.name] = column.to_column(value)
    return columns


def scenario_column_of_path(field_path: str) -> str | None:
    """The column a scenario field path is about ("concrete.pump_m3h", "targets[0].position"),
    or None when it is about no single column (the document as a whole, or a rule)."""
    for column in SCENARIO_COLUMNS:
        path = column.path
        if field_path == path or field_path.startswith(path + "[") or field_path.startswith(path + "."):
            return column.name
    return None
