"""Where SOE keeps what it builds and compiles: the cache folder and the folders inside it.

The cache folder is ``$SOE_CACHE_DIR``, else ``~/.cache/soe``. In it, ``environments/`` holds
the built-in environments (:mod:`simulator.environment.builtin`), ``environments/by-hash/``
the station's store of environments by content hash (:mod:`simulator.environment.store`;
``$SOE_STORE_DIR`` names another folder) and ``numba/`` the compiled kernels, one folder per
version of the sources (:mod:`simulator.compiled_cache`, which ``$NUMBA_CACHE_DIR`` overrides).
This module imports nothing but os and pathlib: the numba cache is set up from it when
``simulator`` is imported. Every function answers from the environment variables at the time
of the call and creates nothing.
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """The cache folder: ``$SOE_CACHE_DIR``, else ``~/.cache/soe``."""
    configured = os.environ.get("SOE_CACHE_DIR")
    return Path(configured) if configured else Path.home() / ".cache" / "soe"


def environments_dir() -> Path:
    """Where built-in environments are cached: ``environments`` in the cache folder."""
    return cache_root() / "environments"


def store_dir() -> Path:
    """The station's store of environments by content hash: ``$SOE_STORE_DIR``, else
    ``environments/by-hash`` in the cache folder."""
    configured = os.environ.get("SOE_STORE_DIR")
    return Path(configured) if configured else environments_dir() / "by-hash"


def numba_dir() -> Path:
    """The default parent of the numba cache folders: ``numba`` in the cache folder."""
    return cache_root() / "numba"
