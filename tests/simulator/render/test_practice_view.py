"""What practice shows on the rock and the HUD: the thickness overlay's "thin" colour only over
the assessed region, the path thread on the surface, its legend, and "near the rock" only when
the nozzle is too close (headless, EGL)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from simulator.controls.state import ControlState
from simulator.render.camera import Camera
from simulator.render.cameras import CameraRig
from simulator.render.hud import Hud, HudState, Legend
from simulator.render.lights import SpotLight
from simulator.render.renderer import Frame, Renderer
from simulator.render.scene import NOZZLE_TOO_CLOSE_M, WARNING_TEXT, SessionView, overlay_region
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on, small_tunnel

from .conftest import SIZE, project

CAMERA = Camera(position=(3.0, 0.0, 0.0)).looking_at(np.zeros(3))
FLOOD = SpotLight(position=(2.5, 0.0, 0.0), direction=(-1.0, 0.0, 0.0), intensity=5.0, inner_deg=60.0,
                  outer_deg=80.0, range_m=20.0, shadows=False)
NEAR = WARNING_TEXT["near_rock"]


def _blueness(pixels: np.ndarray) -> float:
    r, g, b = pixels.reshape(-1, 3).astype(float).mean(axis=0)
    return b - (r + g) / 2


def test_thin_shows_only_inside_the_assessed_region_and_concrete_elsewhere_keeps_its_colour(ctx, panel):
    target = 0.05
    y, z = panel.rest_vertices[:, 1], panel.rest_vertices[:, 2]
    assessed = y < 0.0  # the left half of the wall
    panel.set_thickness(np.where(z > 0.8, target, 0.0))  # a band of concrete across the top
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel, assessed)
    images = {}
    for overlay in (False, True):
        renderer.render(Frame(camera=CAMERA, lights=[FLOOD], overlay=overlay, target_thickness_m=target,
                              tolerance=0.5))
        images[overlay] = renderer.image().astype(int)

    def patch(overlay, y_m, z_m):
        row, col = project(CAMERA, (0.3, y_m, z_m))
        return images[overlay][row - 2:row + 3, col - 2:col + 3]

    # bare rock: blue inside the assessed region, its own colour outside it
    assert _blueness(patch(True, -1.2, -0.8)) > _blueness(patch(False, -1.2, -0.8)) + 30
    assert np.abs(patch(True, 1.2, -0.8) - patch(False, 1.2, -0.8)).max() <= 2
    # concrete on target is green on both sides
    for side in (-1.2, 1.2):
        r, g, b = patch(True, side, 1.4).reshape(-1, 3).mean(axis=0)
        assert g > r + 40 and g > b + 20, (side, r, g, b)


@pytest.fixture(scope="module")
def practice():
    """A session with no assessed region (as free practice) after spraying, a pause, spraying."""
    env = small_tunnel()
    session = Session(scenario_on(env, target_thickness_mm=30), environment=env)
    view = SessionView(session)
    spray = ControlState(axes={"boom_lift": 0.4}, buttons={"spray"})
    pause = ControlState(axes={"boom_slew": 0.5})
    for controls in [spray] * 60 + [pause] * 30 + [spray] * 60:
        view.observe(session.step(controls))
    yield session, view
    session.close()


def test_without_an_assessed_region_bare_rock_is_never_painted_thin(ctx, practice):
    session, view = practice
    assert session.scenario.assessed_region is None
    rig = CameraRig(mode="fixed")
    rig.settle(view.focus(), 2.0)
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(session.env, overlay_region(session))
    images = {}
    for overlay in (False, True):
        frame = view.frame(rig.camera, overlay=overlay, hud=False)
        frame.path = None
        renderer.render(frame)
        images[overlay] = renderer.image().astype(int)
    changed = np.abs(images[True] - images[False]).max(axis=2) > 3
    assert changed.mean() < 0.1, "the overlay tints the bare tunnel"
    assert _blueness(images[True]) < _blueness(images[False]) + 2


def test_the_path_thread_lies_on_the_rock_where_the_jet_hit_not_at_the_nozzle(practice):
    session, view = practice
    env = session.env
    path = view.frame(CameraRig().camera, hud=False).path
    points = path[np.isfinite(path).all(axis=1)]
    assert len(points) >= 60
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(env.vertices).query(points)
    off = np.einsum("kj,kj->k", points - env.vertices[nearest], env.rest_normals[nearest])
    assert np.all(np.abs(off) < 0.05), f"thread up to {np.abs(off).max():.2f} m off the surface"
    assert np.all(off > 0), "the thread sinks into the rock"
    nozzle = np.asarray(session.robot.nozzle_pose()[0])
    assert np.linalg.norm(points - nozzle, axis=1).min() > 0.5, "the thread runs to the nozzle"
    assert (~np.isfinite(path).all(axis=1)).any(), "no break where the spray was off"


def _step_at(view, session, nozzle, jet_dir, robot):
    """A step's result as if the nozzle were at ``nozzle`` pointing along ``jet_dir``."""
    result = session.step(ControlState())
    view.observe(result._replace(nozzle=np.asarray(nozzle, dtype=np.float64),
                                 jet_dir=np.asarray(jet_dir, dtype=np.float64),
                                 robot=robot))


