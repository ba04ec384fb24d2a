"""Regions from geometry: the 45° split of walls, crown and invert; areas and chainage extents."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.environment import procedural, profiles, regions


def test_profile_normals_split_into_floor_walls_and_crown():
    angle = np.radians([90.0, 60.0, 30.0, 0.0, -30.0, -60.0, -90.0, 180.0])
    normals = np.column_stack([np.cos(angle), np.sin(angle)])
    labels = regions.classify_profile(normals)
    assert labels.tolist() == [regions.INVERT, regions.INVERT, regions.LEFT_WALL, regions.LEFT_WALL,
                               regions.LEFT_WALL, regions.CROWN, regions.CROWN, regions.RIGHT_WALL]


def test_region_areas_add_up_to_the_surface_area():
    surface = procedural.horseshoe_tunnel(length=5.0, spacing=0.15)
    areas = regions.region_areas(surface.vertices, surface.faces, surface.region_id, surface.region_names)
    total = regions.vertex_areas(surface.vertices, surface.faces).sum()
    assert sum(areas.values()) == pytest.approx(total)
    # A 6 m wide floor over 5 m, less the narrower horseshoe invert and plus roughness.
    assert 24.0 < areas["invert"] < 30.0


def test_region_summary_gives_the_chainage_extent_to_select_from():
    surface = procedural.horseshoe_tunnel(length=8.0, spacing=0.2)
    area = regions.vertex_areas(surface.vertices, surface.faces)
    rows = regions.region_summary(area, surface.region_id, surface.region_names, surface.chainage)
    by_name = {row["region"]: row for row in rows}
    assert by_name["crown"]["chainage_from_m"] == pytest.approx(0.0)
    assert by_name["crown"]["chainage_to_m"] == pytest.approx(8.0)
    assert by_name["face"]["chainage_from_m"] == pytest.approx(8.0)
    assert sum(row["vertices"] for row in rows) == len(surface.vertices)
    assert math.isclose(sum(row["area_m2"] for row in rows), area.sum())


def _runs(ring: np.ndarray) -> list[int]:
    """The regions of a ring's runs, going round from the first change (cyclic)."""
    changes = np.flatnonzero(ring != np.roll(ring, 1))
    return [int(ring[i]) for i in changes]


def _in_order(ring: np.ndarray, clockwise: bool = True) -> bool:
    """Whether a ring has one run per region, invert, left wall, crown, right wall going round
    clockwise (the other way round for a counter-clockwise loop)."""
    sides = (regions.LEFT_WALL, regions.CROWN, regions.RIGHT_WALL)
    order = [regions.INVERT, *(sides if clockwise else sides[::-1])]
    runs = _runs(ring)
    if len(runs) != 4:
        return False
    first = runs.index(regions.INVERT)
    return runs[first:] + runs[:first] == order


def test_design_profiles_keep_the_45_degree_split_exactly():
    for profile in (profiles.horseshoe(), profiles.d_shaped(), profiles.circular(6.0, 5.0), profiles.circular(6.0)):
        girth = np.arange(400) * profile.perimeter / 400
        normals = profile.inward_normal(girth, 0.05)
        labels = regions.classify_profile(normals)
        assert np.array_equal(labels, regions._pointwise(normals)), profile.name
        assert _in_order(labels), profile.name


def test_a_tunnel_on_noisy_unordered_survey_points_has_four_contiguous_regions_per_ring():
    rng = np.random.default_rng(5)
    truth = profiles.horseshoe(6.0, 5.0)
    shots = truth.position(rng.uniform(0, truth.perimeter, 400)) + rng.normal(0, 0.02, (400, 2))
    surveyed = profiles.from_points(shots[rng.permutation(len(shots))])
    settings = dict(length=2.0, spacing=0.025, overbreak=0.0, lookout=0.0, face=False)
    built = procedural.tunnel(surveyed, **settings)
    per_ring = int(round(surveyed.perimeter / 0.025))
    rings = built.region_id.reshape(-1, per_ring)
    # The 45° rule alone cuts this profile into many strips (what the labels must not do).
    normals = surveyed.inward_normal(np.arange(per_ring) * surveyed.perimeter / per_ring, 0.0125)
    assert regions.changes_per_ring(regions._pointwise(normals))[0] > 8
    assert np.all(regions.changes_per_ring(rings) == 4)
    assert all(_in_order(ring) for ring in rings)
    design = procedural.tunnel(truth, **settings)
    a = regions.region_areas(design.vertices, design.faces, design.region_id, design.region_names)
    b = regions.region_areas(built.vertices, built.faces, built.region_id, built.region_names)
    for name in ("invert", "left_wall", "crown", "right_wall"):
        assert b[name] == pytest.approx(a[name], rel=0.08), name


