"""The stations' HTTP side: environment files by content hash, and result uploads.

Both authenticate with the station key in ``Authorization: Station KEY``
(:data:`simulator.station.protocol.KEY_HEADER`) and carry no cookies, so they are exempt from
CSRF. Answers are JSON ``{"status": ...}`` or ``{"error": CODE, "detail": TEXT}``:

=================================  ======================================================
the station sends                  the server answers
=================================  ======================================================
no key, a wrong, rotated or        401 ``key_refused`` (the station keeps its result and
revoked key                        tries again later)
a result for another station's     403 ``not_your_attempt``
attempt
a result for no such attempt       404 ``no_attempt``
a document or part that does not   400 ``bad_upload``
match its SHA-256, a malformed one
the same upload again              200 ``already_stored`` (stored once)
another result for a graded one    409 ``conflict``
a result for a cancelled attempt   410 ``gone``
more than the upload limit         413 (before the body is read: ``lms.middleware``)
=================================  ======================================================
"""

from __future__ import annotations

import logging

from django.http import FileResponse, HttpRequest, HttpResponse, JsonResponse
from django.views.decorators.csrf import csrf_exempt
from django.views.decorators.http import require_GET, require_POST

from assignments import services
from assignments.selectors import environment_file_for_station
from lms.stations.selectors import station_authenticate
from simulator.station import protocol

logger = logging.getLogger(__name__)

ERROR_CODES = {400: "bad_upload", 403: "not_your_attempt", 404: "no_attempt", 409: "conflict", 410: "gone"}


def _station(request: HttpRequest):
    key = protocol.key_from_header(request.headers.get(protocol.KEY_HEADER))
    return station_authenticate(key) if key else None


def _refused() -> JsonResponse:
    return JsonResponse({"error": "key_refused", "detail": "This station's key is not valid: it was "
                         "rotated or revoked, or it is mistyped. Ask an instructor for a new key."}, status=401)


@csrf_exempt
@require_POST
def result_upload(request: HttpRequest, attempt_id: int) -> HttpResponse:
    """``POST /station-api/attempts/<id>/result``: a multipart upload of the result document
    (part ``result``) and its files, with ``X-SOE-Result-SHA256`` naming the document's hash."""
    station = _station(request)
    if station is None:
        return _refused()
    document = request.FILES.get(protocol.UPLOAD_DOCUMENT)
    if document is None:
        return JsonResponse({"error": "bad_upload", "detail": "The upload has no result document."}, status=400)
    files = {name: request.FILES[name].read() for name in request.FILES if name != protocol.UPLOAD_DOCUMENT}
    try:
        result, created = services.attempt_result_store(
            attempt_id=attempt_id, station=station, document=document.read(),
            sha256=request.headers.get("X-SOE-Result-SHA256", ""), files=files)
    except services.UploadRefused as refusal:
        logger.warning("station %s: result for attempt %s refused (%s): %s", station.pk, attempt_id,
                       refusal.status, refusal.detail)
        return JsonResponse({"error": ERROR_CODES.get(refusal.status, "refused"), "detail": refusal.detail},
                            status=refusal.status)
    if created:
        logger.info("station %s: result for attempt %s stored and graded (%.0f)", station.pk, attempt_id,
                    result.score)
    body = {"status": "stored" if created else "already_stored", "attempt": attempt_id,
            "score": result.final_score, "passed": result.final_passed}
    return JsonResponse(body, status=201 if created else 200)


@require_GET
def environment_download(request: HttpRequest, content_hash: str) -> HttpResponse:
    """``GET /station-api/environments/<hash>.npz``: an environment file an assignment of the
    station's organisation (or the shared catalogue) names."""
    station = _station(request)
    if station is None:
        return _refused()
    path = environment_file_for_station(station, content_hash)
    if path is None:
        return JsonResponse({"error": "no_environment",
                             "detail": "No assignment of this station's organisation names that environment."},
                            status=404)
    return FileResponse(path.open("rb"), content_type="application/octet-stream",
                        as_attachment=True, filename=f"{content_hash}.npz")
