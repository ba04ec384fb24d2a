"""The robot as a trainee sees it: lit at every pose of the boom, its parts told apart, and
not in the way of the tracking view."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.environment.mesh import Environment
from simulator.environment.procedural import horseshoe_tunnel
from simulator.render.camera import Camera
from simulator.render.cameras import CameraRig
from simulator.render.renderer import Frame, Renderer
from simulator.render.scene import SessionView, robot_parts
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on

from .conftest import SIZE, luminance

BOOM_LINKS = ("boom1", "boom1_tele", "boom2", "boom2_tele")
PART_CODE = 32768 - 64  # common.glsl: a part's G-buffer code is PART_CODE + its paint
LIT = 90.0  # mean display luminance (0..255) a lit yellow boom stays above
DARK = 50.0  # a yellow or steel face darker than this (display, 0..255) reads as black in the tunnel


@pytest.fixture(scope="module")
def scene(ctx):
    """A tunnel tall enough for the boom at full lift, the Potenza-class robot in it, and a
    renderer of it."""
    env = Environment.from_surface(horseshoe_tunnel(width=9.0, height=10.0, length=24.0, spacing=0.3, seed=3))
    session = Session(scenario_on(env, target_thickness_mm=30), environment=env)
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(session.env, session.assessed)
    yield session, SessionView(session), renderer
    session.close()


def _pose(session, view, **joints) -> None:
    robot = session.robot
    positions = {joint.name: joint.home for joint in robot.spec.joints}
    positions.update(joints)
    robot.set_joint_positions(positions)
    nozzle, jet = robot.nozzle_pose()
    view.latest.nozzle, view.latest.jet_dir = np.asarray(nozzle), np.asarray(jet)


def _brightness(rgba) -> float:
    """The luminance (0..1) of a URDF colour."""
    return float(np.dot(rgba[:3], (0.2126, 0.7152, 0.0722)))


def _part_codes(renderer: Renderer) -> np.ndarray:
    """(h, w) the G-buffer's code of the last frame, top row first (-1 where not a part)."""
    g = renderer.read_texture(renderer.targets().gbuffer, 4, np.uint8).astype(np.int64)
    code = g[..., 2] * 256 + g[..., 3]
    return np.where((code >= PART_CODE) & (code < 32768), code - PART_CODE, -1)


def _depth(renderer: Renderer) -> np.ndarray:
    """(h, w) the depth buffer of the last frame, top row first."""
    return renderer.read_texture(renderer.targets().depth, 1, np.float32)[..., 0]


def _cameras(session, view) -> dict[str, Camera]:
    """Two views of the boom: from behind the carrier's right, high up, and from the right
    wall level with the boom's middle."""
    x, y, _ = session.robot.carrier_pose
    floor = float(view.lo[2])
    boom = np.mean([session.robot.link_poses()[link][0] for link in BOOM_LINKS], axis=0)
    behind = Camera(position=(x + 3.6, y - 6.0, floor + 4.0), fov_deg=60.0).looking_at(boom)
    side = Camera(position=(x + 4.0, boom[1], floor + 2.0), fov_deg=60.0).looking_at(boom)
    return {"behind": behind, "side": side}


POSES = {
    "boom down": {"boom_lift": -0.3},
    "lifted to the top": {"boom_lift": 1.1345},
    "slewed": {"boom_slew": 0.6981, "boom_lift": 0.4},
    "telescoped": {"boom_lift": 0.5, "boom_telescope": 2.5, "boom2_fold": 0.0, "boom2_telescope": 2.0},
}


@pytest.mark.parametrize("pose", list(POSES))
def test_the_boom_is_lit_at_every_pose(scene, pose):
    session, view, renderer = scene
    _pose(session, view, **POSES[pose])
    parts = robot_parts(session.robot)
    # the boom's sections (painted and bare metal), not its black hose or grey lamp housings
    sections = [shape.link in BOOM_LINKS and _brightness(shape.rgba) > 0.5 for shape in session.robot.spec.visuals]
    without_boom = [part for part, section in zip(parts, sections, strict=True) if not section]
    for name, camera in _cameras(session, view).items():
        frame = view.frame(camera, hud=False, overlay=False)
        renderer.render(frame)
        image, codes, depth = renderer.image(), _part_codes(renderer), _depth(renderer)
        renderer.render(Frame(camera=camera, lights=frame.lights, parts=without_boom))
        # where the boom was drawn: what lies behind it is farther (the paints' codes are no
        # guide, each frame numbers its own palette)
        boom = (codes >= 0) & (depth < _depth(renderer))
        assert boom.sum() > 100, f"{pose}, {name} camera: the boom is not in view"
        shown = luminance(image[boom])
        assert shown.mean() > LIT, f"{pose}, {name} camera: the boom is dark ({shown.mean():.0f})"
        assert (shown < DARK).mean() < 0.1, f"{pose}, {name} camera: {(shown < DARK).mean():.0%} of the boom is black"


def test_the_carrier_and_the_boom_show_their_parts_paints(scene):
    session, view, renderer = scene
    _pose(session, view)
    camera = _cameras(session, view)["behind"]
    parts = robot_parts(session.robot)
    links = [shape.link for shape in session.robot.spec.visuals]
    frame = view.frame(camera, hud=False, overlay=False)
    for group, wanted in (("carrier", 5), ("boom", 3)):
        chosen = [part for part, link in zip(parts, links, strict=True)
                  if (link in BOOM_LINKS) == (group == "boom") and link in (*BOOM_LINKS, "carrier")]
        renderer.render(Frame(camera=camera, lights=frame.lights, parts=chosen))
        codes = _part_codes(renderer)
        drawn = codes[codes >= 0]
        assert drawn.size > 200, f"the {group} is not in view"
        paints, counts = np.unique(drawn, return_counts=True)
        seen = paints[counts > 0.01 * drawn.size]
        # chassis, bodywork, glass, tyres, hopper on the carrier; boom, telescopes, ram, hose on the boom
        assert len(seen) >= wanted, f"the {group} shows {len(seen)} paints, not {wanted}: one-colour blocks"


ROBOT_SHARE = 0.2  # the most of the tracking view the robot may take: it is there to show the work


def test_the_tracking_view_shows_the_work_past_the_robot(scene):
    session, view, renderer = scene
    for pose in ("boom down", "lifted to the top"):
        _pose(session, view, **POSES[pose])
        rig = CameraRig(mode="tracking")
        rig.aspect = SIZE[0] / SIZE[1]
        rig.settle(view.focus(), 1.0)
        renderer.render(view.frame(rig.camera, camera_mode="tracking", hud=False, overlay=False))
        share = float((_part_codes(renderer) >= 0).mean())
        assert share > 0.003, f"{pose}: the nozzle is not in the tracking view"
        assert share < ROBOT_SHARE, f"{pose}: the robot fills {share:.0%} of the tracking view"
