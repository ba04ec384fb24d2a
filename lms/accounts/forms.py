"""The form of a user's own profile: the language SOE speaks to them in."""

from __future__ import annotations

from django import forms
from django.conf import settings
from django.utils.translation import gettext_lazy as _


class LanguageForm(forms.Form):
    language = forms.ChoiceField(
        label=_("Language"),
        required=False,
        choices=[("", _("As my browser asks"))] + list(settings.LANGUAGES),
        help_text=_("Pages, PDF reports and certificates are made in this language."),
    )
