"""``snapshot`` renders a recorded session headless; ``practice`` runs in a real window (Xvfb)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from simulator.cli import main
from simulator.controls.state import ControlState
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on, small_tunnel

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(scenario file, log file, environment file) of 1.5 s of spraying on the small tunnel."""
    folder = tmp_path_factory.mktemp("recorded")
    env = small_tunnel()
    env_path = env.save(folder / "tunnel.npz")
    scenario = scenario_on(env, target_thickness_mm=30)
    scenario_path = folder / "scenario.json"
    scenario_path.write_text(scenario.to_json(), encoding="utf-8")
    with Session(scenario, environment=env, log_path=folder / "session.soelog") as session:
        controls = ControlState(axes={"boom_lift": 0.4, "boom_slew": 0.2}, buttons={"spray"})
        for _ in range(90):
            session.step(controls)
    return scenario_path, folder / "session.soelog", Path(env_path)


def test_snapshot_renders_a_frame_of_the_recorded_session(recorded, tmp_path, capsys):
    scenario, log, env = recorded
    out = tmp_path / "frame.png"
    status = main(["snapshot", "--scenario", str(scenario), "--log", str(log), "--at", "1.0",
                   "--camera", "tracking", "--out", str(out), "--size", "320x180",
                   "--environment", str(env)])
    assert status == 0
    image = np.asarray(Image.open(out))
    assert image.shape == (180, 320, 3) and image.std() > 8
    assert "at 1.00 s" in capsys.readouterr().out


def test_snapshot_past_the_end_of_the_log_is_a_clear_error(recorded, tmp_path, capsys):
    scenario, log, env = recorded
    out = tmp_path / "frame.png"
    status = main(["snapshot", "--scenario", str(scenario), "--log", str(log), "--at", "30",
                   "--out", str(out), "--environment", str(env)])
    assert status == 2
    assert "the log ends at 1.50 s" in capsys.readouterr().err
    assert not out.exists()


def _free_display() -> int:
    for number in range(90, 200):
        if not Path(f"/tmp/.X{number}-lock").exists() and not Path(f"/tmp/.X11-unix/X{number}").exists():
            return number
    pytest.fail("no free X display number between :90 and :199")


@pytest.fixture
def xvfb():
    """A virtual X display (Xvfb) of our own, stopped afterwards."""
    binary = shutil.which("Xvfb")
    if binary is None:
        pytest.fail("Xvfb is not installed; the practice window test needs it (apt-get install xvfb)")
    number = _free_display()
    server = subprocess.Popen([binary, f":{number}", "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 20
    while not Path(f"/tmp/.X11-unix/X{number}").exists():
        if server.poll() is not None or time.monotonic() > deadline:
            server.kill()
            pytest.fail(f"Xvfb did not start on :{number}: {server.stderr.read().decode()[-500:]}")
        time.sleep(0.1)
    yield f":{number}"
    server.terminate()
    server.wait(timeout=10)


@pytest.mark.slow
def test_practice_runs_in_a_window_driven_by_the_keyboard_and_ends_on_a_results_screen(
        xvfb, recorded, tmp_path):
    _, _, env = recorded
    out = tmp_path / "results"
    environ = {**os.environ, "DISPLAY": xvfb, "SDL_VIDEODRIVER": "x11", "SDL_AUDIODRIVER": "dummy"}
    # hold space (spray) and w (boom up) through the keyboard device for a few seconds
    run = subprocess.run(
        [sys.executable, "-m", "simulator", "practice", "--env", str(env), "--device", "keyboard",
         "--size", "320x180", "--duration", "3", "--results-seconds", "0.5",
         "--press", "w@0.1:2.5", "--press", "space@0.3:2.8", "--out", str(out)],
        cwd=REPO, env=environ, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "Traceback" not in run.stderr
    results = json.loads((out / "results.json").read_text())
    assert results["stats"]["time_s"] == pytest.approx(3.0, abs=0.02)
    assert results["stats"]["sprayed_m3"] > 0  # the spray key reached the session
    screen = np.asarray(Image.open(out / "results_screen.png")).astype(float)
    assert screen.shape == (180, 320, 3)
    centre = screen[60:120, 100:220]
    assert centre.std() > 5  # the results text is drawn over the middle of the view
    assert (out / "thickness_map.png").is_file()
