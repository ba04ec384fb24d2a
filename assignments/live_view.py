"""What the live pages read: the key figures, an attempt page's live panel, the monitor's rows.

The key figures are the few statistics a student and an instructor watch while a session runs.
:data:`KEY_FIGURES` is the one list of them: the pages pass it to their scripts with
:func:`key_figures_json`, as JSON in a ``data-config`` attribute (the scripts never name a
metric themselves), and the monitor's
websocket consumer picks the statistics it forwards from the same tuple.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from django.utils.translation import gettext_lazy as _

from assignments.models import OPEN_STATUSES, Attempt, AttemptStatus
from assignments.selectors import attempt_endable_by
from assignments.wording import metric_description, requirement_sentence, unit_label
from lms.accounts.selectors import AnyUser
from lms.stations.models import Station
from lms.stations.selectors import stations_managed_by
from simulator import metrics

KEY_FIGURES: tuple[metrics.Metric, ...] = (
    metrics.ADHESION_RATIO,
    metrics.WASTE_RATIO,
    metrics.THICKNESS_MEAN_MM,
    metrics.COVERAGE_RATIO,
    metrics.SPRAYED_M3,
    metrics.TIME_S,
)

# Column headings: the registry's descriptions are sentences, too long for a figure's label.
_SHORT_LABELS: dict[str, str] = {
    metrics.ADHESION_RATIO.name: _("Adhesion"),
    metrics.WASTE_RATIO.name: _("Waste"),
    metrics.THICKNESS_MEAN_MM.name: _("Mean thickness"),
    metrics.COVERAGE_RATIO.name: _("Coverage"),
    metrics.SPRAYED_M3.name: _("Concrete sprayed"),
    metrics.TIME_S.name: _("Time"),
}

# Decimals shown per unit: a live figure changes several times a second, so it shows only the
# digits a person reads at a glance (whole percent, whole millimetres, litres of concrete).
_DECIMALS: dict[str, int] = {"ratio": 0, "pct": 0, "mm": 0, "m3": 2, "m3/h": 1, "m": 1, "deg": 0,
                             "s": 0, "count": 0, "score": 2}

# The attempt page says "station offline" when its socket is open but no live frame has come
# for this long while the attempt runs: stations stream several times a second (DESIGN §3.5),
# so ten seconds of silence is a lost station, not a slow one.
LIVE_STALE_AFTER_S = 10.0


def metric_display(metric: metrics.Metric) -> dict[str, Any]:
    """How a script prints a value of ``metric``: ``value * scale`` with ``decimals`` decimals,
    then ``unit`` (ratios are stored 0..1 and shown as %)."""
    return {"unit": unit_label(metric), "scale": 100 if metric.unit == "ratio" else 1,
            "decimals": _DECIMALS.get(metric.unit, 2), "seconds": metric.unit == "s"}


def key_figures_json() -> list[dict[str, Any]]:
    """:data:`KEY_FIGURES` for a page's script: ``[{"key", "label", "title", "unit", "scale",
    "decimals", "seconds"}]`` (``key`` is the statistics key; ``title`` the full description)."""
    return [{"key": metric.name, "label": str(_SHORT_LABELS.get(metric.name, metric.name)),
             "title": metric_description(metric).rstrip("."), **metric_display(metric)}
            for metric in KEY_FIGURES]


def attempt_requirement_texts(attempt: Attempt) -> list[str]:
    """The attempt's requirements in plain words, in the order its session evaluates them (the
    order of the live frames' ``requirements``)."""
    return [requirement_sentence(r.metric, r.op, r.value, r.region)
            for r in attempt.version.to_scenario().session_rules().requirements]


def attempt_live_config(attempt: Attempt) -> dict[str, Any]:
    """What the attempt page's script needs (JSON in the panel's ``data-config``): where the socket is, the
    requirements with how to print their values, the key figures and the statuses in which
    the attempt is still live (any other one reloads the page to show the outcome)."""
    scenario = attempt.version.to_scenario()
    requirements = [{"text": text, **metric_display(metrics.get(rule.metric))}
                    for text, rule in zip(attempt_requirement_texts(attempt),
                                          scenario.session_rules().requirements, strict=True)]
    return {
        "attempt_id": attempt.pk,
        "socket_path": f"/ws/attempts/{attempt.pk}/",
        "status": attempt.status,
        "open_statuses": [str(status) for status in OPEN_STATUSES],
        "waiting_status": str(AttemptStatus.LAUNCHED),
        "requirements": requirements,
        "figures": key_figures_json(),
        "time_key": metrics.TIME_S.name,
        "time_limit_s": scenario.time_limit_s,
        "stale_after_s": LIVE_STALE_AFTER_S,
    }


# A station's state on the monitor, in words (the socket sends the keys).
STATION_STATE_LABELS: dict[str, str] = {"offline": _("Offline"), "online": _("Online, free"), "busy": _("Busy")}


def station_state(station: Station, attempt: Attempt | None) -> str:
    """``"offline"``, ``"online"`` or ``"busy"`` (online with an open attempt on it)."""
    if not station.is_online:
        return "offline"
    return "busy" if attempt is not None else "online"


@dataclass(frozen=True)
class MonitorRow:
    """One station on the monitor, as the page first renders it."""

    station: Station
    state: str
    attempt: Attempt | None
    may_end: bool

    @property
    def state_label(self) -> str:
        return str(STATION_STATE_LABELS[self.state])


def monitor_rows(user: AnyUser) -> list[MonitorRow]:
    """Every station of the organisations ``user`` teaches (all for a superuser), with its open
    attempt if it has one and whether ``user`` may end that attempt."""
    stations = list(stations_managed_by(user))
    open_attempts = {attempt.station_id: attempt for attempt in
                     Attempt.objects.filter(station__in=[s.pk for s in stations], status__in=OPEN_STATUSES)
                     .select_related("student", "version__assignment")}
    rows = []
    for station in stations:
        attempt = open_attempts.get(station.pk)
        rows.append(MonitorRow(station=station, state=station_state(station, attempt), attempt=attempt,
                               may_end=attempt is not None and attempt_endable_by(attempt, user)))
    return rows


def monitor_config() -> dict[str, Any]:
    """What the monitor's script needs (JSON in the table's ``data-config``): the socket and the key figures."""
    return {"socket_path": "/ws/monitor/", "figures": key_figures_json(), "time_key": metrics.TIME_S.name,
            "open_statuses": [str(status) for status in OPEN_STATUSES],
            "state_labels": {state: str(label) for state, label in STATION_STATE_LABELS.items()}}
