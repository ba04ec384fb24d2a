"""The instructor's monitor: every station of the organisations they teach, who is on it and how
the session goes, and ending a running attempt from there.

Only instructors (and superusers) open it; students and company admins get 403. An attempt is
ended only by an instructor of its student's organisation: any other attempt is 404 here.
The page is rendered whole on the server; ``static/js/monitor.js`` then keeps it live from the
monitor socket.
"""

from __future__ import annotations

import json

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied, ValidationError
from django.http import Http404, HttpRequest, HttpResponse
from django.shortcuts import redirect, render
from django.urls import reverse
from django.utils.translation import gettext as _
from django.views.decorators.http import require_GET, require_POST

from assignments import services
from assignments.live_view import monitor_config, monitor_rows
from assignments.models import AttemptStatus
from assignments.selectors import attempts_of_students
from lms.accounts.selectors import students_taught_by, user_is_instructor


def _instructor_or_403(request: HttpRequest) -> None:
    if not user_is_instructor(request.user):
        raise PermissionDenied("The monitor is for instructors.")


@login_required
@require_GET
def monitor(request: HttpRequest) -> HttpResponse:
    """The stations table, live once its script connects."""
    _instructor_or_403(request)
    services.attempts_expire()
    # The script builds an end form for a station that becomes busy: it puts the attempt's id
    # in place of this 0.
    config = {**monitor_config(), "end_url": reverse("assignments:monitor_attempt_end", args=[0])}
    return render(request, "monitor/monitor.html", {"rows": monitor_rows(request.user), "config": config,
                                                    "config_json": json.dumps(config)})


@login_required
@require_POST
def monitor_attempt_end(request: HttpRequest, attempt_id: int) -> HttpResponse:
    """End a running attempt (a launched one is cancelled), with a required reason."""
    _instructor_or_403(request)
    attempt = attempts_of_students(students_taught_by(request.user)).filter(pk=attempt_id).first()
    if attempt is None:
        raise Http404("No such attempt among your students'.")
    try:
        ended = services.attempt_end_request(attempt=attempt, by=request.user,
                                             reason=request.POST.get("reason", ""))
    except ValidationError as error:
        messages.error(request, _("Attempt %(number)s was not ended:") % {"number": attempt.pk} + " " + " ".join(error.messages))
    else:
        who = ended.student.get_full_name() or ended.student.get_username()
        where = ended.station.name if ended.station else "its station"
        if ended.status == AttemptStatus.CANCELLED:
            messages.success(request, f"{who}'s attempt had not started yet: it is cancelled.")
        else:
            messages.success(request, f"{where} was asked to end {who}'s session; "
                                      "its results come in and are graded as usual.")
    return redirect("assignments:monitor")
