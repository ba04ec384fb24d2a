"""The concrete engine: exact bookkeeping, determinism, incremental updates, awkward poses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numba import njit

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.kernels import incidence_angle_deg
from simulator.concrete.model import AdhesionModel, SpraySettings
from simulator.environment.geometry import vertex_normals
from simulator.environment.mesh import Environment
from simulator.environment.panel import flat_panel

from .meshes import panel, tunnel

WALL_NOZZLE = np.array([1.5, 0.0, 0.0])
TOWARDS_WALL = np.array([-1.0, 0.0, 0.0])


def _relative(a: float, b: float) -> float:
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    mesh=st.sampled_from(["wall", "overhead", "tunnel"]),
    nozzle=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    aim=st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: math.hypot(*v) > 0.1),
    mix=st.sampled_from(["wet", "dry"]),
    pump=st.floats(0.0, 40.0),
    accelerator=st.floats(0.0, 10.0),
    air=st.floats(2.0, 10.0),
    half_angle=st.floats(1.0, 20.0),
    target=st.floats(0.0, 0.2),
    steps=st.integers(1, 12),
    seed=st.integers(0, 2**31),
)
def test_sprayed_equals_adhered_plus_rebound_plus_fallout_on_every_step(
        mesh, nozzle, aim, mix, pump, accelerator, air, half_angle, target, steps, seed):
    env = tunnel() if mesh == "tunnel" else panel(mesh, spacing=0.05)
    centre = np.array([0.0, 3.0, 2.5]) if mesh == "tunnel" else np.array([0.0, 0.0, 0.0])
    start = centre + 1.5 * np.array(nozzle)
    spray = SpraySettings(mix=mix, pump_m3h=pump, accelerator_pct=accelerator, air_pressure_bar=air,
                          half_angle_deg=half_angle)
    # a thin, accelerator-free sag limit so fall-out really happens on some examples
    model = AdhesionModel(sag_limit_wall_m=0.01, sag_limit_overhead_m=0.004)
    engine = ConcreteEngine(env, model, rays=256, seed=seed)
    assessed = env.rest_vertices[:, 1] > 0.0
    for _ in range(steps):
        split = engine.step(start, np.array(aim), spray, 0.25, True, target, assessed)
        balance = split.adhered_m3 + split.rebound_m3 + split.fallout_m3
        assert split.sprayed_m3 == pytest.approx(pump / 3600 * 0.25, rel=1e-12)
        assert _relative(split.sprayed_m3, balance) <= 1e-9 or split.sprayed_m3 == balance == 0.0
        assert split.missed_m3 + split.blocked_m3 <= split.rebound_m3 * (1 + 1e-12)
    totals = engine.totals
    assert _relative(totals.sprayed_m3, totals.adhered_m3 + totals.rebound_m3 + totals.fallout_m3) <= 1e-9 \
        or totals.sprayed_m3 == 0.0
    # what the balance says stuck is what lies on the surface
    assert env.concrete_volume() == pytest.approx(totals.adhered_m3, rel=1e-9, abs=1e-15)
    # overspray is part of the adhered concrete: outside the assessed region or above target
    outside = env.concrete_volume(~assessed)
    above = float((np.maximum(env.thickness - target, 0.0) * env.vertex_area)[assessed].sum())
    assert totals.overspray_m3 == pytest.approx(outside + above, rel=1e-9, abs=1e-15)
    assert -1e-15 <= totals.overspray_m3 <= totals.adhered_m3 + 1e-15


def _spray(env, seed, steps=30, settings=None):
    engine = ConcreteEngine(env, seed=seed)
    splits = []
    for i in range(steps):
        nozzle = WALL_NOZZLE + np.array([0.0, 0.02 * i, 0.01 * i])
        splits.append(engine.step(nozzle, TOWARDS_WALL, settings or SpraySettings(), 1 / 60, True, 0.03))
    return engine, splits


def test_same_seed_same_inputs_give_bit_identical_results():
    a, b = panel(), panel()
    engine_a, splits_a = _spray(a, seed=7)
    engine_b, splits_b = _spray(b, seed=7)
    assert np.array_equal(a.thickness, b.thickness)
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.normals, b.normals)
    assert [s.adhered_m3 for s in splits_a] == [s.adhered_m3 for s in splits_b]
    assert engine_a.totals == engine_b.totals
    c = panel()
    _spray(c, seed=8)
    assert not np.array_equal(a.thickness, c.thickness)


def test_incremental_normals_and_bounds_match_a_full_recompute():
    env = tunnel()
    engine = ConcreteEngine(env, seed=1)
    before = env.seg_version.copy()
    for i in range(60):
        engine.step(np.array([-1.5, 2.0 + 0.03 * i, 1.5]), np.array([-1.0, 0.0, 0.1]), SpraySettings(),
                    1 / 20, True, 0.05)
    assert env.thickness.max() > 0.01
    np.testing.assert_allclose(env.vertices, env.rest_vertices + env.thickness[:, None] * env.rest_normals)
    np.testing.assert_allclose(env.normals, vertex_normals(env.vertices, env.faces), atol=1e-12)
    seg_lo, seg_hi, cl_lo, cl_hi = env.seg_lo.copy(), env.seg_hi.copy(), env.cluster_lo.copy(), env.cluster_hi.copy()
    block_lo, block_hi = env.block_lo.copy(), env.block_hi.copy()
    env.refresh_bounds()
    for mine, full in ((seg_lo, env.seg_lo), (seg_hi, env.seg_hi), (cl_lo, env.cluster_lo),
                       (cl_hi, env.cluster_hi), (block_lo, env.block_lo), (block_hi, env.block_hi)):
        np.testing.assert_array_equal(mine, full)
    # exactly the segments whose vertices moved or were renormalised changed version
    moved = np.zeros(env.n_segments, dtype=bool)
    renormalised = np.abs(env.normals - env.rest_normals).max(axis=1) > 0
    moved[np.unique(env.vertex_segment[(env.thickness > 0) | renormalised])] = True
    assert np.array_equal(env.seg_version != before, moved)
    assert 0 < moved.sum() < env.n_segments


def test_concrete_moves_vertices_outward_along_the_rest_normal():
    env = panel()
    _spray(env, seed=0)
    touched = env.thickness > 0
    assert touched.any()
    assert (env.vertices[touched, 0] > 0).all()  # the wall faces +x: concrete grows towards +x


def test_no_pump_or_no_trigger_sprays_nothing_and_changes_nothing():
    env = panel()
    engine = ConcreteEngine(env)
    idle = engine.step(WALL_NOZZLE, TOWARDS_WALL, SpraySettings(pump_m3h=0.0), 1 / 60, True, 0.05)
    off = engine.step(WALL_NOZZLE, TOWARDS_WALL, SpraySettings(), 1 / 60, False, 0.05)
    for split in (idle, off):
        assert split.sprayed_m3 == split.adhered_m3 == split.rebound_m3 == 0.0
        assert split.hit_point is None and split.fallout_events == ()
        # one split serves every such step: nobody can change it for the others
        with pytest.raises(AttributeError):
            split.sprayed_m3 = 1.0
    assert not env.thickness.any()
    assert engine.totals.steps == 2 and engine.totals.spray_steps == 0


def test_a_jet_that_hits_nothing_is_all_rebound_and_counted():
    env = panel()
    engine = ConcreteEngine(env)
    split = engine.step(WALL_NOZZLE, -TOWARDS_WALL, SpraySettings(), 1 / 60, True, 0.05)
    assert split.hit_rays == 0 and split.missed_rays == engine.rays
    assert split.rebound_m3 == pytest.approx(split.sprayed_m3) and split.missed_m3 == pytest.approx(split.sprayed_m3)
    assert split.hit_point is None and math.isnan(split.mean_distance_m)
    assert not env.thickness.any()


def test_concrete_falls_short_beyond_the_jets_reach_but_the_axis_still_measures():
    env = panel()
    engine = ConcreteEngine(env)
    far = np.array([7.0, 0.0, 0.0])
    split = engine.step(far, TOWARDS_WALL, SpraySettings(), 1 / 60, True, 0.05)
    assert engine.model.reach_m < 7.0
    assert split.hit_rays == 0 and split.missed_m3 == pytest.approx(split.sprayed_m3)
    assert split.axis_distance_m == pytest.approx(7.0) and split.axis_angle_deg == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(split.hit_point, [0.0, 0.0, 0.0], atol=1e-9)
    assert engine.totals.mean_distance_m == pytest.approx(7.0)
    assert engine.potential_adhesion(far, TOWARDS_WALL, SpraySettings())[:2] == (0.0, pytest.approx(7.0))
    assert not env.thickness.any()


def test_a_nozzle_inside_the_rock_deposits_nothing_and_says_so():
    env = panel()
    engine = ConcreteEngine(env)
    split = engine.step(-WALL_NOZZLE, -TOWARDS_WALL, SpraySettings(), 1 / 60, True, 0.05)
    assert split.nozzle_in_rock
    assert split.blocked_rays == engine.rays
    assert split.adhered_m3 == 0.0 and split.rebound_m3 == pytest.approx(split.sprayed_m3)
    assert not env.thickness.any()
    assert engine.totals.blocked_steps == 1


def test_bad_arguments_raise_and_change_nothing():
    env = panel()
    engine = ConcreteEngine(env)
    for nozzle, jet, dt in (([np.nan, 0, 0], TOWARDS_WALL, 0.1), (WALL_NOZZLE, [0, 0, 0], 0.1),
                            (WALL_NOZZLE, TOWARDS_WALL, -1.0), ([1.0, 2.0], TOWARDS_WALL, 0.1)):
        with pytest.raises(ValueError):
            engine.step(np.asarray(nozzle, dtype=float), np.asarray(jet, dtype=float), SpraySettings(),
                        dt, True, 0.05)
    with pytest.raises(ValueError):
        engine.step(WALL_NOZZLE, TOWARDS_WALL, SpraySettings(), 0.1, True, 0.05, np.ones(3, dtype=bool))
    assert not env.thickness.any() and engine.totals.steps == 0


def test_too_thick_overhead_layers_fall_out_as_events():
    env = panel("overhead", spacing=0.03)
    engine = ConcreteEngine(env, seed=2)
    heavy = SpraySettings(accelerator_pct=0.0)
    splits = [engine.step(np.array([0.0, 0.0, -1.5]), np.array([0.0, 0.0, 1.0]), heavy, 1 / 30, True, 0.05)
              for _ in range(120)]
    events = [e for s in splits for e in s.fallout_events]
    totals = engine.totals
    assert events and totals.fallout_events == len(events)
    assert sum(e.volume_m3 for e in events) == pytest.approx(totals.fallout_m3, rel=1e-9)
    assert all(abs(e.position[2]) < 1e-9 and e.area_m2 > 0 and e.vertices > 0 for e in events)
    limit = AdhesionModel().sag_limit(-1.0, heavy)
    assert env.thickness.max() <= limit + 1e-12


def test_more_accelerator_holds_a_thicker_layer_overhead():
    def fallout(accelerator):
        env = panel("overhead", spacing=0.03)
        engine = ConcreteEngine(env, seed=2)
        spray = SpraySettings(accelerator_pct=accelerator)
        for _ in range(90):
            engine.step(np.array([0.0, 0.0, -1.5]), np.array([0.0, 0.0, 1.0]), spray, 1 / 30, True, 0.05)
        return engine.totals.fallout_m3

    assert fallout(0.0) > fallout(5.0)


def test_overspray_counts_concrete_outside_the_region_and_above_target():
    env = panel()
    engine = ConcreteEngine(env)
    nowhere = np.zeros(env.n_vertices, dtype=bool)
    split = engine.step(WALL_NOZZLE, TOWARDS_WALL, SpraySettings(), 0.2, True, 0.05, nowhere)
    assert split.overspray_m3 == pytest.approx(split.adhered_m3, rel=1e-12)
    env.reset_concrete()
    engine.reset()
    first = engine.step(WALL_NOZZLE, TOWARDS_WALL, SpraySettings(), 0.05, True, 1.0)
    assert first.overspray_m3 == pytest.approx(0.0, abs=1e-15)
    thin = engine.step(WALL_NOZZLE, TOWARDS_WALL, SpraySettings(), 0.2, True, 0.001)
    assert 0 < thin.overspray_m3 <= thin.adhered_m3


def test_potential_adhesion_reads_the_jet_centre_without_spraying():
    env = panel()
    engine = ConcreteEngine(env)
    model, spray = AdhesionModel(), SpraySettings()
    adhesion, distance, angle = engine.potential_adhesion(WALL_NOZZLE, TOWARDS_WALL, spray)
    assert distance == pytest.approx(1.5) and angle == pytest.approx(0.0, abs=1e-6)
    assert adhesion == pytest.approx(model.adhesion(1.5, 1.0, 0.0, 0.0, spray))
    tilted = 1.5 * np.array([math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0])
    oblique = engine.potential_adhesion(tilted, -tilted, spray)
    assert oblique[2] == pytest.approx(30.0, abs=1e-6) and oblique[0] < adhesion
    assert not env.thickness.any()
    adhesion, distance, angle = engine.potential_adhesion(WALL_NOZZLE, -TOWARDS_WALL, spray)
    assert adhesion == 0.0 and math.isnan(distance) and math.isnan(angle)


def test_split_reports_the_hit_point_distance_and_angle():
    env = panel()
    engine = ConcreteEngine(env)
    split = engine.step(WALL_NOZZLE, TOWARDS_WALL, SpraySettings(), 1 / 60, True, 0.05)
    assert split.hit_rays == engine.rays
    np.testing.assert_allclose(split.hit_point, [0.0, 0.0, 0.0], atol=1e-9)
    assert split.mean_distance_m == pytest.approx(1.5, rel=0.01)
    assert 0.0 < split.mean_angle_deg < SpraySettings().half_angle_deg


@njit(cache=False)
def _angles(cosines):
    """The kernel's angle of each of ``cosines``, degrees."""
    out = np.empty_like(cosines)
    for i in range(cosines.shape[0]):
        out[i] = incidence_angle_deg(cosines[i])
    return out


