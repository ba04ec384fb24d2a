"""The IRIs of SOE's xAPI extensions resolve: each answers what it holds, in which unit."""

from __future__ import annotations

from django.http import Http404, HttpRequest, JsonResponse
from django.views.decorators.http import require_GET

from lms.xapi.statements import extension_description


@require_GET
def extension_detail(request: HttpRequest, name: str) -> JsonResponse:
    """Public (an IRI must resolve for whoever reads a statement): ``{"name", "iri", "unit",
    "description"}``; 404 for a name SOE does not use."""
    description = extension_description(name)
    if description is None:
        raise Http404("SOE has no xAPI extension of that name.")
    return JsonResponse(description)
