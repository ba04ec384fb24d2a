"""Built-in environments: made from recipes on first use, cached, reloaded, rebuilt if damaged."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.environment import builtin, regions

LIGHT = {"spacing": 0.3}


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SOE_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_the_three_built_ins_are_the_ones_training_needs():
    assert builtin.names() == ["drift", "curved", "cavern"]
    drift = builtin.recipe("drift")
    assert drift["profile_params"] == {"width": 6.0, "height": 5.0} and drift["face"]
    assert builtin.recipe("curved")["radius"] is not None
    assert builtin.recipe("cavern")["profile_params"] == {"width": 10.0, "height": 8.0}


@pytest.mark.parametrize("name, span", [("drift", 6.0), ("curved", 6.0), ("cavern", 10.0)])
def test_each_built_in_builds_with_its_size_and_regions(name, span):
    env = builtin.environment(name, **LIGHT)
    lo, hi = env.bounds
    across = hi[0] - lo[0] if name != "curved" else np.ptp(env.rest_vertices[env.chainage < 1.0, 0])
    # The design span plus the blasted rock beyond it on both sides.
    assert span - 0.05 < across < span + 0.8
    assert set(np.unique(env.region_id)) == set(range(len(regions.REGION_NAMES)))


def test_first_use_builds_and_caches_then_loads_the_same_environment(cache):
    path = builtin.cache_path("drift", **LIGHT)
    assert not path.exists()
    first = builtin.environment("drift", **LIGHT)
    assert path.is_file() and path.parent.parent == cache
    second = builtin.environment("drift", **LIGHT)
    assert second.content_hash == first.content_hash
    assert second.meta["recipe"]["name"] == "drift"


def test_another_recipe_gets_its_own_cache_file():
    assert builtin.cache_path("drift", spacing=0.3) != builtin.cache_path("drift", spacing=0.25)


def test_a_damaged_cache_file_is_rebuilt():
    env = builtin.environment("drift", **LIGHT)
    path = builtin.cache_path("drift", **LIGHT)
    path.write_bytes(b"not an environment")
    again = builtin.environment("drift", **LIGHT)
    assert again.content_hash == env.content_hash
    assert path.stat().st_size > 1000


def test_a_cache_file_without_derived_structures_is_brought_up_to_date():
    env = builtin.environment("drift", **LIGHT)
    path = builtin.cache_path("drift", **LIGHT)
    env.save(path, compress=False)  # as older code wrote it: the geometry only
    assert not builtin.environment("drift", **LIGHT).derived_from_file  # rebuilt this time
    again = builtin.environment("drift", **LIGHT)
    assert again.derived_from_file and again.content_hash == env.content_hash
    assert np.array_equal(again.vv_idx, env.vv_idx) and np.array_equal(again.rest_normals, env.rest_normals)


def test_an_unknown_name_lists_the_built_ins():
    with pytest.raises(builtin.UnknownBuiltin, match="drift, curved, cavern"):
        builtin.environment("tunnel-of-love")
    with pytest.raises(KeyError):
        builtin.build("nope")
