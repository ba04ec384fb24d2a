"""Certificate pages: the public verification page, my certificates, one certificate, its PDF.

The verification pages need no login and show only the status, the holder's name, the course
and the dates. They are rate-limited per client address (``lms.certification.ratelimit``),
kept out of search engines and caches, and answer an unknown code with one page whatever was
asked (404), so that they never tell a near miss from a wild guess. The other pages are for the
people who may see the certificate (``lms.certification.selectors``); to anyone else a code
answers 404, exactly like a code that does not exist. Revoking and renewing need an instructor
of the holder's organisation (403 for the others who may see it).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import wraps

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied, ValidationError
from django.core.paginator import Paginator
from django.http import Http404, HttpRequest, HttpResponse, HttpResponseBadRequest
from django.shortcuts import redirect, render
from django.urls import reverse
from django.utils import timezone
from django.utils.cache import patch_cache_control
from django.utils.translation import gettext as _
from django.views.decorators.http import require_GET, require_POST

from lms.accounts.selectors import user_is_company_admin, user_is_instructor
from lms.certification import ratelimit, selectors, services
from lms.certification.codes import code_normalise
from lms.certification.forms import RevokeForm, StatusFilterForm, VerifyForm
from lms.certification.models import Certificate, CertificateStatus
from lms.certification.wording import certificate_pdf_bytes, key_figures_line, status_words

PAGE_SIZE = 50
PDF_SIZES = {"a4": "A4", "letter": "letter"}


def _public(view: Callable[..., HttpResponse]) -> Callable[..., HttpResponse]:
    """Marks a public page's every answer not to be indexed, cached or stored."""

    @wraps(view)
    def wrapped(request: HttpRequest, *args, **kwargs) -> HttpResponse:
        response = view(request, *args, **kwargs)
        response["X-Robots-Tag"] = "noindex, nofollow"
        patch_cache_control(response, no_store=True, max_age=0)
        return response

    return wrapped


@require_GET
@_public
def verify(request: HttpRequest) -> HttpResponse:
    """The form to enter a code; a submitted code goes to its verification page."""
    if "code" not in request.GET:
        return render(request, "certification/verify.html", {"form": VerifyForm()})
    form = VerifyForm(request.GET)
    if not form.is_valid():
        return render(request, "certification/verify.html", {"form": form}, status=400)
    typed = form.cleaned_data["code"]
    # A code that cannot be one still gets its page (the same "no certificate" page as any).
    code = code_normalise(typed) or "".join(ch for ch in typed if ch.isalnum())[:32] or "-"
    return redirect("certification:verify_code", code=code)


@require_GET
@_public
def verify_code(request: HttpRequest, code: str) -> HttpResponse:
    """What the certificate with ``code`` is now, in a few facts; 404 with the same page for
    any code that names none; 429 past the rate limit."""
    refused = ratelimit.verify_lookup_refused(request)
    if refused is not None:
        return refused
    certificate = selectors.certificate_by_code(code)
    if certificate is None:
        return render(request, "certification/verify.html", {"form": VerifyForm(), "unknown": True}, status=404)
    return render(request, "certification/verify.html", {
        "form": VerifyForm(), "certificate": certificate, "status": certificate.status,
        "status_words": status_words(certificate), "valid": certificate.status == CertificateStatus.VALID,
    })


@login_required
@require_GET
def certificate_list(request: HttpRequest) -> HttpResponse:
    """My certificates; for instructors and company admins also those of their organisations,
    filtered by status, with the ones expiring within 90 days first."""
    user = request.user
    context: dict = {"mine": selectors.certificates_of(user), "today": timezone.localdate()}
    if user_is_instructor(user) or user_is_company_admin(user):
        form = StatusFilterForm(request.GET or None)
        scoped = selectors.certificates_visible_to(user).exclude(holder=user).order_by(
            "holder__last_name", "holder__username", "-issued_at", "-pk")
        if form.is_valid() and form.cleaned_data["status"]:
            scoped = scoped.filter(selectors.status_filter(form.cleaned_data["status"], context["today"]))
        page = Paginator(scoped, PAGE_SIZE).get_page(request.GET.get("page"))
        context.update(scope=True, form=form, page=page,
                       expiring=selectors.certificates_expiring(user).exclude(holder=user))
    return render(request, "certification/certificate_list.html", context)


def _visible_or_404(request: HttpRequest, code: str) -> Certificate:
    certificate = selectors.certificate_for_viewer(request.user, code)
    if certificate is None:
        raise Http404("No such certificate among those you may see.")
    return certificate


@login_required
@require_GET
def certificate_detail(request: HttpRequest, code: str) -> HttpResponse:
    """One certificate: what it certifies, its status, its PDF; revoke and renew for its instructors."""
    certificate = _visible_or_404(request, code)
    manageable = certificate.is_current and selectors.certificate_manageable_by(certificate, request.user)
    return render(request, "certification/certificate_detail.html", {
        "certificate": certificate, "status_words": status_words(certificate), "status": certificate.status,
        "manageable": manageable, "revoke_form": RevokeForm(),
        "passed": [{**entry, "figures": key_figures_line(entry)} for entry in certificate.passed],
    })


def _managed_or_refused(request: HttpRequest, code: str) -> Certificate:
    certificate = _visible_or_404(request, code)
    if not selectors.certificate_manageable_by(certificate, request.user):
        raise PermissionDenied("Only the instructors of the holder's organisation may change a certificate.")
    return certificate


@login_required
@require_POST
def certificate_revoke(request: HttpRequest, code: str) -> HttpResponse:
    certificate = _managed_or_refused(request, code)
    form = RevokeForm(request.POST)
    if not form.is_valid():
        messages.error(request, " ".join(error for errors in form.errors.values() for error in errors))
        return redirect("certification:detail", code=certificate.code)
    try:
        services.certificate_revoke(certificate=certificate, by=request.user, reason=form.cleaned_data["reason"])
    except ValidationError as error:
        messages.error(request, " ".join(error.messages))
    else:
        messages.success(request, _("Certificate %(code)s is revoked; its verification page says so.") % {"code": certificate.code})
    return redirect("certification:detail", code=certificate.code)


@login_required
@require_POST
def certificate_renew(request: HttpRequest, code: str) -> HttpResponse:
    certificate = _managed_or_refused(request, code)
    try:
        new = services.certificate_renew(certificate=certificate, by=request.user)
    except ValidationError as error:
        messages.error(request, " ".join(error.messages))
        return redirect("certification:detail", code=certificate.code)
    messages.success(request, _("Renewed: certificate %(new)s replaces %(old)s.") % {"new": new.code, "old": certificate.code})
    return redirect("certification:detail", code=new.code)


@login_required
@require_GET
def certificate_pdf(request: HttpRequest, code: str) -> HttpResponse:
    """The certificate as a PDF, ``?size=a4`` (the default) or ``letter``."""
    certificate = _visible_or_404(request, code)
    size = PDF_SIZES.get(request.GET.get("size", "a4").lower())
    if size is None:
        return HttpResponseBadRequest("The page size must be a4 or letter.", content_type="text/plain")
    verify_url = request.build_absolute_uri(reverse("certification:verify_code", args=[certificate.code]))
    response = HttpResponse(certificate_pdf_bytes(certificate, verify_url=verify_url, page_size=size),
                            content_type="application/pdf")
    response["Content-Disposition"] = f'inline; filename="certificate-{certificate.code}.pdf"'
    return response
