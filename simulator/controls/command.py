"""``python -m simulator controls``: tools for the serial radio remote.

``learn --port PORT`` walks the operator through every lever and button of the remote, finds
which channel or bit each one drives (and which way), and writes a mapping file.
``monitor --port PORT`` prints the live raw channels, the mapped controls and the link counters
(frames, checksum errors, garbage, dropped frames), and says so when the remote is lost.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections.abc import Callable, Sequence

from simulator.cli import CommandError
from simulator.controls.mapping import (
    AxisBinding,
    Mapping,
    MappingError,
    Source,
    load_mapping,
    save_mapping,
)
from simulator.controls.serial import DEFAULT_BAUDRATE, Frame, SerialRemote
from simulator.controls.state import AXIS_LABELS, BUTTON_LABELS, BUTTONS, MACHINE_AXES, ControlState

# A lever counts as moved when its channel leaves the rest value by this share of the 16-bit
# range; smaller changes are noise or a neighbouring lever's crosstalk.
MOVED_SHARE = 0.15
FIRST_FRAME_TIMEOUT_S = 5.0
LEARN_DEAD_ZONE = 0.05  # dead zone written for learned levers (share of half range)
LEARN_EXPO = 0.3  # response curve written for learned levers: fine control near the centre


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    learn = sub.add_parser("learn", help="learn the remote's mapping, lever by lever, and write it")
    learn.add_argument("--port", required=True, help="serial port of the remote (e.g. /dev/ttyUSB0)")
    learn.add_argument("--baud", type=int, default=DEFAULT_BAUDRATE, help="line speed (default 115200)")
    learn.add_argument("--out", default="remote-mapping.toml", help="mapping file to write")
    learn.add_argument("--axes", help=f"comma-separated axes to learn (default: {','.join(MACHINE_AXES)})")
    learn.add_argument("--buttons", help=f"comma-separated buttons to learn (default: {','.join(BUTTONS)})")
    learn.add_argument("--name", default="", help="a name for the remote, stored in the file")
    monitor = sub.add_parser("monitor", help="show the remote's live values and link health")
    monitor.add_argument("--port", required=True, help="serial port of the remote")
    monitor.add_argument("--baud", type=int, help="line speed (default: the mapping's, 115200)")
    monitor.add_argument("--mapping", help="mapping file to show mapped controls with (default: shipped)")
    monitor.add_argument("--duration", type=float, help="stop after this many seconds (default: Ctrl-C)")
    monitor.add_argument("--rate", type=float, default=5.0, help="display updates per second (default 5)")


def run(args: argparse.Namespace) -> int:
    if args.action == "learn":
        return _learn(args)
    return _monitor(args)


def _names(text: str | None, valid: Sequence[str], default: Sequence[str], what: str) -> list[str]:
    if text is None:
        return list(default)
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in valid]
    if unknown:
        raise CommandError(f"unknown {what} {', '.join(unknown)}; choose from {', '.join(valid)}")
    return names


def _learn(args: argparse.Namespace) -> int:
    from simulator.controls.state import AXES

    axes = _names(args.axes, AXES, MACHINE_AXES, "axis")
    buttons = _names(args.buttons, BUTTONS, BUTTONS, "button")
    remote = SerialRemote(args.port, Mapping("serial"), baudrate=args.baud, lost_after_s=1.0)
    if not remote.status.connected:
        raise CommandError(f"cannot open the remote: {remote.status.message}")
    reader = _FrameReader(remote)
    try:
        if reader.wait_first(FIRST_FRAME_TIMEOUT_S) is None:
            raise CommandError(
                f"no frames from {args.port} in {FIRST_FRAME_TIMEOUT_S:g} s: is the remote on, "
                f"is it the right port, is the line speed {args.baud}? (docs/serial-protocol.md)"
            )
        mapping = learn_mapping(reader.latest, _ask, print, axes, buttons)
    finally:
        reader.stop()
        remote.close()
    mapping.name = args.name or f"learned on {args.port} {time.strftime('%Y-%m-%d %H:%M')}"
    mapping.baudrate = args.baud
    try:
        save_mapping(mapping, args.out)
    except OSError as error:
        raise CommandError(f"cannot write {args.out}: {error}") from None
    print(f"wrote {args.out}: {len(mapping.axes)} axes, {len(mapping.buttons)} buttons")
    return 0


def _ask(prompt: str) -> str:
    try:
        return input(prompt)
    except EOFError:
        raise CommandError("learning stopped: no more input") from None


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


class _FrameReader:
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


def _monitor(args: argparse.Namespace) -> int:
    try:
        mapping = load_mapping(args.mapping) if args.mapping else None
    except MappingError as error:
        raise CommandError(str(error)) from None
    if mapping is not None and mapping.device != "serial":
        raise CommandError(f"{args.mapping} maps a {mapping.device}, not the serial remote")
    if args.rate <= 0:
        raise CommandError("--rate must be positive")
    remote = SerialRemote(args.port, mapping, baudrate=args.baud)
    print(f"monitoring {args.port} at {remote.baudrate} baud; Ctrl-C to stop")
    started = last_print = time.monotonic()
    frames_at_print, last_message = 0, None
    try:
        while args.duration is None or time.monotonic() - started < args.duration:
            state = remote.poll()
            now = time.monotonic()
            if remote.status.message != last_message:
                print(remote.status.message)
                last_message = remote.status.message
                frames_at_print, last_print = remote.parser.counters.frames, now
            if now - last_print >= 1.0 / args.rate and not remote.status.lost:
                frames = remote.parser.counters.frames
                print(_monitor_line(remote, state, (frames - frames_at_print) / (now - last_print)))
                frames_at_print, last_print = frames, now
            time.sleep(0.005)
    except KeyboardInterrupt:
        pass
    finally:
        remote.close()
    counters = remote.parser.counters
    print(f"frames {counters.frames}, checksum errors {counters.checksum_errors}, "
          f"garbage bytes {counters.garbage_bytes}, dropped frames {counters.dropped_frames}, "
          f"reconnects {remote.status.reconnects}")
    return 0


def _monitor_line(remote: SerialRemote, state: ControlState, rate_hz: float) -> str:
    frame = remote.last_frame
    counters = remote.parser.counters
    raw = " ".join(f"{value:5d}" for value in frame.channels) if frame else "-"
    bits = f"{frame.buttons:#010x}" if frame else "-"
    moved = " ".join(f"{name}={value:+.2f}" for name, value in state.axes.items() if value)
    held = " ".join(sorted(state.buttons))
    return (f"{rate_hz:5.1f} Hz crc-err {counters.checksum_errors} garbage {counters.garbage_bytes} | "
            f"ch {raw} | bits {bits} | {moved or 'centred'} | {held or 'no buttons'}")
