"""Preview images: a perspective view down the tunnel and the unwrapped region map."""

from __future__ import annotations

import numpy as np
from PIL import Image

from simulator.environment import procedural
from simulator.environment.mesh import Environment
from simulator.render import preview


def colour_share(pixels: np.ndarray, colour: tuple[int, int, int]) -> float:
    return float(np.mean(np.all(pixels == colour, axis=-1)))


def test_preview_shows_the_view_and_every_region_on_the_map(tmp_path):
    env = Environment.from_surface(procedural.horseshoe_tunnel(length=8.0, spacing=0.15))
    path = preview.write_preview(env, tmp_path / "drift.png", size=(800, 700), title="drift")
    image = np.asarray(Image.open(path).convert("RGB"))
    assert image.shape == (700, 800, 3)
    view = image[: int(700 * 0.6)]
    # The view is lit rock, not the background.
    assert np.mean(np.any(view != preview.BACKGROUND, axis=-1)) > 0.95
    region_map = image[int(700 * 0.6):]
    for name in env.region_names:
        assert colour_share(region_map, preview.REGION_COLOURS[name]) > 0.005, name


def test_the_view_looks_down_the_tunnel_to_the_face():
    surface = procedural.horseshoe_tunnel(length=8.0, spacing=0.15)
    normals = np.zeros_like(surface.vertices)
    normals[:, 2] = 1.0
    colours = preview.region_colours(surface.region_names)[surface.region_id]
    eye = np.array([0.0, 0.5, 2.5])
    image = preview.render_view(surface.vertices, surface.faces, normals, colours, eye,
                                np.array([0.0, 8.0, 2.2]), (200, 150))
    centre = image[60:90, 90:110].reshape(-1, 3).astype(float)
    # The middle of the picture is the face: darker with distance, but red-dominant.
    assert np.all(centre[:, 0] > centre[:, 1]) and np.all(centre[:, 0] > centre[:, 2])
