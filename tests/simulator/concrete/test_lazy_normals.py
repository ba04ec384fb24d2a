"""The current normals are recomputed when read, not in every spray step, with the same bits."""

from __future__ import annotations

import numpy as np

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.model import SpraySettings
from simulator.environment.geometry import vertex_normals

from .meshes import tunnel


def _pose(i: int) -> tuple[np.ndarray, np.ndarray]:
    return np.array([-1.5, 2.0 + 0.03 * i, 1.5]), np.array([-1.0, 0.0, 0.1])


def test_normals_read_at_the_end_equal_normals_read_after_every_step():
    eager, lazy = tunnel(), tunnel()
    engines = ConcreteEngine(eager, seed=4), ConcreteEngine(lazy, seed=4)
    for i in range(40):
        for engine in engines:
            engine.step(*_pose(i), SpraySettings(), 1 / 20, True, 0.05)
        read = eager.normals  # a renderer reading every frame
        assert read.shape == (eager.n_vertices, 3)
    assert lazy.normal_stale_count[0] > 0, "the engine should only list the normals it moved"
    assert np.array_equal(lazy.normals, eager.normals)
    assert lazy.normal_stale_count[0] == 0 and not lazy.normal_stale_mark.any()
    np.testing.assert_allclose(lazy.normals, vertex_normals(lazy.vertices, lazy.faces), atol=1e-12)
    assert not np.array_equal(lazy.normals, lazy.rest_normals)


def test_a_copy_keeps_its_own_stale_normals():
    env = tunnel()
    engine = ConcreteEngine(env, seed=2)
    for i in range(10):
        engine.step(*_pose(i), SpraySettings(), 1 / 20, True, 0.05)
    twin = env.copy()
    assert twin.normal_stale is not env.normal_stale
    before = env.normals.copy()
    other = ConcreteEngine(twin, seed=3)
    for i in range(10, 30):
        other.step(*_pose(i), SpraySettings(), 1 / 20, True, 0.05)
    assert env.normal_stale_count[0] == 0
    assert np.array_equal(env.normals, before)
    np.testing.assert_allclose(twin.normals, vertex_normals(twin.vertices, twin.faces), atol=1e-12)


def test_setting_the_thickness_gives_fresh_normals_and_an_empty_list():
    env = tunnel()
    engine = ConcreteEngine(env, seed=5)
    for i in range(10):
        engine.step(*_pose(i), SpraySettings(), 1 / 20, True, 0.05)
    env.set_thickness(0.02)
    assert env.normal_stale_count[0] == 0 and not env.normal_stale_mark.any()
    np.testing.assert_allclose(env.normals, vertex_normals(env.vertices, env.faces), atol=1e-12)
