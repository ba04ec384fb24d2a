"""Forms of the assignments app: the admin's assignment form, the grade override form and the
cancel form of an attempt."""

from __future__ import annotations

import re

from django import forms
from django.core.exceptions import ValidationError
from django.forms import BaseInlineFormSet
from django.utils.translation import gettext_lazy as _

from assignments.models import Assignment, AttemptStatus, Result
from assignments.scenario_columns import (
    SCENARIO_COLUMN_NAMES,
    assignment_scenario_document,
    scenario_column_of_path,
)
from assignments.selectors import result_override_problem
from simulator.environment import builtin
from simulator.environment.regions import REGION_NAMES
from simulator.scenario import ScenarioError, validate_scenario

_HASH = re.compile(r"^[0-9a-f]{64}$")
_CHAINAGE = re.compile(r"^chainage:\s*(-?\d+(?:\.\d*)?)\s*-\s*(-?\d+(?:\.\d*)?)$")


def builtin_environment_error(environment: str) -> str | None:
    """Why ``environment`` names no environment (None when it is a built-in or a content hash)."""
    if _HASH.match(environment) or environment in builtin.names():
        return None
    return f"there is no built-in environment {environment!r}; built-ins: {', '.join(builtin.names())} (or give a content hash)"


def selector_error(selector: str, environment: str) -> str | None:
    """Why a region selector cannot select anything of a built-in environment (None when it can,
    or when the environment is a content hash, whose regions the LMS cannot see)."""
    if not selector or environment not in builtin.names():
        return None
    length = float(builtin.recipe(environment)["length"])
    for term in selector.split("+"):
        for factor in (f.strip() for f in term.split("&")):
            if factor in REGION_NAMES or factor == "all":
                continue
            match = _CHAINAGE.match(factor)
            if match is None:
                return f"{factor!r} is not a region of {environment} ({', '.join(REGION_NAMES)}, all, chainage:A-B)"
            low, high = float(match.group(1)), float(match.group(2))
            if not 0 <= low <= high <= length:
                return f"{factor!r}: {environment} runs from chainage 0 to {length:g} m (A <= B)"
    return None


class AssignmentAdminForm(forms.ModelForm):
    """Checks the scenario fields with the simulator's own validator; rules are checked per row."""

    class Meta:
        model = Assignment
        fields = "__all__"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if "environment" in self.fields:
            self.fields["environment"].help_text = (
                f"A built-in ({', '.join(builtin.names())}) or an environment's content hash.")

    def clean(self) -> dict:
        cleaned = super().clean()
        if self.errors:
            return cleaned
        environment = cleaned.get("environment", "")
        for field, problem in (("environment", builtin_environment_error(environment)),
                               ("assessed_region", selector_error(cleaned.get("assessed_region", ""), environment))):
            if problem:
                self.add_error(field, problem)
        if self.errors:
            return cleaned
        instance = Assignment(**{name: cleaned.get(name) for name in SCENARIO_COLUMN_NAMES if name in cleaned})
        try:
            validate_scenario(assignment_scenario_document(instance, with_rules=False))
        except ScenarioError as error:
            field = scenario_column_of_path(error.field_path)
            if field is not None and field in self.fields:
                self.add_error(field, error.message)
            else:
                raise ValidationError(str(error)) from None
        return cleaned


class RuleRowFormSet(BaseInlineFormSet):
    """Requirement and ending-condition rows: a region must be one of the environment's."""

    def clean(self) -> None:
        super().clean()
        environment = self.instance.environment or ""
        if environment not in builtin.names():
            return
        for form in self.forms:
            region = (form.cleaned_data or {}).get("region")
            if region and not form.cleaned_data.get("DELETE") and region not in REGION_NAMES:
                form.add_error("region", f"{environment} has no region {region!r}; regions: {', '.join(REGION_NAMES)}")


class GradeOverrideForm(forms.Form):
    """A change of a result's final grade, with its reason.

    Given the ``result``, it refuses what :func:`assignments.selectors.result_override_problem`
    refuses (a result without the station's statistics, a rejected attempt made a pass) and
    offers a rejected attempt only "Not passed"; the service checks the same again.
    """

    PASSED_CHOICES = [("1", _("Passed")), ("0", _("Not passed"))]

    passed = forms.TypedChoiceField(label=_("Final grade"), choices=PASSED_CHOICES,
                                    coerce=lambda value: value == "1", widget=forms.RadioSelect)
    score = forms.FloatField(label=_("Final score (0–100)"), min_value=0, max_value=100, required=False,
                             help_text=_("Blank keeps the current score."))
    reason = forms.CharField(widget=forms.Textarea(attrs={"rows": 3}), max_length=2000,
                             help_text=_("Required: it is kept with your name and the time."))

    def __init__(self, *args, result: Result | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.result = result
        if result is not None and result.attempt.status == AttemptStatus.REJECTED:
            self.fields["passed"].choices = [("0", _("Not passed"))]
            self.fields["passed"].help_text = _("A rejected attempt cannot be made a pass.")

    def clean_reason(self) -> str:
        reason = self.cleaned_data["reason"].strip()
        if not reason:
            raise ValidationError(_("Give the reason for changing the grade."))
        return reason

    def clean(self) -> dict:
        cleaned = super().clean()
        if self.result is not None:
            problem = result_override_problem(self.result, passed=cleaned.get("passed"))
            if problem is not None:
                self.add_error(*problem)
        return cleaned


class AttemptCancelForm(forms.Form):
    """Cancel a launched attempt; the reason is kept on the attempt."""

    reason = forms.CharField(label=_("Why cancel it"), max_length=500,
                             help_text=_("Kept with the attempt, with your name and the time."))

    def clean_reason(self) -> str:
        reason = self.cleaned_data["reason"].strip()
        if not reason:
            raise ValidationError(_("Give the reason for cancelling."))
        return reason


class AttemptCommentForm(forms.Form):
    """An instructor's comment on an attempt (shown to the student and in the report)."""

    text = forms.CharField(label=_("Comment"), max_length=4000, strip=True,
                           widget=forms.Textarea(attrs={"rows": 3}),
                           help_text=_("Seen by the student and printed in the attempt report."))
