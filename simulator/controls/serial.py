"""The serial radio remote: the framed protocol, a resynchronising parser, and the device.

The wire format is documented in ``docs/serial-protocol.md``; :func:`encode_frame` and
:class:`FrameParser` are its one implementation. :class:`SerialRemote` reads a port through
pyserial without blocking, maps each frame to a :class:`ControlState` with a
:class:`~simulator.controls.mapping.Mapping`, and never lets device trouble escape: garbage
is skipped and counted, a cut frame is dropped, a header that claims more bytes than come
before the next valid frame is given up, a channel the frames lack reads as its lever at
rest, and when the port goes away (unplugged, or no valid frame for ``lost_after_s``) it
reports a lost state (spray off, every axis centred), says why in :attr:`SerialRemote.status`
(and :attr:`SerialRemote.loss_reason`), and reopens the port until the remote is back.
"""

from __future__ import annotations

import binascii
import logging
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from simulator.controls.mapping import Mapping, RawInput, default_mapping
from simulator.controls.state import ControlState

log = logging.getLogger(__name__)

SYNC = b"\xa5\x5a"
MAX_CHANNELS = 32
HEADER_SIZE = 4  # sync (2), channel count (1), sequence (1)
TRAILER_SIZE = 6  # buttons (4), CRC (2)
FRAME_RATE_HZ = 50.0  # the reference remote sends 50 frames per second (docs/serial-protocol.md)
DEFAULT_BAUDRATE = 115200