def test_near_the_rock_warns_only_when_the_nozzle_is_too_close(practice):
    from simulator.robot.robot import RobotStep

    session, view = practice
    env = session.env
    y = float(np.median(env.chainage))
    centre = np.array([0.0, y, float(env.rest_vertices[:, 2].min()) + 1.5])
    jet = np.array([-1.0, 0.0, 0.0])
    wall = session.engine.potential_adhesion(centre, jet, session.settings)[1]
    assert wall > 2.0
    # a link of the boom within the model's warning distance of the invert, nozzle 1.5 m off the wall
    boom_low = RobotStep(collision=False, near_rock=True, min_clearance_m=0.45, nearest_link="nozzle")
    _step_at(view, session, centre + jet * (wall - 1.5), jet, boom_low)
    hud = view.hud()
    assert hud.distance_m == pytest.approx(1.5, abs=0.05)
    assert NEAR not in hud.warnings
    too_close = 0.6 * NOZZLE_TOO_CLOSE_M
    _step_at(view, session, centre + jet * (wall - too_close), jet, boom_low)
    hud = view.hud()
    assert hud.distance_m == pytest.approx(too_close, abs=0.05)
    assert NEAR in hud.warnings


def test_the_overlay_legend_shows_its_colour_scale_in_mm(practice, tmp_path):
    session, view = practice
    assert view.frame(CameraRig().camera, overlay=False).hud.legend is None
    legend = view.frame(CameraRig().camera, overlay=True).hud.legend
    assert legend == Legend(30.0, view.tolerance, assessed=False)
    state = HudState(legend=Legend(50.0, 0.5))
    panel = next(p for p in Hud().layout(state, 1280, 720) if p.name == "legend")
    texts = [line.text for line in panel.lines]
    assert {"0 mm", "25 mm", "50 mm", "75 mm", "100 mm"} <= set(texts)
    drawn = next(p for p in Hud().panels(state, 1280, 720) if p.name == "legend")
    drawn.image.save(tmp_path / "legend.png")
    pixels = np.asarray(drawn.image)[..., :3].astype(int)
    bars = [s for s in panel.shapes if s.fill is not None and s.outline is None]
    left, top = min(s.rect[0] for s in bars), min(s.rect[1] for s in bars)
    bottom = max(s.rect[3] for s in bars)
    column = pixels[top + 1:bottom - 1, left + 3]
    assert len({tuple(c) for c in column}) > 20, "not a graded column"
    low, high = column[-3:].mean(axis=0), column[:3].mean(axis=0)
    assert low[2] > low[0] + 100, "thin is not blue at the bottom"
    assert high[0] > high[1] + 100, "too thick is not red at the top"
    unjudged = Hud().layout(HudState(legend=Legend(50.0, 0.5, assessed=False)), 1280, 720)
    assert any("concrete only" in line.text for p in unjudged for line in p.lines)
    Image.fromarray(pixels.astype(np.uint8)).save(tmp_path / "legend-rgb.png")
