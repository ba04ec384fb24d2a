"""The ``python -m simulator`` command line: one table of subcommands, each in its own module.

Each module of this package holds one subcommand's argument parsing and output, and nothing
else: the work is done by the library packages it calls. A subcommand module exposes ``configure(parser)`` (adds its arguments, or its own
subcommands) and ``run(args) -> int`` (the exit status). The module is imported only when its
command runs, so ``--help`` stays fast and a missing optional dependency only affects its own
command. Expected failures (bad input files, bad settings) raise :class:`CommandError`; the
message is printed without a traceback and the exit status is 2.

The commands with a screen (``station``, ``practice``) take ``--language en|sv`` for their HUD
and results screen; without it the environment chooses (``SOE_LANGUAGE``, then ``LANG`` and the
other gettext variables: ``simulator.i18n``).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from simulator import i18n

if TYPE_CHECKING:
    from simulator.environment.mesh import Environment

# The commands that draw a HUD or a results screen, in the language chosen by --language.
SCREEN_COMMANDS = ("practice", "station")

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "version": ("simulator.cli.version", "print the simulator version"),
    "run": ("simulator.cli.run", "run a scenario headless with the autopilot, the sloppy operator or a script"),
    "replay": ("simulator.cli.replay", "re-simulate a session log headless; --verify checks its statistics"),
    "controls": ("simulator.cli.controls", "serial remote tools: learn a mapping, monitor live values"),
    "env": ("simulator.cli.env", "build, inspect and list tunnel environments"),
    "probe": ("simulator.cli.probe", "spray a test panel from a fixed nozzle and print the rebound split"),
    "practice": ("simulator.cli.practice", "practice in a window: a free session with the HUD and a results screen"),
    "snapshot": ("simulator.cli.snapshot", "render one frame of a recorded session headless (PNG)"),
    "screenshots": ("simulator.cli.screenshots",
                    "the documentation's screenshots: each camera mode, practice and results (PNG)"),
    "station": ("simulator.cli.station",
                "the station program: connect to the LMS and run the attempts launched on this station"),
}


class CommandError(Exception):
    """An error the user can fix; printed as one clear message, exit status 2."""


def load_environment_file(path: str | os.PathLike | None) -> Environment | None:
    """The Environment saved at ``path`` (an ``--environment`` argument), or None when not given.

    An unreadable or damaged file is a :class:`CommandError` naming what is wrong.
    """
    if path is None:
        return None
    from pathlib import Path

    from simulator.environment.mesh import MeshError
    from simulator.environment.resolve import resolve

    try:
        return resolve(Path(path))  # a path object: always a file, never a name or a hash
    except MeshError as error:
        raise CommandError(str(error)) from None


def window_size(text: str) -> tuple[int, int]:
    """An argparse type: ``WIDTHxHEIGHT`` in pixels, each 64..8192."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 1280x720, not {text!r}") from None
    if not (64 <= width <= 8192 and 64 <= height <= 8192):
        raise argparse.ArgumentTypeError(f"window size {text} is outside 64..8192 pixels")
    return width, height


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m simulator",
        description="SOE shotcrete simulator: station program, practice, tools.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        command = sub.add_parser(name, help=help_text, description=help_text)
        command.set_defaults(_module=module_name)
        # configure() is resolved lazily: argparse needs the arguments before parsing, so the
        # chosen command's module is imported in main() and its parser rebuilt there.
    return parser


def command_parser(name: str, **options) -> argparse.ArgumentParser:
    """The parser of the subcommand ``name`` (``options`` go to ArgumentParser)."""
    module_name, help_text = COMMANDS[name]
    parser = argparse.ArgumentParser(prog=f"python -m simulator {name}", description=help_text, **options)
    importlib.import_module(module_name).configure(parser)
    if name in SCREEN_COMMANDS:
        parser.add_argument(
            "--language", choices=i18n.LANGUAGES, default=None,
            help="language of the HUD and the results screen (default: SOE_LANGUAGE or LANG, else en)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        parser.parse_args(argv or ["--help"])
        return 0
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    args = command_parser(name).parse_args(argv[1:])
    if name in SCREEN_COMMANDS:
        i18n.activate(args.language or i18n.language_from_environment())
    try:
        return int(module.run(args) or 0)
    except CommandError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
