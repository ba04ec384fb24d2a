"""Environments found by content hash: a scenario that names a hash runs on the station that has it."""

from __future__ import annotations

import json

import pytest

from simulator import paths
from simulator.environment import builtin, store
from simulator.environment.mesh import Environment, MeshError
from simulator.environment.procedural import horseshoe_tunnel


@pytest.fixture
def station(tmp_path, monkeypatch):
    """A station with an empty cache, and a small environment file that is not in it."""
    monkeypatch.setenv("SOE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("SOE_STORE_DIR", raising=False)  # the store's default place, in that cache
    env = Environment.from_surface(horseshoe_tunnel(length=6.0, spacing=0.25, seed=4))
    return env, env.save(tmp_path / "received.npz")


def _scenario(content_hash):
    from simulator.scenario import load_scenario, validate_scenario

    doc = load_scenario("practice").to_dict()
    doc.update(environment=content_hash, time_limit_s=1.0, assessed_region="left_wall",
               requirements=[], ending_conditions=[])
    return validate_scenario(doc)


def test_a_scenario_naming_a_stored_hash_finds_its_environment(station):
    from simulator.controls.state import ControlState
    from simulator.session import Session

    env, path = station
    assert store.find(env.content_hash) is None
    assert store.add(path) == env.content_hash
    found = store.find(env.content_hash)
    assert found.content_hash == env.content_hash and found.n_vertices == env.n_vertices
    session = Session(_scenario(env.content_hash), 0)
    assert session.env.content_hash == env.content_hash
    assert session.step(ControlState()).step == 1


def test_a_hash_the_station_lacks_is_a_clear_error(station):
    from simulator.scenario import ScenarioError
    from simulator.session import Session

    env, _ = station
    with pytest.raises(ScenarioError, match="not on this station.*env add"):
        Session(_scenario(env.content_hash), 0)


def test_an_altered_file_is_refused_and_nothing_is_stored(station, tmp_path):
    import numpy as np

    env, path = station
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["rest_vertices"] = arrays["rest_vertices"] + 0.01  # geometry no longer its header's hash
    altered = tmp_path / "altered.npz"
    np.savez(altered, **arrays)
    with pytest.raises(MeshError, match="content hash mismatch"):
        store.add(altered)
    assert not paths.store_dir().exists() or not any(paths.store_dir().iterdir())


def test_a_stored_file_under_the_wrong_hash_is_refused_then_repaired_by_adding_again(station):
    env, path = station
    other = Environment.from_surface(horseshoe_tunnel(length=5.0, spacing=0.25, seed=5))
    paths.store_dir().mkdir(parents=True)
    other.save(paths.store_dir() / f"{env.content_hash}.npz")  # a file posing as env
    with pytest.raises(MeshError, match="not " + env.content_hash):
        store.find(env.content_hash)
    store.add(path)  # the real file replaces the impostor
    assert store.find(env.content_hash).content_hash == env.content_hash


def test_a_built_in_resolves_by_its_content_hash_once_built(station):
    env = builtin.environment("drift", spacing=0.3, length=6.0)
    assert paths.store_dir().parent.parent == paths.cache_root()
    assert store.find(env.content_hash).content_hash == env.content_hash
    header = store.header_hash(builtin.cache_path("drift", spacing=0.3, length=6.0))
    assert header == env.content_hash


def test_env_add_command_stores_a_file_and_refuses_a_broken_one(station, tmp_path, capsys):
    from simulator.cli import main

    env, path = station
    assert main(["env", "add", str(path)]) == 0
    assert env.content_hash in capsys.readouterr().out
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not an environment")
    assert main(["env", "add", str(broken)]) == 2
    assert "not a readable environment file" in capsys.readouterr().err
    assert json.dumps(sorted(p.name for p in paths.store_dir().iterdir())) == json.dumps([f"{env.content_hash}.npz"])


def test_a_build_is_not_stored_until_it_is_added(station, tmp_path, capsys):
    from simulator.cli import main

    out = tmp_path / "built.npz"
    assert main(["env", "build", "--from", "procedural", "--length", "3", "--spacing", "0.3", "--out", str(out),
                 "--no-preview", "--quiet"]) == 0
    content_hash = capsys.readouterr().out.split("content hash")[1].split()[0]
    assert store.find(content_hash) is None
    assert not paths.store_dir().exists() or not any(paths.store_dir().iterdir())
    assert main(["env", "add", str(out)]) == 0
    assert store.find(content_hash).content_hash == content_hash
