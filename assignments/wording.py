"""Requirements and ending conditions in plain words, with units a student reads.

The metric registry stores ratios as 0..1 and volumes in m³; students read percentages and
"at least 70 %". Everything the LMS prints about a rule goes through here, so the admin, the
assignment page and the results speak the same way.
"""

from __future__ import annotations

from simulator import metrics

UNIT_LABELS = {"s": "s", "m3": "m³", "m3/h": "m³/h", "mm": "mm", "m": "m", "deg": "°", "ratio": "%",
               "pct": "%", "count": "", "score": ""}

_OP_WORDS = {">=": "at least", ">": "more than", "<=": "at most", "<": "less than", "==": "exactly"}
_ENDING_WORDS = {">=": "reaches", ">": "passes", "<=": "falls to", "<": "falls below", "==": "equals"}

REGION_WORDS = {"invert": "the invert", "left_wall": "the left wall", "right_wall": "the right wall",
                "crown": "the crown", "face": "the face"}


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


def metric_title(metric_name: str) -> str:
    """A short title for a metric: its description without the final full stop."""
    return metrics.get(metric_name).description.rstrip(".")


def _region_words(region: str | None) -> str:
    if not region:
        return ""
    return f" on {REGION_WORDS.get(region, region.replace('_', ' '))}"


def requirement_sentence(metric_name: str, op: str, value: float, region: str | None = None) -> str:
    """``"Share of the sprayed concrete that stayed on the surface: at least 70 %"``; a count
    held at zero reads ``"...: none"``."""
    if metrics.get(metric_name).integer and value == 0 and op in ("<=", "=="):
        return f"{metric_title(metric_name)}{_region_words(region)}: none"
    return f"{metric_title(metric_name)}{_region_words(region)}: {_OP_WORDS[op]} {format_value(metric_name, value)}"


def ending_sentence(metric_name: str, op: str, value: float, region: str | None = None) -> str:
    """``"Ends when concrete pumped out of the nozzle reaches 2 m³"``."""
    title = metric_title(metric_name)
    return (f"Ends when {title[0].lower()}{title[1:]}{_region_words(region)} "
            f"{_ENDING_WORDS[op]} {format_value(metric_name, value)}")


_ENDED_WORDS = {">=": "reached", ">": "passed", "<=": "fell to", "<": "fell below", "==": "reached"}


def ended_sentence(metric_name: str, op: str, value: float, region: str | None = None) -> str:
    """An ending condition that was reached: ``"Concrete pumped out of the nozzle reached 2 m³"``."""
    return f"{metric_title(metric_name)}{_region_words(region)} {_ENDED_WORDS[op]} {format_value(metric_name, value)}"


def failed_for_good_sentence(metric_name: str, op: str, value: float, region: str | None,
                             current: float | None) -> str:
    """A requirement that could no longer be met, and the value that settled it:
    ``"Times the boom ran into the rock: none — could no longer be met (reached 2)"``."""
    return (f"{requirement_sentence(metric_name, op, value, region)} — could no longer be met "
            f"(reached {format_value(metric_name, current)})")


def stop_sentence(stopped: str) -> str:
    """A stop from outside, already in words (``"ended by the operator"``), as a sentence."""
    return stopped[:1].upper() + stopped[1:]
