"""Learning a radio remote: which channel or bit each lever and button of the remote drives.

:func:`learn_mapping` walks the operator through every lever and button (push it, hold it,
push it the other way) while a :class:`FrameReader` keeps reading the serial line, and returns
the :class:`~simulator.controls.mapping.Mapping` found: for each lever its channel, rest value,
range and direction; for each button its bit. ``python -m simulator controls learn`` runs it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence

from simulator.controls.mapping import AxisBinding, Mapping, Source
from simulator.controls.serial import Frame, SerialRemote
from simulator.controls.state import AXIS_LABELS, BUTTON_LABELS

# A lever counts as moved when its channel leaves the rest value by this share of the 16-bit
# range; smaller changes are noise or a neighbouring lever's crosstalk.
MOVED_SHARE = 0.15
LEARN_DEAD_ZONE = 0.05  # dead zone written for learned levers (share of half range)
LEARN_EXPO = 0.3  # response curve written for learned levers: fine control near the centre


def learn_mapping(
    latest: Callable[[], Frame | None],
    ask: Callable[[str], str],
    say: Callable[[str], None],
    axes: Sequence[str],
    buttons: Sequence[str],
) -> Mapping:
    """Ask the operator to move each lever and press each button; return the mapping found.

    latest : the newest frame received (the caller keeps reading the port meanwhile)
    ask    : shows a prompt, returns the operator's answer ("" = Enter, "s" = skip)
    say    : prints a line
    """
    mapping = Mapping("serial")
    ask("Leave every lever centred and no button pressed, then press Enter. ")
    rest = latest()
    used_channels: set[int] = set()
    span = 65535
    for axis in axes:
        label, positive = AXIS_LABELS[axis]
        while True:
            answer = ask(f"Push the lever for {label.upper()} fully {positive} and hold it; Enter (s = skip): ")
            if answer.strip().lower() == "s":
                say(f"  {axis}: skipped")
                break
            frame = latest()
            deltas = [abs(a - b) for a, b in zip(frame.channels, rest.channels, strict=False)]
            channel = max(range(len(deltas)), key=deltas.__getitem__)
            if deltas[channel] < MOVED_SHARE * span:
                say("  no lever moved; try again")
                continue
            if channel in used_channels:
                say(f"  that is channel {channel}, already mapped; try again")
                continue
            first = frame.channels[channel]
            ask(f"Now push {label.upper()} fully the other way and hold it; Enter: ")
            second = latest().channels[channel]
            center = rest.channels[channel]
            low, high = sorted((first, second))
            if (second - center) * (first - center) > 0 or abs(second - center) < MOVED_SHARE * span:
                # a one-way lever (or it was not moved back past the rest): the rest is one end
                low, high = min(low, center), max(high, center)
            mapping.axes[axis] = AxisBinding(
                Source("channel", channel), None, None, float(low), float(center), float(high),
                LEARN_DEAD_ZONE, LEARN_EXPO, invert=first < center,
            )
            used_channels.add(channel)
            say(f"  {axis}: channel {channel}, rest {center}, range {low}..{high}"
                f"{', inverted' if first < center else ''}")
            break
    used_bits: set[int] = set()
    for button in buttons:
        while True:
            answer = ask(f"Press and hold the button for {BUTTON_LABELS[button].upper()}; Enter (s = skip): ")
            if answer.strip().lower() == "s":
                say(f"  {button}: skipped")
                break
            changed = (latest().buttons ^ rest.buttons) & ~sum(1 << bit for bit in used_bits)
            if not changed:
                say("  no new button pressed; try again")
                continue
            bit = (changed & -changed).bit_length() - 1
            if changed & (changed - 1):
                say(f"  several buttons changed; taking bit {bit}")
            mapping.buttons[button] = Source("bit", bit)
            used_bits.add(bit)
            say(f"  {button}: bit {bit}")
            break
    return mapping


class FrameReader:
    """Keeps reading the port in a thread so frames don't pile up while the operator reads."""

    def __init__(self, remote: SerialRemote) -> None:
        self._remote = remote
        self._frame: Frame | None = None
        self._lock = threading.Lock()
        self._first = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="remote-reader", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            frames = self._remote.read_frames()
            if frames:
                with self._lock:
                    self._frame = frames[-1]
                self._first.set()
            time.sleep(0.005)

    def wait_first(self, timeout_s: float) -> Frame | None:
        self._first.wait(timeout_s)
        return self.latest()

    def latest(self) -> Frame | None:
        with self._lock:
            return self._frame

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
