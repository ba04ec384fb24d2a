"""Preview images of environments for the admin: the unwrapped region map, cached on disk.

The picture shows the tunnel cut along the invert and laid flat: chainage across (towards the
face on the right), girth up, each region in its own colour with its name, so an instructor sees
what an assessed-region selector such as ``left_wall&chainage:2-6`` covers. Built-in
environments are built (or loaded from their cache) on first request; the PNG is then cached
under MEDIA_ROOT by name.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from django.conf import settings

WIDTH, HEIGHT, MARGIN = 640, 260, 28
REGION_COLOURS = {"invert": (150, 135, 110), "left_wall": (70, 130, 180), "crown": (95, 170, 95),
                  "right_wall": (200, 150, 60), "face": (170, 90, 150)}
OTHER_COLOUR = (128, 128, 128)


class PreviewUnavailable(Exception):
    """No preview can be made for this environment name (the message says why)."""


def _cache_path(name: str) -> Path:
    return Path(settings.MEDIA_ROOT) / "environment-previews" / f"{name}.png"


def environment_preview_png(name: str) -> bytes:
    """The PNG preview of environment ``name``, from the cache or rendered now."""
    path = _cache_path(name)
    if path.exists():
        return path.read_bytes()
    from simulator.environment import builtin

    if name not in builtin.names():
        raise PreviewUnavailable(f"{name!r} is not a built-in environment; the LMS keeps no environment "
                                 "files yet, so only built-ins have a preview")
    png = region_map_png(builtin.environment(name))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    return png


def region_map_png(env) -> bytes:
    """The unwrapped region map of ``env`` (an Environment) as PNG bytes.

    The shell fills the picture, chainage across and girth up, each pixel coloured by the region
    of the nearest vertex; the face, which has no chainage of its own, is the band on the right.
    """
    from PIL import Image, ImageDraw
    from scipy.spatial import cKDTree

    names = env.region_names
    face = env.region_id == names.index("face") if "face" in names else np.zeros(env.n_vertices, dtype=bool)
    shell = ~face
    w, h = WIDTH - 2 * MARGIN, HEIGHT - 2 * MARGIN
    face_w = w // 10 if face.any() else 0
    shell_w = w - face_w - (4 if face_w else 0)
    chainage, girth = env.chainage[shell], env.girth[shell]
    c0, g0 = float(chainage.min()), float(girth.min())
    span_c, span_g = max(float(np.ptp(chainage)), 1e-6), max(float(np.ptp(girth)), 1e-6)
    # nearest shell vertex of every pixel, in metres
    px, py = np.meshgrid(np.arange(shell_w), np.arange(h))
    query = np.column_stack([c0 + (px.ravel() + 0.5) / shell_w * span_c, g0 + (h - py.ravel() - 0.5) / h * span_g])
    _, nearest = cKDTree(np.column_stack([chainage, girth])).query(query)
    palette = np.array([REGION_COLOURS.get(name, OTHER_COLOUR) for name in names], dtype=np.uint8)
    pixels = np.full((h, w, 3), 255, dtype=np.uint8)
    pixels[:, :shell_w] = palette[env.region_id[shell][nearest]].reshape(h, shell_w, 3)
    if face_w:
        pixels[:, w - face_w:] = palette[names.index("face")]
    image = Image.new("RGB", (WIDTH, HEIGHT), "white")
    image.paste(Image.fromarray(pixels), (MARGIN, MARGIN))
    draw = ImageDraw.Draw(image)
    for index, name in enumerate(names):
        if name == "face" and face_w:
            draw.text((MARGIN + w - face_w + 4, MARGIN + h // 2), "face", fill="black")
            continue
        where = env.region_id[shell] == index
        if where.any():
            y = MARGIN + int((g0 + span_g - float(np.median(girth[where]))) / span_g * h)
            draw.text((MARGIN + shell_w // 2 - 24, y - 6), name, fill="black")
    draw.text((MARGIN, HEIGHT - MARGIN + 6),
              f"chainage {c0:.0f} to {c0 + span_c:.0f} m across, towards the face; girth up", fill="black")
    draw.text((MARGIN, 6), f"{env.meta.get('name', '') or 'environment'}: {env.n_vertices:,} vertices",
              fill="black")
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()
