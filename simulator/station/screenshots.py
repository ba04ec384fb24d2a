"""Screenshots of the station as a trainee sees it, for the documentation (headless, EGL).

:func:`take_screenshots` runs a short session of a shipped scenario (by default free practice
in the built-in ``drift``) with the autopilot at the remote, then renders, with the HUD: each
camera mode (``camera-<mode>.png``, each camera placed as a trainee would take it there; the
overlay off, to show the rock and the concrete as they are), practice from the tracking camera
with the thickness overlay and its legend on (``practice.png``), and the results screen with
the thickness map (``results.png``, as practice mode shows it when the session ends). The
images are reduced to a 256-colour palette, so that they stay small in the repository.
``python -m simulator screenshots`` is the command (its defaults write ``docs/images/``).
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

from simulator.render.cameras import MODES, CameraRig, ViewInput

DEFAULT_SIZE = (960, 540)
DEFAULT_SCENARIO = "practice"
DEFAULT_SECONDS = 30.0  # the autopilot has set up and sprayed a first stretch of wall foot by then
SHOTS = tuple(f"camera-{mode}" for mode in MODES) + ("practice", "results")
PALETTE_COLOURS = 256


def take_screenshots(out_dir: str | Path, *, size: tuple[int, int] = DEFAULT_SIZE,
                     scenario: str | object = DEFAULT_SCENARIO, seconds: float = DEFAULT_SECONDS,
                     environment: object | None = None, operator: str = "autopilot") -> list[Path]:
    """Write the screenshots (:data:`SHOTS`, as ``NAME.png``) into ``out_dir`` (made if
    missing) and return their paths.

    size : (width, height) px;  scenario : a shipped scenario's name, a JSON file or a Scenario;
    seconds : session time the operator works before the pictures are taken, s (> 0);
    environment : an Environment to use instead of the scenario's built-in one;
    operator : a registered operator's spec (:func:`simulator.operators.from_spec`).
    """
    from PIL import Image

    from simulator import operators
    from simulator.render.gl import headless_context
    from simulator.render.renderer import Renderer
    from simulator.render.scene import SessionView, overlay_region
    from simulator.scenario import Scenario, load_scenario
    from simulator.session import Session
    from simulator.station.results import results_lines, results_screen, write_results

    width, height = size
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise ValueError(f"screenshot size {width}x{height} is outside 16..8192 pixels")
    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds!r}")
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    driver = operators.from_spec(operator)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    def save(name: str, pixels) -> None:
        # max-coverage keeps the few saturated colours (overlay, legend, HUD swatches) that a
        # median cut merges into the rock's greys
        image = Image.fromarray(pixels).quantize(PALETTE_COLOURS, method=Image.Quantize.MAXCOVERAGE)
        path = out / f"{name}.png"
        image.save(path, optimize=True)
        paths.append(path)

    with Session(scenario, environment=environment) as session:
        driver.reset(session)
        view = SessionView(session)
        while session.time_s < seconds - session.dt / 2 and not session.ended:
            controls = driver.controls(session)
            if controls is None:
                break
            view.observe(session.step(controls))
        ctx = headless_context()
        try:
            renderer = Renderer(ctx, size)
            renderer.set_environment(session.env, overlay_region(session))
            focus = view.focus()
            rig = CameraRig()
            rig.aspect = width / height
            for mode in MODES:
                _place(rig, focus, mode)
                renderer.render(view.frame(rig.camera, camera_mode=mode, overlay=False))
                save(f"camera-{mode}", renderer.image())
            _place(rig, focus, "tracking")
            renderer.render(view.frame(rig.camera, camera_mode="tracking", overlay=True))
            save("practice", renderer.image())
            with tempfile.TemporaryDirectory(prefix="soe-screens-") as folder:
                results = write_results(session, Path(folder))
                lines = results_lines(results["stats"], session.evaluation)
                frame = view.frame(rig.camera, camera_mode="tracking", overlay=True,
                                   results=results_screen(results["evaluation"], lines))
                frame.hud = replace(frame.hud, results_image=results["thickness_map"])
                renderer.render(frame)
                save("results", renderer.image())
        finally:
            ctx.release()
    return paths


def _place(rig: CameraRig, focus, mode: str, dt: float = 1 / 30) -> None:
    """Put ``rig`` in ``mode`` where a trainee would have taken it: free flown up to the view
    over the carrier, swap orbited a little from the tracking camera, map walked from the
    operator's stand towards the work (a click on the floor ahead), the others settled."""
    fixed = rig.controllers["fixed"]
    if mode == "free":
        rig.set_mode("fixed")
        fixed.index = fixed.NAMES.index("overview")
        rig.settle(focus, 0.1)
        fixed.index = 0
    elif mode == "swap":
        rig.set_mode("tracking")
        rig.settle(focus)
        rig.set_mode("swap")
        for _ in range(40):  # round the work, so the boom does not hide it
            rig.update(dt, ViewInput(sticks={"boom_slew": -0.5}), focus)
        return
    elif mode == "map":
        rig.set_mode("fixed")
        rig.settle(focus, 0.1)
        rig.set_mode("map")
        rig.update(dt, ViewInput(click=(0.3, -0.8)), focus)
        for _ in range(int(6.0 / dt)):
            if rig.controllers["map"].destination is None:
                break
            rig.update(dt, ViewInput(), focus)
        return
    rig.set_mode(mode)
    rig.settle(focus)