def test_the_angle_of_incidence_agrees_with_the_library_acos():
    cosines = np.concatenate([np.linspace(-1.0, 1.0, 200_001), [-1.5, -1.0, -0.0, 0.0, 1.0, 1.5]])
    ours = _angles(cosines)
    reference = np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))
    assert np.abs(ours - reference).max() < 1.3e-6
    assert ours[-1] == 0.0 and ours[-6] == pytest.approx(180.0, abs=1e-12)


def test_a_step_s_mean_angle_is_the_share_weighted_angle_of_its_rays():
    env = panel()
    engine = ConcreteEngine(env)
    direction = np.array([-1.0, 0.31, 0.12])
    split = engine.step(WALL_NOZZLE, direction, SpraySettings(), 1 / 60, True, 0.05)
    assert split.hit_rays == engine.rays
    # the panel is the plane x = 0 facing +x: each ray's angle is that of its direction with -x
    rays = engine._ray_dir[:engine.rays]
    angles = np.degrees(np.arccos(np.clip(-rays[:, 0], -1.0, 1.0)))
    expected = float((angles * engine._shares).sum() / engine._shares.sum())
    assert split.mean_angle_deg == pytest.approx(expected, abs=1e-5)
    assert expected == pytest.approx(math.degrees(math.acos(1.0 / np.linalg.norm(direction))), abs=1.0)


