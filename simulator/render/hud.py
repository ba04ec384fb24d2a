"""The heads-up display: gauge, statistics, requirement panel and warnings, drawn with Pillow.

The layout (:meth:`Hud.layout`) is worked out for the viewport's size in pixels and the
display's scale (its DPI over 96): every line of text is measured with the font it is drawn
with, panels are as wide as their widest line, long lines are wrapped to what the window
leaves them, and nothing is placed outside the window: statistics top left, requirements top
right, warnings top centre (below the two when the band between them is too narrow), the
potential-adhesion gauge bottom centre, the thickness overlay's legend (its colour scale in
mm) bottom right while the overlay is shown; a results screen and a pause banner cover the
middle when asked for. Each panel is a small RGBA image drawn from that layout and cached by what it
shows, so a panel is re-drawn (and re-uploaded by the renderer) only when it changes, not every
frame.

The statistics show where the sprayed concrete went as one bar of four parts that add up to
all of it: stuck on the target, overspray (stuck, but outside the assessed region or above the
target thickness), rebound and fall-out (``adhered_m3`` includes ``overspray_m3``, so the parts
are adhered − overspray, overspray, rebound and fall-out; their shares are rounded so that they
sum to 100 %). Numbers are in the units an operator uses (mm, m³, %, bar), converted here from
the SI values of the state.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import cache, lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from simulator.i18n import N_
from simulator.i18n import gettext as _
from simulator.render.overlays import overlay_colour

BACKGROUND = (10, 12, 16, 170)
TEXT = (235, 238, 240, 255)
DIM = (160, 168, 176, 255)
STATE_COLOURS = {"met": (70, 200, 90, 255), "pending": (230, 190, 60, 255),
                 "failed": (230, 70, 60, 255)}
WARNING_COLOUR = (200, 40, 30, 220)
# the parts of the sprayed concrete, in the bar's order: (label, colour)
SPLIT_PARTS = ((N_("on target"), (70, 200, 90, 255)), (N_("overspray"), (230, 190, 60, 255)),
               (N_("rebound"), (110, 150, 210, 255)), (N_("fall-out"), (230, 70, 60, 255)))

# The camera modes' names (simulator.render.cameras.MODES) for the catalogue: the HUD shows them
# in the station's language.
CAMERA_MODE_WORDS = (N_("free"), N_("tracking"), N_("fixed"), N_("swap"), N_("map"))

BASE_SIZE = (1280, 720)  # the window the base sizes below are chosen for
BASE_FONT_PX = 16
MIN_FONT_PX = 9  # smaller is not readable on a station screen


@dataclass(frozen=True)
class RequirementLine:
    """One requirement as the panel shows it: ``state`` is "met", "pending" or "failed"."""

    label: str
    state: str
    value: str = ""


@dataclass(frozen=True)
class Legend:
    """The thickness overlay's colour scale: ``target_mm`` the target thickness, ``tolerance``
    the share above it still on target; ``assessed`` False when the session has no assessed
    region (then bare rock keeps its colour and only concrete is coloured)."""

    target_mm: float
    tolerance: float
    assessed: bool = True


@dataclass(frozen=True)
class HudState:
    """Everything the HUD shows, in SI units (converted for display).

    sprayed_m3, adhered_m3, overspray_m3, rebound_m3, fallout_m3 : the session's balance, as
    the metrics of the same names (overspray is part of adhered);
    potential_adhesion : 0..1 where the jet would land now, or None (nothing in reach);
    distance_m / angle_deg : nozzle-to-surface distance and jet angle off the normal (nan: none);
    results : (title, lines) for the results screen, or None;
    legend : the thickness overlay's scale while the overlay is shown, or None.
    """

    time_s: float = 0.0
    time_limit_s: float | None = None
    sprayed_m3: float = 0.0
    adhered_m3: float = 0.0
    overspray_m3: float = 0.0
    rebound_m3: float = 0.0
    fallout_m3: float = 0.0
    pump_m3h: float = 0.0
    accelerator_pct: float = 0.0
    air_pressure_bar: float = 0.0
    spraying: bool = False
    potential_adhesion: float | None = None
    distance_m: float = float("nan")
    angle_deg: float = float("nan")
    requirements: tuple[RequirementLine, ...] = ()
    warnings: tuple[str, ...] = ()
    camera: str = ""
    paused: bool = False
    results: tuple[str, tuple[str, ...]] | None = None
    results_image: str | None = None  # PNG shown under the results (the thickness map)
    legend: Legend | None = None
    extra: tuple[str, ...] = field(default_factory=tuple)

    def split_m3(self) -> tuple[float, float, float, float]:
        """(on target, overspray, rebound, fall-out) m³, in the order of SPLIT_PARTS; they
        add up to ``sprayed_m3`` (to rounding)."""
        overspray = max(0.0, self.overspray_m3)
        return (max(0.0, self.adhered_m3 - overspray), overspray, max(0.0, self.rebound_m3),
                max(0.0, self.fallout_m3))


def split_percent(parts: tuple[float, ...]) -> tuple[int, ...] | None:
    """Whole percentages of ``parts`` that add up to exactly 100 (largest remainders get the
    rounding), or None when there is nothing to split."""
    total = float(sum(parts))
    if not total > 0:
        return None
    exact = [100.0 * p / total for p in parts]
    whole = [math.floor(e) for e in exact]
    order = sorted(range(len(parts)), key=lambda i: whole[i] - exact[i])
    for i in order[:100 - sum(whole)]:
        whole[i] += 1
    return tuple(whole)


FONT_FILE = "DejaVuSansMono.ttf"  # monospaced, so the statistics line up; found on most Linuxes
# Pillow's built-in fallback font lacks a few symbols; these stand in for them.
_FALLBACK_GLYPHS = str.maketrans({"³": "3", "°": " deg", "✓": "+", "✗": "x", "•": "-"})


@cache
def font(size: int) -> ImageFont.FreeTypeFont:
    try:
        return ImageFont.truetype(FONT_FILE, size)
    except OSError:
        return ImageFont.load_default(size=size)


def _printable(text: str, size: int) -> str:
    """``text`` with symbols the chosen font cannot draw replaced."""
    if getattr(font(size), "path", "").endswith(FONT_FILE):
        return text
    return text.translate(_FALLBACK_GLYPHS)


# Measuring text costs tens of microseconds a line; the HUD is laid out every frame from
# mostly the same lines, so measurements are remembered.
@lru_cache(maxsize=4096)
def text_box(text: str, size: int) -> tuple[int, int, int, int]:
    """The ink box (left, top, right, bottom) px of ``text`` drawn at (0, 0) in the HUD font."""
    left, top, right, bottom = font(size).getbbox(_printable(text, size))
    return int(math.floor(left)), int(math.floor(top)), int(math.ceil(right)), int(math.ceil(bottom))


@lru_cache(maxsize=4096)
def text_width(text: str, size: int) -> int:
    return max(text_box(text, size)[2], int(math.ceil(font(size).getlength(_printable(text, size)))))


@lru_cache(maxsize=512)
def wrap(text: str, size: int, width: int) -> tuple[str, ...]:
    """``text`` broken at spaces (or, for a word too long, anywhere) into lines no wider than
    ``width`` px in the HUD font."""
    lines: list[str] = []
    line = ""
    for word in text.split(" "):
        candidate = f"{line} {word}" if line else word
        if text_width(candidate, size) <= width:
            line = candidate
            continue
        if line:
            lines.append(line)
        while text_width(word, size) > width and len(word) > 1:
            cut = len(word) - 1
            while cut > 1 and text_width(word[:cut], size) > width:
                cut -= 1
            lines.append(word[:cut])
            word = word[cut:]
        line = word
    lines.append(line)
    return tuple(lines)


def _percent(ratio: float) -> str:
    return "--" if ratio != ratio else f"{ratio * 100:.0f} %"


def _clock(seconds: float) -> str:
    seconds = max(0.0, seconds)
    return f"{int(seconds // 60):d}:{seconds % 60:04.1f}"


def gauge_colour(value: float) -> tuple[int, int, int, int]:
    """Red (0) through amber to green (1)."""
    value = float(np.clip(value, 0.0, 1.0))
    if value < 0.5:
        return (230, int(70 + 240 * value), 50, 255)
    return (int(230 - 300 * (value - 0.5)), 190, 70, 255)


@dataclass(frozen=True)
class TextLine:
    """A line of text placed in a panel: ``box`` its ink (left, top, right, bottom) in the
    panel's pixels; ``swatch`` a colour drawn as a small square before it (the bar's legend)."""

    text: str
    colour: tuple[int, int, int, int]
    size: int
    x: int
    y: int
    box: tuple[int, int, int, int]
    swatch: tuple[int, int, int, int] | None = None


@dataclass(frozen=True)
class Shape:
    """A filled rectangle (left, top, right, bottom) px in its panel; ``outline`` or not."""

    rect: tuple[int, int, int, int]
    fill: tuple[int, int, int, int] | None  # None: the outline alone
    outline: tuple[int, int, int, int] | None = None
    rounded: int = 0


@dataclass(frozen=True)
class PanelLayout:
    """One panel: its rectangle (x, y, width, height) in the viewport, what it draws (in its
    own pixels), and ``background`` (None: transparent)."""

    name: str
    x: int
    y: int
    width: int
    height: int
    lines: tuple[TextLine, ...]
    shapes: tuple[Shape, ...] = ()
    background: tuple[int, int, int, int] | None = BACKGROUND
    picture: str | None = None  # PNG path drawn at picture_rect
    picture_rect: tuple[int, int, int, int] | None = None

    @property
    def key(self) -> tuple:
        return (self.width, self.height, self.lines, self.shapes, self.background, self.picture,
                self.picture_rect)


@dataclass(frozen=True)
class Panel:
    """A drawn panel: ``key`` identifies its content, (x, y) its top-left pixel in the viewport."""

    name: str
    key: tuple
    image: Image.Image
    x: int
    y: int


class _Column:
    """Lines stacked top to bottom in a panel, with the panel's padding, measuring as it goes."""

    def __init__(self, size: int, pad: int) -> None:
        self.size, self.pad = size, pad
        self.y = pad
        self.width = 0
        self.lines: list[TextLine] = []
        self.shapes: list[Shape] = []
        self.line_height = int(math.ceil(size * 1.3))

    def text(self, text: str, colour, size: int | None = None, swatch=None, indent: int = 0) -> None:
        size = size or self.size
        x = self.pad + indent + (int(size * 1.2) if swatch is not None else 0)
        box = text_box(text, size)
        placed = (x + box[0], self.y + box[1], x + box[2], self.y + box[3])
        self.lines.append(TextLine(text, colour, size, x, self.y, placed, swatch))
        self.width = max(self.width, x + text_width(text, size))
        self.y += max(int(math.ceil(size * 1.3)), box[3])

    def space(self, pixels: int) -> None:
        self.y += pixels

    def panel(self, name: str, x: int, y: int, min_width: int = 0, **kwargs) -> PanelLayout:
        width = max(min_width, self.width + self.pad)
        return PanelLayout(name, x, y, width, self.y + self.pad, tuple(self.lines), tuple(self.shapes),
                           **kwargs)


