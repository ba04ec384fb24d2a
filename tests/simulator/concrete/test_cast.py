"""The cone ray caster agrees with exact references: brute force and Embree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.jet import orthonormal_basis, sample_jet
from simulator.concrete.kernels import _segments_near, exact_hit, triangle_terms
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


def test_a_cast_within_reach_gives_the_unlimited_casts_hits_up_to_the_reach():
    """Within a reach the caster visits only the segments near the cone (by their grid cells);
    it must still find every hit the cast without a limit finds up to that reach."""
    env = tunnel()
    engine = ConcreteEngine(env, rays=512, seed=3)
    settings = SpraySettings(pump_m3h=30.0)
    # concrete first, so segments' bounds have grown past their cells (and the refit tracks it)
    for step in range(30):
        nozzle = np.array([-1.2, 1.6 + 0.03 * step, 1.5 + 0.02 * step])
        engine.step(nozzle, np.array([-1.0, 0.1, 0.05]), settings, 1 / 30, True, 0.3)
    assert env.thickness.max() > 0.02
    # every segment's bounds lie within its grid cell grown by the reach the refit kept
    # (to rounding: the cast widens its box by a micrometre)
    cell_lo = env.seg_grid_frame[:3] + env.seg_cell * env.seg_grid_frame[3]
    reach = env.seg_grid_frame[4] + 1e-9
    assert (env.seg_lo >= cell_lo - reach).all()
    assert (env.seg_hi <= cell_lo + env.seg_grid_frame[3] + reach).all()
    rng = np.random.default_rng(11)
    culled = 0
    for nozzle, aim in _random_poses(env, rng, 40):
        axis = aim / np.linalg.norm(aim)
        tan_half = math.tan(math.radians(rng.uniform(2.0, 25.0)))
        uv, _ = sample_jet(300, rng, 0.5)
        uv *= tan_half
        reach = float(rng.choice([0.4, 1.0, 2.0, 4.0]))
        near = engine.cast(nozzle, axis, tan_half, uv, max_range=reach)
        visited, _ = _segments_near(nozzle, axis, tan_half * (1.0 + 1e-7) + 1e-12, reach, env.seg_grid,
                                    env.seg_grid_frame, env.n_segments)
        culled += visited < env.n_segments
        tri, t, bu, bv, side = engine.cast(nozzle, axis, tan_half, uv)
        within = t <= reach
        assert np.array_equal(near[0], np.where(within, tri, -1))
        assert np.array_equal(near[1][within], t[within]) and np.isinf(near[1][~within]).all()
        assert np.array_equal(near[2][within], bu[within]) and np.array_equal(near[3][within], bv[within])
        assert np.array_equal(near[4], np.where(within, side, 0))
    assert culled >= 20  # the segments near the cone, not all of them, were tested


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


def _gnomonic(points: np.ndarray, nozzle: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(N, 2) gnomonic coordinates of ``points`` (N, 3) seen from ``nozzle`` along unit ``axis``."""
    e1, e2, axis = orthonormal_basis(axis)
    w = points - nozzle
    depth = w @ axis
    return np.column_stack([(w @ e1) / depth, (w @ e2) / depth])


@njit(cache=True)
def _every_triangle(origin, axis, e1, e2, ray_uv, vertices, faces):
    """The caster's exact test (``exact_hit``) on every ray and every triangle, with no
    culling, grid or refusal: the nearest hit (the lower triangle on a tie)."""
    n = ray_uv.shape[0]
    tri = np.full(n, -1, dtype=np.int32)
    dist = np.full(n, np.inf)
    for r in range(n):
        dx = axis[0] + ray_uv[r, 0] * e1[0] + ray_uv[r, 1] * e2[0]
        dy = axis[1] + ray_uv[r, 0] * e1[1] + ray_uv[r, 1] * e2[1]
        dz = axis[2] + ray_uv[r, 0] * e1[2] + ray_uv[r, 1] * e2[2]
        norm = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
        for f in range(faces.shape[0]):
            f1x, f1y, f1z, f2x, f2y, f2z, sx, sy, sz, qx, qy, qz, tn = triangle_terms(vertices, faces, f, origin)
            hit, t, _, _, _ = exact_hit(dx * norm, dy * norm, dz * norm, f1x, f1y, f1z, f2x, f2y, f2z,
                                        sx, sy, sz, qx, qy, qz, tn)
            if hit and 1e-9 < t and (t < dist[r] or (t == dist[r] and f < tri[r])):
                tri[r], dist[r] = f, t
    return tri, dist


@pytest.mark.parametrize("tilt_deg", [0.0, 60.0, 89.0, 89.95])
def test_rays_through_the_corners_and_edges_of_triangles_get_the_exact_test(tilt_deg):
    # The caster refuses rays lying outside a triangle's edges in the gnomonic plane before the
    # exact test. Rays aimed exactly at the panel's vertices and at its edges' midpoints, where
    # two or more triangles meet, must come out as the exact test alone gives them on every
    # triangle, to the bit: seen square on, obliquely and at a grazing angle (triangles seen
    # nearly edge-on). (Float64 Möller–Trumbore itself lets a ray through a shared corner
    # slip between its triangles now and then; that stays as it is.)
    env = panel(spacing=0.05, size=1.0)
    engine = ConcreteEngine(env)
    tilt = math.radians(tilt_deg)
    aim = np.array([-math.cos(tilt), math.sin(tilt), 0.0])
    nozzle = np.array([0.0, 0.0, 0.02]) - 0.6 * aim
    near = np.linalg.norm(env.vertices - (nozzle + 0.6 * aim), axis=1) < 0.2
    faces = env.faces[near[env.faces].all(axis=1)]
    edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1), axis=0)
    points = np.concatenate([env.vertices[np.unique(faces)], env.vertices[edges].mean(axis=1)])
    uv = _gnomonic(points, nozzle, aim)
    tan_half = 1.0001 * float(np.linalg.norm(uv, axis=1).max())
    tri, t, _, _, side = engine.cast(nozzle, aim, tan_half, uv)
    e1, e2, axis = orthonormal_basis(aim)
    ref_tri, ref_t = _every_triangle(nozzle, axis, e1, e2, uv, env.vertices, env.faces)
    assert len(points) > 100
    assert np.array_equal(tri, ref_tri)
    assert np.array_equal(t, ref_t)
    hits = side == 1
    assert hits.mean() > 0.8
    assert np.allclose(t[hits], np.linalg.norm(points - nozzle, axis=1)[hits], rtol=1e-9, atol=0.0)
