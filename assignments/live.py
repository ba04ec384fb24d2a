"""What the live pages are told about attempts and stations, and the notifications that tell them.

The attempt page (``/ws/attempts/<id>/``) and the instructor's monitor (``/ws/monitor/``) get
their records from here: :func:`attempt_info` and :func:`station_info` build the frames'
``attempt`` and ``station`` objects (the shapes ``docs/station-protocol.md`` lists), and
:func:`attempt_status_publish` / :func:`station_status_publish` tell the watchers after a
service has written a change. Live figures do not come through here: the station consumer
streams them, coalesced (``lms.live.fanout``). Everything sent from here is also what a page
reads when it connects, so a notification lost by the channel layer costs a moment's
staleness, never a wrong record.
"""

from __future__ import annotations

from typing import Any

from django.urls import reverse

from assignments.live_view import attempt_requirement_texts, station_state
from assignments.models import Attempt
from assignments.selectors import attempt_open_on
from lms.stations.live import attempt_group, monitor_group, publish
from lms.stations.models import Station


def _result_info(attempt: Attempt) -> dict[str, Any] | None:
    result = getattr(attempt, "result", None) if attempt.pk else None
    if result is None:
        return None
    return {"score": result.final_score, "passed": result.final_passed, "reason": result.reason}


def attempt_info(attempt: Attempt, *, ended_reason: str | None = None) -> dict[str, Any]:
    """The ``attempt`` object of the attempt page's frames."""
    scenario = attempt.version.to_scenario()
    return {
        "id": attempt.pk,
        "status": attempt.status,
        "status_display": attempt.get_status_display(),
        "station": attempt.station.name if attempt.station_id else None,
        "assignment": attempt.version.assignment.title,
        "requirements": attempt_requirement_texts(attempt),
        "time_limit_s": scenario.time_limit_s,
        "ended_reason": ended_reason,
        "result": _result_info(attempt),
        "url": reverse("assignments:attempt_detail", args=[attempt.pk]),
    }


def station_info(station: Station, attempt: Attempt | None | bool = True) -> dict[str, Any]:
    """The ``station`` object of the monitor's frames, without live figures.

    attempt : the station's open attempt if the caller has it (None: it has none), True to look
    """
    if attempt is True:
        attempt = attempt_open_on(station)
    state = station_state(station, attempt)
    return {
        "id": station.pk,
        "name": station.name,
        "organisation": station.organisation.name,
        "state": state,
        "last_seen": station.last_seen_at.isoformat() if station.last_seen_at else None,
        "software_version": station.software_version,
        "attempt": None if attempt is None else {
            "id": attempt.pk,
            "student": attempt.student.get_full_name() or attempt.student.get_username(),
            "assignment": attempt.version.assignment.title,
            "status": attempt.status,
            "status_display": attempt.get_status_display(),
            "url": reverse("assignments:attempt_detail", args=[attempt.pk]),
        },
    }


def station_status_publish(station: Station) -> None:
    """Tell the station's organisation's monitors its state now (after the transaction)."""
    frame = {"type": "monitor.update", "stations": [station_info(station)]}
    publish(monitor_group(station.organisation_id), {"type": "monitor.forward", "frame": frame})


def attempt_status_publish(attempt: Attempt, *, ended_reason: str | None = None) -> None:
    """Tell the attempt's watchers, and its station's monitors, its status now."""
    frame = {"type": "attempt.status", "attempt": attempt_info(attempt, ended_reason=ended_reason)}
    publish(attempt_group(attempt.pk), {"type": "attempt.forward", "frame": frame})
    if attempt.station_id is not None:
        station_status_publish(attempt.station)
