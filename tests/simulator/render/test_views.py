"""A running session seen through every camera mode and every stereo mode (headless)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from simulator.controls.state import ControlState
from simulator.render.cameras import MODES, CameraRig, ViewInput
from simulator.render.renderer import Renderer
from simulator.render.scene import SessionView
from simulator.render.stereo import StereoMode
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on, small_tunnel

from .conftest import SIZE, project


@pytest.fixture(scope="module")
def sprayed():
    """A session on the small tunnel after two seconds of lifting the boom and spraying."""
    env = small_tunnel()
    session = Session(scenario_on(env, target_thickness_mm=30), environment=env)
    view = SessionView(session)
    controls = ControlState(axes={"boom_lift": 0.4}, buttons={"spray"})
    for _ in range(120):
        view.observe(session.step(controls))
    yield session, view
    session.close()


def _differ(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


def test_every_camera_mode_gives_its_own_view(ctx, sprayed, tmp_path):
    session, view = sprayed
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(session.env, session.assessed)
    rig = CameraRig()
    images = {}
    for mode in MODES:
        rig.set_mode(mode)
        rig.settle(view.focus(), 2.0)
        if mode == "swap":  # it takes over where the last camera was: turn it with the sticks
            for _ in range(30):
                rig.update(1 / 30, ViewInput(sticks={"boom_slew": 1.0}), view.focus())
        renderer.render(view.frame(rig.camera, camera_mode=mode))
        images[mode] = renderer.image()
        Image.fromarray(images[mode]).save(tmp_path / f"camera-{mode}.png")
        assert images[mode].std() > 8, f"{mode}: a flat image"
    focus = view.focus()
    tracking = CameraRig(mode="tracking")
    tracking.settle(focus, 3.0)
    for point in (focus.nozzle, focus.hit):
        row, col = project(tracking.camera, point)
        assert 0 <= row < SIZE[1] and 0 <= col < SIZE[0], "tracking lost the nozzle or the hit point"
    for a, b in (("tracking", "fixed"), ("tracking", "swap"), ("fixed", "swap")):
        assert _differ(images[a], images[b]) > 3, f"{a} and {b} show the same view"


def test_fixed_viewpoints_swap_sticks_and_map_clicks_move_the_camera(sprayed):
    _, view = sprayed
    focus = view.focus()
    rig = CameraRig(mode="fixed")
    first = np.asarray(rig.update(0.1, ViewInput(), focus).position)
    second = np.asarray(rig.update(0.1, ViewInput(next_view=True), focus).position)
    assert np.linalg.norm(second - first) > 1.0

    rig.set_mode("swap")
    before = np.asarray(rig.update(0.05, ViewInput(), focus).position)
    for _ in range(30):
        rig.update(1 / 30, ViewInput(sticks={"boom_slew": 1.0, "boom_lift": 0.5}), focus)
    assert np.linalg.norm(np.asarray(rig.camera.position) - before) > 0.5
    assert rig.drives_camera

    rig.set_mode("map")
    start = np.array([0.0, 8.0, focus.floor_z + 1.7])
    rig.camera = rig.camera.moved_to(start).looking_at(start + np.array([0.0, 3.0, -1.5]))
    rig.update(0.01, ViewInput(click=(0.0, 0.0)), focus)  # click the floor straight ahead
    for _ in range(60):
        rig.update(1 / 30, ViewInput(), focus)
    moved = np.asarray(rig.camera.position) - start
    assert moved[1] > 1.0 and abs(rig.camera.position[2] - (focus.floor_z + 1.7)) < 0.5


def test_every_stereo_mode_shows_two_eyes(ctx, sprayed, tmp_path):
    session, view = sprayed
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(session.env, session.assessed)
    rig = CameraRig(mode="tracking")
    rig.settle(view.focus(), 2.0)
    images = {}
    for mode in StereoMode:
        renderer.render(view.frame(rig.camera, hud=False, stereo=mode, eye_separation_m=0.3, focal_m=2.0))
        images[mode] = renderer.image()
        Image.fromarray(images[mode]).save(tmp_path / f"stereo-{mode.value}.png")
    right_eye = renderer.image("right")
    Image.fromarray(right_eye).save(tmp_path / "stereo-quad-buffer-right.png")

    half = SIZE[0] // 2
    sbs = images[StereoMode.SIDE_BY_SIDE]
    left, right = sbs[:, :half], sbs[:, half:half * 2]
    assert 0.5 < _differ(left, right) < 40  # the same scene, seen from two eyes
    quad_left = images[StereoMode.QUAD_BUFFER]
    assert _differ(quad_left, right_eye) > 0.5
    assert _differ(quad_left, images[StereoMode.MONO]) < 40
    colour = images[StereoMode.ANAGLYPH].astype(int)
    mono = images[StereoMode.MONO].astype(int)
    fringe = np.abs(colour[..., 0] - colour[..., 1]).mean()  # red (left) against cyan (right)
    assert fringe > np.abs(mono[..., 0] - mono[..., 1]).mean() + 2
