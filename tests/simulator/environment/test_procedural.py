"""Procedural tunnels: shape, regions, orientation, spacing, roughness, curves and speed."""

from __future__ import annotations

import time

import numpy as np
import pytest

from simulator.environment import procedural, profiles, regions
from tests.simulator.environment.helpers import (
    boundary_loops,
    edge_lengths,
    face_normals,
    is_manifold,
)


def smooth(**settings):
    return procedural.horseshoe_tunnel(overbreak=0.0, lookout=0.0, **settings)


def test_smooth_horseshoe_has_the_requested_size():
    surface = smooth(width=6.0, height=5.0, length=10.0, spacing=0.1)
    lo, hi = surface.vertices.min(axis=0), surface.vertices.max(axis=0)
    assert hi[0] - lo[0] == pytest.approx(6.0, abs=0.01)
    assert hi[2] == pytest.approx(5.0, abs=0.01)
    assert lo[2] == pytest.approx(0.0, abs=1e-9)
    assert (lo[1], hi[1]) == pytest.approx((0.0, 10.0))


def test_every_vertex_has_a_region_and_all_five_regions_are_present():
    surface = procedural.horseshoe_tunnel(length=8.0, spacing=0.15)
    assert surface.region_names == ("invert", "left_wall", "crown", "right_wall", "face")
    assert len(surface.region_id) == len(surface.vertices)
    assert surface.region_id.min() >= 0 and surface.region_id.max() < 5
    assert set(np.unique(surface.region_id)) == {0, 1, 2, 3, 4}


def test_regions_sit_where_a_sprayer_expects_them():
    surface = smooth(length=6.0, spacing=0.1)
    v, rid = surface.vertices, surface.region_id
    shell = rid != regions.FACE
    assert np.all(v[rid == regions.INVERT, 2] < 0.01)
    assert np.all(v[rid == regions.LEFT_WALL, 0] < 0.0)
    assert np.all(v[rid == regions.RIGHT_WALL, 0] > 0.0)
    assert np.all(v[rid == regions.CROWN, 2] > 4.0)
    assert np.all(v[rid == regions.FACE, 1] == pytest.approx(6.0))
    # Left and right are mirror images.
    areas = regions.region_areas(v, surface.faces, rid, surface.region_names)
    assert areas["left_wall"] == pytest.approx(areas["right_wall"], rel=0.02)
    assert shell.sum() > 0


def test_normals_point_into_the_tunnel_air():
    surface = procedural.horseshoe_tunnel(length=6.0, spacing=0.12)
    normals = face_normals(surface.vertices, surface.faces)
    centres = surface.vertices[surface.faces].mean(axis=1)
    on_face = (surface.region_id[surface.faces] == regions.FACE).all(axis=1)
    to_axis = np.column_stack([-centres[:, 0], np.zeros(len(centres)), 2.5 - centres[:, 2]])
    assert np.all(np.einsum("ij,ij->i", normals[~on_face], to_axis[~on_face]) > 0.0)
    assert np.all(normals[on_face, 1] < 0.0)


def test_tunnel_with_face_is_closed_except_the_portal():
    surface = procedural.horseshoe_tunnel(length=6.0, spacing=0.12)
    assert is_manifold(surface.faces)
    loops = boundary_loops(surface.faces)
    assert len(loops) == 1
    assert np.allclose(surface.vertices[loops[0], 1], 0.0)


def test_open_tunnel_has_two_open_ends_and_no_face():
    surface = procedural.horseshoe_tunnel(length=6.0, spacing=0.12, face=False)
    loops = boundary_loops(surface.faces)
    ends = sorted(float(surface.vertices[loop, 1].mean()) for loop in loops)
    assert ends == pytest.approx([0.0, 6.0])
    assert not np.any(surface.region_id == regions.FACE)


@pytest.mark.parametrize("spacing", [0.05, 0.2])
def test_edges_are_evenly_spaced_at_the_target(spacing):
    surface = smooth(length=4.0, spacing=spacing)
    lengths = edge_lengths(surface.vertices, surface.faces)
    assert np.median(lengths) == pytest.approx(spacing, rel=0.05)
    assert np.percentile(lengths, 99) < 1.5 * spacing
    assert lengths.min() > 0.3 * spacing


def test_overbreak_only_digs_into_the_rock_and_reaches_its_amplitude():
    design = smooth(length=8.0, spacing=0.1)
    rough = procedural.horseshoe_tunnel(length=8.0, spacing=0.1, overbreak=0.2, lookout=0.0)
    # The shell vertices come first, ring by ring, in the same order with or without rock.
    shell = slice(0, int(np.sum(design.region_id != regions.FACE)))
    moved = rough.vertices[shell] - design.vertices[shell]
    centre = np.array([0.0, 0.0, 2.5])
    outward = design.vertices[shell] - centre
    outward[:, 1] = 0.0
    assert np.all(np.einsum("ij,ij->i", moved, outward) >= -1e-9)
    depth = np.linalg.norm(moved, axis=1)
    walls = rough.region_id[shell] != regions.INVERT
    assert 0.15 < depth[walls].max() <= 0.2 + 1e-9
    assert 0.05 < depth[walls].mean() < 0.15
    # The floor is mucked out and levelled: much smoother than the walls (away from the foot,
    # where the wall's overbreak fades out).
    floor = ~walls & (np.abs(design.vertices[shell, 0]) < 2.0)
    assert depth[floor].max() < 0.5 * depth[walls].max()


