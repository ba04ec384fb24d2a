"""``python -m simulator controls``: tools for the serial radio remote.

``learn --port PORT`` walks the operator through every lever and button of the remote, finds
which channel or bit each one drives (and which way), and writes a mapping file.
``monitor --port PORT`` prints the live raw channels, the mapped controls and the link counters
(frames, checksum errors, garbage, dropped frames), and says so when the remote is lost.
"""

from __future__ import annotations

import argparse
import logging
import time
from collections.abc import Sequence

from simulator.cli import CommandError
from simulator.controls import serial as serial_module
from simulator.controls.learn import FrameReader, learn_mapping
from simulator.controls.mapping import Mapping, MappingError, load_mapping, save_mapping
from simulator.controls.serial import DEFAULT_BAUDRATE, SerialRemote
from simulator.controls.state import BUTTONS, MACHINE_AXES, ControlState

FIRST_FRAME_TIMEOUT_S = 5.0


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
    reader = FrameReader(remote)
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


def _monitor(args: argparse.Namespace) -> int:
    try:
        mapping = load_mapping(args.mapping) if args.mapping else None
    except MappingError as error:
        raise CommandError(str(error)) from None
    if mapping is not None and mapping.device != "serial":
        raise CommandError(f"{args.mapping} maps a {mapping.device}, not the serial remote")
    if args.rate <= 0:
        raise CommandError("--rate must be positive")
    # the monitor prints every loss itself: the module's warning would repeat it on stderr
    logger = serial_module.log
    if not logger.handlers:
        logger.addHandler(logging.NullHandler())
    remote = SerialRemote(args.port, mapping, baudrate=args.baud)
    print(f"monitoring {args.port} at {remote.baudrate} baud; Ctrl-C to stop")
    started = last_print = time.monotonic()
    status = remote.status
    print(status.message)
    frames_at_print, shown = 0, (status.lost, status.losses, status.message)
    try:
        while args.duration is None or time.monotonic() - started < args.duration:
            state = remote.poll()
            now = time.monotonic()
            # one line per loss and per return: a loss whose reason changes while it lasts
            # (unplugged, then not reopened yet) is still the one loss
            lost, losses, message = status.lost, status.losses, status.message
            if lost != shown[0] or losses != shown[1] or (not lost and message != shown[2]):
                print(message)
                frames_at_print, last_print = remote.parser.counters.frames, now
            shown = (lost, losses, message)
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
          f"losses {remote.status.losses}, reconnects {remote.status.reconnects}")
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
