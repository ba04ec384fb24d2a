"""Every camera mode in every built-in environment frames the work from a spot in the clear:
inside the tunnel, at least the documented clearance from the rock, the nozzle and the hit point
in view and not hidden by the rock or the boom."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from simulator.controls.state import ControlState
from simulator.environment import builtin
from simulator.render.cameras import MODES, CameraRig, FixedCamera, ViewInput
from simulator.render.scene import SessionView, robot_parts
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on

CLEARANCE_M = 0.4  # docs/render.md: cameras keep at least this far from the rock
ASPECT = 16 / 9
# three boom poses: lifted towards the face, slewed to one wall, slewed to the other and tilted
MOVES = (({"boom_lift": 0.4}, 30), ({"boom_slew": 0.6, "boom_lift": 0.3}, 60),
         ({"boom_slew": -0.8, "nozzle_tilt": 0.5}, 90))


def _directions(count: int = 240) -> np.ndarray:
    """``count`` unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    i = np.arange(count) + 0.5
    z = 1 - 2 * i / count
    phi = math.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


DIRECTIONS = _directions()


@pytest.fixture(scope="module")
def built_ins(tmp_path_factory):
    """The built-in environments at a coarse spacing, built once into a cache of their own."""
    saved = os.environ.get("SOE_CACHE_DIR")
    os.environ["SOE_CACHE_DIR"] = str(tmp_path_factory.mktemp("builtins"))
    try:
        yield {name: builtin.environment(name, spacing=0.3) for name in builtin.names()}
    finally:
        if saved is None:
            os.environ.pop("SOE_CACHE_DIR", None)
        else:
            os.environ["SOE_CACHE_DIR"] = saved


def _poses(env):
    """(session, focus) at each boom pose of MOVES in turn (the same session, moved on)."""
    session = Session(scenario_on(env), environment=env)
    try:
        view = SessionView(session)
        for axes, steps in MOVES:
            for _ in range(steps):
                view.observe(session.step(ControlState(axes=axes, buttons={"spray"})))
            focus = view.focus()
            assert focus.hit is not None, "the jet reaches no rock"
            yield session, focus
    finally:
        session.close()


def _cast(session, origin, direction, max_range=math.inf):
    tri, t, _, _, side = session.engine.cast(np.asarray(origin, dtype=np.float64), direction, 1e-9,
                                             np.zeros((1, 2)), max_range=max_range)
    return int(tri[0]), float(t[0]), int(side[0])


def _in_the_clear(session, eye) -> tuple[bool, float]:
    """(inside the tunnel, distance to the nearest surface m) by casting rays all round."""
    nearest, inside = math.inf, True
    for direction in DIRECTIONS:
        tri, t, side = _cast(session, eye, direction)
        if tri >= 0:  # misses leave through an open end
            inside &= side == 1  # the rock faces the tunnel: a back face means behind the rock
            nearest = min(nearest, t)
    for vertical in ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)):  # under the crown, over the floor
        inside &= _cast(session, eye, np.array(vertical))[2] == 1
    return inside, nearest


def _rock_hides(session, eye, point) -> bool:
    delta = np.asarray(point) - eye
    length = float(np.linalg.norm(delta))
    tri, _, _ = _cast(session, eye, delta / length, max_range=length - 0.05)
    return tri >= 0


def _boom_hides(session, eye, point, skip_end_m=0.0) -> bool:
    """A robot part (its drawn shape's box) on the line from ``eye`` to ``point``, leaving out
    the last ``skip_end_m`` (the nozzle itself sits inside the nozzle head)."""
    delta = np.asarray(point) - eye
    length = float(np.linalg.norm(delta))
    t = np.linspace(0.0, (length - skip_end_m) / length, 400)
    points = np.c_[eye + t[:, None] * delta, np.ones(len(t))]
    for part in robot_parts(session.robot):
        local = points @ np.linalg.inv(part.model).T
        if (np.abs(local[:, :3]) <= 0.5).all(axis=1).any():
            return True
    return False


