"""Project-level views: the landing page, the health endpoint and the login lockout page."""

from __future__ import annotations

from typing import Any

from axes.helpers import get_client_username, get_cool_off, get_failure_limit
from django.conf import settings
from django.http import HttpRequest, HttpResponse, JsonResponse
from django.shortcuts import render
from django.views.decorators.cache import never_cache
from django.views.decorators.http import require_GET

from lms.health import health


@require_GET
def home(request: HttpRequest) -> HttpResponse:
    return render(request, "home.html")


@never_cache
@require_GET
async def healthz(request: HttpRequest) -> JsonResponse:
    """JSON state of the database and the channel layer: 200 when both work, 503 otherwise."""
    report = await health()
    return JsonResponse(report, status=200 if report["status"] == "ok" else 503)


def login_locked_out(request: HttpRequest, response: Any = None, credentials: Any = None) -> HttpResponse:
    """The page of a refused login while django-axes holds a lockout (``AXES_LOCKOUT_CALLABLE``).

    Status 429; says for how long, and who can lift it. It reads the same for a username that
    exists and one that does not.
    """
    if not isinstance(credentials, dict):
        # axes' async middleware passes the credentials in the response's place
        credentials = response if isinstance(response, dict) else None
    cool_off = get_cool_off(request)
    context = {
        "username": get_client_username(request, credentials) or "",
        "failure_limit": get_failure_limit(request, credentials),
        "cool_off_minutes": round(cool_off.total_seconds() / 60) if cool_off else None,
    }
    return render(request, "registration/locked_out.html", context, status=settings.AXES_HTTP_RESPONSE_CODE)
