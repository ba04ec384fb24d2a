"""The apps import in one direction: ``lms.accounts`` (identity, organisations, roles, scoping)
at the bottom, ``assignments`` on it, then ``lms.courses``, ``lms.stations``, ``lms.demo`` and
the project modules. The demo data, which needs all of them, is an app of its own."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from django.apps import apps

ROOT = Path(__file__).resolve().parents[2]


def imported_modules(package: str) -> dict[str, set[str]]:
    """Every module a package's files import (absolute names), by file."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / package.replace(".", "/")).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module)
        found[str(path.relative_to(ROOT))] = names
    return found


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


@pytest.mark.parametrize(("package", "allowed"), [
    ("lms.accounts", ("lms.accounts",)),
    ("assignments", ("assignments", "lms.accounts")),
])
def test_a_lower_layer_imports_nothing_of_the_project_above_it(package, allowed):
    for path, names in imported_modules(package).items():
        wrong = sorted(name for name in names
                       if (_within(name, "lms") or _within(name, "assignments"))
                       and not any(_within(name, ok) for ok in allowed))
        assert not wrong, f"{path} imports {', '.join(wrong)}"


def test_the_demo_data_is_an_app_without_models():
    config = apps.get_app_config("demo")
    assert config.name == "lms.demo" and list(config.get_models()) == []