def _in_frame(camera, point) -> bool:
    view, proj, _ = camera.eye(0, 0.0, 1.0, ASPECT)
    clip = proj @ view @ np.r_[np.asarray(point, dtype=np.float64), 1.0]
    if clip[3] <= 0:
        return False
    return bool(np.all(np.abs(clip[:2] / clip[3]) <= 1.0))


def _cameras(focus):
    """(label, camera) for every mode and every fixed viewpoint, each as a trainee meets it."""
    out = []
    for mode in ("tracking", "free", "map"):  # a station that starts in this mode
        rig = CameraRig(mode=mode)
        rig.aspect = ASPECT
        out.append((mode, rig.settle(focus, 2.0)))
    rig = CameraRig(mode="fixed")
    rig.aspect = ASPECT
    for name in FixedCamera.NAMES:
        out.append((f"fixed/{name}", rig.update(1 / 30, ViewInput(), focus)))
        rig.update(1 / 30, ViewInput(next_view=True), focus)
    rig.set_mode("swap")  # the camera button steps on from the fixed views to swap
    out.append(("swap", rig.settle(focus, 1.0)))
    assert {label.split("/")[0] for label, _ in out} == set(MODES)
    return out


@pytest.mark.parametrize("name", builtin.names())
def test_every_camera_frames_nozzle_and_hit_from_the_clear(built_ins, name):
    failures = []
    for session, focus in _poses(built_ins[name]):
        for label, camera in _cameras(focus):
            eye = np.asarray(camera.position, dtype=np.float64)
            where = f"{name} {label} at {np.round(eye, 2).tolist()}"
            inside, nearest = _in_the_clear(session, eye)
            if not inside:
                failures.append(f"{where}: outside the tunnel")
            if nearest < CLEARANCE_M:
                failures.append(f"{where}: {nearest:.2f} m from the rock")
            for what, point, skip in (("nozzle", focus.nozzle, 0.35), ("hit point", focus.hit, 0.0)):
                if not _in_frame(camera, point):
                    failures.append(f"{where}: the {what} is out of frame")
                if _rock_hides(session, eye, point):
                    failures.append(f"{where}: the rock hides the {what}")
                if _boom_hides(session, eye, point, skip):
                    failures.append(f"{where}: the robot hides the {what}")
    assert not failures, "\n".join(failures)


def test_tracking_frames_the_work_from_the_clear_while_the_boom_moves(built_ins):
    """Through a lift, slews to both walls and the trainee panning the camera round to straight
    behind the boom, the eased tracking camera keeps its clearance, and neither the boom nor the
    rock comes between it and the hit point (checked every 5th frame; the camera may lag a
    moment behind a fast boom, so two checks may miss)."""
    env = built_ins["drift"]
    moving = Session(scenario_on(env), environment=env)
    try:
        view = SessionView(moving)
        rig = CameraRig(mode="tracking")
        rig.settle(view.focus(), 1.0)
        failures = []
        for step in range(360):
            axes = ({"boom_lift": 0.5} if step < 60 else
                    {"boom_slew": 0.8 if step < 160 else -0.8 if step < 200 else 0.0, "boom_telescope": 0.3})
            view.observe(moving.step(ControlState(axes=axes, buttons={"spray"})))
            focus = view.focus()
            pan = -0.5 if 200 <= step < 260 else 0.0  # the orbit's 0.6 rad off the boom's line, undone
            camera = rig.update(moving.dt, ViewInput(camera_axes=(pan, 0.0, 0.0)), focus)
            if step % 5 or focus.hit is None:
                continue
            eye = np.asarray(camera.position, dtype=np.float64)
            inside, nearest = _in_the_clear(moving, eye)
            if not inside or nearest < CLEARANCE_M:
                failures.append(f"step {step}: {nearest:.2f} m from the rock, inside {inside}")
            if _boom_hides(moving, eye, focus.hit) or _rock_hides(moving, eye, focus.hit):
                failures.append(f"step {step}: the hit point is hidden")
        assert len(failures) <= 2, "\n".join(failures)
    finally:
        moving.close()
