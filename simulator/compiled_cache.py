"""Where numba keeps the machine code of SOE's kernels: one folder per version of the sources.

numba's own cache checks only the file that holds a compiled function, so a kernel that
inlines a function from another module (the spray kernels use the adhesion curve of
``simulator.concrete.model`` and the jet pattern of ``simulator.concrete.jet``) would keep its
old machine code after that other module changed. Keying the cache folder on a hash of every
source file of the simulator makes any change compile afresh. The folder is
``$NUMBA_CACHE_DIR`` (or ``$SOE_CACHE_DIR/numba``, or ``~/.cache/soe/numba``) plus the hash;
folders of other versions unused for a day are removed.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import time
from pathlib import Path

from simulator import paths

STALE_S = 24 * 3600.0  # a folder of other sources unused this long is removed, s


def sources_hash(root: Path, patterns: tuple[str, ...] = ("**/*.py",)) -> str:
    """A hash of the files under ``root`` that the glob ``patterns`` name (every ``.py`` file by
    default; their names and contents), 16 hex digits."""
    digest = hashlib.sha256()
    for path in sorted({path for pattern in patterns for path in root.glob(pattern) if path.is_file()}):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_folder(root: Path) -> Path:
    """The numba cache folder for the sources under ``root``."""
    configured = os.environ.get("SOE_NUMBA_BASE") or os.environ.get("NUMBA_CACHE_DIR")
    if configured:
        base = Path(configured)
    else:
        base = paths.numba_dir()
    return base / sources_hash(root)


def install(root: Path) -> Path:
    """Point numba's cache at :func:`cache_folder` (before any kernel is compiled) and prune
    stale folders; returns the folder."""
    folder = cache_folder(root)
    base = folder.parent
    os.environ.setdefault("SOE_NUMBA_BASE", str(base))  # child processes key on the same base
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba" in sys.modules:  # numba read its settings at import: set them there too
        sys.modules["numba"].config.CACHE_DIR = str(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)
        for other in base.iterdir():
            if other != folder and other.is_dir() and time.time() - other.stat().st_mtime > STALE_S:
                shutil.rmtree(other, ignore_errors=True)
    except OSError:
        pass  # a read-only home: numba falls back to compiling in memory
    return folder
