"""``python -m simulator controls learn`` and ``monitor`` against an emulated remote on a pty."""

from __future__ import annotations

import sys
import threading
import time

import pytest

from simulator.cli import controls as command
from simulator.cli import main
from simulator.controls.mapping import RawInput, load_mapping
from tests.simulator.controls.emulator import EmulatedRemote


@pytest.fixture
def emulated(tmp_path):
    remote = EmulatedRemote(tmp_path / "ttyREMOTE")
    yield remote
    remote.close()


class _Operator:
    """Plays the person at the remote: before each Enter, puts the levers where the prompt asks."""

    def __init__(self, remote: EmulatedRemote, script) -> None:
        self.remote = remote
        self.script = list(script)

    def readline(self) -> str:
        if not self.script:
            return ""
        channels, bits = self.script.pop(0)
        self.remote.set({i: 32768 for i in range(12)} | channels, bits)
        time.sleep(0.2)  # ten frames at 50 Hz
        return "\n"


def test_learn_walks_through_levers_and_buttons_and_writes_a_working_mapping(
    emulated, tmp_path, monkeypatch, capsys
):
    emulated.start()
    script = [
        ({}, 0),                 # all at rest
        ({5: 2000}, 0),          # drive "forward" moves channel 5 down: an inverted lever
        ({5: 63000}, 0),         # and the other way
        ({}, 0),                 # boom lift: the operator forgot to move it
        ({2: 64000}, 0),         # boom lift up
        ({2: 1000}, 0),          # boom lift down
        ({}, 1 << 3),            # spray button
        ({}, 1 << 10),           # end button
    ]
    monkeypatch.setattr(sys, "stdin", _Operator(emulated, script))
    out = tmp_path / "remote.toml"
    status = main(["controls", "learn", "--port", emulated.port, "--out", str(out),
                   "--axes", "drive,boom_lift", "--buttons", "spray,end"])
    printed = capsys.readouterr().out
    assert status == 0
    assert "no lever moved; try again" in printed
    mapping = load_mapping(out)
    assert mapping.axes["drive"].source.index == 5 and mapping.axes["drive"].invert
    assert mapping.axes["boom_lift"].source.index == 2 and not mapping.axes["boom_lift"].invert
    assert mapping.buttons["spray"].index == 3 and mapping.buttons["end"].index == 10
    channels = [32768] * 12
    channels[5], channels[2] = 2000, 1000
    state = mapping.apply(RawInput(channels=channels, bits=1 << 3))
    assert state.axis("drive") == 1.0 and state.axis("boom_lift") == -1.0 and state.button("spray")


def test_learn_reports_a_silent_remote_and_a_missing_port(emulated, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(command, "FIRST_FRAME_TIMEOUT_S", 0.3)
    assert main(["controls", "learn", "--port", emulated.port, "--out", str(tmp_path / "m.toml")]) == 2
    assert "no frames from" in capsys.readouterr().err
    assert main(["controls", "learn", "--port", str(tmp_path / "nope")]) == 2
    assert "cannot open the remote" in capsys.readouterr().err
    assert not (tmp_path / "m.toml").exists()
    assert main(["controls", "learn", "--port", emulated.port, "--axes", "boom_lfit"]) == 2
    assert "unknown axis boom_lfit" in capsys.readouterr().err


def test_monitor_shows_live_values_and_the_lost_remote(emulated, capsys):
    emulated.set({3: 65535}, bits=1)
    emulated.start()
    threading.Timer(0.8, emulated.unplug).start()
    assert main(["controls", "monitor", "--port", emulated.port, "--duration", "1.5", "--rate", "10"]) == 0
    printed = capsys.readouterr().out
    assert "boom_lift=+1.00" in printed and "spray" in printed and " Hz " in printed
    assert "remote lost" in printed
    assert "checksum errors 0" in printed


def test_monitor_prints_one_line_per_loss_however_its_reason_changes(emulated, capsys):
    emulated.set(bits=1)
    emulated.start()
    threading.Timer(0.6, emulated.unplug).start()  # unplugged, then not found at each retry
    threading.Timer(1.5, emulated.replug).start()
    assert main(["controls", "monitor", "--port", emulated.port, "--duration", "2.5", "--rate", "2"]) == 0
    captured = capsys.readouterr()
    lines = (captured.out + captured.err).splitlines()  # what a terminal shows
    lost = [line for line in lines if "lost" in line and not line.startswith("frames ")]
    assert len(lost) == 1 and "unplugged" in lost[0], lines
    assert sum(line.startswith("remote OK") for line in lines) == 2  # first frames, and back
    assert "losses 1, reconnects 1" in lines[-1]
