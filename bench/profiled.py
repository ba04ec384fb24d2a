"""``lms.asgi``'s application, optionally profiled: for ``bench/stations.py --profile``.

``daphne bench.profiled:application`` serves exactly ``lms.asgi:application``. With
``BENCH_PROFILE=PATH`` in its environment the worker runs under cProfile from import on, and
writes the statistics (``pstats``) to ``PATH`` when it exits (daphne stops on SIGINT and the
interpreter exits normally, so ``atexit`` runs).
"""

from __future__ import annotations

import atexit
import os

_profile = None


def start_profile() -> None:
    """Start cProfile when ``BENCH_PROFILE`` names a file (once per process)."""
    global _profile
    target = os.environ.get("BENCH_PROFILE")
    if not target or _profile is not None:
        return
    import cProfile

    _profile = cProfile.Profile()
    _profile.enable()

    def dump() -> None:
        _profile.disable()
        _profile.dump_stats(target)
    atexit.register(dump)


def __getattr__(name: str):  # the application is built on first use, after start_profile
    if name == "application":
        start_profile()
        from lms.asgi import application
        return application
    raise AttributeError(name)
