"""The account page: a user's own language, and the way to their password change."""

from __future__ import annotations

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.http import HttpRequest, HttpResponse
from django.shortcuts import redirect, render
from django.utils import translation
from django.utils.translation import gettext as _
from django.views.decorators.http import require_http_methods

from lms.accounts.forms import LanguageForm
from lms.accounts.selectors import profile_language
from lms.accounts.services import profile_set_language


@login_required
@require_http_methods(["GET", "POST"])
def account(request: HttpRequest) -> HttpResponse:
    """``/account/``: choose the language (GET shows, POST saves and comes back)."""
    if request.method == "POST":
        form = LanguageForm(request.POST)
        if form.is_valid():
            language = form.cleaned_data["language"]
            profile_set_language(user=request.user, language=language)
            # The confirmation is already in the language just chosen.
            translation.activate(language or translation.get_language_from_request(request))
            messages.success(request, _("Your language is saved."))
            return redirect("accounts:account")
    else:
        form = LanguageForm(initial={"language": profile_language(request.user)})
    return render(request, "registration/account.html", {"form": form})
