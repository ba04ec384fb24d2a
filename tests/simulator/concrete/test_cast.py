"""The cone ray caster agrees with exact references: brute force and Embree."""

from __future__ import annotations

import math

import numpy as np

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.jet import sample_jet
from simulator.concrete.model import SpraySettings

from .meshes import brute_force_cast, directions, panel, tunnel


def _random_poses(env, rng, count):
    """Nozzle positions inside the tunnel aimed at random points of its surface."""
    poses = []
    while len(poses) < count:
        nozzle = np.array([rng.uniform(-2.0, 2.0), rng.uniform(1.0, 5.0), rng.uniform(0.5, 4.0)])
        target = env.rest_vertices[rng.integers(env.n_vertices)]
        poses.append((nozzle, target - nozzle))
    return poses


def test_cone_cast_matches_brute_force_on_a_rough_tunnel():
    env = tunnel()
    engine = ConcreteEngine(env)
    # concrete on the surface first, so the cast runs against a deformed mesh
    settings = SpraySettings()
    engine.step(np.array([-1.5, 3.0, 2.0]), np.array([-1.0, 0.0, 0.0]), settings, 0.5, True, 0.1)
    rng = np.random.default_rng(5)
    agree = total = 0
    for nozzle, aim in _random_poses(env, rng, 12):
        half = math.radians(rng.uniform(2.0, 12.0))
        uv, _ = sample_jet(300, rng, 0.5)
        uv *= math.tan(half)
        tri, t, _, _, side = engine.cast(nozzle, aim / np.linalg.norm(aim), math.tan(half), uv)
        ref_tri, ref_t = brute_force_cast(env.vertices, env.faces, nozzle, directions(aim, uv))
        same = (tri == ref_tri) | np.isclose(t, ref_t, rtol=0.0, atol=1e-9)
        agree += int(same.sum())
        total += len(same)
        assert ((side == 0) == (ref_tri < 0)).all()
    assert agree / total >= 0.9999


def test_cone_cast_matches_embree_while_spraying():
    from embreex import mesh_construction, rtcore_scene

    env = tunnel()
    engine = ConcreteEngine(env, rays=512, seed=3)
    settings = SpraySettings(pump_m3h=30.0)
    agree = total = 0
    for step in range(40):
        nozzle = np.array([-1.4, 2.0 + 0.05 * step, 1.5 + 0.02 * step])
        engine.step(nozzle, np.array([-1.0, 0.1, 0.05]), settings, 1 / 30, True, 0.05)
        if step % 10:
            continue
        origin, axis, tan_half, ray_uv, _ = engine.last_jet
        tri, t, _, _, _ = engine.cast(origin, axis, tan_half, ray_uv)
        scene = rtcore_scene.EmbreeScene()
        mesh_construction.TriangleMesh(scene, env.vertices.astype(np.float32), env.faces)
        dirs = directions(axis, ray_uv).astype(np.float32)
        result = scene.run(np.repeat(origin[None].astype(np.float32), len(dirs), axis=0), dirs, output=1)
        prim, tfar = result["primID"], result["tfar"]
        same = (prim == tri) | ((prim >= 0) & (np.abs(tfar - t) < 1e-4)) | ((prim < 0) & (tri < 0))
        agree += int(same.sum())
        total += len(same)
    assert agree / total >= 0.9999


def test_rays_that_leave_the_panel_miss_and_a_nozzle_behind_it_hits_the_back():
    env = panel()
    engine = ConcreteEngine(env)
    uv, _ = sample_jet(200, np.random.default_rng(0), 0.5)
    uv *= math.tan(math.radians(8))
    _, _, _, _, side = engine.cast(np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), math.tan(math.radians(8)), uv)
    assert (side == 0).all()
    _, t, _, _, side = engine.cast(np.array([-0.5, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), math.tan(math.radians(8)), uv)
    assert (side == 2).all()
    assert np.allclose(t, 0.5 / np.cos(np.arctan(np.linalg.norm(uv, axis=1))))