class Hud:
    """Lays out and draws the panels of a :class:`HudState` for a viewport (see module docstring).

    scale : the display's scale over a 96 DPI screen (2 on a typical high-DPI laptop); the HUD
    grows with it on top of growing with the window.
    """

    def __init__(self, scale: float = 1.0) -> None:
        if not scale > 0:
            raise ValueError(f"HUD scale must be positive, got {scale!r}")
        self.scale = scale
        self._cache: dict[str, tuple[tuple, Image.Image]] = {}

    def metrics(self, width: int, height: int) -> tuple[float, int, int]:
        """(scale factor, font px, margin px) for a ``width`` x ``height`` viewport."""
        if width <= 0 or height <= 0:
            raise ValueError(f"viewport must have a positive size, got {width} x {height}")
        s = max(0.4, min(width / BASE_SIZE[0], height / BASE_SIZE[1])) * self.scale
        size = max(MIN_FONT_PX, int(round(BASE_FONT_PX * s)))
        return s, size, max(4, int(round(12 * s)))

    def layout(self, state: HudState, width: int, height: int) -> list[PanelLayout]:
        """Where every panel goes and what it draws, for a ``width`` x ``height`` px viewport."""
        s, size, margin = self.metrics(width, height)
        pad = max(4, int(round(10 * s)))
        room = width - 2 * margin  # the widest a panel may be
        out: list[PanelLayout] = []

        stats = self._stats(state, size, pad, s, room)
        stats = _fitted(stats, margin, margin, width, height)
        out.append(stats)

        top_right_bottom = margin
        if state.requirements:
            requirements = self._requirements(state, size, pad, max(room // 3, room - stats.width - margin))
            requirements = _fitted(requirements, width - margin - requirements.width, margin, width, height)
            top_right_bottom = requirements.y + requirements.height
            out.append(requirements)

        if state.warnings:
            band_left = stats.x + stats.width + margin
            band_right = (out[-1].x - margin) if state.requirements else width - margin
            in_band = self._warnings(state.warnings, size, pad, max(1, band_right - band_left))
            if in_band.width <= band_right - band_left and \
                    len(in_band.lines) == len(state.warnings):
                x = band_left + (band_right - band_left - in_band.width) // 2
                warnings = _fitted(in_band, x, margin, width, height)
            else:  # no room between the panels: under them, across the window
                warnings = self._warnings(state.warnings, size, pad, room)
                top = max(stats.y + stats.height, top_right_bottom) + margin // 2
                warnings = _fitted(warnings, (width - warnings.width) // 2, top, width, height)
            out.append(warnings)

        gauge = self._gauge(state, size, pad, s, room)
        gauge = _fitted(gauge, (width - gauge.width) // 2, height - gauge.height - margin, width, height)
        out.append(gauge)

        if state.legend is not None and state.results is None:
            legend = self._legend(state.legend, size, pad, s)
            out.append(_fitted(legend, width - legend.width - margin, height - legend.height - margin,
                               width, height))

        if state.results is not None:
            out.append(self._results(state, size, pad, s, width, max(gauge.y - margin // 2, height // 2), margin))
        elif state.paused:
            column = _Column(size + max(1, int(4 * s)), pad)
            column.text(_("PAUSED"), TEXT)
            for line in wrap(_("P resume   R reset   Esc end"), column.size, room - 2 * pad):
                column.text(line, DIM)
            paused = column.panel("paused", 0, 0, min_width=int(360 * s))
            out.append(_fitted(paused, (width - paused.width) // 2, (height - paused.height) // 2,
                               width, height))
        return out

    def panels(self, state: HudState, width: int, height: int) -> list[Panel]:
        """The panels to draw over a ``width`` x ``height`` pixel viewport."""
        out = []
        for layout in self.layout(state, width, height):
            key = layout.key
            cached = self._cache.get(layout.name)
            if cached is None or cached[0] != key:
                cached = (key, draw_panel(layout))
                self._cache[layout.name] = cached
            out.append(Panel(layout.name, key, cached[1], layout.x, layout.y))
        return out

    # --- the panels -------------------------------------------------------------------------
    @staticmethod
    def _stats(state: HudState, size: int, pad: int, s: float, room: int) -> PanelLayout:
        column = _Column(size, pad)
        clock = _clock(state.time_s)
        if state.time_limit_s:
            clock += f" / {_clock(state.time_limit_s)}"
        column.text(_("time").ljust(12) + clock, TEXT)
        column.text(_("sprayed").ljust(12) + f"{state.sprayed_m3:.3f} m³", TEXT)
        parts = state.split_m3()
        shares = split_percent(parts)
        bar_top = column.y + max(1, int(2 * s))
        bar_h = max(6, int(round(12 * s)))
        column.space(bar_h + max(2, int(6 * s)))
        for (label, colour), share in zip(SPLIT_PARTS, shares or (None,) * len(parts), strict=True):
            column.text(f"{_(label):<10}{'--' if share is None else f'{share:3d} %'}", TEXT, swatch=colour)
        column.text(_("pump").ljust(12) + f"{state.pump_m3h:.0f} m³/h", DIM)
        column.text(_("accelerator").ljust(12) + f"{state.accelerator_pct:.1f} %", DIM)
        column.text(_("air").ljust(12) + f"{state.air_pressure_bar:.1f} bar", DIM)
        column.text(_("SPRAYING") if state.spraying else _("spray off"),
                    STATE_COLOURS["met"] if state.spraying else DIM)
        for line in state.extra:
            column.text(line, DIM)
        width = min(room, max(column.width + pad, int(250 * s)))
        left, right = pad, width - pad
        column.shapes.append(Shape((left, bar_top, right, bar_top + bar_h), (30, 32, 36, 255), DIM))
        total = float(sum(parts))
        if total > 0:
            x = float(left)
            for (_label, colour), part in zip(SPLIT_PARTS, parts, strict=True):
                end = x + (right - left) * part / total
                if int(round(end)) > int(round(x)):
                    column.shapes.append(Shape((int(round(x)), bar_top, int(round(end)), bar_top + bar_h),
                                               colour))
                x = end
        return column.panel("stats", 0, 0, min_width=width)

    @staticmethod
    def _requirements(state: HudState, size: int, pad: int, room: int) -> PanelLayout:
        column = _Column(size, pad)
        column.text(_("requirements"), DIM)
        indent = text_width("✓ ", size)
        for r in state.requirements:
            mark = "✓" if r.state == "met" else "✗" if r.state == "failed" else "•"
            text = f"{mark} {r.label}" + (f"  {r.value}" if r.value else "")
            colour = STATE_COLOURS.get(r.state, TEXT)
            for i, line in enumerate(wrap(text, size, room - 2 * pad - indent)):
                column.text(line, colour, indent=indent if i else 0)
        return column.panel("requirements", 0, 0)

    @staticmethod
    def _warnings(warnings: tuple[str, ...], size: int, pad: int, room: int) -> PanelLayout:
        column = _Column(size, pad)
        inner = room - 2 * pad
        starts = []
        for text in warnings:
            starts.append(len(column.lines))
            for line in wrap(_(text), size, inner):
                column.text(line, TEXT)
            column.space(pad // 2)
        width = column.width + pad
        # one red box behind each warning's lines
        ends = starts[1:] + [len(column.lines)]
        for start, end in zip(starts, ends, strict=True):
            top = column.lines[start].y - pad // 2
            bottom = column.lines[end - 1].y + column.line_height + pad // 4
            column.shapes.append(Shape((0, top, width - 1, bottom), WARNING_COLOUR, rounded=max(2, pad // 2)))
        return column.panel("warnings", 0, 0, min_width=width, background=None)

    @staticmethod
    def _gauge(state: HudState, size: int, pad: int, s: float, room: int) -> PanelLayout:
        column = _Column(size, pad)
        value = state.potential_adhesion
        column.text(_("adhesion here: %(value)s") % {"value": _("out of reach") if value is None
                                                      else f"{value * 100:.0f} %"}, TEXT)
        bar_top = column.y
        bar_h = max(6, int(round(18 * s)))
        column.space(bar_h + max(2, int(4 * s)))
        detail = []
        if state.distance_m == state.distance_m:
            detail.append(_("distance %(metres)s m") % {"metres": f"{state.distance_m:.1f}"})
        if state.angle_deg == state.angle_deg:
            detail.append(_("angle %(degrees)s°") % {"degrees": f"{state.angle_deg:.0f}"})
        if state.camera:
            detail.append(_("camera: %(camera)s") % {"camera": _(state.camera)})
        width = min(room, max(int(420 * s), text_width("   ".join(detail), size) + 2 * pad))
        line = ""
        for item in detail:  # as many items to a line as fit
            candidate = f"{line}   {item}" if line else item
            if line and text_width(candidate, size) > width - 2 * pad:
                column.text(line, DIM)
                candidate = item
            line = candidate
        if line:
            column.text(line, DIM)
        left, right = pad, width - pad
        column.shapes.append(Shape((left, bar_top, right, bar_top + bar_h), (30, 32, 36, 255), DIM))
        if value is not None:
            fill_to = left + int((right - left) * float(np.clip(value, 0.0, 1.0)))
            column.shapes.append(Shape((left, bar_top, fill_to, bar_top + bar_h), gauge_colour(value)))
        return column.panel("gauge", 0, 0, min_width=width)

    @staticmethod
    def _legend(legend: Legend, size: int, pad: int, s: float) -> PanelLayout:
        """A column of the overlay's colours, thin at the bottom, with the thickness in mm beside
        its stops."""
        column = _Column(size, pad)
        column.text(_("thickness"), DIM)
        top = column.y + max(2, int(4 * s))
        bar_h, bar_w = max(60, int(round(160 * s))), max(8, int(round(16 * s)))
        bottom = top + bar_h
        left = pad
        top_ratio = 2.0
        rows = max(2, bar_h // 2)  # a band of colour every 2 px
        edges = np.linspace(bottom, top, rows + 1)
        colours = overlay_colour((np.arange(rows) + 0.5) / rows * top_ratio, legend.tolerance,
                                 legend.assessed)
        for i, rgb in enumerate(colours):
            rgba = (*(int(round(255 * c)) for c in rgb), 255)
            column.shapes.append(Shape((left, int(round(edges[i + 1])), left + bar_w, int(round(edges[i]))), rgba))
        column.shapes.append(Shape((left, top, left + bar_w, bottom), None, DIM))
        x = left + bar_w + max(3, int(6 * s))
        label_size = max(MIN_FONT_PX, int(round(size * 0.85)))
        stops = (0.0, 0.5, 1.0, 1.0 + legend.tolerance, top_ratio)
        widest = 0
        for ratio in stops:
            text = f"{ratio * legend.target_mm:.0f} mm"
            box = text_box(text, label_size)
            y = int(round(bottom - (bottom - top) * ratio / top_ratio)) - (box[1] + box[3]) // 2
            y = max(top - box[1] - (box[3] - box[1]) // 2, y)
            column.lines.append(TextLine(text, TEXT, label_size, x, y,
                                         (x + box[0], y + box[1], x + box[2], y + box[3])))
            column.shapes.append(Shape((left + bar_w, int(round(bottom - (bottom - top) * ratio / top_ratio)),
                                        x - 1, int(round(bottom - (bottom - top) * ratio / top_ratio))), DIM))
            widest = max(widest, x + text_width(text, label_size))
        column.width = max(column.width, widest)
        label_h = text_box("0 mm", label_size)[3]
        column.y = max(bottom, max(line.box[3] for line in column.lines)) + max(1, label_h // 4)
        if not legend.assessed:
            column.text(_("concrete only"), DIM, size=label_size)
        return column.panel("legend", 0, 0)

    @staticmethod
    def _results(state: HudState, size: int, pad: int, s: float, width: int, bottom: int,
                 margin: int) -> PanelLayout:
        """The results panel, centred above ``bottom`` (the gauge's top: the thickness map
        scales to the room left there rather than run over the gauge)."""
        title, lines = state.results
        size += max(1, int(2 * s))
        room = min(width - 2 * margin, max(int(560 * s), 0))
        column = _Column(size, pad)
        for line in wrap(title, size, room - 2 * pad):
            column.text(line, TEXT)
        for text in lines:
            for line in wrap(text, size, room - 2 * pad):
                column.text(line, TEXT)
        panel_width = max(room, column.width + pad)
        picture = picture_rect = None
        if state.results_image is not None:
            picture_size = _picture_size(state.results_image, os.stat(state.results_image).st_mtime_ns)
            space = max(40, bottom - 2 * margin - column.y - 2 * pad)
            scale = min((panel_width - 2 * pad) / picture_size[0], space / picture_size[1])
            w, h = max(1, int(picture_size[0] * scale)), max(1, int(picture_size[1] * scale))
            left = (panel_width - w) // 2
            picture_rect = (left, column.y, left + w, column.y + h)
            picture = state.results_image
            column.space(h + pad)
        panel = column.panel("results", 0, 0, min_width=panel_width, picture=picture,
                             picture_rect=picture_rect)
        return _fitted(panel, (width - panel.width) // 2, (bottom - panel.height) // 2, width, bottom)


@lru_cache(maxsize=8)
def _picture_size(path: str, mtime_ns: int) -> tuple[int, int]:
    """(width, height) px of the PNG at ``path`` as of ``mtime_ns`` (read once, not every frame)."""
    with Image.open(path) as image:
        return image.size


def _fitted(panel: PanelLayout, x: int, y: int, width: int, height: int) -> PanelLayout:
    """``panel`` placed at (x, y), moved in so that it lies inside the viewport where it fits."""
    x = max(0, min(x, width - panel.width))
    y = max(0, min(y, height - panel.height))
    return PanelLayout(panel.name, x, y, panel.width, panel.height, panel.lines, panel.shapes,
                       panel.background, panel.picture, panel.picture_rect)


def draw_panel(layout: PanelLayout) -> Image.Image:
    """The RGBA image of one laid-out panel."""
    image = Image.new("RGBA", (layout.width, layout.height), layout.background or (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    for shape in layout.shapes:
        if shape.rounded:
            draw.rounded_rectangle(shape.rect, radius=shape.rounded, fill=shape.fill, outline=shape.outline)
        else:
            draw.rectangle(shape.rect, fill=shape.fill, outline=shape.outline)
    if layout.picture is not None and layout.picture_rect is not None:
        left, top, right, bottom = layout.picture_rect
        with Image.open(layout.picture) as source:
            picture = source.convert("RGBA").resize((right - left, bottom - top))
        image.paste(picture, (left, top), picture)
    for line in layout.lines:
        if line.swatch is not None:
            side = max(4, int(line.size * 0.7))
            top = line.y + (line.box[1] - line.y + line.box[3] - line.y) // 2 - side // 2
            draw.rectangle((line.x - int(line.size * 1.2), top, line.x - int(line.size * 1.2) + side, top + side),
                           fill=line.swatch)
        draw.text((line.x, line.y), _printable(line.text, line.size), font=font(line.size), fill=line.colour)
    return image
