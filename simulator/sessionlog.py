"""The session log format: a header and every step's controls, binary and compressed.

This module reads and writes the format only; :mod:`simulator.replay` re-simulates logs and
verifies their statistics.

A session is a pure function of (scenario, seed, controls), so the log holds just those: a
header (the scenario, the seed, the software versions and build (:mod:`simulator.build`), dt,
the concrete model's parameters, the control layout) and one
:class:`~simulator.controls.state.ControlState` record per step. The file is a sequence of
records, each framed as::

    tag (4 bytes) | count (u32) | payload length (u32) | CRC-32 (u32) | payload

after an 8-byte signature. ``HEAD`` holds the header as zlib-compressed JSON; each ``STEP``
holds ``count`` control records, compressed by one zlib stream that is sync-flushed at every
block, so each block can be read as soon as it is written and the dictionary carries across
blocks; ``CKPT`` (format 2) holds the session's state after ``count`` steps
(:mod:`simulator.checkpoint`), written between blocks every ``CHECKPOINT_EVERY_S`` of a
session, so a verifier can replay the stretches between them side by side; ``END_`` (written
on a clean close) holds the step count, why the session stopped, its final statistics and the
SHA-256 of every byte before it. A writer flushes a block every ``block_steps`` steps, so a station that crashes loses at most that many steps: the reader
returns everything up to the last complete block and reports the log incomplete. A checksum
that fails anywhere but in a torn last block means the file was altered, as does a record that
runs past the end of a log which ends with its end record (a closed log has no torn block), and
reading stops with :class:`LogError`. The checksums show corruption, not authorship: the LMS trusts an
attempt because replaying its log reproduces the statistics the station reported.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import zlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from simulator.controls.state import RECORD_SIZE, ControlState, held_in_records

SIGNATURE = b"SOELOG\x00\x01"
FORMAT_VERSION = 2
# Formats this reader takes: 1 is format 2 without checkpoints.
READABLE_FORMATS = (1, 2)
_FRAME = struct.Struct("<4sIII")
_HEAD, _STEP, _CKPT, _END = b"HEAD", b"STEP", b"CKPT", b"END_"
# A block a second at the default 60 Hz: a crash loses at most a second of controls.
BLOCK_STEPS = 60
# Bound on one record's payload so a corrupt length cannot make the reader allocate gigabytes.
_MAX_PAYLOAD = 64 * 1024 * 1024
# How far from a log's end its end record is looked for (it holds the final statistics as
# compressed JSON: a few kilobytes)
_END_SEARCH_BYTES = 1024 * 1024


class LogError(ValueError):
    """A file that is not a session log, or one whose contents were altered."""


def _frame(tag: bytes, count: int, payload: bytes) -> bytes:
    head = _FRAME.pack(tag, count, len(payload), 0)
    crc = zlib.crc32(payload, zlib.crc32(head[:12]))
    return _FRAME.pack(tag, count, len(payload), crc) + payload


class LogWriter:
    """Append a session's controls to a log file as the session runs.

    path        : the file to create (an existing file is replaced)
    header      : JSON-serialisable dict (see :meth:`simulator.session.Session.log_header`)
    block_steps : steps per block; a crash loses at most this many
    fsync       : force each block to disk (stations: yes; tests and benches: no)
    """

    def __init__(self, path: str | Path, header: Mapping[str, Any], *,
                 block_steps: int = BLOCK_STEPS, fsync: bool = False) -> None:
        if block_steps < 1:
            raise ValueError("block_steps must be at least 1")
        self.path = Path(path)
        self.block_steps = block_steps
        self.steps = 0
        self._fsync = fsync
        self._pending: list[bytes] = []
        self._compressor = zlib.compressobj(6)
        self._digest = hashlib.sha256()
        self._file: IO[bytes] | None = open(self.path, "wb")
        document = {"format": FORMAT_VERSION, **header}
        self._write(SIGNATURE)
        self._write(_frame(_HEAD, 0, zlib.compress(json.dumps(document, sort_keys=True).encode())))
        self._sync()

    def append(self, controls: ControlState) -> None:
        """Record one step's controls."""
        if self._file is None:
            raise ValueError(f"log {self.path} is closed")
        self._pending.append(controls.encode())
        self.steps += 1
        if len(self._pending) >= self.block_steps:
            self.flush()

    def flush(self) -> None:
        """Write the steps recorded so far as one complete block."""
        if self._file is None or not self._pending:
            return
        data = self._compressor.compress(b"".join(self._pending))
        data += self._compressor.flush(zlib.Z_SYNC_FLUSH)
        self._write(_frame(_STEP, len(self._pending), data))
        self._pending.clear()
        self._sync()

    def checkpoint(self, data: bytes) -> None:
        """Record the session's state after the steps recorded so far (its checkpoint bytes,
        :meth:`simulator.session.Session.checkpoint`), after a block of those steps."""
        if self._file is None:
            raise ValueError(f"log {self.path} is closed")
        self.flush()
        self._write(_frame(_CKPT, self.steps, data))
        self._sync()

    def close(self, *, stopped: str | None = None, stats: Mapping[str, float] | None = None) -> None:
        """Finish the log: the last block and the END record (why it stopped, final stats)."""
        if self._file is None:
            return
        self.flush()
        end = {"steps": self.steps, "stopped": stopped, "stats": dict(stats or {}),
               "sha256": self._digest.hexdigest()}
        self._write(_frame(_END, self.steps, zlib.compress(json.dumps(end, sort_keys=True).encode())))
        self._sync()
        self._file.close()
        self._file = None

    def abandon(self) -> None:
        """Close without an END record, keeping every complete block (the log reads as incomplete)."""
        if self._file is not None:
            self.flush()
            self._file.close()
            self._file = None

    def _write(self, data: bytes) -> None:
        assert self._file is not None
        self._file.write(data)
        self._digest.update(data)

    def _sync(self) -> None:
        assert self._file is not None
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is None:
            self.close()
        else:
            self.abandon()


