"""Headless frames of recorded sessions: replay a session log to a moment and render it.

The session is re-simulated from its log (deterministic, so the frame shows exactly what the
student saw at that time, concrete included), the path thread and the particles are rebuilt on
the way, the chosen camera mode is given a few seconds to settle, and one frame is rendered
through EGL with the full pipeline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simulator.render.cameras import CameraRig
from simulator.render.stereo import StereoMode


class SnapshotError(ValueError):
    """The snapshot cannot be made (bad log, other scenario, time past the end); says why."""


def start_camera(rig: CameraRig, focus, mode: str) -> None:
    """Put ``rig`` in ``mode``, starting the free and map cameras from the operator's stand."""
    if mode in ("free", "map"):
        rig.set_mode("fixed")
        rig.settle(focus, 0.1)
    rig.set_mode(mode)
    rig.settle(focus)


def snapshot(scenario, log_path: str | Path, at_s: float, *, camera: str = "tracking",
             size: tuple[int, int] = (1280, 720), stereo: StereoMode = StereoMode.MONO,
             environment: str | None = None, overlay: bool = True, hud: bool = True
             ) -> tuple[np.ndarray, float]:
    """The frame of the session recorded in ``log_path`` at ``at_s`` seconds.

    scenario : the Scenario the log was recorded on (checked against the log's header)
    environment : built-in name or .npz path (default: the scenario's built-in)
    Returns (image (height, width, 3) uint8, the session time shown, s).
    """
    from simulator.render.gl import headless_context
    from simulator.render.renderer import Renderer
    from simulator.render.scene import SessionView, load_environment, overlay_region
    from simulator.scenario import ScenarioError
    from simulator.session import Session, SessionError
    from simulator.sessionlog import LogError, read_log

    try:
        header, reader = read_log(log_path)
    except LogError as error:
        raise SnapshotError(str(error)) from None
    except OSError as error:
        raise SnapshotError(f"cannot read the session log {log_path}: {error.strerror}") from None
    if header.get("scenario") != scenario.to_dict():
        raise SnapshotError(f"the log {log_path} was recorded on another scenario "
                            f"({header.get('scenario', {}).get('name', '?')!r})")
    if environment is None and scenario.environment_is_hash:
        raise SnapshotError("the scenario names an environment by hash; give --environment FILE.npz")
    try:
        env = load_environment(environment or scenario.environment)
        session = Session.from_log_header(header, environment=env)
    except (ValueError, ScenarioError, SessionError) as error:
        raise SnapshotError(str(error)) from None
    with session:
        view = SessionView(session)
        try:
            for controls in reader:
                if session.time_s + session.dt / 2 > at_s or session.ended:
                    break
                view.observe(session.step(controls), controls.device_lost)
        except LogError as error:
            raise SnapshotError(f"the session log {log_path} is damaged: {error}") from None
        if session.time_s + session.dt / 2 < at_s:
            raise SnapshotError(f"the log ends at {session.time_s:.2f} s, before {at_s:g} s")
        rig = CameraRig()
        rig.aspect = size[0] / size[1]
        try:
            start_camera(rig, view.focus(), camera)
        except ValueError as error:
            raise SnapshotError(str(error)) from None
        ctx = headless_context()
        try:
            renderer = Renderer(ctx, size)
            renderer.set_environment(session.env, overlay_region(session))
            renderer.render(view.frame(rig.camera, camera_mode=camera, overlay=overlay, hud=hud,
                                       stereo=stereo))
            return renderer.image(), session.time_s
        finally:
            ctx.release()
