"""Finding an environment from what a user or a scenario names: a file, a content hash or a name.

:func:`resolve` is the one place that turns such a reference into an
:class:`~simulator.environment.mesh.Environment`: a path loads that file, a 64-hex content
hash is looked up in the station's store (:mod:`simulator.environment.store`), and anything
else must be a built-in name (:mod:`simulator.environment.builtin`, built and cached on first
use). A reference that finds nothing raises :class:`EnvironmentNotFound`, whose message says
what to do; a file or stored file that is found but damaged raises the
:class:`~simulator.environment.mesh.MeshError` of its load. Callers translate either into
their own errors and do whatever else they need (a session checks a given environment against
its scenario's hash and removes its concrete).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from simulator.environment import builtin, store
from simulator.environment.mesh import Environment, MeshError

_HASH = re.compile(rf"^[0-9a-f]{{{store.HASH_LENGTH}}}$")


class EnvironmentNotFound(MeshError):
    """No environment file, stored content hash or built-in matches a reference; the message
    says what to give instead."""


def _is_file_reference(ref: str | os.PathLike) -> bool:
    """Whether :func:`resolve` takes ``ref`` for a file: a path object, or a string ending in
    ``.npz`` or holding a path separator."""
    if isinstance(ref, os.PathLike):
        return True
    return ref.endswith(".npz") or os.sep in ref or (os.altsep is not None and os.altsep in ref)


def resolve(ref: str | os.PathLike) -> Environment:
    """The environment ``ref`` names, loaded (its content hash checked).

    ref : a path to an environment file (a path object always is one; a string is one when it
          ends in ``.npz`` or holds a path separator), the content hash of an environment in
          the station's store (64 hex digits), or a built-in name (``drift``, ``curved``, ...)
    Raises EnvironmentNotFound when there is no such file, the store lacks the hash, or no
    built-in has the name; MeshError for a file (or stored file) that is damaged or not an
    environment; BuiltinError for a built-in whose recipe cannot be built.
    """
    if _is_file_reference(ref):
        path = Path(ref)
        if not path.is_file():
            raise EnvironmentNotFound(f"{path}: there is no such environment file; check the path")
        return Environment.load(path)
    if _HASH.match(ref):
        found = store.find(ref)
        if found is None:
            raise EnvironmentNotFound(f"environment {ref} is not on this station; add its file (python -m "
                                      "simulator env add ENV.npz) or pass it (--environment ENV.npz)")
        return found
    if ref not in builtin.names():
        raise EnvironmentNotFound(f"unknown environment {ref!r}; built-in ones: {', '.join(builtin.names())}, "
                                  "or give an environment file (.npz) or the content hash of a stored one")
    return builtin.environment(ref)
