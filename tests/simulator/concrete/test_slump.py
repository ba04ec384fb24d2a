"""Fresh concrete on a floor slumps to a heap at the slump angle, volume for volume."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.model import AdhesionModel, SpraySettings
from simulator.environment.geometry import vertex_normals

from .meshes import panel

MODEL = AdhesionModel()
DOWN = np.array([0.0, 0.0, -1.0])


def _still_shot(litres=5.0, height=0.5, seed=0, threads=1, env=None):
    """A nozzle held still ``height`` above a floor panel, spraying ``litres``."""
    env = env if env is not None else panel("floor", spacing=0.02, size=1.2)
    engine = ConcreteEngine(env, seed=seed, threads=threads)
    settings = SpraySettings()
    steps = round(litres / 1e3 / settings.flow_m3s / (1 / 60))
    for _ in range(steps):
        split = engine.step(np.array([0.0, 0.0, height]), DOWN, settings, 1 / 60, True, 0.05)
        assert math.isclose(split.sprayed_m3, split.adhered_m3 + split.rebound_m3 + split.fallout_m3,
                            rel_tol=1e-9)
    return env, engine


def test_a_still_shot_on_a_floor_slumps_to_a_heap_not_a_needle():
    env, engine = _still_shot()
    volume = env.concrete_volume()
    assert volume == pytest.approx(engine.totals.adhered_m3, rel=1e-9)  # the slump keeps the volume
    # a cone of this volume at the slump angle, and the jet's spot on its top: the heap stays
    # near that height, where without the slump the jet piled a 0.45 m needle
    tan = math.tan(math.radians(MODEL.slump_angle_deg))
    cone = (3.0 * volume / (math.pi * tan)) ** (1.0 / 3.0) * tan
    peak = env.thickness.max()
    assert 0.7 * cone < peak < 1.4 * cone < 0.25
    # no slope between neighbours is much steeper than the slump angle
    rest = env.rest_vertices
    for v in np.flatnonzero(env.thickness > 0.005):
        for nb in env.vv_idx[env.vv_ptr[v]:env.vv_ptr[v + 1]]:
            run = math.hypot(*(rest[nb, :2] - rest[v, :2]))
            assert env.thickness[v] - env.thickness[nb] <= tan * run + 2e-3


def test_a_heap_sprayed_from_close_never_grows_through_the_nozzle():
    env, engine = _still_shot(litres=20.0, height=0.5)
    assert env.thickness.max() < 0.35  # the nozzle is 0.5 m above the floor
    assert engine.totals.fallout_m3 == 0.0  # a floor does not sag


def test_the_slump_keeps_the_bookkeeping_of_what_it_moved():
    env, _ = _still_shot(litres=3.0)
    covered = env.thickness > 0
    # the slump spread concrete beyond the jet's spot (about 0.1 m across at 0.5 m)
    assert np.ptp(env.rest_vertices[covered, 0]) > 0.2
    np.testing.assert_allclose(env.vertices, env.rest_vertices + env.thickness[:, None] * env.rest_normals)
    np.testing.assert_allclose(env.normals, vertex_normals(env.vertices, env.faces), atol=1e-12)
    bounds = [a.copy() for a in (env.seg_lo, env.seg_hi, env.cluster_lo, env.cluster_hi, env.block_lo, env.block_hi)]
    env.refresh_bounds()
    for mine, full in zip(bounds, (env.seg_lo, env.seg_hi, env.cluster_lo, env.cluster_hi, env.block_lo,
                                   env.block_hi), strict=True):
        np.testing.assert_array_equal(mine, full)
    # every vertex that holds concrete is in the log of moved vertices (the robot's contact check)
    logged = np.zeros(env.n_vertices, dtype=bool)
    logged[env.touched_log[:min(int(env.touched_total[0]), len(env.touched_log))]] = True
    assert logged[covered].all()


def test_the_slump_is_deterministic_and_the_same_on_threads():
    env_a, engine_a = _still_shot(litres=2.0, seed=3)
    env_b, engine_b = _still_shot(litres=2.0, seed=3, threads=2)
    assert np.array_equal(env_a.thickness, env_b.thickness)
    assert np.array_equal(engine_a.fresh, engine_b.fresh)
    assert engine_a.totals.adhered_m3 == engine_b.totals.adhered_m3


def test_walls_and_set_concrete_do_not_slump():
    wall = panel("wall", spacing=0.02, size=1.2)
    engine = ConcreteEngine(wall, seed=0)
    for _ in range(60):
        engine.step(np.array([0.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), SpraySettings(), 1 / 60, True, 0.05)
    assert np.ptp(wall.rest_vertices[wall.thickness > 0, 1]) < 0.2  # the spot, no spreading
    # a set layer on a floor stays where it is: only fresh concrete flows
    floor = panel("floor", spacing=0.02, size=1.2)
    peak = np.zeros(floor.n_vertices)
    peak[np.argmin(np.linalg.norm(floor.rest_vertices, axis=1))] = 0.05
    floor.set_thickness(peak)
    _still_shot(litres=0.2, height=0.5, env=floor)
    assert floor.thickness.max() >= 0.05
