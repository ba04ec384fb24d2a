"""A thickness map image: the tunnel surface unwrapped (chainage across, girth up), as PNG.

Colours run blue (bare) through cyan to green at the target, yellow at the over-thick limit
(target plus tolerance) and red at twice the target and beyond. Where the map shows surface
outside the assessed region, bare rock is a neutral stone colour (nobody was asked to cover it)
and concrete fades in from cyan as it builds up. Pixels take the area-weighted mean thickness
of the vertices that fall in them; pixels between vertices take their nearest filled neighbour,
and pixels farther than a few vertex spacings from any vertex of the map are left grey (no
surface there). Under the map a legend band, in type sized to the image, says what the map
spans and gives the colour scale with its stops in millimetres.
:func:`worked_area` picks the part of the surface worth mapping after a session: the assessed
region and the concrete, with a margin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simulator.concrete.stats import OVERTHICK_TOLERANCE_SHARE
from simulator.environment.mesh import Environment
from simulator.i18n import gettext

# colour stops: (thickness / target, RGB)
STOPS = (
    (0.0, (30, 60, 200)),
    (0.5, (40, 170, 220)),
    (1.0, (40, 180, 60)),
    (1.0 + OVERTHICK_TOLERANCE_SHARE, (235, 215, 40)),
    (2.0, (210, 40, 30)),
)
BACKGROUND = (90, 90, 90)
BARE_ROCK = (150, 145, 138)  # bare rock outside the assessed region
LEGEND_FONT = "DejaVuSans.ttf"  # found on most Linuxes; Pillow's own font stands in for it
WORKED_MARGIN_M = 1.0  # worked_area's margin around the assessed region and the concrete, m


def colour(ratio: np.ndarray) -> np.ndarray:
    """RGB (k, 3) uint8 for thickness / target ratios (k,)."""
    xs = np.array([s[0] for s in STOPS])
    rgb = np.array([s[1] for s in STOPS], dtype=np.float64)
    clipped = np.clip(ratio, xs[0], xs[-1])
    return np.stack([np.interp(clipped, xs, rgb[:, c]) for c in range(3)], axis=-1).astype(np.uint8)


def map_colour(ratio: np.ndarray, assessed: np.ndarray | None = None) -> np.ndarray:
    """RGB (k, 3) uint8 for thickness / target ratios (k,); where ``assessed`` (k,) bool is
    False, bare rock is :data:`BARE_ROCK` and concrete fades in from the half-way colour."""
    judged = colour(ratio)
    if assessed is None or assessed.all():
        return judged
    ratio = np.asarray(ratio, dtype=np.float64)
    fade = np.clip(ratio * 2.0, 0.0, 1.0)[..., None]
    free = np.asarray(BARE_ROCK) + (colour(np.maximum(ratio, 0.5)).astype(np.float64) - BARE_ROCK) * fade
    return np.where(np.asarray(assessed)[..., None], judged, np.round(free).astype(np.uint8))


def _girth_cut(env: Environment, selected: np.ndarray) -> tuple[float, float]:
    """(cut, period) m: where to open the profile so that the ``selected`` (n,) bool vertices
    lie in one piece of girth. A closed profile starts at the left wall foot; a selection
    across it (the wall foot and the invert beside it) is opened at its widest gap instead.
    (0, period) when the profile need not be turned."""
    period = float(env.girth.max()) + env.spacing
    girth = np.unique(env.girth[selected])
    if len(girth) < 2:
        return 0.0, period
    gaps = np.diff(girth)
    seam = girth[0] + period - girth[-1]
    widest = int(np.argmax(gaps))
    if gaps[widest] <= max(2.0 * seam, 3.0 * env.spacing):
        return 0.0, period
    return float(girth[widest] + gaps[widest] / 2), period


def _girth_from(env: Environment, cut: float, period: float) -> np.ndarray:
    """Girth (n,) m measured from ``cut`` round the profile (the plain girth for cut 0)."""
    return env.girth if cut == 0.0 else np.mod(env.girth - cut, period)


def worked_area(env: Environment, assessed: np.ndarray | None, margin_m: float = WORKED_MARGIN_M
                ) -> np.ndarray:
    """The vertices (n,) bool a session's map shows: those within ``margin_m`` (chainage and
    girth) of the box around the assessed vertices (``assessed`` (n,) bool, or None for none)
    and the concrete, the face left out; the whole surface but the face when neither exists."""
    keep = np.ones(env.n_vertices, dtype=bool)
    if "face" in env.region_names:
        keep &= env.region_id != env.region_names.index("face")
    worked = keep & (env.thickness > 0)
    if assessed is not None:
        worked |= keep & np.asarray(assessed, dtype=bool)
    if not worked.any():
        return keep
    x, y = env.chainage, _girth_from(env, *_girth_cut(env, worked))
    inside = ((x >= x[worked].min() - margin_m) & (x <= x[worked].max() + margin_m)
              & (y >= y[worked].min() - margin_m) & (y <= y[worked].max() + margin_m))
    return keep & inside


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.truetype(LEGEND_FONT, size)
    except OSError:
        return ImageFont.load_default(size=size)


def thickness_map_png(env: Environment, path: str | Path, target_m: float,
                      mask: np.ndarray | None = None, width: int = 1200,
                      assessed: np.ndarray | None = None) -> Path:
    """Write the unwrapped thickness map of ``env`` to ``path`` (PNG) and return the path.

    target_m : target thickness, m (> 0);  mask : (n,) bool vertices to show (default: all but
    the "face" region, which does not unwrap with the shell);  width : image width, pixels;
    assessed : (n,) bool vertices judged against the target (default: all); the others show
    bare rock in a stone colour and only their concrete coloured
    """
    from PIL import Image, ImageDraw
    from scipy.ndimage import distance_transform_edt

    if not target_m > 0:
        raise ValueError(f"target_m must be positive, got {target_m!r}")
    if mask is None:
        mask = np.ones(env.n_vertices, dtype=bool)
        if "face" in env.region_names:
            mask &= env.region_id != env.region_names.index("face")
    if assessed is not None and np.shape(assessed) != (env.n_vertices,):
        raise ValueError(f"assessed has shape {np.shape(assessed)}, expected ({env.n_vertices},)")
    if not mask.any():
        raise ValueError("nothing to map: the mask selects no vertex")
    cut, period = _girth_cut(env, mask)
    x, y = env.chainage[mask], _girth_from(env, cut, period)[mask]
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
    judged = None
    if assessed is not None and not np.asarray(assessed)[mask].all():
        # a pixel is judged where most of its area is assessed
        share = np.bincount(flat, weights=area * np.asarray(assessed, dtype=np.float64)[mask],
                            minlength=width * height)
        judged = (share >= 0.5 * weight).reshape(height, width)[iy, ix]
    image = map_colour(mean[iy, ix] / target_m, judged)
    image[distance > reach] = BACKGROUND

    # the legend band: what the map spans, then the colour scale with its stops in mm
    size = max(12, int(round(width / 45)))  # readable when the results screen shrinks the map
    font = _font(size)
    margin = max(8, size // 2)
    line = int(round(size * 1.35))
    strip_h = max(10, size)
    band = margin + line + strip_h + 6 + line + margin
    canvas = Image.new("RGB", (width, height + band), (255, 255, 255))
    canvas.paste(Image.fromarray(image, "RGB"), (0, 0))
    draw = ImageDraw.Draw(canvas)
    top = height + margin
    # a profile opened elsewhere than at its start reads on from below zero across the start
    g0, g1 = (y0 + cut) % period, (y1 + cut) % period
    if g0 > g1:
        g0 -= period
    caption = gettext("thickness (mm): chainage %(x0)s to %(x1)s m across, girth %(g0)s to %(g1)s m up") % {
        "x0": f"{x0:.1f}", "x1": f"{x1:.1f}", "g0": f"{g0:.1f}", "g1": f"{g1:.1f}"}
    draw.text((margin, top), caption, fill=(0, 0, 0), font=font)
    bar_left, bar_right = margin, width - margin
    if judged is not None:  # the stone colour's key, at the right of the scale
        key = gettext("bare rock, not assessed")
        key_w = int(draw.textlength(key, font=font)) + strip_h + margin
        bar_right -= key_w + 2 * margin
        swatch = (bar_right + 2 * margin, top + line)
        draw.rectangle((*swatch, swatch[0] + strip_h, swatch[1] + strip_h), fill=BARE_ROCK, outline=(0, 0, 0))
        draw.text((swatch[0] + strip_h + margin // 2, swatch[1] + strip_h // 2), key, fill=(0, 0, 0),
                  font=font, anchor="lm")
    strip_top = top + line
    ratios = np.linspace(0.0, STOPS[-1][0], max(2, bar_right - bar_left))
    strip = np.repeat(colour(ratios)[None], strip_h, axis=0)
    canvas.paste(Image.fromarray(strip, "RGB"), (bar_left, strip_top))
    for ratio, _ in STOPS:
        tick = bar_left + int(ratio / STOPS[-1][0] * (bar_right - bar_left - 1))
        draw.line([(tick, strip_top - 2), (tick, strip_top + strip_h + 4)], fill=(0, 0, 0))
        label = f"{ratio * target_m * 1e3:.0f}"
        anchor = "la" if ratio == 0 else "ra" if ratio == STOPS[-1][0] else "ma"
        draw.text((tick, strip_top + strip_h + 6), label, fill=(0, 0, 0), font=font, anchor=anchor)
    path = Path(path)
    canvas.save(path, format="PNG")
    return path
