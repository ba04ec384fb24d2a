"""Reading ``deploy/soe.env.example`` as systemd's EnvironmentFile= does (KEY=VALUE lines,
``#`` comments), for the tests that run SOE with the example's settings."""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from tests.live_server import ROOT

EXAMPLE = ROOT / "deploy" / "soe.env.example"


def read_env_file(path: Path = EXAMPLE) -> dict[str, str]:
    values: dict[str, str] = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        key, separator, value = line.partition("=")
        assert separator and key == key.strip() and key.isupper(), f"not KEY=VALUE: {line!r}"
        values[key] = value
    return values


def example_environment(**overrides: str) -> dict[str, str]:
    """The process environment of a service run with the example's settings (a real key, as an
    operator must set, and ``overrides``), without the test suite's own settings."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("DJANGO_SETTINGS_MODULE", "DATABASE_URL", "REDIS_URL", "REDIS_PREFIX")}
    env.update(read_env_file())
    env["SECRET_KEY"] = secrets.token_urlsafe(50)
    env.update(overrides)
    return env
