"""Project-level views: the landing page and the health endpoint."""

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