def test_an_oblique_jet_s_hit_point_lies_on_its_axis_at_its_distance():
    env = panel()
    engine = ConcreteEngine(env)
    nozzle = np.array([1.3, 0.07, -0.11])
    direction = np.array([-1.0, 0.23, -0.17])
    split = engine.step(nozzle, direction, SpraySettings(), 1 / 60, True, 0.05)
    unit = direction / math.sqrt(direction[0] ** 2 + direction[1] ** 2 + direction[2] ** 2)
    # the point the axis reaches, to the bit, and on the wall (the plane x = 0)
    np.testing.assert_array_equal(split.hit_point, nozzle + split.axis_distance_m * unit)
    assert split.hit_point[0] == pytest.approx(0.0, abs=1e-9)
    assert split.axis_distance_m == pytest.approx(1.3 / -unit[0], rel=1e-9)


def test_a_jet_hitting_more_triangles_than_the_deposit_workspace_holds_deposits_the_same(monkeypatch):
    import simulator.concrete.engine as engine_module

    def spray(pool_triangles):
        monkeypatch.setattr(engine_module, "POOL_TRIANGLES", pool_triangles)
        env = panel()
        engine = ConcreteEngine(env, seed=4)
        splits = [engine.step(WALL_NOZZLE + np.array([0.0, 0.01 * i, 0.0]), TOWARDS_WALL, SpraySettings(),
                              1 / 60, True, 0.03) for i in range(5)]
        return env, engine, splits

    full = engine_module.POOL_TRIANGLES
    small_env, small, small_splits = spray(3)
    env, engine, splits = spray(full)
    assert small._pool_ptr.shape[0] == 4 and engine._pool_ptr.shape[0] > 4
    for a, b in zip(small_splits, splits, strict=True):
        assert a.adhered_m3 == pytest.approx(b.adhered_m3, rel=1e-12)
        assert _relative(a.sprayed_m3, a.adhered_m3 + a.rebound_m3 + a.fallout_m3) <= 1e-9
    np.testing.assert_allclose(small_env.thickness, env.thickness, rtol=1e-12, atol=1e-18)
    assert env.concrete_volume() == pytest.approx(engine.totals.adhered_m3, rel=1e-9)



