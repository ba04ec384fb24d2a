"""Plots over time for the attempt review: small inline SVG line charts, drawn on the server.

No JavaScript and no image files: each chart is an accessible ``<svg role="img">`` with a title,
axis labels in the metric's unit and the path of the values. Ratios are drawn as percentages.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from django.utils.html import format_html
from django.utils.safestring import SafeString
from django.utils.translation import gettext as _

from assignments.wording import metric_title, unit_label
from simulator import metrics

WIDTH, HEIGHT = 640, 180
LEFT, RIGHT, TOP, BOTTOM = 56, 12, 14, 30


def _nice_max(value: float) -> float:
    """A round axis maximum at or above ``value``: 1, 2 or 5 times a power of ten."""
    if value <= 0:
        return 1.0
    power = 10.0 ** math.floor(math.log10(value))
    return next(step * power for step in (1, 2, 5, 10) if step * power >= value * (1 - 1e-12))


def line_chart(metric_name: str, times: Sequence[float], values: Sequence[float]) -> SafeString:
    """An SVG chart of one metric over time.

    times  : (k,) seconds;  values : (k,) in the metric's registry unit (ratios 0..1)
    """
    metric = metrics.get(metric_name)
    scale = 100.0 if metric.unit == "ratio" else 1.0
    shown = [v * scale for v in values]
    unit = unit_label(metric)
    t_max = max(times[-1] if times else 0.0, 1e-9)
    low = min(0.0, min(shown, default=0.0))
    high = _nice_max(max(shown, default=0.0)) if metric.unit != "ratio" else 100.0
    span = (high - low) or 1.0
    plot_w, plot_h = WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM
    points = " ".join(
        f"{LEFT + plot_w * t / t_max:.1f},{TOP + plot_h * (1 - (v - low) / span):.1f}"
        for t, v in zip(times, shown, strict=True)
    )
    title = _("%(metric)s (%(unit)s) over time") % {"metric": metric_title(metric_name), "unit": unit or metric.unit}
    return format_html(
        '<svg class="chart" viewBox="0 0 {w} {h}" role="img" aria-labelledby="chart-{name}">'
        '<title id="chart-{name}">{title}</title>'
        '<line x1="{l}" y1="{b}" x2="{r}" y2="{b}" class="axis"/>'
        '<line x1="{l}" y1="{t}" x2="{l}" y2="{b}" class="axis"/>'
        '<text x="{lt}" y="{ty}" class="tick" text-anchor="end">{high}</text>'
        '<text x="{lt}" y="{b}" class="tick" text-anchor="end">{low}</text>'
        '<text x="{l}" y="{by}" class="tick">0 s</text>'
        '<text x="{r}" y="{by}" class="tick" text-anchor="end">{tmax} s</text>'
        '<polyline points="{points}" class="line"/>'
        '</svg>',
        w=WIDTH, h=HEIGHT, name=metric_name, title=title, l=LEFT, r=WIDTH - RIGHT, t=TOP,
        b=TOP + plot_h, lt=LEFT - 6, ty=TOP + 10, by=HEIGHT - 8, points=points,
        high=f"{high:g} {unit}".strip(), low=f"{low:g} {unit}".strip(), tmax=f"{t_max:.0f}",
    )


def charts_for(series: dict[str, list[float]]) -> list[tuple[str, str, SafeString]]:
    """One ``(name, title, chart)`` per metric in a result's series (``time_s`` is the x axis),
    in registry order."""
    times = series.get(metrics.TIME_S.name) or []
    if len(times) < 2:
        return []
    return [(name, f"{metric_title(name)} ({unit_label(metrics.get(name)) or metrics.get(name).unit})",
             line_chart(name, times, series[name]))
            for name in metrics.names() if name != metrics.TIME_S.name and name in series]
