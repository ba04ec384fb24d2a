"""Built-in environments: made on first use from their recipes and cached on disk.

Nothing large is committed: each built-in is a procedural recipe (a few numbers and a seed), so
it is rebuilt identically anywhere. The first use builds it and saves the Environment under the
cache folder (``$SOE_CACHE_DIR``, else ``~/.cache/soe``), named by the recipe's hash, so a
changed recipe never picks up a stale file; later uses load it (the content hash is checked on
load, and a damaged cache file is rebuilt).

* ``drift``: a straight 6 x 5 m horseshoe drift, 20 m to the face, bolted, blasted rock;
* ``curved``: the same profile on a 60 m radius curve, 30 m long, with a face;
* ``cavern``: a 10 x 8 m horseshoe cavern section, 15 m long, with a face.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from simulator import paths
from simulator.environment import profiles, regions
from simulator.environment.surface import Surface

if TYPE_CHECKING:
    from simulator.environment.mesh import Environment

_COMMON: dict[str, Any] = {
    "builder": "procedural",
    "face": True,
    "overbreak": 0.15,
    "overbreak_scale": 1.5,
    "round_length": 4.0,
    "lookout": 0.1,
}

RECIPES: dict[str, dict[str, Any]] = {
    "drift": {
        **_COMMON,
        "description": "straight 6 x 5 m horseshoe drift with a face",
        "profile": "horseshoe", "profile_params": {"width": 6.0, "height": 5.0},
        "length": 20.0, "spacing": 0.025, "radius": None, "bolt_spacing": 1.5, "seed": 1,
    },
    "curved": {
        **_COMMON,
        "description": "6 x 5 m horseshoe tunnel on a 60 m radius curve with a face",
        "profile": "horseshoe", "profile_params": {"width": 6.0, "height": 5.0},
        "length": 30.0, "spacing": 0.03, "radius": 60.0, "bolt_spacing": 1.5, "seed": 2,
    },
    "cavern": {
        **_COMMON,
        "description": "10 x 8 m horseshoe cavern section with a face",
        "profile": "horseshoe", "profile_params": {"width": 10.0, "height": 8.0},
        "length": 15.0, "spacing": 0.035, "radius": None, "bolt_spacing": 2.0, "seed": 3,
        "overbreak": 0.2, "lookout": 0.15,
    },
}


class BuiltinError(ValueError):
    """A recipe that cannot be built (the message says why)."""


class UnknownBuiltin(BuiltinError, KeyError):
    """No built-in environment has that name (the message lists the names)."""

    def __str__(self) -> str:
        return str(self.args[0])


def names() -> list[str]:
    """The built-in environment names."""
    return list(RECIPES)


def recipe(name: str, **overrides: Any) -> dict[str, Any]:
    """The recipe of a built-in, with ``overrides`` applied (for example a coarser spacing)."""
    if name not in RECIPES:
        raise UnknownBuiltin(f"no built-in environment {name!r} (built-ins: {', '.join(RECIPES)})")
    return {**RECIPES[name], **overrides, "name": name}


def from_recipe(spec: dict[str, Any]) -> Surface:
    """Build the surface a procedural recipe describes (the ``meta["recipe"]`` of a build)."""
    if spec.get("builder") != "procedural":
        raise BuiltinError(f"only procedural recipes can be rebuilt, not {spec.get('builder')!r}")
    shape = profiles.PROFILES.get(spec.get("profile", ""))
    if shape is None:
        raise BuiltinError(f"unknown profile {spec.get('profile')!r} (use {', '.join(profiles.PROFILES)})")
    settings = {key: spec[key] for key in ("length", "spacing", "radius", "face", "overbreak",
                                           "overbreak_scale", "round_length", "lookout",
                                           "bolt_spacing", "seed") if key in spec}
    from simulator.environment import procedural  # it imports scipy: only a build needs it

    surface = procedural.tunnel(shape(**spec.get("profile_params", {})), name=spec.get("name"), **settings)
    if "name" in spec:
        surface.meta["recipe"]["name"] = spec["name"]
    return surface


def recipe_hash(spec: dict[str, Any]) -> str:
    """sha256 of a recipe's canonical JSON and of the builder code (names the cache file), hex.

    The builder modules' source is part of the hash, so a change to how tunnels are generated
    never serves a cache file made by the old code.
    """
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode())
    procedural = importlib.util.find_spec("simulator.environment.procedural").origin  # found, not imported
    for source in (procedural, profiles.__file__, regions.__file__):
        digest.update(Path(source).read_bytes())
    return digest.hexdigest()


def cache_path(name: str, **overrides: Any) -> Path:
    """The cache file of a built-in (whether or not it exists yet)."""
    spec = recipe(name, **overrides)
    return paths.environments_dir() / f"{name}-{recipe_hash(spec)[:16]}.npz"


def environment(name: str, **overrides: Any) -> Environment:
    """The built-in Environment ``name``: loaded from the cache, or built and cached first.

    overrides : recipe fields to change (e.g. ``spacing=0.1`` for a light version); they are
                part of the cache key
    returns   : :class:`simulator.environment.mesh.Environment`
    """
    from simulator.environment.mesh import Environment, MeshError

    path = cache_path(name, **overrides)
    if path.is_file():
        try:
            env = Environment.load(path)
        except MeshError:
            path.unlink(missing_ok=True)  # damaged cache file: rebuild below
        else:
            if not env.derived_from_file:
                _write_cache(path, env)  # written by other code: refresh what it derived
            _into_store(path, env)
            return env
    env = Environment.from_surface(from_recipe(recipe(name, **overrides)))
    _write_cache(path, env)
    _into_store(path, env)
    return env


def _write_cache(path: Path, env: Any) -> None:
    """Write a built-in's cache file whole or not at all; loaded on every session start, so
    uncompressed and with its derived structures (read speed over size)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.stem}.{os.getpid()}.part.npz")
    try:
        env.save(partial, compress=False, derived=True)
        os.replace(partial, path)
    except OSError:
        partial.unlink(missing_ok=True)
        if not path.is_file():
            raise


def _into_store(path: Path, env: Environment) -> None:
    """Make a built-in findable by its content hash too (a link, once)."""
    from simulator.environment import store

    try:
        store.add(path, env)
    except OSError:
        pass  # a read-only cache: the built-in still works by name


build = environment
"""Alias of :func:`environment` (the name the session uses)."""
