"""Forms of the certificate pages: the code to verify, the list's filter, a revocation."""

from __future__ import annotations

from django import forms
from django.utils.translation import gettext_lazy as _

from lms.certification.models import CertificateStatus
from lms.certification.services import REVOKE_REASON_MAX


class VerifyForm(forms.Form):
    code = forms.CharField(label=_("Certificate code"), max_length=64, strip=True,
                           help_text=_("As printed on the certificate, e.g. K7QF-3MZP-W2AD-T6XB-QH4R."),
                           error_messages={"required": _("Enter the code printed on the certificate.")})


class StatusFilterForm(forms.Form):
    status = forms.ChoiceField(label=_("Status"), required=False,
                               choices=[("", _("Any status")), *CertificateStatus.choices])


class RevokeForm(forms.Form):
    reason = forms.CharField(label=_("Reason for revoking"), max_length=REVOKE_REASON_MAX,
                             widget=forms.Textarea(attrs={"rows": 3}),
                             help_text=_("Kept with the certificate's record; never shown on the public page."),
                             error_messages={"required": _("Give the reason for revoking the certificate.")})