def test_loose_vertices_are_the_ones_no_triangle_of_their_own_segment_uses():
    from simulator.concrete.kernels import loose_vertices

    # vertex 3 belongs to segment 0, but its only triangle is drawn by segment 1
    faces = np.array([[0, 1, 2], [3, 4, 5], [4, 5, 6]], dtype=np.int32)
    vertex_segment = np.array([0, 0, 0, 0, 1, 1, 1], dtype=np.int32)
    face_segment = np.array([0, 1, 1], dtype=np.int32)
    ptr, loose = loose_vertices(faces, vertex_segment, face_segment, np.array([0, 4, 7]))
    assert loose.tolist() == [3] and ptr.tolist() == [0, 1, 1]

    env = tunnel()  # and on a real mesh, as the definition gives them
    ptr, loose = loose_vertices(env.faces, env.vertex_segment, env.face_segment, env.seg_vertex_ptr)
    own = env.vertex_segment[env.faces] == env.face_segment[:, None]
    used = np.zeros(env.n_vertices, dtype=bool)
    used[env.faces[own]] = True
    assert np.array_equal(loose, np.flatnonzero(~used)) and ptr[-1] == len(loose)


def _raster_layer(env: Environment, half: float, target: float = 0.05) -> None:
    """Passes 0.15 m apart across the wall panel at a steady 0.6 m/s, the nozzle 1.5 m off."""
    engine = ConcreteEngine(env, rays=512, seed=0)
    settings = SpraySettings()
    assessed = np.ones(env.n_vertices, dtype=bool)
    for i, z in enumerate(np.arange(-half, half + 1e-9, 0.15)):
        ys = np.arange(-half - 0.3, half + 0.3, 0.01)
        for y in ys if i % 2 == 0 else ys[::-1]:
            engine.step(np.array([1.5, y, z]), TOWARDS_WALL, settings, 1 / 60, True, target, assessed)


def test_an_even_layer_is_as_thick_on_small_vertices_as_on_large_ones():
    # a scanned mesh has vertices of uneven area; the splash is a thickness profile, so the
    # layer under a steady raster must not follow the mesh (a small vertex piling up more)
    surface = flat_panel(1.8, 1.8, 0.03, "wall")
    rng = np.random.default_rng(1)
    surface.vertices[:, 1:] += rng.uniform(-0.3, 0.3, (len(surface.vertices), 2)) * 0.03
    env = Environment.from_surface(surface, segment_size=0.5)
    _raster_layer(env, half=0.6)
    inner = (np.abs(env.rest_vertices[:, 1]) < 0.4) & (np.abs(env.rest_vertices[:, 2]) < 0.4)
    thickness, area = env.thickness[inner], env.vertex_area[inner]
    assert area.std() / area.mean() > 0.15  # the mesh is uneven enough to show it
    assert abs(np.corrcoef(thickness, 1 / area)[0, 1]) < 0.5
    assert thickness.std() / thickness.mean() < 0.08
