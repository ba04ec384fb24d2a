"""Session log files: round trip, crash-truncated files, altered files."""

import struct
import subprocess
import sys
import zlib

import pytest

from simulator.controls.state import AXES, BUTTONS, RECORD_SIZE, ControlState
from simulator.sessionlog import SIGNATURE, LogError, LogWriter, log_checkpoints, read_log

HEADER = {"seed": 7, "dt": 1 / 60, "scenario": {"environment": "drift"}}


def _controls(count: int) -> list[ControlState]:
    """A varied, reproducible stream of control states."""
    states = []
    for i in range(count):
        axes = {name: ((i * 7 + k * 13) % 41 - 20) / 20 for k, name in enumerate(AXES)}
        buttons = [name for k, name in enumerate(BUTTONS) if (i >> k) & 1]
        states.append(ControlState(axes, buttons, device_lost=(i % 97 == 96)))
    return states


def _write(path, states, *, block_steps=10, close=True):
    writer = LogWriter(path, HEADER, block_steps=block_steps)
    for state in states:
        writer.append(state)
    if close:
        writer.close(stopped="ended by the instructor", stats={"time_s": 1.5})
    else:
        writer.abandon()


def test_round_trip(tmp_path):
    path = tmp_path / "a.soelog"
    states = _controls(250)
    _write(path, states)
    header, reader = read_log(path)
    assert header["seed"] == 7 and header["scenario"] == {"environment": "drift"}
    assert list(reader) == states
    assert reader.complete and reader.steps == 250
    assert reader.stopped == "ended by the instructor"
    assert reader.final_stats == {"time_s": 1.5}


def test_log_is_compact(tmp_path):
    path = tmp_path / "a.soelog"
    steady = [ControlState({"boom_slew": 0.5}, ["spray"])] * 36_000  # ten minutes at 60 Hz
    _write(path, steady, block_steps=60)
    assert path.stat().st_size < 40_000


def test_every_truncation_reads_up_to_the_last_complete_block(tmp_path):
    path = tmp_path / "a.soelog"
    states = _controls(45)
    _write(path, states, block_steps=10)
    data = path.read_bytes()
    head_end = len(SIGNATURE) + 16 + struct.unpack_from("<I", data, len(SIGNATURE) + 8)[0]
    seen = set()
    for cut in range(head_end, len(data)):
        (tmp_path / "cut.soelog").write_bytes(data[:cut])
        _, reader = read_log(tmp_path / "cut.soelog")
        got = list(reader)
        assert got == states[:len(got)]
        assert len(got) % 10 == 0 or len(got) == 45
        assert not reader.complete and reader.problem
        seen.add(len(got))
    assert seen == {0, 10, 20, 30, 40, 45}


