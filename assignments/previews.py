"""Preview images of environments for the admin, rendered once and cached on disk.

The picture is the environments' own preview (:mod:`simulator.render.preview`): a view
down the tunnel and the unwrapped region map with each region's area, so an instructor sees
what an assessed-region selector such as ``left_wall&chainage:2-6`` covers. Built-in
environments are built (or loaded from their cache) on the first request; the PNG is then
cached under MEDIA_ROOT by name.
"""

from __future__ import annotations

from pathlib import Path

from django.conf import settings

SIZE = (900, 750)  # pixels


class PreviewUnavailable(Exception):
    """No preview can be made for this environment name (the message says why)."""


def environment_preview_png(name: str) -> bytes:
    """The PNG preview of environment ``name``, from the cache or rendered now."""
    path = Path(settings.MEDIA_ROOT) / "environment-previews" / f"{name}.png"
    if path.exists():
        return path.read_bytes()
    from simulator.environment import builtin
    from simulator.render.preview import write_preview

    if name not in builtin.names():
        raise PreviewUnavailable(f"{name!r} is not a built-in environment; the LMS keeps no environment "
                                 "files yet, so only built-ins have a preview")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".part.png")
    write_preview(builtin.environment(name), partial, size=SIZE, title=name)
    partial.replace(path)
    return path.read_bytes()
