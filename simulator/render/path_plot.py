"""A path plot image: the nozzle's path over the tunnel outline, seen from behind and from the side.

Travel is grey; spraying is coloured from blue (early) to red (late). The side view spans the
stretch of tunnel the nozzle worked in.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

# The side view spans the nozzle's chainage range plus this much either side, m.
SIDE_WINDOW_M = 3.0


def path_plot_png(session: Any, path: Path, size: tuple[int, int] = (1400, 640)) -> None:
    """Draw the nozzle path over the tunnel outline: cross-section (x, z) and side (y, z).

    Travel is grey; spraying is coloured from blue (early) to red (late).
    """
    from PIL import Image, ImageDraw

    width, height = size
    image = Image.new("RGB", size, "white")
    draw = ImageDraw.Draw(image)
    rest = session.env.rest_vertices
    every = max(1, len(rest) // 40_000)
    outline = rest[::every]
    points = session.path
    spraying = session.path_spraying
    margin, gap = 40, 40
    panel_w = (width - 2 * margin - gap) // 2
    panel_h = height - 2 * margin - 20
    # the side view shows the stretch of tunnel the nozzle worked in, SIDE_WINDOW_M either side
    y_lo, y_hi = points[:, 1].min() - SIDE_WINDOW_M, points[:, 1].max() + SIDE_WINDOW_M
    for panel, (axis, title) in enumerate(((0, "cross-section, looking at the face (x, z)"),
                                           (1, "side view, face to the right (chainage y, z)"))):
        left = margin + panel * (panel_w + gap)
        top = margin + 20
        shown = outline if axis == 0 else outline[(outline[:, 1] >= y_lo) & (outline[:, 1] <= y_hi)]
        both = np.vstack([shown[:, [axis, 2]], points[:, [axis, 2]]])
        lo, hi = both.min(axis=0), both.max(axis=0)
        scale = min(panel_w / max(hi[0] - lo[0], 1e-6), panel_h / max(hi[1] - lo[1], 1e-6))

        def to_px(xy: np.ndarray, lo=lo, scale=scale, left=left, top=top) -> np.ndarray:
            return np.column_stack([left + (xy[:, 0] - lo[0]) * scale,
                                    top + panel_h - (xy[:, 1] - lo[1]) * scale])

        for x, y in to_px(shown[:, [axis, 2]]):
            draw.point((float(x), float(y)), fill=(205, 205, 205))
        pixels = to_px(points[:, [axis, 2]])
        count = len(pixels)
        for i in range(1, count):
            if spraying[i]:
                t = i / max(count - 1, 1)
                colour = (int(255 * t), 40, int(255 * (1 - t)))
                line_width = 2
            else:
                colour, line_width = (150, 150, 150), 1
            draw.line([tuple(pixels[i - 1]), tuple(pixels[i])], fill=colour, width=line_width)
        draw.text((left, margin - 5), title, fill="black")
    draw.text((margin, height - margin + 5),
              f"nozzle path: {session.time_s:.0f} s; grey = moving, blue -> red = spraying, early -> late",
              fill="black")
    image.save(path)
