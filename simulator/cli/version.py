"""``python -m simulator version``: print the simulator's version."""

from __future__ import annotations

import argparse

from simulator import __version__


def configure(parser: argparse.ArgumentParser) -> None:
    """No arguments."""


def run(args: argparse.Namespace) -> int:
    print(__version__)
    return 0
