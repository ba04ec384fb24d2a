"""``python -m simulator``: every listed subcommand has working help; the simulator is Django-free."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from simulator.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[3]


def simulator(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "simulator", *args], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def test_help_lists_every_subcommand():
    result = simulator("--help")
    assert result.returncode == 0
    for name in COMMANDS:
        assert name in result.stdout


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_each_subcommand_answers_help(name):
    result = simulator(name, "--help")
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout


def test_unknown_subcommand_is_a_clear_error():
    result = simulator("sprayy")
    assert result.returncode == 2
    assert "invalid choice" in result.stderr


def test_version():
    result = simulator("version")
    assert result.returncode == 0
    from simulator import __version__

    assert result.stdout.strip() == __version__


def test_simulator_never_imports_django():
    code = (
        "import importlib, pkgutil, sys, simulator\n"
        "for info in pkgutil.walk_packages(simulator.__path__, 'simulator.'):\n"
        "    if info.name != 'simulator.__main__':\n"
        "        importlib.import_module(info.name)\n"
        "bad = sorted(m for m in sys.modules if m == 'django' or m.startswith('django.'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
