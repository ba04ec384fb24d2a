"""Fixtures of the renderer tests: one headless (EGL) context and small scenes."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.environment.mesh import Environment
from simulator.environment.panel import flat_panel

SIZE = (320, 180)  # small frames: the CI renders on the CPU (llvmpipe)


@pytest.fixture(scope="session")
def ctx():
    from simulator.render.gl import headless_context

    context = headless_context()
    yield context
    context.release()


@pytest.fixture(scope="module", autouse=True)
def current_context(ctx):
    """Make the shared context current again for each module: the preview renders with a
    context of its own, and releasing that leaves none current for the renderers after it."""
    ctx.__enter__()


@pytest.fixture(scope="session")
def panel_env() -> Environment:
    """A 4 x 4 m wall panel in the plane x = 0 facing +x, 0.1 m spacing."""
    return Environment.from_surface(flat_panel(width=4.0, height=4.0, spacing=0.1))


@pytest.fixture
def panel(panel_env) -> Environment:
    env = panel_env.copy()
    env.reset_concrete()
    return env


def luminance(image: np.ndarray) -> np.ndarray:
    """(h, w) float luminance of an (h, w, 3) uint8 image."""
    return image.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def project(camera, point, size=SIZE) -> tuple[int, int]:
    """(row, column) of the pixel where ``point`` (3,) appears."""
    view, proj, _ = camera.eye(0, 0.0, 1.0, size[0] / size[1])
    clip = proj @ view @ np.r_[np.asarray(point, dtype=np.float64), 1.0]
    x, y = clip[:2] / clip[3]
    return int((1 - (y + 1) / 2) * size[1]), int((x + 1) / 2 * size[0])
