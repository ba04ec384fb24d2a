"""The serial remote: protocol parsing, and a real pyserial link through a pseudo-terminal."""

from __future__ import annotations

import random
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simulator.controls.serial import (
    FRAME_RATE_HZ,
    MAX_CHANNELS,
    SYNC,
    FrameParser,
    SerialRemote,
    encode_frame,
)
from simulator.controls.state import MACHINE_AXES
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


@settings(max_examples=80, deadline=None)
@given(claims=st.lists(st.integers(min_value=1, max_value=MAX_CHANNELS), min_size=6, max_size=6),
       tails=st.lists(st.binary(max_size=6), min_size=6, max_size=6),
       channels=st.integers(min_value=1, max_value=12), after=st.booleans(), bytewise=st.booleans())
def test_a_fake_header_never_holds_back_the_frame_behind_it(claims, tails, channels, after, bytewise):
    # Each period's bytes: a real frame and noise that looks like a header (sync, a channel
    # count) before or after it. However long a frame the noise claims, the real frame comes
    # out of the very feed that completes it, not periods later.
    parser = FrameParser()
    values = [40000 + i for i in range(channels)]
    for seq, (claim, tail) in enumerate(zip(claims, tails, strict=True)):
        noise = SYNC + bytes([claim]) + tail
        frame = encode_frame(values, 0b1, seq)
        period = frame + noise if after else noise + frame
        end = len(frame) if after else len(period)  # where the real frame's last byte is
        pieces = [period[i : i + 1] for i in range(len(period))] if bytewise else [period[:end], period[end:]]
        done_at = None
        consumed = 0
        for piece in pieces:
            consumed += len(piece)
            if any(f.seq == seq and list(f.channels) == values for f in parser.feed(piece)):
                done_at = consumed
        assert done_at == end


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


@pytest.mark.parametrize("channels", [9, 1])
def test_pty_link_at_10_hz_with_fake_headers_delivers_every_frame_on_time(tmp_path, channels):
    rate_hz = 10.0  # the slowest documented frame rate: a held-back frame costs the most here
    emulated = EmulatedRemote(tmp_path / "ttyREMOTE", channels=channels, rate_hz=rate_hz)
    emulated.prefix = SYNC + bytes([MAX_CHANNELS])  # line noise claiming a 74-byte frame
    emulated.set({0: 65535}, bits=0b1)  # drive fully forward, spray held
    remote = SerialRemote(emulated.port)
    received_at: dict[int, float] = {}
    states = []
    try:
        emulated.start()
        _poll_until(remote, lambda s: not remote.status.lost)
        started = time.monotonic()
        while time.monotonic() - started < 1.5:
            states.append(remote.poll())
            if remote.last_frame is not None:
                received_at.setdefault(remote.last_frame.seq, time.monotonic())
            time.sleep(0.005)
    finally:
        emulated.close()
        remote.close()
    delays = [received_at[seq] - emulated.sent_at[seq] for seq in received_at]
    assert len(delays) >= 12
    assert max(delays) < 1.0 / rate_hz  # no frame waits for the noise's claimed length
    assert all(not s.device_lost and s.button("spray") for s in states)  # no false "remote lost"
    assert remote.status.losses == 0
    assert states[-1].axis("drive") == 1.0
    # a 1-channel remote on the 9-axis default: the 8 levers it lacks stay at rest
    assert all(states[-1].axis(name) == 0.0 for name in MACHINE_AXES[channels:])
    assert remote.parser.counters.bad_headers > 0


def test_channels_a_remote_lacks_are_held_centred_and_named(tmp_path):
    emulated = EmulatedRemote(tmp_path / "ttyREMOTE", channels=8)  # one short of the default's 9
    emulated.set({3: 65535}, bits=0b1)
    remote = SerialRemote(emulated.port)
    try:
        emulated.start()
        state = _poll_until(remote, lambda s: s.button("spray"))
    finally:
        emulated.close()
        remote.close()
    assert state.axis("boom_lift") == 1.0
    assert state.axis("nozzle_tilt") == 0.0  # not full speed down for as long as it is on
    assert remote.status.absent == ("nozzle_tilt",)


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
    assert "unplugged" in remote.loss_reason  # what the station's banner says
    for _ in range(20):  # keeps failing to reopen, quietly
        assert remote.poll().device_lost
        time.sleep(0.01)
    assert remote.loss_reason and remote.status.losses == 1  # still the one loss

    emulated.replug()
    state = _poll_until(remote, lambda s: s.button("spray"))
    assert state.button("spray") and state.axis("boom_lift") > 0.5
    assert not remote.status.lost and remote.status.reconnects == 1
    assert remote.loss_reason is None and remote.status.losses == 1
    remote.close()


def test_silent_remote_counts_as_lost_until_frames_return(emulated):
    emulated.set(bits=0b1)
    remote = SerialRemote(emulated.port, lost_after_s=0.2)
    emulated.start()
    assert _poll_until(remote, lambda s: s.button("spray")).button("spray")
    emulated.stop()  # out of radio range: the port stays, the frames stop
    state = _poll_until(remote, lambda s: s.device_lost)
    assert state.device_lost and "no valid frame" in remote.status.message
    assert remote.loss_reason.startswith("no valid frame")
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
