"""Forms of the assignments app: the admin's assignment form and the grade override form."""

from __future__ import annotations

from django import forms
from django.core.exceptions import ValidationError

from assignments.models import Assignment
from assignments.selectors import assignment_scenario_document
from simulator.scenario import ScenarioError, validate_scenario

# Where a scenario validation error lands in the admin form: the first part of its field path.
_SCENARIO_FIELDS = {
    "environment": "environment", "robot": "robot", "target_thickness_mm": "target_thickness_mm",
    "assessed_region": "assessed_region", "time_limit_s": "time_limit_s", "step_hz": "step_hz",
    "targets": "targets", "concrete.mix": "mix", "concrete.pump_m3h": "pump_m3h",
    "concrete.accelerator_pct": "accelerator_pct", "concrete.air_pressure_bar": "air_pressure_bar",
    "good_pose.distance_min_m": "good_distance_min_m", "good_pose.distance_max_m": "good_distance_max_m",
    "good_pose.angle_max_deg": "good_angle_max_deg",
}


def scenario_error_field(error: ScenarioError) -> str | None:
    """The form field a scenario error is about (None: the form as a whole)."""
    path = error.field_path
    for prefix, name in _SCENARIO_FIELDS.items():
        if path == prefix or path.startswith(prefix + "[") or path.startswith(prefix + "."):
            return name
    return None


class AssignmentAdminForm(forms.ModelForm):
    """Checks the scenario fields with the simulator's own validator; rules are checked per row."""

    class Meta:
        model = Assignment
        fields = "__all__"

    def clean(self) -> dict:
        cleaned = super().clean()
        if self.errors:
            return cleaned
        instance = Assignment(**{name: cleaned.get(name) for name in _SCENARIO_FIELDS.values()
                                 if name in cleaned})
        try:
            validate_scenario(assignment_scenario_document(instance, with_rules=False))
        except ScenarioError as error:
            field = scenario_error_field(error)
            if field is not None and field in self.fields:
                self.add_error(field, error.message)
            else:
                raise ValidationError(str(error)) from None
        return cleaned


class GradeOverrideForm(forms.Form):
    passed = forms.TypedChoiceField(label="Final grade", choices=[("1", "Passed"), ("0", "Not passed")],
                                    coerce=lambda value: value == "1", widget=forms.RadioSelect)
    score = forms.FloatField(label="Final score (0–100)", min_value=0, max_value=100, required=False,
                             help_text="Blank keeps the current score.")
    reason = forms.CharField(widget=forms.Textarea(attrs={"rows": 3}), max_length=2000,
                             help_text="Required: it is kept with your name and the time.")

    def clean_reason(self) -> str:
        reason = self.cleaned_data["reason"].strip()
        if not reason:
            raise ValidationError("Give the reason for changing the grade.")
        return reason
