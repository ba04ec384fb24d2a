"""A thickness map image: the tunnel surface unwrapped (chainage across, girth up), as PNG.

Colours run blue (bare) through cyan to green at the target, yellow at the over-thick limit
(target plus tolerance) and red at twice the target and beyond. Pixels take the area-weighted
mean thickness of the vertices that fall in them; pixels between vertices take their nearest
filled neighbour, and pixels farther than a few vertex spacings from any vertex of the map are
left grey (no surface there). A scale bar in millimetres runs along the bottom.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simulator.concrete.stats import OVERTHICK_TOLERANCE_SHARE
from simulator.environment.mesh import Environment

# colour stops: (thickness / target, RGB)
STOPS = (
    (0.0, (30, 60, 200)),
    (0.5, (40, 170, 220)),
    (1.0, (40, 180, 60)),
    (1.0 + OVERTHICK_TOLERANCE_SHARE, (235, 215, 40)),
    (2.0, (210, 40, 30)),
)
BACKGROUND = (90, 90, 90)


def colour(ratio: np.ndarray) -> np.ndarray:
    """RGB (k, 3) uint8 for thickness / target ratios (k,)."""
    xs = np.array([s[0] for s in STOPS])
    rgb = np.array([s[1] for s in STOPS], dtype=np.float64)
    clipped = np.clip(ratio, xs[0], xs[-1])
    return np.stack([np.interp(clipped, xs, rgb[:, c]) for c in range(3)], axis=-1).astype(np.uint8)


def thickness_map_png(env: Environment, path: str | Path, target_m: float,
                      mask: np.ndarray | None = None, width: int = 1200) -> Path:
    """Write the unwrapped thickness map of ``env`` to ``path`` (PNG) and return the path.

    target_m : target thickness, m (> 0);  mask : (n,) bool vertices to show (default: all but
    the "face" region, which does not unwrap with the shell);  width : image width, pixels
    """
    from PIL import Image, ImageDraw
    from scipy.ndimage import distance_transform_edt

    if not target_m > 0:
        raise ValueError(f"target_m must be positive, got {target_m!r}")
    if mask is None:
        mask = np.ones(env.n_vertices, dtype=bool)
        if "face" in env.region_names:
            mask &= env.region_id != env.region_names.index("face")
    if not mask.any():
        raise ValueError("nothing to map: the mask selects no vertex")
    x, y = env.chainage[mask], env.girth[mask]
    thickness, area = env.thickness[mask], env.vertex_area[mask]
    x0, x1, y0, y1 = float(x.min()), float(x.max()), float(y.min()), float(y.max())
    span_x, span_y = max(x1 - x0, 1e-6), max(y1 - y0, 1e-6)
    width = int(np.clip(width, 200, 4000))
    height = int(np.clip(round(width * span_y / span_x), 60, 4000))
    px = np.minimum(((x - x0) / span_x * width).astype(np.int64), width - 1)
    py = np.minimum(((y1 - y) / span_y * height).astype(np.int64), height - 1)
    flat = py * width + px
    weight = np.bincount(flat, weights=area, minlength=width * height)
    value = np.bincount(flat, weights=area * thickness, minlength=width * height)
    filled = (weight > 0).reshape(height, width)
    mean = np.where(weight > 0, value / np.maximum(weight, 1e-300), 0.0).reshape(height, width)
    distance, (iy, ix) = distance_transform_edt(~filled, return_indices=True)
    pixel = min(span_x / width, span_y / height)
    reach = max(3.0, 3.0 * env.spacing / pixel)
    image = colour(mean[iy, ix] / target_m)
    image[distance > reach] = BACKGROUND

    bar_height, margin = 46, 12
    canvas = Image.new("RGB", (width, height + bar_height), (255, 255, 255))
    canvas.paste(Image.fromarray(image, "RGB"), (0, 0))
    draw = ImageDraw.Draw(canvas)
    bar_left, bar_right = margin, width - margin
    ratios = np.linspace(0.0, STOPS[-1][0], bar_right - bar_left)
    strip = np.repeat(colour(ratios)[None], 14, axis=0)
    canvas.paste(Image.fromarray(strip, "RGB"), (bar_left, height + 6))
    for ratio, _ in STOPS:
        tick = bar_left + int(ratio / STOPS[-1][0] * (bar_right - bar_left - 1))
        draw.line([(tick, height + 4), (tick, height + 22)], fill=(0, 0, 0))
        label = f"{ratio * target_m * 1e3:.0f} mm"
        draw.text((min(tick + 2, width - 48), height + 24), label, fill=(0, 0, 0))
    draw.text((margin, 4), f"chainage {x0:.1f}-{x1:.1f} m across, girth {y0:.1f}-{y1:.1f} m up",
              fill=(255, 255, 255))
    path = Path(path)
    canvas.save(path, format="PNG")
    return path