def test_lookouts_step_out_at_every_blast_round():
    surface = procedural.horseshoe_tunnel(length=16.0, spacing=0.1, overbreak=0.0, lookout=0.2,
                                          round_length=4.0)
    wall = (surface.region_id == regions.LEFT_WALL) & (np.abs(surface.vertices[:, 2] - 1.5) < 0.06)
    x = surface.vertices[wall, 0]
    y = surface.vertices[wall, 1]
    order = np.argsort(y)
    depth = x.max() - x[order]  # metres beyond the design wall (the left wall is at -x)
    steps = np.flatnonzero(np.diff(depth) < -0.03)
    rounds = len(np.unique(np.round(y[order][steps] / 1.0)))
    assert np.ptp(x) == pytest.approx(0.2, abs=0.02)
    assert rounds in (3, 4)


def test_same_seed_same_tunnel_other_seed_other_rock():
    a = procedural.horseshoe_tunnel(length=4.0, spacing=0.15, seed=3)
    b = procedural.horseshoe_tunnel(length=4.0, spacing=0.15, seed=3)
    c = procedural.horseshoe_tunnel(length=4.0, spacing=0.15, seed=4)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert not np.allclose(a.vertices, c.vertices)


def test_bolt_plates_stand_proud_of_the_rock_in_a_pattern():
    plain = procedural.horseshoe_tunnel(length=9.0, spacing=0.05, overbreak=0.0, lookout=0.0)
    bolted = procedural.horseshoe_tunnel(length=9.0, spacing=0.05, overbreak=0.0, lookout=0.0,
                                         bolt_spacing=1.5)
    shell = slice(0, int(np.sum(plain.region_id != regions.FACE)))
    proud = np.linalg.norm(bolted.vertices[shell] - plain.vertices[shell], axis=1)
    raised = proud > 0.5 * procedural.BOLT_PLATE_HEIGHT_M
    assert proud.max() == pytest.approx(procedural.BOLT_PLATE_HEIGHT_M)
    assert not np.any(raised & (plain.region_id[shell] == regions.INVERT))
    assert np.all(plain.vertices[shell][raised, 2] >= procedural.BOLT_MIN_HEIGHT_M - 0.1)
    # 6 rows of bolts over 9 m at 1.5 m, a dozen or so around the arch each.
    centres = np.unique(np.round(plain.chainage[shell][raised] / 1.5 - 0.5))
    assert len(centres) == 6


def test_curved_tunnel_follows_the_radius():
    radius = 60.0
    surface = procedural.horseshoe_tunnel(length=30.0, spacing=0.15, radius=radius,
                                          overbreak=0.0, lookout=0.0)
    shell = surface.vertices[surface.region_id != regions.FACE]
    distance = np.hypot(shell[:, 0] - radius, shell[:, 1])
    # Seen from the centre of the curve, the walls are half the 6 m span either side of it.
    assert (distance.min(), distance.max()) == pytest.approx((radius - 3.0, radius + 3.0), abs=0.01)
    face = surface.vertices[surface.region_id == regions.FACE]
    angle = 30.0 / radius
    assert face[:, 1].mean() < radius * np.sin(angle) + 0.5
    assert face[:, 0].mean() == pytest.approx(radius * (1 - np.cos(angle)), abs=0.3)
    assert surface.chainage.max() == pytest.approx(30.0)
    assert len(boundary_loops(surface.faces)) == 1


@pytest.mark.parametrize(
    "profile, width, height",
    [
        (profiles.d_shaped(5.0, 4.5), 5.0, 4.5),
        (profiles.circular(7.0), 7.0, 7.0),
        (profiles.circular(7.0, height=6.0), 7.0, 6.0),
    ],
)
def test_other_profiles_build_closed_tunnels_of_their_size(profile, width, height):
    surface = procedural.tunnel(profile, length=5.0, spacing=0.12, overbreak=0.0, lookout=0.0)
    span = np.ptp(surface.vertices, axis=0)
    assert span[0] == pytest.approx(width, abs=0.02)
    assert span[2] == pytest.approx(height, abs=0.02)
    assert len(boundary_loops(surface.faces)) == 1
    assert is_manifold(surface.faces)


def test_bad_settings_are_refused_with_a_reason():
    with pytest.raises(procedural.ProceduralError, match="spacing"):
        procedural.horseshoe_tunnel(spacing=0.0)
    with pytest.raises(procedural.ProceduralError, match="radius"):
        procedural.horseshoe_tunnel(radius=5.0)
    with pytest.raises(profiles.ProfileError, match="units"):
        procedural.horseshoe_tunnel(width=6000.0, height=5000.0)
    with pytest.raises(procedural.ProceduralError, match="finite"):
        procedural.horseshoe_tunnel(length=float("nan"))


@pytest.mark.slow
def test_a_million_vertex_tunnel_builds_in_seconds():
    start = time.perf_counter()
    surface = procedural.horseshoe_tunnel(length=100.0, spacing=0.045)
    elapsed = time.perf_counter() - start
    assert len(surface.vertices) > 1_000_000
    assert elapsed < 15.0
