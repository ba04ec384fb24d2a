"""Requirements and ending conditions in plain words, with units a student reads.

The metric registry stores ratios as 0..1 and volumes in m³; students read percentages and
"at least 70 %". Everything the LMS prints about a rule goes through here, so the admin, the
assignment page and the results speak the same way, in the active language (Django's): the
sentences are in the LMS's catalogue, the metric descriptions in the simulator's
(``simulator.i18n``), where the station's HUD finds them too.
"""

from __future__ import annotations

from django.utils.formats import get_format, number_format
from django.utils.translation import get_language, gettext_lazy, gettext_noop
from django.utils.translation import gettext as _

from simulator import i18n, metrics

UNIT_LABELS = {"s": "s", "m3": "m³", "m3/h": "m³/h", "mm": "mm", "m": "m", "deg": "°", "ratio": "%",
               "pct": "%", "count": "", "score": ""}

# "%(title)s" is a metric's description, "%(value)s" a value with its unit.
_REQUIREMENT_WORDS = {
    ">=": gettext_lazy("%(title)s: at least %(value)s"),
    ">": gettext_lazy("%(title)s: more than %(value)s"),
    "<=": gettext_lazy("%(title)s: at most %(value)s"),
    "<": gettext_lazy("%(title)s: less than %(value)s"),
    "==": gettext_lazy("%(title)s: exactly %(value)s"),
}
_ENDING_WORDS = {
    ">=": gettext_lazy("Ends when %(title)s reaches %(value)s"),
    ">": gettext_lazy("Ends when %(title)s passes %(value)s"),
    "<=": gettext_lazy("Ends when %(title)s falls to %(value)s"),
    "<": gettext_lazy("Ends when %(title)s falls below %(value)s"),
    "==": gettext_lazy("Ends when %(title)s equals %(value)s"),
}

REGION_WORDS = {"invert": gettext_lazy("the invert"), "left_wall": gettext_lazy("the left wall"),
                "right_wall": gettext_lazy("the right wall"), "crown": gettext_lazy("the crown"),
                "face": gettext_lazy("the face")}
# A metric over a region: "Thinnest concrete anywhere in the region on the crown".
_ON_REGION = gettext_lazy("%(title)s on %(region)s")


def unit_label(metric: metrics.Metric) -> str:
    """The unit as printed next to a value: "%" for ratios, "m³" for volumes, "" for counts."""
    return UNIT_LABELS.get(metric.unit, metric.unit)


def metric_choice_label(metric: metrics.Metric) -> str:
    """The admin dropdown's label: name, unit and what it measures."""
    unit = {"ratio": "ratio 0–1", "count": "count", "score": "score −1…1"}.get(metric.unit, metric.unit)
    return f"{metric.name} [{unit}] — {metric.description}"


def metric_choices() -> list[tuple[str, str]]:
    """Every registered metric as ``(name, label)`` for a choices field."""
    return [(metric.name, metric_choice_label(metric)) for metric in metrics.METRICS]


def format_value(metric_name: str, value: float | None) -> str:
    """``value`` in the metric's display unit: ``0.7`` ratio -> ``"70 %"``, ``2`` m3 -> ``"2 m³"``."""
    if value is None:
        return "—"
    return _decimal_point(_format_value(metric_name, value))


def _decimal_point(text: str) -> str:
    """``text`` with the decimal separator of the active language (Swedish writes "2,5 m³")."""
    separator = get_format("DECIMAL_SEPARATOR")
    return text if separator == "." else text.replace(".", separator)


def _format_value(metric_name: str, value: float) -> str:
    metric = metrics.get(metric_name)
    if metric.unit == "ratio":
        text = f"{value * 100:.4g} %"
    elif metric.unit == "pct":
        text = f"{value:.4g} %"
    elif metric.integer:
        text = f"{value:.0f}"
    else:
        text = f"{value:.4g}"
        unit = unit_label(metric)
        if unit:
            text += unit if unit == "°" else f" {unit}"
    return text


def metric_description(metric: metrics.Metric) -> str:
    """The metric's description in the active language (the simulator's catalogue)."""
    return i18n.translation(get_language() or i18n.SOURCE_LANGUAGE).gettext(metric.description)


def metric_title(metric_name: str) -> str:
    """A short title for a metric: its description without the final full stop."""
    return metric_description(metrics.get(metric_name)).rstrip(".")


def region_words(region: str) -> str:
    """A region as a sentence names it: ``"the crown"``; an unknown one by its name."""
    words = REGION_WORDS.get(region)
    return str(words) if words is not None else region.replace("_", " ")


