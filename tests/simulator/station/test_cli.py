"""``python -m simulator station``: its options, clear errors for bad ones, and the fault path
of a station killed between the outbox and the upload (a real process against a fake LMS)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.simulator.station.helpers import KEY, FakeLMS
from tests.simulator.station.test_program import launch

ROOT = Path(__file__).resolve().parents[3]


def station(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "simulator", "station", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=60, **kwargs)


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "station.key"
    path.write_text(f"\n  {KEY}\n")
    return path


def test_help_lists_the_options():
    result = station("--help")
    assert result.returncode == 0
    for option in ("--server", "--key-file", "--device", "--headless", "--data-dir", "--speed"):
        assert option in result.stdout


@pytest.mark.parametrize("server, message", [
    ("ftp://lms:21", "must start with http:// or https://"),
    ("http://lms:8000/lms/", "without a path or query"),
    ("http://lms:8000/?x=1", "without a path or query"),
    ("https://user:pw@lms", "must not carry credentials"),
    ("http://", "names no host"),
])
def test_a_bad_server_url_is_a_clear_error(server, message, key_file, tmp_path):
    result = station("--server", server, "--key-file", str(key_file), "--headless", "--device", "autopilot",
                     "--data-dir", str(tmp_path / "data"))
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr


def test_a_missing_or_empty_key_file_is_a_clear_error(tmp_path):
    empty = tmp_path / "empty.key"
    empty.write_text("\n  \n")
    for path, message in ((tmp_path / "none.key", "cannot read the key file"), (empty, "is empty")):
        result = station("--server", "http://lms:8000", "--key-file", str(path), "--headless",
                         "--device", "autopilot")
        assert result.returncode == 2 and message in result.stderr


def test_headless_needs_an_operator(key_file):
    result = station("--server", "http://lms:8000", "--key-file", str(key_file), "--headless")
    assert result.returncode == 2
    assert "--headless needs --device autopilot or sloppy" in result.stderr


def test_a_negative_speed_is_refused(key_file):
    result = station("--server", "http://lms:8000", "--key-file", str(key_file), "--headless",
                     "--device", "autopilot", "--speed", "-1")
    assert result.returncode == 2 and "--speed" in result.stderr


def _start(lms, key_file, data, **env):
    return subprocess.Popen(
        [sys.executable, "-m", "simulator", "station", "--server", lms.origin, "--key-file", str(key_file),
         "--headless", "--device", "autopilot", "--speed", "0", "--data-dir", str(data)],
        cwd=ROOT, env={**os.environ, **env}, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_a_station_killed_after_the_outbox_write_delivers_on_the_next_start(key_file, tmp_path):
    data = tmp_path / "data"
    with FakeLMS(heartbeat_s=5) as lms:
        first = _start(lms, key_file, data, SOE_STATION_FAILPOINT="before-upload")
        lms.wait_for(lambda: lms.frames("hello"), 60, "hello")
        lms.send(launch(12, "l-1"))
        _, stderr = first.communicate(timeout=180)
        assert first.returncode == 70, stderr[-2000:]
        assert lms.http.posts == [] and not lms.frames("attempt.ended")
        assert [p.name for p in (data / "outbox").iterdir()] == ["000001-attempt-12"]

        hellos = len(lms.frames("hello"))  # the first run may have said hello again on a slow machine
        second = _start(lms, key_file, data)
        lms.wait_for(lambda: len(lms.frames("hello")) > hellos, 60, "the second run's hello")
        # results are delivered at start as well as after each accepted hello
        # (simulator/station/link.py): the hello lists the waiting attempt unless that first
        # delivery had it stored before the socket was up
        assert lms.frames("hello")[hellos]["payload"]["outbox"] == [12] or lms.http.posts
        lms.wait_for(lambda: lms.http.posts, 60, "the upload")
        # a second attempt, stopped by SIGTERM while it runs: its results are kept
        lms.send(launch(13, "l-2", {"environment": "drift", "time_limit_s": 600.0}))
        lms.wait_for(lambda: any(d["payload"]["attempt"] == 13 for d in lms.frames("live")), 120, "attempt 13")
        time.sleep(0.5)
        second.send_signal(signal.SIGTERM)
        _, stderr = second.communicate(timeout=60)
    assert second.returncode == 0, stderr[-2000:]
    assert [p.path for p in lms.http.posts][0] == "/station-api/attempts/12/result"
    assert not (data / "outbox" / "000001-attempt-12").exists()
    ended = [d["payload"] for d in lms.frames("attempt.ended")]
    assert {"attempt": 13, "reason": "the station program was stopped",
            "stopped": "the station program was stopped"} in ended
    kept = [p.name for p in (data / "outbox").iterdir() if p.name.endswith("-attempt-13")]
    delivered = [p for p in lms.http.posts if p.path == "/station-api/attempts/13/result"]
    assert kept or delivered  # in the outbox for the next start, unless it went out already
    assert KEY not in stderr and "Traceback" not in stderr
    assert "link: online as Bay 1 (Tunnel Co)" in stderr


def test_a_mapping_for_another_device_is_refused_before_connecting(key_file, tmp_path):
    # a learned serial remote's file, given with the keyboard: no window opens, nothing connects
    learned = tmp_path / "remote.toml"
    learned.write_text((ROOT / "simulator" / "controls" / "serial-default.toml").read_text())
    result = station("--server", "http://lms:8000", "--key-file", str(key_file), "--device", "keyboard",
                     "--mapping", str(learned), "--data-dir", str(tmp_path / "data"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "--mapping" in result.stderr and "is a serial remote mapping" in result.stderr
    assert not (tmp_path / "data").exists()
    result = station("--server", "http://lms:8000", "--key-file", str(key_file), "--headless",
                     "--device", "autopilot", "--mapping", str(learned))
    assert result.returncode == 2 and "for a control device" in result.stderr
