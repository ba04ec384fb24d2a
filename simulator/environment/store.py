"""Environments by content hash: what a station finds when a scenario names a hash.

A scenario names its environment by a built-in name or by the content hash of an environment
file (:attr:`Environment.content_hash`: the geometry and regions, sha256). The store keeps
such files under ``$SOE_CACHE_DIR/environments/by-hash/HASH.npz`` (default ``~/.cache/soe``;
``$SOE_STORE_DIR`` names another folder):
``env add FILE`` puts a file built or received there, a station puts what it downloads for a
scenario, and every built-in is linked in when it is built or first loaded, so its hash
resolves too (``env build`` writes only its output file: a build is stored once added).
Files are linked where the file system allows and copied otherwise; a file is only taken in
once it has loaded and its hash checked, and it is written under a temporary name and moved
into place, so a half-written or altered file is never found under a hash.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np

from simulator import paths
from simulator.environment.mesh import Environment, MeshError

HASH_LENGTH = 64  # hex digits of a sha256 content hash


def stored_path(content_hash: str) -> Path:
    """Where the store keeps the file of ``content_hash`` (which may not be there); ValueError
    for a string that is not a content hash."""
    if len(content_hash) != HASH_LENGTH or any(c not in "0123456789abcdef" for c in content_hash):
        raise ValueError(f"{content_hash!r} is not a {HASH_LENGTH}-hex content hash")
    return paths.store_dir() / f"{content_hash}.npz"


def add(source: Path, env: Environment | None = None) -> str:
    """Take the environment file ``source`` into the store; returns its content hash.

    env : the Environment already loaded from ``source`` (saves loading it again to check it;
          a stored file of that hash is then trusted if it is the same file or its header
          names the hash, where without ``env`` it is loaded and checked, and replaced when
          damaged)
    Raises MeshError for a file that is not a sound environment (nothing is stored then) and
    OSError when the store cannot be written.
    """
    source = Path(source)
    thorough = env is None
    if env is None:
        env = Environment.load(source)  # checks the header's hash against the geometry
    target = stored_path(env.content_hash)
    if target.is_file() and _holds(target, source, env.content_hash, thorough):
        return env.content_hash
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f"{target.stem}.{os.getpid()}.part.npz")
    try:
        try:
            os.link(source, partial)
        except OSError:  # another file system, or links not allowed: a copy
            shutil.copyfile(source, partial)
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)
    return env.content_hash


def _holds(target: Path, source: Path, content_hash: str, thorough: bool) -> bool:
    """Whether the stored ``target`` already is a sound file of ``content_hash``."""
    try:
        if os.path.samefile(target, source):
            return True
        if thorough:
            return Environment.load(target).content_hash == content_hash
        return header_hash(target) == content_hash
    except (OSError, MeshError):
        return False


def header_hash(path: Path) -> str | None:
    """The content hash an environment file's header names (not checked), or None."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return json.loads(data["header"].tobytes().decode()).get("content_hash")
    except (OSError, ValueError, KeyError, EOFError, UnicodeDecodeError, zipfile.BadZipFile):
        return None


def find(content_hash: str) -> Environment | None:
    """The stored environment with ``content_hash``, loaded and checked; None when there is
    none. A stored file that is damaged or whose geometry is not that hash raises MeshError."""
    path = stored_path(content_hash)
    if not path.is_file():
        return None
    env = Environment.load(path)
    if env.content_hash != content_hash:
        raise MeshError(f"{path}: holds environment {env.content_hash}, not {content_hash}")
    return env
