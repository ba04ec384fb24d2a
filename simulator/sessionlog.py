"""Session logs: a header and every step's controls, binary and compressed, replayable headless.

A session is a pure function of (scenario, seed, controls), so the log holds just those: a
header (the scenario, the seed, the software versions and build (:mod:`simulator.build`), dt,
the concrete model's parameters, the control layout) and one
:class:`~simulator.controls.state.ControlState` record per step. The file is a sequence of
records, each framed as::

    tag (4 bytes) | count (u32) | payload length (u32) | CRC-32 (u32) | payload

after an 8-byte signature. ``HEAD`` holds the header as zlib-compressed JSON; each ``STEP``
holds ``count`` control records, compressed by one zlib stream that is sync-flushed at every
block, so each block can be read as soon as it is written and the dictionary carries across
blocks; ``END_`` (written on a clean close) holds the step count, why the session stopped, its
final statistics and the SHA-256 of every byte before it. A writer flushes a block every
``block_steps`` steps, so a station that crashes loses at most that many steps: the reader
returns everything up to the last complete block and reports the log incomplete. A checksum
that fails anywhere but in a torn last block means the file was altered, and reading stops
with :class:`LogError`. The checksums show corruption, not authorship: the LMS trusts an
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
from typing import IO, TYPE_CHECKING, Any

from simulator import __version__
from simulator.build import build_id
from simulator.controls.state import RECORD_SIZE, ControlState

if TYPE_CHECKING:
    from simulator.session import Session

SIGNATURE = b"SOELOG\x00\x01"
FORMAT_VERSION = 1
_FRAME = struct.Struct("<4sIII")
_HEAD, _STEP, _END = b"HEAD", b"STEP", b"END_"
# A block a second at the default 60 Hz: a crash loses at most a second of controls.
BLOCK_STEPS = 60
# Bound on one record's payload so a corrupt length cannot make the reader allocate gigabytes.
_MAX_PAYLOAD = 64 * 1024 * 1024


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
        if self.header.get("format") != FORMAT_VERSION:
            self._file.close()
            raise LogError(f"{self.path}: log format {self.header.get('format')!r} is not "
                           f"{FORMAT_VERSION}, which this simulator reads")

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
        if tag not in (_HEAD, _STEP, _END) or length > _MAX_PAYLOAD:
            raise LogError(f"{self.path}: damaged record at byte {start}")
        payload = self._file.read(length)
        if len(payload) < length:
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

    def __iter__(self) -> Iterator[ControlState]:
        decompressor = zlib.decompressobj()
        try:
            while (record := self._record()) is not None:
                tag, count, payload, digest_before = record
                if tag == _END:
                    self._finish(count, payload, digest_before)
                    return
                if tag != _STEP:
                    raise LogError(f"{self.path}: a second header inside the log")
                data = decompressor.decompress(payload)
                if len(data) != count * RECORD_SIZE:
                    raise LogError(f"{self.path}: a block says {count} steps but holds "
                                   f"{len(data)} bytes (altered)")
                states, problem = ControlState.decode_block(data)
                for controls in states:
                    self.steps += 1
                    yield controls
                if problem is not None:
                    raise LogError(f"{self.path}: step {self.steps}: {problem}")
            if not self.problem:
                self.problem = "the log has no end record (the session did not close)"
        except zlib.error:
            raise LogError(f"{self.path}: a block does not decompress (altered)") from None
        finally:
            self._file.close()

    def _finish(self, count: int, payload: bytes, digest_before: str) -> None:
        try:
            end = json.loads(zlib.decompress(payload))
        except (zlib.error, ValueError):
            raise LogError(f"{self.path}: the end record is not readable") from None
        if end.get("steps") != self.steps or count != self.steps:
            raise LogError(f"{self.path}: the end record counts {end.get('steps')} steps, "
                           f"the blocks hold {self.steps} (altered)")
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


def replay_log(path: str | Path, *, environment: Any = None, progress: Any = None,
               threads: int | None = None) -> tuple[Session, LogReader]:
    """Re-simulate the log at ``path`` headless; the session after the last recorded step.

    environment : the Environment for a scenario that names a content hash (None: built-in)
    progress    : optional callable(steps_done) called every block, for progress bars
    threads     : the concrete engine's threads (None: every core numba may use; the result
                  is the same for any count)
    Returns the session and the reader (``complete``, ``stopped``, ``final_stats``).
    """
    from simulator.concrete.engine import MAX_THREADS
    from simulator.session import Session

    reader = LogReader(path)
    session = Session.from_log_header(reader.header, environment=environment,
                                      threads=MAX_THREADS if threads is None else threads)
    for controls in reader:
        session.step(controls)
        if progress is not None and reader.steps % BLOCK_STEPS == 0:
            progress(reader.steps)
    if reader.stopped is not None and not session.ended:
        session.stop(reader.stopped)
    return session, reader


def other_build(header: Mapping[str, Any]) -> str | None:
    """A sentence for the user when the log was recorded by another build of the simulation
    than this one (``software.build`` in its header, see :mod:`simulator.build`), where a
    difference may come from the changed code rather than from an altered log; None on this
    build."""
    software = header.get("software")
    software = software if isinstance(software, Mapping) else {}
    recorded, version = software.get("build"), software.get("simulator")
    if recorded == build_id():
        return None
    this = f"this is build {build_id()} ({__version__})"
    if recorded is None:
        return (f"the log does not say which build of the simulator recorded it (simulator {version}); "
                f"{this}, so a difference may come from changed code rather than from an altered log")
    return (f"the log was recorded by build {recorded} of the simulator ({version}), {this}: "
            "a difference may come from the changed code rather than from an altered log")


# Verification: how close a replay must come to the statistics a station reported. The session
# is deterministic, so a replay on the same build is bit-identical; the tolerance absorbs only
# last-digit differences of float sums across machines. Counts must match exactly.
VERIFY_RTOL = 1e-9
VERIFY_ATOL = 1e-9


def verify_stats(
    expected: Mapping[str, float],
    replayed: Mapping[str, float],
    *,
    rtol: float = VERIFY_RTOL,
    atol: float = VERIFY_ATOL,
) -> list[str]:
    """Every metric of ``expected`` that ``replayed`` does not reproduce, one sentence each.

    A value matches when ``|replayed - expected| <= atol + rtol * |expected|`` (counts: exactly).
    Keys are statistics keys (``coverage_ratio@crown``); an unknown or missing key differs.
    """
    from simulator import metrics

    differences = []
    for key, want in expected.items():
        try:
            metric, _ = metrics.split_qualified(key)
        except KeyError:
            differences.append(f"{key}: not a metric")
            continue
        if key not in replayed:
            differences.append(f"{key}: the replay does not compute it")
            continue
        got = replayed[key]
        if not isinstance(want, (int, float)) or isinstance(want, bool):
            differences.append(f"{key}: reported value {want!r} is not a number")
            continue
        close = got == want if metric.integer else abs(got - want) <= atol + rtol * abs(want)
        if not close:
            differences.append(f"{key}: reported {want!r}, replay gives {got!r} "
                               f"(difference {got - want:.3g} {metric.unit})")
    return differences