def _titled(metric_name: str, region: str | None, *, lower: bool = False) -> str:
    title = metric_title(metric_name)
    if lower:
        title = title[:1].lower() + title[1:]
    if not region:
        return title
    return _ON_REGION % {"title": title, "region": region_words(region)}


def requirement_sentence(metric_name: str, op: str, value: float, region: str | None = None) -> str:
    """``"Share of the sprayed concrete that stayed on the surface: at least 70 %"``; a count
    held at zero reads ``"...: none"``."""
    title = _titled(metric_name, region)
    if metrics.get(metric_name).integer and value == 0 and op in ("<=", "=="):
        return _("%(title)s: none") % {"title": title}
    return _REQUIREMENT_WORDS[op] % {"title": title, "value": format_value(metric_name, value)}


def ending_sentence(metric_name: str, op: str, value: float, region: str | None = None) -> str:
    """``"Ends when concrete pumped out of the nozzle reaches 2 m³"``."""
    return _ENDING_WORDS[op] % {"title": _titled(metric_name, region, lower=True),
                                "value": format_value(metric_name, value)}


_ENDED_WORDS = {
    ">=": gettext_lazy("%(title)s reached %(value)s"),
    ">": gettext_lazy("%(title)s passed %(value)s"),
    "<=": gettext_lazy("%(title)s fell to %(value)s"),
    "<": gettext_lazy("%(title)s fell below %(value)s"),
    "==": gettext_lazy("%(title)s reached %(value)s"),
}


def ended_sentence(metric_name: str, op: str, value: float, region: str | None = None) -> str:
    """An ending condition that was reached: ``"Concrete pumped out of the nozzle reached 2 m³"``."""
    return _ENDED_WORDS[op] % {"title": _titled(metric_name, region), "value": format_value(metric_name, value)}


def failed_for_good_sentence(metric_name: str, op: str, value: float, region: str | None,
                             current: float | None) -> str:
    """A requirement that could no longer be met, and the value that settled it:
    ``"Times the boom ran into the rock: none — could no longer be met (reached 2)"``."""
    return _("%(requirement)s — could no longer be met (reached %(value)s)") % {
        "requirement": requirement_sentence(metric_name, op, value, region),
        "value": format_value(metric_name, current)}


# The stops a station reports in words (simulator.session.OPERATOR_ENDED, the grader's own); a
# stop in other words is shown as the station wrote it.
_STOP_WORDS = (gettext_noop("ended by the operator"), gettext_noop("ended before an ending condition was reached"),
               gettext_noop("ended by an instructor"))


def stop_sentence(stopped: str) -> str:
    """A stop from outside, already in words (``"ended by the operator"``), as a sentence."""
    stopped = _(stopped)
    return stopped[:1].upper() + stopped[1:]


def _rounded(value: float, places: int) -> str:
    """``value`` to ``places`` decimals in the active language's format, rounded as Python's
    ``format`` rounds it (the English summary is written with f-strings): Django's
    ``number_format`` cuts a float's digits off rather than rounding them, so 0.55 s would read
    0.5 here and 0.6 in the stored summary."""
    return number_format(round(value, places), places)


def verification_summary(verification) -> str:
    """What the replay of an attempt found (an ``assignments.models.Verification``), in the
    active language: made again from the record's figures, as ``assignments.verification``
    wrote it in English when it ran; a log that could not be replayed says why as stored (in
    the active language where its words are in the catalogue)."""
    other = verification.other_build
    if verification.verified:
        found = (_("and reproduced every statistic the station reported and its thickness field")
                 if verification.result.thickness_field
                 else _("and reproduced every statistic the station reported"))
        text = _("The server replayed the %(steps)s steps (%(session)s s) of the session log in %(replay)s s %(found)s.") % {
            "steps": number_format(verification.steps, force_grouping=True),
            "session": _rounded(verification.session_s, 0), "replay": _rounded(verification.replay_s, 1),
            "found": found}
        return text + (" " + _("The log was recorded by another build: %(build)s.") % {"build": other} if other else "")
    if verification.differences:
        differences = verification.differences
        more = len(differences) - 5
        text = _("The replay does not reproduce what the station reported: %(names)s.") % {
            "names": ", ".join(dict.fromkeys(d["key"] for d in differences[:5]))
            + (" " + _("and %(more)s more") % {"more": more} if more > 0 else "")}
        return text + (" " + _("Note: %(build)s.") % {"build": other} if other else "")
    return _(verification.summary)
