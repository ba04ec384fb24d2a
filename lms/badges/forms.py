"""The form of the credential check: a credential file to upload, or its text pasted."""

from __future__ import annotations

import json
from typing import Any

from django import forms
from django.utils.translation import gettext_lazy as _

MAX_CREDENTIAL_BYTES = 256 * 1024
SIZE_WORDS = "256 KB"


class CredentialCheckForm(forms.Form):
    file = forms.FileField(label=_("Credential file"), required=False,
                           help_text=_("The .json file of an Open Badge, as downloaded from SOE or a wallet."))
    pasted = forms.CharField(label=_("Or paste the credential"), required=False, strip=True,
                             widget=forms.Textarea(attrs={"rows": 10, "spellcheck": "false"}))

    def clean_file(self):
        upload = self.cleaned_data.get("file")
        if upload is not None and upload.size > MAX_CREDENTIAL_BYTES:
            raise forms.ValidationError(_("The file is larger than %(size)s; a credential is far smaller. "
                                          "Check that it is the credential file.") % {"size": SIZE_WORDS})
        return upload

    def clean_pasted(self):
        pasted = self.cleaned_data.get("pasted", "")
        if len(pasted.encode("utf-8")) > MAX_CREDENTIAL_BYTES:
            raise forms.ValidationError(_("The pasted text is larger than %(size)s; a credential is far smaller.")
                                        % {"size": SIZE_WORDS})
        return pasted

    def clean(self) -> dict[str, Any]:
        cleaned = super().clean()
        if self.errors:
            return cleaned
        upload, pasted = cleaned.get("file"), cleaned.get("pasted")
        if upload is not None and pasted:
            raise forms.ValidationError(_("Upload a file or paste the credential, not both."))
        if upload is None and not pasted:
            raise forms.ValidationError(_("Upload a credential file or paste its text."))
        if upload is not None:
            try:
                pasted = upload.read().decode("utf-8-sig")
            except UnicodeDecodeError as error:
                raise forms.ValidationError(_("The file is not text: a credential is a JSON file.")) from error
        try:
            cleaned["document"] = json.loads(pasted)
        except ValueError as error:
            raise forms.ValidationError(_("This is not JSON (%(error)s, line %(line)s); a credential "
                                          "is a JSON object.") % {"error": error.msg, "line": error.lineno}) from error
        if not isinstance(cleaned["document"], dict):
            raise forms.ValidationError(_("This JSON is not an object; a credential is a JSON object."))
        return cleaned
