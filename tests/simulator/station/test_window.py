"""The station's window: the idle screen's words and layout, clear errors for a device that is
missing, and (under Xvfb) a whole run in a window: idle, an attempt driven by the autopilot
with its result uploaded once, the results screen, idle again."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from simulator.station.link import (
    CLOSE_REASONS,
    CONNECTING,
    KEY_REFUSED,
    OFFLINE,
    ONLINE,
    LinkState,
)
from simulator.station.window import CARD_BACKGROUND, card_image, idle_card
from tests.simulator.render import test_commands
from tests.simulator.station.helpers import KEY, FakeLMS
from tests.simulator.station.test_program import launch

ROOT = Path(__file__).resolve().parents[3]
STATION = {"id": 3, "name": "Bay 1", "organisation": "Tunnel Co"}  # what FakeLMS accepts with
SIZE = (320, 240)
needs_xvfb = pytest.mark.skipif(shutil.which("Xvfb") is None, reason="Xvfb is not installed")
xvfb = test_commands.xvfb  # the practice window tests' virtual display


def _words(state: LinkState, station=None, **kwargs) -> list[str]:
    title, lines = idle_card(state, station, "http://lms:8000", **kwargs)
    return [title] + [text for text, _ in lines]


def test_the_idle_screen_names_the_station_and_says_the_link_state_in_words():
    assert _words(LinkState(CONNECTING))[:2] == ["SOE station", "not connected yet"]
    online = _words(LinkState(ONLINE, station=STATION), STATION)
    assert online[:2] == ["Bay 1", "Tunnel Co"]
    assert "online" in online and "waiting for an attempt" in online
    assert "server  http://lms:8000" in online
    offline = _words(LinkState(OFFLINE, "cannot connect: refused", retry_at=100.0), STATION, now=96.2)
    assert "offline, retrying in 4 s" in offline and "cannot connect: refused" in offline
    refused = _words(LinkState(OFFLINE, CLOSE_REASONS[KEY_REFUSED], retry_at=130.0), now=100.0)
    assert "key refused: get a new key from your instructor" in refused
    assert "press Esc again to quit" in _words(LinkState(CONNECTING), quit_armed=True)


def test_long_lines_wrap_inside_a_small_window():
    title, lines = idle_card(LinkState(OFFLINE, "cannot connect: [Errno 111] Connect call failed "
                                                "('192.168.100.200', 8443) after a long wait",
                                       retry_at=0.0), STATION, "https://lms.tunnel-company.example:8443", now=0.0)
    image = np.asarray(card_image(title, lines, SIZE)).astype(int)
    assert image.shape == (240, 320, 3)
    margin = image[:, :8]  # no text reaches the edge: it wraps
    assert (margin == CARD_BACKGROUND).all()
    assert (image != CARD_BACKGROUND).any(axis=2).sum() > 500  # and there is text


def _station(*args: str, env=None, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "simulator", "station", *args], cwd=ROOT,
                            env={**os.environ, "SDL_AUDIODRIVER": "dummy", **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "station.key"
    path.write_text(KEY + "\n")
    return path


def test_a_missing_serial_port_is_a_clear_error_before_anything_connects(key_file, tmp_path):
    run = _station("--server", "http://127.0.0.1:9", "--key-file", str(key_file),
                   "--device", "serial:/dev/ttyNO-SUCH-PORT", "--data-dir", str(tmp_path / "data"))
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 2
    assert "no serial port /dev/ttyNO-SUCH-PORT" in stderr and "Traceback" not in stderr
    assert "link:" not in stderr


@needs_xvfb
@pytest.mark.slow
def test_a_missing_gamepad_is_a_clear_error(xvfb, key_file, tmp_path):
    run = _station("--server", "http://127.0.0.1:9", "--key-file", str(key_file), "--device", "gamepad",
                   "--size", "320x240", "--data-dir", str(tmp_path / "data"),
                   env={"DISPLAY": xvfb, "SDL_VIDEODRIVER": "x11", "SDL_JOYSTICK_DEVICE": "/dev/null"})
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 2, stderr[-2000:]
    assert "gamepad" in stderr and "Traceback" not in stderr


def _wait_for_file(path: Path, timeout: float) -> np.ndarray:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"no {path.name}"
        time.sleep(0.1)
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


@needs_xvfb
@pytest.mark.slow
def test_the_station_window_idles_runs_an_attempt_shows_its_results_and_idles_again(xvfb, key_file, tmp_path):
    shots = tmp_path / "shots"
    data = tmp_path / "data"
    with FakeLMS(heartbeat_s=5) as lms:
        expected_idle = np.asarray(card_image(*idle_card(LinkState(ONLINE, station=STATION), STATION, lms.origin),
                                              SIZE)).astype(int)
        station = _station("--server", lms.origin, "--key-file", str(key_file), "--device", "autopilot",
                           "--speed", "0", "--size", "320x240", "--data-dir", str(data),
                           env={"DISPLAY": xvfb, "SDL_VIDEODRIVER": "x11", "SOE_STATION_SCREENSHOTS": str(shots)})
        try:
            lms.wait_for(lambda: lms.frames("hello"), 60, "hello")
            # the idle screen shows the station as the server named it
            lms.wait_for(lambda: (shots / "idle-1.png").exists() and np.array_equal(
                np.asarray(Image.open(shots / "idle-1.png").convert("RGB")).astype(int), expected_idle),
                30, "the idle screen with the station's name")
            assert lms.frames("hello")[0]["payload"]["capabilities"] == ["autopilot", "window"]
            lms.send(launch(12, "l-1", {"environment": "drift", "time_limit_s": 1.0}))
            lms.wait_for(lambda: lms.frames("attempt.ended"), 240, "attempt.ended")
            lms.wait_for(lambda: lms.http.posts, 60, "the upload")
            # back to the idle screen once the results screen closes by itself
            idle_again = _wait_for_file(shots / "idle-2.png", 60)
            lms.wait_for(lambda: np.array_equal(np.asarray(Image.open(shots / "idle-2.png").convert("RGB")).astype(int),
                                                expected_idle), 20, "the idle screen again")
        finally:
            station.send_signal(signal.SIGTERM)
            _, stderr = station.communicate(timeout=60)
    assert station.returncode == 0, stderr[-3000:]
    assert "Traceback" not in stderr and KEY not in stderr
    ended = [d["payload"] for d in lms.frames("attempt.ended")]
    assert ended == [{"attempt": 12, "reason": "time_s >= 1 reached", "stopped": None}]
    assert [p.path for p in lms.http.posts] == ["/station-api/attempts/12/result"]  # once
    assert lms.frames("live")  # the monitor saw it run
    session = _wait_for_file(shots / "session-1.png", 1)
    assert session.shape == (240, 320, 3) and session.std() > 8  # the 3D view, not a card
    assert np.abs(session - idle_again).mean() > 10
    results = np.asarray(Image.open(data / "sessions" / "12" / "results_screen.png")).astype(float)
    assert results[60:180, 80:240].std() > 5  # the results text over the middle of the view
    assert (shots / "launch-1.png").is_file() and (shots / "results-1.png").is_file()


def test_the_device_is_opened_with_the_mapping_it_was_given(tmp_path):
    # a station whose keyboard sprays on F (its learned or edited file), not the shipped Space
    from simulator.controls.mapping import load_mapping
    from simulator.station.practice import PracticeApp, PracticeOptions

    path = tmp_path / "keys.toml"
    shipped = (Path(__file__).resolve().parents[3] / "simulator" / "controls" / "keyboard-default.toml").read_text()
    path.write_text(shipped.replace('spray = "key:space"', 'spray = "key:f"'))
    keyboard = PracticeApp(None, "keyboard", PracticeOptions(mapping=load_mapping(path)))._open_device()
    keyboard.key_down("space")
    assert not keyboard.poll().button("spray")
    keyboard.key_down("f")
    assert keyboard.poll().button("spray")
    shipped_keyboard = PracticeApp(None, "keyboard", PracticeOptions())._open_device()
    shipped_keyboard.key_down("space")
    assert shipped_keyboard.poll().button("spray")