class LogReader:
    """Read a session log lazily: ``header`` at once, controls as they are iterated.

    After iteration: ``steps`` (controls read), ``complete`` (the END record was there and
    agreed), ``stopped`` and ``final_stats`` (from the END record; None / {} when incomplete),
    and ``problem`` (why an incomplete log stopped early, in words).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.steps = 0
        self.complete = False
        self.stopped: str | None = None
        self.final_stats: dict[str, float] = {}
        self.problem = ""
        try:
            self._file: IO[bytes] = open(self.path, "rb")
        except OSError as error:
            raise LogError(f"cannot read session log {self.path}: {error.strerror}") from None
        self._digest = hashlib.sha256()
        signature = self._file.read(len(SIGNATURE))
        self._digest.update(signature)
        if signature != SIGNATURE:
            self._file.close()
            raise LogError(f"{self.path} is not an SOE session log")
        record = self._record()
        if record is None or record[0] != _HEAD:
            self._file.close()
            raise LogError(f"{self.path}: the header is missing or damaged")
        try:
            self.header: dict[str, Any] = json.loads(zlib.decompress(record[2]))
        except (zlib.error, ValueError):
            self._file.close()
            raise LogError(f"{self.path}: the header is not readable") from None
        if self.header.get("format") not in READABLE_FORMATS:
            self._file.close()
            raise LogError(f"{self.path}: log format {self.header.get('format')!r} is not one this "
                           f"simulator reads ({', '.join(map(str, READABLE_FORMATS))})")
        self.checkpoint_steps: list[int] = []

    def _record(self) -> tuple[bytes, int, bytes, str] | None:
        """The next record (tag, count, payload, SHA-256 of the file before it: only for the
        END record, the one that holds it, "" for the others), or None at a clean or torn end;
        LogError for an altered record."""
        start = self._file.tell()
        frame = self._file.read(_FRAME.size)
        if not frame:
            return None
        if len(frame) < _FRAME.size:
            self.problem = f"the log ends inside a record at byte {start}"
            return None
        tag, count, length, crc = _FRAME.unpack(frame)
        if tag not in (_HEAD, _STEP, _CKPT, _END) or length > _MAX_PAYLOAD:
            raise LogError(f"{self.path}: damaged record at byte {start}")
        payload = self._file.read(length)
        if len(payload) < length:
            if self._closed():
                # a log that closed cleanly has no torn record: this one's length was altered
                raise LogError(f"{self.path}: the record at byte {start} claims {length:,} bytes, "
                               f"more than the log holds (altered)")
            self.problem = f"the log ends inside a record at byte {start} (the session did not close)"
            return None
        if zlib.crc32(payload, zlib.crc32(frame[:12])) != crc:
            if not self._file.read(1):
                self.problem = f"the last record, at byte {start}, is torn"
                return None
            raise LogError(f"{self.path}: the record at byte {start} fails its checksum (altered)")
        digest_before = self._digest.hexdigest() if tag == _END else ""
        self._digest.update(frame)
        self._digest.update(payload)
        return tag, count, payload, digest_before

    def _closed(self) -> bool:
        """Whether the file ends with an intact end record: the one a clean close writes last,
        found from the file's end (an END tag whose frame runs exactly to the end of the file
        and whose checksum holds)."""
        # called after a short read, at the end of the file: nothing is read after it
        size = self._file.seek(0, os.SEEK_END)
        self._file.seek(max(len(SIGNATURE), size - _END_SEARCH_BYTES))
        tail = self._file.read()
        at = len(tail)
        while (at := tail.rfind(_END, 0, at)) >= 0:
            if at + _FRAME.size <= len(tail):
                _, count, length, crc = _FRAME.unpack(tail[at:at + _FRAME.size])
                payload = tail[at + _FRAME.size:]
                if len(payload) == length and zlib.crc32(payload, zlib.crc32(tail[at:at + 12])) == crc:
                    return True
        return False

    def __iter__(self) -> Iterator[ControlState]:
        return self.controls()

    def controls(self, start: int = 0) -> Iterator[ControlState]:
        """The controls of the steps after the first ``start`` (those are read, checked and
        counted in ``steps``, not decoded): where a replay from a checkpoint begins."""
        blocks = self._blocks()
        try:
            for tag, count, data in blocks:
                if tag != _STEP:
                    continue
                if self.steps + count <= start:
                    self.steps += count
                    continue
                skip = max(start - self.steps, 0)
                self.steps += skip
                states, problem = ControlState.decode_block(data[skip * RECORD_SIZE:])
                for controls in states:
                    self.steps += 1
                    yield controls
                if problem is not None:
                    raise LogError(f"{self.path}: step {self.steps}: {problem}")
        finally:
            blocks.close()

    def _blocks(self) -> Iterator[tuple[bytes, int, bytes]]:
        """Each block as (STEP, its step count, its records decompressed) and each checkpoint
        as (CKPT, the steps before it, its payload), in order and checked; then the end record,
        checked against them (``complete``, ``stopped``, ``final_stats``), or ``problem``."""
        decompressor = zlib.decompressobj()
        steps = 0
        try:
            while (record := self._record()) is not None:
                tag, count, payload, digest_before = record
                if tag == _END:
                    self._finish(count, payload, digest_before, steps)
                    return
                if tag == _CKPT:
                    if count != steps or self.header.get("format") == 1:
                        raise LogError(f"{self.path}: a checkpoint says {count} steps after step {steps} (altered)")
                    self.checkpoint_steps.append(count)
                    yield tag, count, payload
                    continue
                if tag != _STEP:
                    raise LogError(f"{self.path}: a second header inside the log")
                data = decompressor.decompress(payload)
                if len(data) != count * RECORD_SIZE:
                    raise LogError(f"{self.path}: a block says {count} steps but holds "
                                   f"{len(data)} bytes (altered)")
                steps += count
                yield tag, count, data
            if not self.problem:
                self.problem = "the log has no end record (the session did not close)"
        except zlib.error:
            raise LogError(f"{self.path}: a block does not decompress (altered)") from None
        finally:
            self._file.close()

    def _finish(self, count: int, payload: bytes, digest_before: str, steps: int) -> None:
        try:
            end = json.loads(zlib.decompress(payload))
        except (zlib.error, ValueError):
            raise LogError(f"{self.path}: the end record is not readable") from None
        if end.get("steps") != steps or count != steps:
            raise LogError(f"{self.path}: the end record counts {end.get('steps')} steps, "
                           f"the blocks hold {steps} (altered)")
        if end.get("sha256") != digest_before:
            raise LogError(f"{self.path}: the content hash in the end record does not match (altered)")
        if self._file.read(1):
            raise LogError(f"{self.path}: data after the end record")
        self.complete = True
        self.stopped = end.get("stopped")
        self.final_stats = dict(end.get("stats") or {})


def read_log(path: str | Path) -> tuple[dict[str, Any], LogReader]:
    """The header of the log at ``path`` and an iterator over its controls (a :class:`LogReader`)."""
    reader = LogReader(path)
    return reader.header, reader


def log_checkpoints(path: str | Path) -> tuple[dict[int, bytes], np.ndarray]:
    """The checkpoints of the log at ``path`` by the step they follow, and whether each of its
    steps sprayed (the spray button held: (steps,) bool), every record checked as a replay
    checks it and the controls not decoded."""
    reader = LogReader(path)
    found: dict[int, bytes] = {}
    sprays: list[np.ndarray] = []
    for tag, count, data in reader._blocks():
        if tag == _CKPT:
            found[count] = data
        else:
            sprays.append(held_in_records(data, "spray"))
    return found, np.concatenate(sprays) if sprays else np.zeros(0, dtype=bool)
