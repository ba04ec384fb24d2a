"""The records filter as a form: its choices are only what the viewer may see.

An organisation, course or person id that is not among the viewer's choices is a form error
("Select a valid choice"), so a foreign id never reaches a query; and were it to,
:func:`lms.records.selectors.records_for` would still keep to the viewer's scope.
"""

from __future__ import annotations

from django import forms
from django.utils.translation import gettext_lazy as _

from lms.certification.models import CertificateStatus
from lms.records.models import ExportFormat
from lms.records.selectors import (
    RecordFilter,
    Viewer,
    records_courses,
    records_organisations,
    records_people,
)

FILTER_FIELDS = ("organisation", "course", "status", "issued_from", "issued_to", "person")


class PersonChoiceField(forms.ModelChoiceField):
    def label_from_instance(self, obj) -> str:
        name = obj.get_full_name()
        return f"{name} ({obj.get_username()})" if name else obj.get_username()


class RecordFilterForm(forms.Form):
    organisation = forms.ModelChoiceField(label=_("Organisation"), queryset=None, required=False,
                                          empty_label=_("All organisations"))
    course = forms.ModelChoiceField(label=_("Course"), queryset=None, required=False, empty_label=_("All courses"))
    status = forms.ChoiceField(label=_("Status"), required=False,
                               choices=[("", _("Any status")), *CertificateStatus.choices])
    issued_from = forms.DateField(label=_("Issued from"), required=False,
                                  widget=forms.DateInput(attrs={"type": "date"}))
    issued_to = forms.DateField(label=_("Issued to"), required=False, widget=forms.DateInput(attrs={"type": "date"}))
    person = PersonChoiceField(label=_("Person"), queryset=None, required=False, empty_label=_("Everyone"))

    def __init__(self, viewer: Viewer, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.fields["organisation"].queryset = records_organisations(viewer)
        self.fields["course"].queryset = records_courses(viewer)
        self.fields["person"].queryset = records_people(viewer)

    def clean(self) -> dict:
        cleaned = super().clean()
        first, last = cleaned.get("issued_from"), cleaned.get("issued_to")
        if first and last and first > last:
            raise forms.ValidationError(_("The first day of issue is after the last."))
        return cleaned

    def record_filter(self) -> RecordFilter:
        """The filter of a valid form."""
        data = self.cleaned_data
        return RecordFilter(
            organisation_ids=(data["organisation"].pk,) if data.get("organisation") else (),
            course_id=data["course"].pk if data.get("course") else None, status=data.get("status") or "",
            issued_from=data.get("issued_from"), issued_to=data.get("issued_to"),
            person_id=data["person"].pk if data.get("person") else None)


class ExportForm(RecordFilterForm):
    """The filter of the page, and which export of it."""

    format = forms.ChoiceField(choices=ExportFormat.choices)
    include_reports = forms.BooleanField(label=_("Include attempt reports"), required=False)
