"""The heads-up display: gauge, statistics, requirement panel and warnings, drawn with Pillow.

Each panel is a small RGBA image drawn from a :class:`HudState` and cached by the text it shows,
so a panel is re-drawn (and re-uploaded by the renderer) only when what it says changes, not
every frame. Panels are laid out for the viewport size: statistics top left, requirements top
right, warnings top centre, the potential-adhesion gauge bottom centre; a results screen and a
pause banner cover the middle when asked for. Numbers shown are in the units an operator uses
(mm, m³, %, bar), converted here from the SI values of the state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

BACKGROUND = (10, 12, 16, 170)
TEXT = (235, 238, 240, 255)
DIM = (160, 168, 176, 255)
STATE_COLOURS = {"met": (70, 200, 90, 255), "pending": (230, 190, 60, 255),
                 "failed": (230, 70, 60, 255)}
WARNING_COLOUR = (200, 40, 30, 220)


@dataclass(frozen=True)
class RequirementLine:
    """One requirement as the panel shows it: ``state`` is "met", "pending" or "failed"."""

    label: str
    state: str
    value: str = ""


@dataclass(frozen=True)
class HudState:
    """Everything the HUD shows, in SI units (converted for display).

    potential_adhesion : 0..1 where the jet would land now, or None (nothing in reach);
    distance_m / angle_deg : nozzle-to-surface distance and jet angle off the normal (nan: none);
    results : (title, lines) for the results screen, or None.
    """

    time_s: float = 0.0
    time_limit_s: float | None = None
    sprayed_m3: float = 0.0
    adhesion_ratio: float = float("nan")
    waste_ratio: float = float("nan")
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
    extra: tuple[str, ...] = field(default_factory=tuple)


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


def _percent(ratio: float) -> str:
    return "--" if ratio != ratio else f"{ratio * 100:.0f} %"


def _clock(seconds: float) -> str:
    seconds = max(0.0, seconds)
    return f"{int(seconds // 60):d}:{seconds % 60:04.1f}"


def _text_panel(lines: list[tuple[str, tuple[int, int, int, int]]], size: int, width: int
                ) -> Image.Image:
    line_height = int(size * 1.35)
    image = Image.new("RGBA", (width, line_height * len(lines) + 14), BACKGROUND)
    draw = ImageDraw.Draw(image)
    for i, (text, colour) in enumerate(lines):
        draw.text((10, 7 + i * line_height), _printable(text, size), font=font(size), fill=colour)
    return image


def _results_panel(lines: list[tuple[str, tuple[int, int, int, int]]], size: int, width: int,
                   image_path: str | None, max_height: int) -> Image.Image:
    text = _text_panel(lines, size, width)
    if image_path is None:
        return text
    picture = Image.open(image_path).convert("RGBA")
    scale = min((width - 20) / picture.width, max(40, max_height - text.height - 60) / picture.height)
    picture = picture.resize((max(1, int(picture.width * scale)), max(1, int(picture.height * scale))))
    panel = Image.new("RGBA", (width, text.height + picture.height + 10), BACKGROUND)
    panel.paste(text, (0, 0))
    panel.paste(picture, ((width - picture.width) // 2, text.height), picture)
    return panel


def gauge_colour(value: float) -> tuple[int, int, int, int]:
    """Red (0) through amber to green (1)."""
    value = float(np.clip(value, 0.0, 1.0))
    if value < 0.5:
        return (230, int(70 + 240 * value), 50, 255)
    return (int(230 - 300 * (value - 0.5)), 190, 70, 255)


@dataclass(frozen=True)
class Panel:
    """A drawn panel: ``key`` identifies its content, (x, y) its top-left pixel in the viewport."""

    name: str
    key: tuple
    image: Image.Image
    x: int
    y: int


class Hud:
    """Lays out and draws the panels of a :class:`HudState` for a viewport (see module docstring)."""

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = scale
        self._cache: dict[str, tuple[tuple, Image.Image]] = {}

    def _panel(self, name: str, key: tuple, draw) -> tuple[tuple, Image.Image]:
        cached = self._cache.get(name)
        if cached is None or cached[0] != key:
            cached = (key, draw())
            self._cache[name] = cached
        return cached

    def panels(self, state: HudState, width: int, height: int) -> list[Panel]:
        """The panels to draw over a ``width`` x ``height`` pixel viewport."""
        s = max(0.4, min(width / 1280.0, height / 720.0)) * self.scale
        size = max(7, int(16 * s))
        out = []

        clock = _clock(state.time_s)
        if state.time_limit_s:
            clock += f" / {_clock(state.time_limit_s)}"
        stats = (
            (f"time        {clock}", TEXT),
            (f"concrete    {state.sprayed_m3:.3f} m³", TEXT),
            (f"adhesion    {_percent(state.adhesion_ratio)}", TEXT),
            (f"waste       {_percent(state.waste_ratio)}", TEXT),
            (f"pump        {state.pump_m3h:.0f} m³/h", DIM),
            (f"accelerator {state.accelerator_pct:.1f} %", DIM),
            (f"air         {state.air_pressure_bar:.1f} bar", DIM),
            ("SPRAYING" if state.spraying else "spray off",
             STATE_COLOURS["met"] if state.spraying else DIM),
        ) + tuple((line, DIM) for line in state.extra)
        key, image = self._panel("stats", (stats, size), lambda: _text_panel(list(stats), size, int(250 * s)))
        out.append(Panel("stats", key, image, int(12 * s), int(12 * s)))

        if state.requirements:
            lines = [("requirements", DIM)] + [
                (f"{'✓' if r.state == 'met' else '✗' if r.state == 'failed' else '•'} {r.label}"
                 + (f"  {r.value}" if r.value else ""), STATE_COLOURS.get(r.state, TEXT))
                for r in state.requirements]
            panel_width = int(330 * s)
            key, image = self._panel("requirements", (tuple(lines), size),
                                     lambda: _text_panel(lines, size, panel_width))
            out.append(Panel("requirements", key, image, width - panel_width - int(12 * s), int(12 * s)))

        if state.warnings:
            key, image = self._panel("warnings", (state.warnings, size),
                                     lambda: self._warnings(state.warnings, size))
            out.append(Panel("warnings", key, image, (width - image.width) // 2, int(12 * s)))

        gauge_key = (None if state.potential_adhesion is None else round(state.potential_adhesion, 2),
                     None if state.distance_m != state.distance_m else round(state.distance_m, 1),
                     None if state.angle_deg != state.angle_deg else round(state.angle_deg),
                     state.camera, size)
        key, image = self._panel("gauge", gauge_key, lambda: self._gauge(state, size, s))
        out.append(Panel("gauge", key, image, (width - image.width) // 2,
                         height - image.height - int(12 * s)))

        if state.results is not None:
            title, lines = state.results
            body = [(title, TEXT)] + [(line, TEXT) for line in lines]
            key, image = self._panel("results", (tuple(body), size, state.results_image),
                                     lambda: _results_panel(body, size + 2, int(560 * s),
                                                            state.results_image, height))
            out.append(Panel("results", key, image, (width - image.width) // 2,
                             (height - image.height) // 2))
        elif state.paused:
            body = [("PAUSED", TEXT), ("P resume   R reset   Esc end", DIM)]
            key, image = self._panel("paused", (size,), lambda: _text_panel(body, size + 4, int(360 * s)))
            out.append(Panel("paused", key, image, (width - image.width) // 2,
                             (height - image.height) // 2))
        return out

    @staticmethod
    def _warnings(warnings: tuple[str, ...], size: int) -> Image.Image:
        line_height = int(size * 1.5)
        width = max(int(font(size).getlength(w)) for w in warnings) + 30
        image = Image.new("RGBA", (width, line_height * len(warnings) + 8), (0, 0, 0, 0))
        draw = ImageDraw.Draw(image)
        for i, text in enumerate(warnings):
            top = 4 + i * line_height
            draw.rounded_rectangle((0, top, width - 1, top + line_height - 4), radius=6,
                                   fill=WARNING_COLOUR)
            draw.text((15, top + 2), _printable(text, size), font=font(size), fill=TEXT)
        return image

    @staticmethod
    def _gauge(state: HudState, size: int, s: float) -> Image.Image:
        width, bar_h = int(420 * s), int(18 * s)
        image = Image.new("RGBA", (width, int(size * 1.4) * 2 + bar_h + 20), BACKGROUND)
        draw = ImageDraw.Draw(image)
        value = state.potential_adhesion
        label = "adhesion here: " + ("out of reach" if value is None else f"{value * 100:.0f} %")
        draw.text((10, 5), _printable(label, size), font=font(size), fill=TEXT)
        top = 8 + int(size * 1.4)
        draw.rectangle((10, top, width - 10, top + bar_h), outline=DIM, fill=(30, 32, 36, 255))
        if value is not None:
            fill_to = 10 + int((width - 20) * float(np.clip(value, 0.0, 1.0)))
            draw.rectangle((10, top, fill_to, top + bar_h), fill=gauge_colour(value))
        detail = []
        if state.distance_m == state.distance_m:
            detail.append(f"distance {state.distance_m:.1f} m")
        if state.angle_deg == state.angle_deg:
            detail.append(f"angle {state.angle_deg:.0f}°")
        if state.camera:
            detail.append(f"camera: {state.camera}")
        draw.text((10, top + bar_h + 4), _printable("   ".join(detail), size), font=font(size), fill=DIM)
        return image
