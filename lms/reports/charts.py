"""Vector charts of the attempt report: a metric over time and the nozzle's path.

Both are reportlab ``Drawing`` objects (lines and text in the PDF, sharp at any zoom, and
nothing a reader could mistake for a screenshot). Sizes are in PDF points; the data's own units
are seconds and metres, written on the axes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from django.utils.translation import gettext
from reportlab.graphics.charts.lineplots import LinePlot
from reportlab.graphics.shapes import Circle, Drawing, Group, Line, Rect, String
from reportlab.graphics.widgets.markers import makeMarker
from reportlab.lib import colors
from reportlab.pdfbase.pdfmetrics import stringWidth

from lms.reports.documents import NozzlePath, SeriesPlot
from lms.reports.fonts import FontSet, drawable
from lms.reports.palette import ACCENT, GOOD, GRID, INK, MUTED, THRESHOLD

SERIES = ACCENT
OUTLINE = GOOD

Point = tuple[float, float]


@dataclass(frozen=True)
class _Line:
    """One polyline of a chart and how it is stroked."""

    points: Sequence[Point]
    color: colors.Color
    width: float
    dash: tuple[float, ...] | None = None
    marker: str | None = None


def _ticks(low: float, high: float, count: int = 5) -> tuple[float, float, float]:
    """A round tick step for [low, high] and the range widened to whole steps."""
    if not high > low:
        low, high = low - 1.0, high + 1.0
    raw = (high - low) / count
    magnitude = 10 ** math.floor(math.log10(raw))
    step = next(m * magnitude for m in (1, 2, 2.5, 5, 10) if m * magnitude >= raw)
    return step, math.floor(low / step) * step, math.ceil(high / step) * step


def _plot(drawing: Drawing, box: tuple[float, float, float, float],
          x: tuple[float, float, Sequence[float]], y: tuple[float, float, Sequence[float]],
          lines: Sequence[_Line], fonts: FontSet) -> None:
    """Axes with ticks and grid over ``box`` (x, y, width, height) and the lines in them."""
    plot = LinePlot()
    plot.x, plot.y, plot.width, plot.height = box
    plot.data = [list(line.points) for line in lines]
    for index, line in enumerate(lines):
        plot.lines[index].strokeColor = line.color
        plot.lines[index].strokeWidth = line.width
        if line.dash:
            plot.lines[index].strokeDashArray = line.dash
        if line.marker:
            plot.lines[index].symbol = makeMarker(line.marker, size=4, fillColor=line.color,
                                                  strokeColor=line.color)
    for axis, (low, high, steps) in ((plot.xValueAxis, x), (plot.yValueAxis, y)):
        axis.valueMin, axis.valueMax, axis.valueSteps = low, high, list(steps)
        axis.labels.fontName = fonts.sans
        axis.labels.fontSize = 7
        axis.labels.fillColor = MUTED
        axis.strokeColor = MUTED
        axis.visibleGrid = True
        axis.gridStrokeColor = GRID
        axis.gridStrokeWidth = 0.5
        step = steps[1] - steps[0] if len(steps) > 1 else 1.0
        axis.labelTextFormat = _number_format(step)
    plot.xValueAxis.labels.dy = -3
    plot.yValueAxis.labels.dx = -4
    drawing.add(plot)


def _number_format(step: float):
    decimals = 0
    while decimals < 6 and abs(step * 10**decimals - round(step * 10**decimals)) > 1e-6:
        decimals += 1

    def format_tick(value: float) -> str:
        text = f"{value:.{decimals}f}"
        return "0" if float(text) == 0 else text

    return format_tick


def _steps(low: float, high: float, step: float) -> list[float]:
    first = math.ceil(low / step - 1e-9)
    last = math.floor(high / step + 1e-9)
    return [index * step for index in range(first, last + 1)]


def _text(drawing: Drawing, x: float, y: float, text: str, fonts: FontSet, *, size: float = 7,
          bold: bool = False, anchor: str = "start", color: colors.Color = MUTED,
          angle: float = 0) -> None:
    font = fonts.bold if bold else fonts.sans
    string = String(0, 0, drawable(text, font), fontName=font, fontSize=size, fillColor=color,
                    textAnchor=anchor)
    if angle:
        group = Group(string)
        group.translate(x, y)
        group.rotate(angle)
        drawing.add(group)
    else:
        string.x, string.y = x, y
        drawing.add(string)


def blank_drawing(width: float, height: float, fonts: FontSet, **kwargs) -> Drawing:
    """An empty drawing whose text starts in the embedded family (reportlab's default is the
    base-14 Helvetica, which would be named in the PDF though never drawn)."""
    return Drawing(width, height, initialFontName=fonts.sans, **kwargs)


LEGEND_SAMPLE = 16  # pt, the stretch of line shown before each legend label
LEGEND_GAP = 12  # pt between one legend entry and the next


def _label_width(label: str, fonts: FontSet) -> float:
    return stringWidth(drawable(label, fonts.sans), fonts.sans, 7)


def _legend_width(entries: Sequence[tuple[str, _Line]], fonts: FontSet) -> float:
    return sum(LEGEND_SAMPLE + 4 + _label_width(label, fonts) + LEGEND_GAP
               for label, _ in entries) - LEGEND_GAP


def _legend(drawing: Drawing, x: float, y: float, entries: Sequence[tuple[str, _Line]],
            fonts: FontSet) -> None:
    for label, line in entries:
        if line.marker:
            drawing.add(Circle(x + 8, y + 2.5, 2, fillColor=line.color, strokeColor=line.color))
        else:
            drawing.add(Line(x, y + 2.5, x + LEGEND_SAMPLE, y + 2.5, strokeColor=line.color,
                             strokeWidth=line.width, strokeDashArray=line.dash))
        _text(drawing, x + LEGEND_SAMPLE + 4, y, label, fonts)
        x += LEGEND_SAMPLE + 4 + _label_width(label, fonts) + LEGEND_GAP


def _empty(drawing: Drawing, box: tuple[float, float, float, float], message: str,
           fonts: FontSet) -> None:
    x, y, width, height = box
    drawing.add(Rect(x, y, width, height, strokeColor=GRID, fillColor=None))
    _text(drawing, x + width / 2, y + height / 2, message, fonts, size=8, anchor="middle")


def series_chart(series: SeriesPlot, *, width: float, height: float, fonts: FontSet) -> Drawing:
    """``series`` over time as a line chart: time in seconds along x, the metric in its unit up
    y, the threshold (when there is one) as a dashed line. Values that are not finite numbers
    are left out; with none left the chart says so."""
    drawing = blank_drawing(width, height, fonts)
    unit = f" ({series.unit})" if series.unit else ""
    unit_suffix = f" {series.unit}" if series.unit else ""
    _text(drawing, 0, height - 10, f"{series.title}{unit}", fonts, size=9, bold=True, color=INK)
    box = (38, 30, width - 48, height - 52)
    points = [(t, v) for t, v in zip(series.times_s, series.values, strict=True)
              if math.isfinite(t) and math.isfinite(v)]
    if not points:
        _empty(drawing, box, gettext("No values were recorded"), fonts)
        return drawing
    times = [t for t, _ in points]
    values = [v for _, v in points] + ([series.threshold] if series.threshold is not None else [])
    x_step, x_low, x_high = _ticks(min(times), max(times))
    y_step, y_low, y_high = _ticks(min(values), max(values), 4)
    lines = [_Line(points, SERIES, 1.4)]
    if series.threshold is not None:
        lines.append(_Line([(x_low, series.threshold), (x_high, series.threshold)], THRESHOLD,
                           1.0, (4, 3)))
    _plot(drawing, box, (x_low, x_high, _steps(x_low, x_high, x_step)),
          (y_low, y_high, _steps(y_low, y_high, y_step)), lines, fonts)
    _text(drawing, box[0] + box[2], 4, gettext("time (s)"), fonts, anchor="end")
    if series.threshold is not None:  # one line needs no legend; the title names it
        entries = [(gettext("recorded"), lines[0]),
                   (gettext("threshold %(value)s") % {"value": f"{series.threshold:g}{unit_suffix}"}, lines[1])]
        _legend(drawing, box[0], 4, entries, fonts)
    return drawing


def _runs(points: Sequence[Point], flags: Sequence[bool]) -> list[tuple[bool, list[Point]]]:
    """The path cut where spraying starts or stops; each run keeps the point where the next one
    begins, so the drawn path has no gaps."""
    runs: list[tuple[bool, list[Point]]] = []
    start = 0
    for index in range(1, len(points)):
        if flags[index] != flags[start]:
            runs.append((flags[start], list(points[start:index + 1])))
            start = index
    runs.append((flags[start], list(points[start:])))
    return runs


def _equal_scale(points: Sequence[Point], width: float, height: float
                 ) -> tuple[tuple[float, float, list[float]], tuple[float, float, list[float]]]:
    """Axis ranges that show every point with one metre as long across as up."""
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    room = 1.08  # 4 % of the span free on either side
    # At least 10 cm across, so a nozzle that hardly moved is not blown up to the whole chart.
    metres_per_point = max((max(xs) - min(xs)) * room / width,
                           (max(ys) - min(ys)) * room / height, 0.1 * room / max(width, height))
    centre_x, centre_y = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    half_x, half_y = width * metres_per_point / 2, height * metres_per_point / 2
    step = _ticks(0, max(2 * half_x, 2 * half_y), 6)[0]
    x = (centre_x - half_x, centre_x + half_x)
    y = (centre_y - half_y, centre_y + half_y)
    return (*x, _steps(*x, step)), (*y, _steps(*y, step))


def nozzle_chart(path: NozzlePath, *, width: float, height: float, fonts: FontSet) -> Drawing:
    """The nozzle's path in metres, one metre as long across as up: spraying as a solid line,
    moving without spraying as a thin dashed one, the area's outline in green, the start marked."""
    drawing = blank_drawing(width, height, fonts)
    box = (38, 30, width - 48, height - 52)
    flags = path.spraying if path.spraying is not None else (True,) * len(path.points_xy_m)
    kept = [(p, f) for p, f in zip(path.points_xy_m, flags, strict=True)
            if math.isfinite(p[0]) and math.isfinite(p[1])]
    points = [p for p, _ in kept]
    if not points:
        _empty(drawing, box, gettext("No nozzle positions were recorded"), fonts)
        return drawing
    spraying_line = _Line((), SERIES, 1.6)
    moving_line = _Line((), MUTED, 0.6, (2, 2))
    outline_line = _Line((), OUTLINE, 1.0)
    lines: list[_Line] = []
    if path.outline_xy_m:
        outline = list(path.outline_xy_m) + [path.outline_xy_m[0]]
        lines.append(_Line(outline, outline_line.color, outline_line.width))
    for spraying, run in _runs(points, [f for _, f in kept]):
        style = spraying_line if spraying else moving_line
        lines.append(_Line(run, style.color, style.width, style.dash))
    start_marker = _Line([points[0]], INK, 0, marker="Circle")
    lines.append(start_marker)
    x, y = _equal_scale(points + list(path.outline_xy_m), box[2], box[3])
    _plot(drawing, box, x, y, lines, fonts)
    _text(drawing, box[0] + box[2], 4, "x (m)", fonts, anchor="end")
    _text(drawing, 8, box[1] + box[3], "y (m)", fonts, anchor="end", angle=90)
    entries: list[tuple[str, _Line]] = []
    if path.spraying is None:
        entries.append((gettext("nozzle path"), spraying_line))
    else:
        entries += [(gettext("spraying"), spraying_line), (gettext("moving, not spraying"), moving_line)]
    if path.outline_xy_m:
        entries.append((gettext("area to spray"), outline_line))
    entries.append((gettext("start"), start_marker))
    _legend(drawing, box[0], height - 10, entries, fonts)
    return drawing