def test_a_killed_writer_leaves_a_readable_log(tmp_path):
    path = tmp_path / "crash.soelog"
    script = (
        "import os\n"
        "from simulator.controls.state import ControlState\n"
        "from simulator.sessionlog import LogWriter\n"
        f"w = LogWriter({str(path)!r}, {{'seed': 1}}, block_steps=60)\n"
        "for i in range(1000):\n"
        "    w.append(ControlState({'boom_lift': (i % 9) / 9}, ['spray'] if i % 2 else []))\n"
        "os._exit(9)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], cwd=".", capture_output=True)
    assert result.returncode == 9
    _, reader = read_log(path)
    got = list(reader)
    assert len(got) == 960  # 16 full blocks; the 40 steps still in memory are lost
    assert got[1] == ControlState({"boom_lift": 1 / 9}, ["spray"])
    assert not reader.complete


def _frames(data: bytes):
    """(offset, tag, count, length) of every record."""
    offset = len(SIGNATURE)
    while offset < len(data):
        tag, count, length, _ = struct.unpack_from("<4sIII", data, offset)
        yield offset, tag, count, length
        offset += 16 + length


def test_a_flipped_byte_is_caught(tmp_path):
    path = tmp_path / "a.soelog"
    _write(path, _controls(100))
    data = bytearray(path.read_bytes())
    offset, tag, _, length = [f for f in _frames(bytes(data)) if f[1] == b"STEP"][3]
    data[offset + 16 + length // 2] ^= 0x40
    path.write_bytes(bytes(data))
    with pytest.raises(LogError, match="checksum"):
        list(read_log(path)[1])


def test_a_flipped_byte_in_a_records_length_is_caught_not_taken_for_a_crash(tmp_path):
    """A longer length makes the record run past the end of the file, as a torn last block
    would; but a log that closed has no torn block."""
    path = tmp_path / "a.soelog"
    _write(path, _controls(100))
    data = bytearray(path.read_bytes())
    offset, _, _, _ = [f for f in _frames(bytes(data)) if f[1] == b"STEP"][3]
    data[offset + 9] ^= 0xFF  # the second byte of the payload length
    path.write_bytes(bytes(data))
    with pytest.raises(LogError, match="more than the log holds"):
        list(read_log(path)[1])
    # the same record torn by a crash (the file ends inside it, no end record) still reads
    path.write_bytes(bytes(data[:offset + 16 + 5]))
    _, controls = read_log(path)
    assert len(list(controls)) == 30


def test_a_rewritten_block_with_a_fresh_checksum_is_caught(tmp_path):
    """Replacing the controls of a block and recomputing its CRC breaks the content hash."""
    path = tmp_path / "a.soelog"
    states = _controls(30)
    _write(path, states, block_steps=30)
    data = path.read_bytes()
    offset, tag, count, length = [f for f in _frames(data) if f[1] == b"STEP"][0]
    forged = [ControlState({"boom_slew": 1.0}, ["spray"])] * count
    compressor = zlib.compressobj(6)
    payload = compressor.compress(b"".join(s.encode() for s in forged)) + compressor.flush(zlib.Z_SYNC_FLUSH)
    head = struct.pack("<4sII", tag, count, len(payload))
    frame = head + struct.pack("<I", zlib.crc32(payload, zlib.crc32(head))) + payload
    path.write_bytes(data[:offset] + frame + data[offset + 16 + length:])
    with pytest.raises(LogError, match="altered"):
        list(read_log(path)[1])


def test_a_forged_record_no_device_can_produce_is_refused_at_its_step(tmp_path):
    """A block rewritten with a fresh CRC around a record no device writes (unknown buttons
    and flags) is refused as it is read, naming the step."""
    path = tmp_path / "a.soelog"
    _write(path, _controls(30), block_steps=30)
    data = path.read_bytes()
    offset, tag, count, length = [f for f in _frames(data) if f[1] == b"STEP"][0]
    records = [ControlState().encode()] * count
    records[4] = b"\xff" * RECORD_SIZE
    compressor = zlib.compressobj(6)
    payload = compressor.compress(b"".join(records)) + compressor.flush(zlib.Z_SYNC_FLUSH)
    head = struct.pack("<4sII", tag, count, len(payload))
    frame = head + struct.pack("<I", zlib.crc32(payload, zlib.crc32(head))) + payload
    path.write_bytes(data[:offset] + frame + data[offset + 16 + length:])
    reader = read_log(path)[1]
    with pytest.raises(LogError, match="step 4: corrupt control record"):
        list(reader)
    assert reader.steps == 4


def test_not_a_log(tmp_path):
    path = tmp_path / "x.soelog"
    path.write_bytes(b"hello world, not a log at all")
    with pytest.raises(LogError, match="not an SOE session log"):
        read_log(path)
    with pytest.raises(LogError, match="cannot read"):
        read_log(tmp_path / "missing.soelog")


def _write_with_checkpoints(path, states, every=25):
    writer = LogWriter(path, HEADER, block_steps=10)
    for i, state in enumerate(states, 1):
        writer.append(state)
        if i % every == 0:
            writer.checkpoint(f"state after {i}".encode())
    writer.close(stats={"time_s": 1.5})


def test_checkpoints_sit_between_blocks_at_their_step(tmp_path):
    path = tmp_path / "a.soelog"
    states = _controls(100)
    _write_with_checkpoints(path, states)
    found, spraying = log_checkpoints(path)
    assert found == {25: b"state after 25", 50: b"state after 50", 75: b"state after 75",
                     100: b"state after 100"}
    assert list(spraying) == [state.button("spray") for state in states]
    header, reader = read_log(path)
    assert header["format"] == 2
    assert list(reader) == states and reader.complete
    assert reader.checkpoint_steps == [25, 50, 75, 100]


def test_the_controls_after_a_step_are_read_from_the_middle_of_a_block(tmp_path):
    path = tmp_path / "a.soelog"
    states = _controls(100)
    _write_with_checkpoints(path, states)
    for start in (0, 25, 33, 99, 100):
        reader = read_log(path)[1]
        assert list(reader.controls(start)) == states[start:]
        assert reader.steps == 100 and reader.complete


def test_a_checkpoint_moved_to_another_step_is_caught(tmp_path):
    """A checkpoint frame claiming another step than the one it follows (checksum made anew)."""
    path = tmp_path / "a.soelog"
    _write_with_checkpoints(path, _controls(60))
    data = path.read_bytes()
    offset, tag, count, length = [f for f in _frames(data) if f[1] == b"CKPT"][0]
    payload = data[offset + 16:offset + 16 + length]
    head = struct.pack("<4sII", tag, count + 1, len(payload))
    frame = head + struct.pack("<I", zlib.crc32(payload, zlib.crc32(head))) + payload
    path.write_bytes(data[:offset] + frame + data[offset + 16 + length:])
    with pytest.raises(LogError, match="a checkpoint says 26 steps after step 25"):
        list(read_log(path)[1])
    with pytest.raises(LogError, match="a checkpoint says 26 steps after step 25"):
        log_checkpoints(path)


def test_a_log_of_format_1_still_reads(tmp_path):
    """Logs written before checkpoints (format 1) replay as they did."""
    path = tmp_path / "a.soelog"
    states = _controls(30)
    writer = LogWriter(path, {**HEADER, "format": 1}, block_steps=10)
    for state in states:
        writer.append(state)
    writer.close()
    header, reader = read_log(path)
    assert header["format"] == 1 and list(reader) == states and reader.complete
