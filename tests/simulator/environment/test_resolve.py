"""One way to find an environment: by file, by content hash in the store, or by built-in name."""

from __future__ import annotations

from pathlib import Path

import pytest

from simulator.environment import builtin, store
from simulator.environment.mesh import Environment, MeshError
from simulator.environment.procedural import horseshoe_tunnel
from simulator.environment.resolve import EnvironmentNotFound, resolve


@pytest.fixture
def station(tmp_path, monkeypatch):
    """An empty cache and store, a small built-in ``tiny`` and a small environment file."""
    monkeypatch.setenv("SOE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("SOE_STORE_DIR", str(tmp_path / "store"))
    monkeypatch.setitem(builtin.RECIPES, "tiny", {**builtin.RECIPES["drift"], "length": 6.0, "spacing": 0.3})
    env = Environment.from_surface(horseshoe_tunnel(length=6.0, spacing=0.25, seed=4))
    return env, env.save(tmp_path / "received.npz")


def test_a_path_loads_that_file(station):
    env, path = station
    for ref in (path, str(path)):
        assert resolve(ref).content_hash == env.content_hash


def test_a_path_object_is_a_file_even_when_it_reads_like_a_name(station, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(EnvironmentNotFound, match="tiny: there is no such environment file"):
        resolve(Path("tiny"))
    assert resolve("tiny").meta["recipe"]["name"] == "tiny"


def test_a_missing_file_is_not_found_and_a_damaged_one_is_refused(station, tmp_path):
    with pytest.raises(EnvironmentNotFound, match="no such environment file"):
        resolve(str(tmp_path / "elsewhere.npz"))
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not an environment")
    with pytest.raises(MeshError, match="not a readable environment file") as refused:
        resolve(broken)
    assert not isinstance(refused.value, EnvironmentNotFound)


def test_a_content_hash_is_found_in_the_store(station):
    env, path = station
    with pytest.raises(EnvironmentNotFound, match=f"{env.content_hash} is not on this station.*env add"):
        resolve(env.content_hash)
    store.add(path)
    assert resolve(env.content_hash).content_hash == env.content_hash


def test_a_name_is_a_built_in_and_an_unknown_one_lists_them(station):
    env = resolve("tiny")
    assert env.content_hash == builtin.environment("tiny").content_hash
    with pytest.raises(EnvironmentNotFound, match="unknown environment 'tunnel9'; built-in ones: drift, "):
        resolve("tunnel9")
