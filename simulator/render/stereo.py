"""Stereo presentation modes and how each lays out its eye images.

* ``mono``: one centre eye over the whole viewport.
* ``side-by-side``: left eye in the left half, right eye in the right half (for mirror viewers,
  3D monitors in SBS mode and head-mounted displays); each half has its own aspect.
* ``anaglyph``: both eyes rendered at full size and combined into one red-cyan image.
* ``quad-buffer``: both eyes at full size into the left and right back buffers of a stereo
  window (where the driver offers a stereo pixel format); headless, the two eye images are kept
  apart and can be read one by one.
"""

from __future__ import annotations

from enum import StrEnum


class StereoMode(StrEnum):
    MONO = "mono"
    SIDE_BY_SIDE = "side-by-side"
    ANAGLYPH = "anaglyph"
    QUAD_BUFFER = "quad-buffer"


DEFAULT_EYE_SEPARATION_M = 0.065  # mean adult interpupillary distance, 63-65 mm (Dodgson 2004)
DEFAULT_FOCAL_M = 3.0  # zero-parallax plane near the nozzle-to-rock working distance


def parse_stereo(name: str) -> StereoMode:
    """The mode called ``name``; ValueError lists the choices."""
    try:
        return StereoMode(name)
    except ValueError:
        choices = ", ".join(mode.value for mode in StereoMode)
        raise ValueError(f"unknown stereo mode {name!r}; choose one of {choices}") from None


def eye_viewports(mode: StereoMode, width: int, height: int
                  ) -> list[tuple[int, tuple[int, int, int, int]]]:
    """[(side, (x, y, w, h))]: the eyes to render (-1 left, 0 centre, +1 right) and where."""
    if mode is StereoMode.MONO:
        return [(0, (0, 0, width, height))]
    if mode is StereoMode.SIDE_BY_SIDE:
        half = width // 2
        return [(-1, (0, 0, half, height)), (1, (half, 0, width - half, height))]
    return [(-1, (0, 0, width, height)), (1, (0, 0, width, height))]
