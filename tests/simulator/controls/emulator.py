"""A radio remote emulated on a pseudo-terminal pair, for the serial tests.

The test side holds the pty master (the "radio receiver"); the code under test opens the slave
through pyserial like any serial port. A thread sends frames at the device rate from whatever
channel values and button bits the test sets. ``unplug()`` closes the master (reads on the slave
then fail like a pulled USB adapter); ``replug()`` opens a new pty and repoints the stable link
path at it, as udev does with /dev/serial/by-id links.
"""

from __future__ import annotations

import os
import threading
import time
import tty
from pathlib import Path

from simulator.controls.serial import FRAME_RATE_HZ, encode_frame


class EmulatedRemote:
    def __init__(self, link: Path, channels: int = 12, rate_hz: float = FRAME_RATE_HZ) -> None:
        self.link = Path(link)
        self.channels = [32768] * channels
        self.bits = 0
        self.rate_hz = rate_hz
        self.sent = 0
        self.sent_at: dict[int, float] = {}  # sequence number -> time.monotonic() it was written
        self.extra: list[bytes] = []  # raw bytes to send before the next frame (garbage, cuts)
        self.prefix = b""  # raw bytes to send before every frame (line noise)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master = -1
        self._slave = -1
        self._open_pty()

    @property
    def port(self) -> str:
        return str(self.link)

    def _open_pty(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)  # a full line drops bytes, as a real UART does
        if self.link.is_symlink():
            self.link.unlink()
        self.link.symlink_to(os.ttyname(self._slave))

    def set(self, channels: dict[int, int] | None = None, bits: int | None = None) -> None:
        with self._lock:
            for index, value in (channels or {}).items():
                self.channels[index] = value
            if bits is not None:
                self.bits = bits

    def inject(self, data: bytes) -> None:
        with self._lock:
            self.extra.append(data)

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_time = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                data = b"".join(self.extra) + self.prefix + encode_frame(self.channels, self.bits, self.sent)
                self.extra.clear()
                seq = self.sent % 256
                self.sent += 1
            try:
                self.sent_at[seq] = time.monotonic()
                os.write(self._master, data)
            except BlockingIOError:
                pass
            except OSError:
                return
            next_time += period
            time.sleep(max(0.0, next_time - time.monotonic()))

    def unplug(self) -> None:
        self.stop()
        os.close(self._master)
        os.close(self._slave)
        self._master = self._slave = -1
        self.link.unlink()

    def replug(self) -> None:
        self._open_pty()
        self.start()

    def close(self) -> None:
        self.stop()
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1