@pytest.mark.parametrize("truth", [profiles.d_shaped(5.0, 4.5), profiles.circular(7.0, 6.0),
                                   profiles.circular(6.0), profiles.horseshoe(16.0, 9.0)],
                         ids=["d_shaped", "cut circle", "full circle", "road tunnel"])
def test_every_surveyed_profile_gets_four_runs_per_ring_close_to_its_design(truth):
    rng = np.random.default_rng(8)
    count = int(truth.perimeter / 0.04)  # a profile scanner's shots, 4 cm apart
    shots = truth.position(rng.uniform(0, truth.perimeter, count)) + rng.normal(0, 0.02, (count, 2))
    surveyed = profiles.from_points(shots[rng.permutation(len(shots))])
    settings = dict(length=2.0, spacing=0.03, overbreak=0.0, lookout=0.0, face=False)
    built = procedural.tunnel(surveyed, **settings)
    rings = built.region_id.reshape(-1, int(round(surveyed.perimeter / 0.03)))
    assert np.all(regions.changes_per_ring(rings) == 4)
    assert all(_in_order(ring) for ring in rings)
    design = procedural.tunnel(truth, **settings)
    a = regions.region_areas(design.vertices, design.faces, design.region_id, design.region_names)
    b = regions.region_areas(built.vertices, built.faces, built.region_id, built.region_names)
    # On a circle the 45° points move by 6 cm per degree of noise in the normal: within a metre.
    tolerance = 1.0 * settings["length"]
    for name in ("invert", "left_wall", "crown", "right_wall"):
        assert b[name] == pytest.approx(a[name], abs=tolerance), name


def _rough_rings(rings: int, per_ring: int, seed: int, stagger: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Normals of a scan-like rough horseshoe, ring after ring (rings * per_ring, 2), as the
    scan reconstruction passes them (every other ring shifted half a step round if
    ``stagger``), and the design labels of the unshifted girths."""
    truth = profiles.horseshoe(6.0, 5.0)
    step = truth.perimeter / per_ring
    girth = np.arange(per_ring) * step + (np.arange(rings) % 2 * 0.5 * step * stagger)[:, None]
    base = truth.position(girth.ravel()).reshape(rings, per_ring, 2)
    normal = truth.inward_normal(girth.ravel(), 0.05).reshape(rings, per_ring, 2)
    chainage = np.repeat(np.arange(rings) * 0.05, per_ring)
    rough = procedural.fractal_noise(chainage, girth.ravel(), 0.6, 0.05, truth.perimeter, seed)
    depth = (0.15 * rough).reshape(rings, per_ring)
    shell = base - depth[..., None] * normal
    w = 1
    tangent = np.roll(shell, -w, axis=1) - np.roll(shell, w, axis=1)
    normals = np.stack([tangent[..., 1], -tangent[..., 0]], axis=-1).reshape(-1, 2)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, regions.classify_profile(normal[0])


@pytest.mark.parametrize("rings, per_ring, stagger", [(30, 500, False), (40, 400, True), (300, 997, False)])
def test_scan_like_rough_rings_given_one_after_another_get_four_runs_each(rings, per_ring, stagger):
    normals, design = _rough_rings(rings, per_ring, seed=7, stagger=stagger)
    assert np.median(regions.changes_per_ring(regions._pointwise(normals).reshape(rings, per_ring))) > 8
    labels = regions.classify_profile(normals).reshape(rings, per_ring)
    assert np.all(regions.changes_per_ring(labels) == 4)
    assert all(_in_order(ring) for ring in labels)
    # Close to the design: the regions of the smooth profile, give or take the roughness.
    assert np.mean(labels == design[None]) > 0.93
    assert np.array_equal(regions.classify_profile(normals, per_ring=per_ring).reshape(rings, per_ring), labels)


def test_a_loop_run_the_other_way_gets_its_regions_in_the_other_order():
    normals, _ = _rough_rings(1, 500, seed=3)
    flipped = normals[::-1]
    labels = regions.classify_profile(flipped)
    assert regions.changes_per_ring(labels)[0] == 4 and _in_order(labels, clockwise=False)
    assert np.array_equal(labels, regions.classify_profile(normals)[::-1])


def test_loops_of_a_length_that_does_not_divide_the_points_are_refused():
    normals, _ = _rough_rings(2, 100, seed=1)
    with pytest.raises(ValueError, match="loops of 70"):
        regions.classify_profile(normals, per_ring=70)
