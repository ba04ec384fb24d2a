"""``python -m simulator station``: the station program, connected to the LMS.

``python -m simulator station --server URL --key-file FILE [--device keyboard|gamepad|
serial:PORT|autopilot|sloppy] [--mapping FILE] [--headless] [--data-dir DIR] [--speed FACTOR]
[--size WxH]`` connects to the LMS at ``URL``
(``http(s)://host:port``; the websocket is ``ws(s)://host:port/ws/station/``), says hello with
the station key read from the first non-empty line of ``FILE`` (sent in the Authorization
header only, never printed) and runs the attempts the LMS launches on this station, delivering
their results (see :mod:`simulator.station.program`). It logs one line per change to stderr.

``--data-dir`` (default ``$SOE_STATION_DIR``, else ``~/.local/share/soe-station``) holds
``outbox/`` (results not yet delivered), ``sessions/<attempt>/`` (each attempt's log and
results) and ``environments/``, the station's store of environment files by content hash:
``$SOE_STORE_DIR`` is set to it for this process, so :mod:`simulator.environment.store` keeps
what the server sends there. SIGINT or SIGTERM stops a running attempt (its results stay in the
outbox for the next start) and exits with status 0.

Without ``--headless`` the station opens one window for the life of the program (see
:mod:`simulator.station.window`): the idle screen with the station's name and the link's
state, each attempt's student and assignment, the session with the HUD driven by the device
(keyboard by default; the autopilot and the sloppy operator drive in the window too) and the
results screen. Closing the window stops the program as SIGTERM does. ``--mapping`` gives the
control device a mapping file of its own (one ``controls learn`` wrote for this station's
remote) instead of the shipped one. ``--headless`` needs the autopilot or the sloppy operator
and logs only.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
from pathlib import Path
from urllib.parse import urlsplit

from simulator.cli import CommandError, window_size

DEVICES = "keyboard|gamepad|serial:PORT|autopilot|sloppy"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--server", required=True, metavar="URL",
                        help="the LMS, http(s)://host:port (no path, query or credentials)")
    parser.add_argument("--key-file", required=True, type=Path, metavar="FILE",
                        help="file whose first non-empty line is the station key (soe_PREFIX_SECRET)")
    parser.add_argument("--device", default="keyboard", metavar=DEVICES,
                        help="what drives the sessions: a control device in the window, or the "
                             "autopilot / sloppy operator (default keyboard)")
    parser.add_argument("--mapping", type=Path, default=None, metavar="FILE",
                        help="the control device's mapping file, e.g. one `controls learn` wrote "
                             "(default: the shipped one)")
    parser.add_argument("--headless", action="store_true",
                        help="no window: log to stderr; needs --device autopilot or sloppy")
    parser.add_argument("--data-dir", type=Path, default=None, metavar="DIR",
                        help="outbox, sessions and environment store (default $SOE_STATION_DIR, "
                             "else ~/.local/share/soe-station)")
    parser.add_argument("--speed", type=float, default=1.0, metavar="FACTOR",
                        help="simulated seconds per wall-clock second (default 1; 0: as fast as possible)")
    parser.add_argument("--size", type=window_size, default=(1280, 720), metavar="WIDTHxHEIGHT",
                        help="the window's size (default 1280x720)")


def server_urls(text: str) -> tuple[str, str]:
    """The (websocket URL, HTTP origin) of a ``--server`` URL; CommandError when it is not
    ``http(s)://host[:port]``."""
    try:
        parts = urlsplit(text.strip())
        port = parts.port
    except ValueError as error:
        raise CommandError(f"--server {text!r} is not a URL: {error}") from None
    if parts.scheme not in ("http", "https"):
        raise CommandError(f"--server must start with http:// or https://, not {text!r}")
    if not parts.hostname:
        raise CommandError(f"--server {text!r} names no host")
    if parts.username is not None or parts.password is not None:
        raise CommandError("--server must not carry credentials; the key goes in --key-file")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise CommandError(f"--server is the server's origin only (http(s)://host:port), without a "
                           f"path or query: {parts.scheme}://{parts.netloc}")
    host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
    netloc = host if port is None else f"{host}:{port}"
    origin = f"{parts.scheme}://{netloc}"
    return f"{'wss' if parts.scheme == 'https' else 'ws'}://{netloc}/ws/station/", origin


def read_key(path: Path) -> str:
    """The station key: the first non-empty line of ``path``; CommandError when unreadable or empty."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise CommandError(f"cannot read the key file {path}: {getattr(error, 'strerror', None) or error}") from None
    for line in text.splitlines():
        if line.strip():
            key = line.strip()
            if any(c.isspace() for c in key) or len(key) > 200:
                raise CommandError(f"the key file {path} does not hold a station key on its first line")
            return key
    raise CommandError(f"the key file {path} is empty; put the station key from the LMS on its first line")


def run(args: argparse.Namespace) -> int:
    ws_url, origin = server_urls(args.server)
    key = read_key(args.key_file)
    device = args.device
    if args.headless and device not in ("autopilot", "sloppy"):
        raise CommandError(f"--headless needs --device autopilot or sloppy (no one can drive "
                           f"{device!r} without a window)")
    mapping = None
    if args.mapping is not None:
        from simulator.controls.mapping import MappingError, mapping_for_device

        try:
            mapping = mapping_for_device(args.mapping, device)
        except MappingError as error:
            raise CommandError(f"--mapping: {error}") from None
    if not (math.isfinite(args.speed) and args.speed >= 0):
        raise CommandError("--speed must be a number >= 0 (0: as fast as possible)")
    data_dir = args.data_dir or Path(os.environ.get("SOE_STATION_DIR") or
                                     Path.home() / ".local" / "share" / "soe-station")
    try:
        for name in ("outbox", "sessions", "environments"):
            (data_dir / name).mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CommandError(f"cannot use the data folder {data_dir}: {error.strerror}") from None
    os.environ["SOE_STORE_DIR"] = str(data_dir / "environments")

    logging.basicConfig(stream=sys.stderr, level=logging.INFO,
                        format="%(asctime)s %(levelname)s %(message)s")
    from simulator.station.outbox import OutboxError
    from simulator.station.program import StationConfig, StationProgram

    try:
        program = StationProgram(StationConfig(ws_url=ws_url, origin=origin, key=key, data_dir=data_dir,
                                               device=device, headless=args.headless, speed=args.speed,
                                               window_size=args.size, mapping=mapping))
    except OutboxError as error:
        raise CommandError(str(error)) from None
    if args.headless:
        return program.run()
    from simulator.station.practice import PracticeError

    try:
        return program.run()
    except PracticeError as error:  # no display, no device, no OpenGL 3.3: before any connection
        raise CommandError(str(error)) from None
