"""Forms of the course pages and of the admin's CSV enrolment."""

from __future__ import annotations

from django import forms
from django.core.exceptions import ValidationError
from django.forms import BaseInlineFormSet
from django.utils.translation import gettext_lazy as _

from lms.courses.selectors import PaperQuestion
from lms.courses.services import CSV_COLUMNS, CSV_MAX_BYTES, NOT_ON_PAPER


class EnrolmentCsvForm(forms.Form):
    """The file to preview, and the organisation whose students it names."""

    organisation = forms.ModelChoiceField(queryset=None, help_text=(
        "The file names students of this organisation; accounts for the other names are created here."))
    file = forms.FileField(help_text=f"CSV (UTF-8) with a header line; columns: {', '.join(CSV_COLUMNS)} "
                                     "(only username is required).")

    def __init__(self, *args, organisations, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.fields["organisation"].queryset = organisations

    def clean_file(self):
        upload = self.cleaned_data["file"]
        if upload.size > CSV_MAX_BYTES:
            raise ValidationError(f"The file is larger than {CSV_MAX_BYTES // 1000} kB.")
        return upload


class EnrolmentCsvConfirmForm(forms.Form):
    """The confirmation of a previewed plan, naming it by its digest."""

    plan = forms.RegexField(regex=r"^[0-9a-f]{64}$", widget=forms.HiddenInput)


class OptionFormSet(BaseInlineFormSet):
    """A question's options: at least two, exactly one of them correct."""

    def clean(self) -> None:
        super().clean()
        kept = [form for form in self.forms
                if form.cleaned_data and not form.cleaned_data.get("DELETE", False)]
        if len(kept) < 2:
            raise ValidationError(_("A question needs at least two options."))
        correct = sum(1 for form in kept if form.cleaned_data.get("correct"))
        if correct != 1:
            raise ValidationError(_("Mark exactly one option as correct (%(correct)s are marked).") % {"correct": correct})


NOT_OPEN = _("This paper is no longer open: it was submitted already, or a newer one was drawn. "
             "Nothing was recorded.")


class QuizForm(forms.Form):
    """One radio group per question of a paper, in the paper's order; the field of question ``q``
    is ``question_<q.pk>``, and the hidden ``paper`` names the try the answers are for.

    paper : the questions drawn (``lms.courses.selectors.PaperQuestion``)
    attempt_id : the open try; a form posted for another is refused
    disabled : render only, for an instructor's preview
    """

    paper = forms.IntegerField(widget=forms.HiddenInput, required=False)

    def __init__(self, *args, paper: list[PaperQuestion], attempt_id: int | None = None,
                 disabled: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.questions = [entry.question for entry in paper]
        self.attempt_id = attempt_id
        self.fields["paper"].initial = attempt_id
        for number, entry in enumerate(paper, 1):
            self.fields[f"question_{entry.question.pk}"] = forms.TypedChoiceField(
                label=f"{number}. {entry.question.text}", coerce=int, widget=forms.RadioSelect,
                choices=[(option.pk, option.text) for option in entry.options], disabled=disabled,
                error_messages={"required": _("Choose one answer."),
                                "invalid_choice": _("That is not one of this question's answers.")},
            )

    def clean(self) -> dict:
        cleaned = super().clean()
        # Django ignores fields it does not know; a forged answer to another question must not
        # pass unnoticed.
        if any(key.startswith("question_") and key not in self.fields for key in self.data):
            raise ValidationError(NOT_ON_PAPER)
        if self.attempt_id is None or cleaned.get("paper") != self.attempt_id:
            raise ValidationError(NOT_OPEN)
        return cleaned

    def answers(self) -> dict[int, int]:
        """Question id -> chosen option id (after ``is_valid()``)."""
        return {question.pk: self.cleaned_data[f"question_{question.pk}"] for question in self.questions}
