"""docs/deploy.md names only what exists: every ``manage.py`` command (run as ``soe NAME`` there)
is a command of SOE, every file of ``deploy/`` is there, and every unit it starts has its file.
tests/deploy/test_production.py runs the commands themselves."""

from __future__ import annotations

import re

from django.core.management import get_commands

from tests.live_server import ROOT

PAGE = (ROOT / "docs" / "deploy.md").read_text()


def code() -> str:
    """The page's command lines: its fenced blocks and its inline code."""
    return "\n".join(re.findall(r"```(?:sh)?\n(.*?)```", PAGE, re.S) + re.findall(r"`([^`\n]+)`", PAGE))


def test_every_management_command_on_the_page_exists():
    named = set(re.findall(r"(?m)(?:^\s*soe|\bmanage\.py) ([a-z_]+)\b", code()))
    assert {"deploycheck", "restorecheck", "migrate", "collectstatic", "createsuperuser"} <= named
    assert named - set(get_commands()) == set()


def test_every_deploy_file_and_unit_on_the_page_exists():
    files = set(re.findall(r"deploy/([\w.@-]*[\w@])", PAGE)) | set(re.findall(r"`([\w-]+(?:@?\.service|\.timer|\.sh|\.conf))`", PAGE))
    assert {"nginx.conf", "backup.sh", "restore.sh", "restore-drill.sh", "soe-asgi@.service"} <= files
    assert sorted(name for name in files if not (ROOT / "deploy" / name).is_file()) == []
    units = set(re.findall(r"\b(soe-[a-z]+)@(?:\d+|\*|\$port)", code())) | set(re.findall(r"\b(soe-backup)\.timer", code()))
    assert units == {"soe-asgi", "soe-worker", "soe-backup"}
    for unit in units - {"soe-backup"}:
        assert (ROOT / "deploy" / f"{unit}@.service").is_file(), unit
    # every file of deploy/ is on the page
    shipped = {p.name for p in (ROOT / "deploy").iterdir() if p.name != "README.md"}
    assert shipped - files == set()
