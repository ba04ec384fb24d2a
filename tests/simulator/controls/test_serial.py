"""The serial remote: protocol parsing, and a real pyserial link through a pseudo-terminal."""

from __future__ import annotations

import random
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simulator.controls.serial import FRAME_RATE_HZ, FrameParser, SerialRemote, encode_frame
from tests.simulator.controls.emulator import EmulatedRemote


def _frames(count: int, seed: int = 0) -> list[tuple[list[int], int, int]]:
    rng = random.Random(seed)
    return [([rng.randrange(65536) for _ in range(rng.randint(1, 16))], rng.getrandbits(32), i)
            for i in range(count)]


@settings(max_examples=60, deadline=None)
@given(garbage=st.lists(st.binary(max_size=40), min_size=8, max_size=8),
       cuts=st.lists(st.integers(min_value=1, max_value=30), min_size=1, max_size=20))
def test_parser_recovers_every_frame_from_garbage_in_any_chunking(garbage, cuts):
    sent = _frames(8)
    stream = b"".join(junk + encode_frame(ch, bits, seq) for junk, (ch, bits, seq) in zip(garbage, sent, strict=True))
    parser = FrameParser()
    received = []
    position, i = 0, 0
    while position < len(stream):
        size = cuts[i % len(cuts)]
        received += parser.feed(stream[position : position + size])
        position += size
        i += 1
    got = [(list(f.channels), f.buttons, f.seq) for f in received]
    # garbage may imitate a frame only by passing a 16-bit CRC; every real frame comes through
    assert [frame for frame in got if frame in sent] == sent


def test_parser_drops_cut_and_corrupt_frames_and_counts_them():
    good = [encode_frame([1000 * i + 1, 2, 3], i, i) for i in range(4)]
    corrupt = bytearray(good[1])
    corrupt[5] ^= 0xFF
    stream = good[0] + bytes(corrupt) + good[2][:7] + good[3]
    parser = FrameParser()
    frames = parser.feed(stream)
    assert [f.seq for f in frames] == [0, 3]
    assert parser.counters.checksum_errors >= 2
    assert parser.counters.dropped_frames == 2  # seq 1 and 2 never arrived


def test_parser_rejects_impossible_channel_counts():
    parser = FrameParser()
    frames = parser.feed(b"\xa5\x5a\x00\x01" + b"\xa5\x5a\xff" + encode_frame([7], 0, 9))
    assert [f.channels for f in frames] == [(7,)]
    assert parser.counters.bad_headers == 2


def _poll_until(remote: SerialRemote, condition, timeout_s: float = 3.0):
    deadline = time.monotonic() + timeout_s
    state = remote.poll()
    while not condition(state) and time.monotonic() < deadline:
        time.sleep(0.005)
        state = remote.poll()
    return state


@pytest.fixture
def emulated(tmp_path):
    remote = EmulatedRemote(tmp_path / "ttyREMOTE")
    yield remote
    remote.close()


def test_pty_link_carries_frames_at_device_rate_and_maps_them(emulated):
    emulated.set({3: 65535, 0: 0}, bits=0b1)  # boom lift fully up, drive fully back, spray
    remote = SerialRemote(emulated.port)
    emulated.start()
    state = _poll_until(remote, lambda s: not remote.status.lost)
    started, sent_before = time.monotonic(), emulated.sent
    while time.monotonic() - started < 1.0:
        state = remote.poll()
        time.sleep(0.01)
    rate = (emulated.sent - sent_before) / (time.monotonic() - started)
    emulated.stop()
    _poll_until(remote, lambda s: False, timeout_s=0.1)  # read what is still in the line
    assert remote.parser.counters.frames == emulated.sent  # every frame sent came through
    assert remote.parser.counters.dropped_frames == 0
    assert 0.8 * FRAME_RATE_HZ < rate < 1.2 * FRAME_RATE_HZ
    assert state.axis("boom_lift") == 1.0
    assert state.axis("drive") == -1.0
    assert state.axis("boom_slew") == 0.0  # centred lever inside the dead zone
    assert state.button("spray") and not state.button("end")
    assert remote.parser.counters.checksum_errors == 0
    remote.close()


def test_pty_link_survives_fuzzed_garbage_and_cut_frames(emulated):
    rng = random.Random(5)
    emulated.set({2: 49152}, bits=0b1)
    remote = SerialRemote(emulated.port)
    emulated.start()
    _poll_until(remote, lambda s: not remote.status.lost)
    for i in range(60):
        junk = bytes(rng.randrange(256) for _ in range(rng.randint(0, 30)))
        if i % 3 == 0:
            junk += b"\xa5\x5a" + bytes([rng.randint(1, 40)])  # false sync with a length
        if i % 4 == 0:
            junk += encode_frame([65535] * 12, 0xFFFF, 200)[: rng.randint(1, 30)]  # cut frame
        emulated.inject(junk)
        remote.poll()
        time.sleep(0.02)
    state = _poll_until(remote, lambda s: False, timeout_s=0.2)
    counters = remote.parser.counters
    assert counters.garbage_bytes > 0 and counters.checksum_errors + counters.bad_headers > 0
    assert not remote.status.lost
    assert state.button("spray")
    assert state.axis("boom_slew") == pytest.approx(remote.mapping.axes["boom_slew"].shape(49152), abs=1e-4)
    assert state.axis("boom_slew") > 0.3
    remote.close()


def test_pty_unplug_stops_the_spray_and_replug_recovers(emulated):
    emulated.set({3: 60000}, bits=0b1)
    remote = SerialRemote(emulated.port, reconnect_every_s=0.1)
    emulated.start()
    state = _poll_until(remote, lambda s: s.button("spray"))
    assert state.button("spray")

    emulated.unplug()
    state = _poll_until(remote, lambda s: s.device_lost)
    assert state.device_lost and not state.button("spray") and state.axis("boom_lift") == 0.0
    assert remote.status.lost and "lost" in remote.status.message
    for _ in range(20):  # keeps failing to reopen, quietly
        assert remote.poll().device_lost
        time.sleep(0.01)

    emulated.replug()
    state = _poll_until(remote, lambda s: s.button("spray"))
    assert state.button("spray") and state.axis("boom_lift") > 0.5
    assert not remote.status.lost and remote.status.reconnects == 1
    remote.close()


def test_silent_remote_counts_as_lost_until_frames_return(emulated):
    emulated.set(bits=0b1)
    remote = SerialRemote(emulated.port, lost_after_s=0.2)
    emulated.start()
    assert _poll_until(remote, lambda s: s.button("spray")).button("spray")
    emulated.stop()  # out of radio range: the port stays, the frames stop
    state = _poll_until(remote, lambda s: s.device_lost)
    assert state.device_lost and "no valid frame" in remote.status.message
    emulated.start()
    assert _poll_until(remote, lambda s: s.button("spray")).button("spray")
    remote.close()


def test_missing_port_reads_as_lost_without_raising(tmp_path):
    remote = SerialRemote(str(tmp_path / "nothing-here"))
    state = remote.poll()
    assert state.device_lost and not remote.status.connected
    assert "cannot open" in remote.status.message


def test_checksum_is_crc16_ccitt_false_as_documented():
    from simulator.controls.serial import crc16

    assert crc16(b"123456789") == 0x29B1
    frame = encode_frame([1, 2], 0b101, 7)
    assert frame[:2] == b"\xa5\x5a" and frame[2] == 2 and frame[3] == 7 and len(frame) == 10 + 2 * 2
