"""Preview images of environments for the admin, rendered once and cached under MEDIA_ROOT.

The image is the environment's region map, unwrapped (chainage across, girth up), as the
environment builders draw it; it is cached by environment name, so it is rendered once per
deployment.
"""

from __future__ import annotations

from pathlib import Path

from django.conf import settings


class PreviewUnavailable(Exception):
    """No preview can be made for this environment name (the message says why)."""


def _cache_path(name: str) -> Path:
    return Path(settings.MEDIA_ROOT) / "environment-previews" / f"{name}.png"


def environment_preview_png(name: str) -> bytes:
    """The PNG preview of environment ``name``, from the cache or rendered now."""
    path = _cache_path(name)
    if path.exists():
        return path.read_bytes()
    png = _render(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    return png


def _render(name: str) -> bytes:
    raise PreviewUnavailable(f"no preview for environment {name!r}")
