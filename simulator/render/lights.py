"""Spot lights: the robot's boom lights and the tunnel's work lights.

Intensities are in renderer units: a light of intensity ``I`` lights a surface at ``d`` metres
facing it with ``I / (d² + 1)`` (before the cone and the range window), and the tone mapper is
exposed so that about 1 unit reads as a well-lit grey. The defaults are chosen to look like the
real thing, not photometric: LED work lights on a sprayer boom are a few 10,000 lm, tunnel
lighting during spraying is much dimmer, which is why the operator relies on the boom lights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from simulator.render.camera import look_at, perspective

BOOM_LIGHT_INTENSITY = 60.0
TUNNEL_LIGHT_INTENSITY = 18.0
TUNNEL_LIGHT_SPACING_M = 12.0  # typical temporary tunnel lighting pitch
WARM_WHITE = (1.0, 0.93, 0.82)
COOL_WHITE = (0.9, 0.95, 1.0)


@dataclass(frozen=True)
class SpotLight:
    """A spot light.

    position : (3,) metres; direction : (3,) unit, where it points; colour : linear rgb;
    intensity : renderer units (module docstring); inner_deg / outer_deg : half-angles of the
    full-intensity core and of the edge of the cone; range_m : distance where it fades to zero;
    shadows : whether it casts (variance) shadows.
    """

    position: tuple[float, float, float]
    direction: tuple[float, float, float]
    colour: tuple[float, float, float] = WARM_WHITE
    intensity: float = BOOM_LIGHT_INTENSITY
    inner_deg: float = 20.0
    outer_deg: float = 35.0
    range_m: float = 30.0
    shadows: bool = True

    def view_proj(self) -> np.ndarray:
        """The light's shadow-map view-projection (4, 4), covering its whole cone."""
        position = np.asarray(self.position, dtype=np.float64)
        direction = np.asarray(self.direction, dtype=np.float64)
        up = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.95 else np.array([0.0, 1.0, 0.0])
        view = look_at(position, position + direction, up)
        return perspective(2.0 * self.outer_deg + 4.0, 1.0, 0.05, self.range_m) @ view


def tunnel_lights(env, spacing: float = TUNNEL_LIGHT_SPACING_M, drop_m: float = 0.4,
                  intensity: float = TUNNEL_LIGHT_INTENSITY) -> list[SpotLight]:
    """Work lights hung under the crown every ``spacing`` metres of chainage, pointing down.

    env : an Environment (reads ``rest_vertices`` and ``chainage``); the light sits ``drop_m``
    below the highest rest vertex of each chainage band.
    """
    vertices = np.asarray(env.rest_vertices)
    chainage = np.asarray(env.chainage)
    if len(vertices) == 0:
        return []
    lights = []
    start, stop = float(chainage.min()), float(chainage.max())
    count = max(1, int(math.floor((stop - start) / spacing)))
    for i in range(count):
        centre = start + (i + 0.5) * (stop - start) / count
        band = np.flatnonzero(np.abs(chainage - centre) < min(spacing, stop - start) * 0.25 + 0.5)
        if band.size == 0:
            continue
        top = vertices[band[np.argmax(vertices[band, 2])]]
        lights.append(SpotLight(
            position=(float(top[0]), float(top[1]), float(top[2] - drop_m)),
            direction=(0.0, 0.0, -1.0), colour=COOL_WHITE, intensity=intensity,
            inner_deg=40.0, outer_deg=70.0, range_m=16.0, shadows=False))
    return lights
