"""Open Badges pages: a certificate's credential, the issuer's DID document, the status list,
and the public credential check.

The credential is served to those who may see the certificate (``lms.certification.selectors``),
404 to anyone else, like its PDF. The DID document and the status list are public: verifiers
need them. The check page needs no login; like the code verification page it is rate-limited
per client address (the same counter) and kept out of search engines and caches.
"""

from __future__ import annotations

import json
from typing import Any

from django.contrib.auth.decorators import login_required
from django.http import Http404, HttpRequest, HttpResponse
from django.shortcuts import render
from django.utils.cache import patch_cache_control
from django.views.decorators.http import require_GET, require_http_methods

from lms.badges.credentials import certificate_credential, credential_verify
from lms.badges.forms import CredentialCheckForm
from lms.badges.issuer import did_document
from lms.badges.services import badges_key_current
from lms.badges.status import status_list_credential
from lms.certification import ratelimit
from lms.certification.selectors import certificate_for_viewer

CREDENTIAL_TYPE = "application/vc+ld+json"


def _json(document: dict[str, Any], content_type: str) -> HttpResponse:
    return HttpResponse(json.dumps(document, indent=2, ensure_ascii=False), content_type=content_type)


@login_required
@require_GET
def certificate_credential_download(request: HttpRequest, code: str) -> HttpResponse:
    """The certificate's OpenBadgeCredential as a file to save or import into a wallet."""
    certificate = certificate_for_viewer(request.user, code)
    if certificate is None:
        raise Http404("No such certificate among those you may see.")
    response = _json(certificate_credential(certificate), CREDENTIAL_TYPE)
    response["Content-Disposition"] = f'attachment; filename="certificate-{certificate.code}.credential.json"'
    patch_cache_control(response, private=True, no_store=True)
    return response


@require_GET
def did_json(request: HttpRequest) -> HttpResponse:
    """The issuer's DID document (did:web), listing every signing key, retired ones too."""
    badges_key_current()  # a verifier may come before the first credential: publish a key
    response = _json(did_document(), "application/did+json")
    response["Access-Control-Allow-Origin"] = "*"
    return response


@require_GET
def status_list(request: HttpRequest, number: int) -> HttpResponse:
    """The revocation status list credential (only list 1 exists)."""
    if number != 1:
        raise Http404("There is one status list, number 1.")
    response = _json(status_list_credential(), CREDENTIAL_TYPE)
    response["Access-Control-Allow-Origin"] = "*"
    patch_cache_control(response, no_cache=True, max_age=0)
    return response


@require_http_methods(["GET", "POST"])
def credential_check(request: HttpRequest) -> HttpResponse:
    """A form to upload or paste a credential; POST says whether it is valid, and why not."""
    context: dict[str, Any] = {"form": CredentialCheckForm()}
    status = 200
    if request.method == "POST":
        refused = ratelimit.verify_lookup_refused(request)
        if refused is not None:
            return refused
        form = CredentialCheckForm(request.POST, request.FILES)
        if form.is_valid():
            context["check"] = credential_verify(form.cleaned_data["document"])
        else:
            context["form"] = form
            status = 400
    response = render(request, "badges/credential_check.html", context, status=status)
    response["X-Robots-Tag"] = "noindex, nofollow"
    patch_cache_control(response, no_store=True, max_age=0)
    return response