def frame_size(channels: int) -> int:
    """Bytes in a frame carrying ``channels`` 16-bit channels."""
    return HEADER_SIZE + 2 * channels + TRAILER_SIZE


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection)."""
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass(frozen=True)
class Frame:
    """One decoded frame: sequence number, raw channel values (0..65535), button bits."""

    seq: int
    channels: tuple[int, ...]
    buttons: int


def encode_frame(channels: Sequence[int], buttons: int, seq: int) -> bytes:
    """The bytes of one frame (what a remote sends).

    channels : 1..32 values, each 0..65535
    buttons  : 32-bit bitfield, bit 0 = button 0
    seq      : frame counter, taken modulo 256
    """
    if not 1 <= len(channels) <= MAX_CHANNELS:
        raise ValueError(f"a frame carries 1..{MAX_CHANNELS} channels, not {len(channels)}")
    body = struct.pack(f"<BB{len(channels)}HI", len(channels), seq % 256, *channels, buttons)
    return SYNC + body + struct.pack("<H", crc16(body))


@dataclass
class ParserCounters:
    """What the parser has seen since it started.

    frames          : valid frames decoded
    checksum_errors : candidate frames whose CRC did not match (corrupt or cut frames)
    bad_headers     : sync bytes followed by an impossible channel count, or by a claimed
                      frame given up because a valid frame started inside it
    garbage_bytes   : bytes skipped while looking for a sync
    dropped_frames  : frames missing according to the sequence counter
    """

    frames: int = 0
    checksum_errors: int = 0
    bad_headers: int = 0
    garbage_bytes: int = 0
    dropped_frames: int = 0


class FrameParser:
    """Turns a byte stream in arbitrary pieces into frames, resynchronising after garbage."""

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._last_seq: int | None = None
        self.counters = ParserCounters()

    def reset(self) -> None:
        """Forget a partial frame (after the port was reopened)."""
        self._buffer.clear()
        self._last_seq = None

    def feed(self, data: bytes) -> list[Frame]:
        """Add received bytes; return the frames completed by them, oldest first."""
        buffer = self._buffer
        buffer += data
        frames: list[Frame] = []
        counters = self.counters
        while True:
            start = buffer.find(SYNC)
            if start < 0:
                keep = 1 if buffer[-1:] == SYNC[:1] else 0
                counters.garbage_bytes += len(buffer) - keep
                del buffer[: len(buffer) - keep]
                break
            if start:
                counters.garbage_bytes += start
                del buffer[:start]
            if len(buffer) < HEADER_SIZE:
                break
            count = buffer[2]
            if not 1 <= count <= MAX_CHANNELS:
                counters.bad_headers += 1
                counters.garbage_bytes += 1
                del buffer[:1]
                continue
            size = frame_size(count)
            if len(buffer) < size:
                # Still arriving, or noise that looks like a header and claims a length no
                # real frame will fill. A valid frame starting inside the claim settles it:
                # the claim is given up at once instead of holding that frame back until
                # the claimed length has come in (frames later, at a slow frame rate).
                later = self._valid_frame_inside()
                if later is None:
                    break
                counters.bad_headers += 1
                counters.garbage_bytes += later
                del buffer[:later]
                continue
            body = bytes(buffer[2 : size - 2])
            (crc,) = struct.unpack_from("<H", buffer, size - 2)
            if crc != crc16(body):
                counters.checksum_errors += 1
                counters.garbage_bytes += 1
                del buffer[:1]
                continue
            seq = body[1]
            channels = struct.unpack_from(f"<{count}H", body, 2)
            (buttons,) = struct.unpack_from("<I", body, 2 + 2 * count)
            del buffer[:size]
            if self._last_seq is not None:
                counters.dropped_frames += (seq - self._last_seq - 1) % 256
            self._last_seq = seq
            counters.frames += 1
            frames.append(Frame(seq, channels, buttons))
        return frames

    def _valid_frame_inside(self) -> int | None:
        """The offset of the first sync after the buffer's start that begins a complete frame
        with a good checksum; None when there is none yet (the buffer is shorter than the frame
        claimed at its start, so this looks at most one claimed frame's bytes)."""
        buffer = self._buffer
        position = buffer.find(SYNC, 1)
        while position >= 0:
            if len(buffer) - position >= HEADER_SIZE and 1 <= buffer[position + 2] <= MAX_CHANNELS:
                size = frame_size(buffer[position + 2])
                if len(buffer) - position >= size:
                    (crc,) = struct.unpack_from("<H", buffer, position + size - 2)
                    if crc == crc16(bytes(buffer[position + 2 : position + size - 2])):
                        return position
            position = buffer.find(SYNC, position + 1)
        return None


@dataclass
class RemoteStatus:
    """How the remote is doing, for the HUD and ``controls monitor``.

    connected : the port is open
    lost      : no usable frames: unplugged, not found, or silent for ``lost_after_s``
    reason    : why it is lost, in words for the operator ("" while frames come)
    message   : one line for the operator ("remote lost: <reason>", "remote OK on ...")
    losses    : times the remote went from working to lost (each is one loss, however its
                reason changes while it lasts: unplugged, then cannot be reopened)
    reconnects: times the port was reopened after being lost
    absent    : controls the mapping binds to channels the frames do not carry (held centred)
    """

    connected: bool = False
    lost: bool = True
    reason: str = "not connected yet"
    message: str = "remote not connected yet"
    losses: int = 0
    reconnects: int = 0
    absent: tuple[str, ...] = ()


class SerialRemote:
    """The radio remote on a serial port, polled once per station frame.

    port         : device path (``/dev/ttyUSB0``, ``COM3``, a ``/dev/serial/by-id`` link)
    mapping      : channel/bit -> control mapping; the shipped serial default if None
    baudrate     : line speed; the mapping's if None
    lost_after_s : silence after which the remote counts as lost (spray stops)
    reconnect_every_s : how often a lost port is reopened
    clock        : monotonic seconds (injected by tests)
    """

    def __init__(
        self,
        port: str,
        mapping: Mapping | None = None,
        baudrate: int | None = None,
        lost_after_s: float = 0.3,
        reconnect_every_s: float = 0.5,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.port = port
        self.mapping = mapping if mapping is not None else default_mapping("serial")
        self.baudrate = baudrate or self.mapping.baudrate
        self.lost_after_s = lost_after_s
        self.reconnect_every_s = reconnect_every_s
        self._clock = clock
        self.parser = FrameParser()
        self.status = RemoteStatus()
        self.last_frame: Frame | None = None
        self._serial = None
        self._last_frame_time = -float("inf")
        self._next_attempt = -float("inf")
        self._state = ControlState.lost()
        self._ever_connected = False
        self._absent: dict[int, tuple[str, ...]] = {}  # channel count -> controls it lacks
        self.connect()

    def connect(self) -> bool:
        """Try to open the port now; True when it is open."""
        import serial

        now = self._clock()
        self._next_attempt = now + self.reconnect_every_s
        try:
            self._serial = serial.Serial(self.port, self.baudrate, timeout=0, write_timeout=0)
        except (serial.SerialException, OSError, ValueError) as error:
            self._serial = None
            self._set_lost(f"cannot open {self.port} ({_reason(error)}); retrying")
            return False
        self.parser.reset()
        if self._ever_connected:
            self.status.reconnects += 1
        self._ever_connected = True
        self._last_frame_time = now
        self.status.connected = True
        self.status.message = f"remote on {self.port}: waiting for frames"
        if self.status.lost:
            self.status.reason = f"{self.port} open, waiting for frames"
        log.info("serial remote opened on %s", self.port)
        return True

    def read_frames(self) -> list[Frame]:
        """Every frame received since the last call (reopening a lost port when due)."""
        now = self._clock()
        if self._serial is None:
            if now < self._next_attempt or not self.connect():
                return []
        try:
            waiting = self._serial.in_waiting
            data = self._serial.read(waiting) if waiting else b""
        except Exception as error:  # pyserial raises SerialException, OSError, TypeError on unplug
            self._drop_port(f"{self.port} unplugged or failed ({_reason(error)}); reconnecting")
            return []
        frames = self.parser.feed(data) if data else []
        if frames:
            self.last_frame = frames[-1]
            self._last_frame_time = now
            if self.status.lost:
                log.info("serial remote on %s: receiving frames", self.port)
            self.status.lost = False
            self.status.reason = ""
            self.status.absent = absent = self._absent_controls(len(self.last_frame.channels))
            self.status.message = f"remote OK on {self.port}"
            if absent:
                self.status.message += (f"; its frames carry {len(self.last_frame.channels)} channels, "
                                        f"none for {', '.join(absent)} (held centred)")
        elif now - self._last_frame_time > self.lost_after_s:
            self._set_lost(f"no valid frame on {self.port} for over {self.lost_after_s:g} s")
        return frames

    def poll(self) -> ControlState:
        """The controls now: the latest frame mapped, or the lost state (spray off)."""
        frames = self.read_frames()
        if self.status.lost:
            self._state = ControlState.lost()
        elif frames:
            frame = frames[-1]
            self._state = self.mapping.apply(RawInput(channels=frame.channels, bits=frame.buttons))
        return self._state

    @property
    def loss_reason(self) -> str | None:
        """Why the remote is lost, for the station's banner; None while frames come."""
        return self.status.reason if self.status.lost else None

    def _absent_controls(self, channels: int) -> tuple[str, ...]:
        absent = self._absent.get(channels)
        if absent is None:
            absent = self._absent[channels] = tuple(self.mapping.absent(RawInput(channels=(0,) * channels)))
            if absent:
                log.warning("serial remote on %s sends %d channels; the mapping has no channel for %s: "
                            "held centred", self.port, channels, ", ".join(absent))
        return absent

    def close(self) -> None:
        """Close the port; the remote reads as lost afterwards."""
        if self._serial is not None:
            try:
                self._serial.close()
            except Exception:  # closing a vanished device may fail; it is gone either way
                pass
        self._serial = None
        self.status.connected = False
        self.status.lost = True
        self.status.reason = "closed"
        self.status.message = "remote closed"
        self._next_attempt = float("inf")
        self._state = ControlState.lost()

    def _drop_port(self, reason: str) -> None:
        if self._serial is not None:
            try:
                self._serial.close()
            except Exception:  # the device is already gone
                pass
        self._serial = None
        self.status.connected = False
        self._next_attempt = self._clock() + self.reconnect_every_s
        self._set_lost(reason)

    def _set_lost(self, reason: str) -> None:
        status = self.status
        if not status.lost:
            status.losses += 1
            log.warning("remote lost: %s", reason)
        status.lost = True
        status.reason = reason
        status.message = f"remote lost: {reason}"
        self._state = ControlState.lost()


def _reason(error: BaseException) -> str:
    text = str(error).strip()
    return text or type(error).__name__
