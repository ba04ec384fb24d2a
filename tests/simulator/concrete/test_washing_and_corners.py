"""Washing coverage follows the water jet over the rock; corner strips lie where the walls meet
the face and the invert, and their coverage counts only concrete at target."""

from __future__ import annotations

import numpy as np
import pytest

from simulator import metrics
from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.stats import RegionGauge
from simulator.concrete.washing import WASH_REACH_M, WashingTracker
from simulator.environment.corners import CORNER_BAND_M, CORNER_PAIRS, corner_mask
from simulator.environment.mesh import Environment
from simulator.environment.panel import flat_panel
from simulator.environment.procedural import horseshoe_tunnel


@pytest.fixture(scope="module")
def panel() -> Environment:
    return Environment.from_surface(flat_panel(width=3.0, height=2.0, spacing=0.05))


def tracker(env: Environment) -> WashingTracker:
    return WashingTracker(env, ConcreteEngine(env, rays=16).cast)


def whole_surface(env: Environment, name: str, target_m: float = 0.05, **kwargs) -> float:
    """Field metric ``name`` over the whole surface, as a session's RegionGauge reads it."""
    gauge = RegionGauge(env, np.ones(env.n_vertices, dtype=bool))
    return gauge.figures(target_m, [name], **kwargs)[name]


def washed_ratio(env: Environment, washing: WashingTracker) -> float:
    return whole_surface(env, metrics.WASHED_RATIO.name, washed=washing.washed)


def test_the_jet_washes_the_patch_it_points_at_and_nothing_else(panel):
    washing = tracker(panel)
    nozzle, towards_wall = np.array([1.5, -1.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    assert washing.step(nozzle, towards_wall, water=False) == 0
    assert washing.step(nozzle, towards_wall, water=True) > 0
    washed = panel.rest_vertices[washing.washed]
    radius = np.hypot(washed[:, 1] + 1.0, washed[:, 2])
    assert radius.max() < 1.5 * np.tan(np.radians(10.0)) + 0.1
    assert 0.0 < washed_ratio(panel, washing) < 0.1


def test_a_sweep_washes_the_whole_panel(panel):
    washing = tracker(panel)
    for y in np.arange(-1.5, 1.51, 0.1):
        for z in np.arange(-1.0, 1.01, 0.2):
            washing.step(np.array([1.2, y, z]), np.array([-1.0, 0.0, 0.0]), water=True)
    assert washed_ratio(panel, washing) > 0.97


def test_the_jet_does_not_wash_beyond_its_reach(panel):
    washing = tracker(panel)
    washing.step(np.array([WASH_REACH_M + 0.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), water=True)
    assert not washing.washed.any()


@pytest.fixture(scope="module")
def drift() -> Environment:
    return Environment.from_surface(horseshoe_tunnel(length=6.0, spacing=0.15, overbreak=0.0))


def test_corners_lie_along_the_face_and_the_wall_feet(drift):
    corners = drift.corners
    face = drift.region_mask("face")
    walls = drift.region_mask("left_wall+right_wall")
    crown_middle = drift.region_mask("crown") & drift.region_mask("chainage:2-4")
    assert corners[face].any() and corners[walls].any()
    assert not corners[crown_middle].any()
    wall_feet = drift.rest_vertices[corners & walls & drift.region_mask("chainage:2-4"), 2]
    assert wall_feet.max() < 0.2 + 2 * CORNER_BAND_M


def _corners_by_definition(env: Environment) -> np.ndarray:
    """Every vertex of one side against every vertex of the other, no grid."""
    mask = np.zeros(env.n_vertices, dtype=bool)
    names = env.region_names
    for one, others in CORNER_PAIRS:
        first = env.region_id == names.index(one)
        second = np.isin(env.region_id, [names.index(o) for o in others])
        for side, across in ((first, second), (second, first)):
            a, b = env.rest_vertices[side], env.rest_vertices[across]
            near = np.zeros(len(a), dtype=bool)
            for lo in range(0, len(a), 256):
                gap = np.linalg.norm(a[lo:lo + 256, None, :] - b[None, :, :], axis=2)
                near[lo:lo + 256] = (gap < CORNER_BAND_M).any(axis=1)
            mask[np.flatnonzero(side)[near]] = True
    return mask


def test_the_corner_mask_is_every_vertex_within_the_band_of_the_other_surface(drift):
    assert np.array_equal(corner_mask(drift.rest_vertices, drift.region_id, drift.region_names), _corners_by_definition(drift))


def test_the_corner_mask_holds_a_point_just_inside_the_band_and_not_one_just_outside():
    inside, outside = CORNER_BAND_M * (1 - 1e-9), CORNER_BAND_M * (1 + 1e-9)
    env = Environment.from_surface(horseshoe_tunnel(length=3.0, spacing=0.3, overbreak=0.0))
    face = np.flatnonzero(env.region_mask("face"))
    walls = np.flatnonzero(env.region_mask("left_wall+right_wall"))
    for offset, expected in ((inside, True), (outside, False)):
        moved = env.copy()
        # one face vertex far from everything, then a wall vertex at ``offset`` from it, in the next cell of the grid
        lone, wall = face[len(face) // 2], walls[0]
        moved.rest_vertices = moved.rest_vertices.copy()
        moved.rest_vertices[lone] = (49.9, 50.0, 50.0)
        moved.rest_vertices[wall] = (49.9 + offset, 50.0, 50.0)
        mask = corner_mask(moved.rest_vertices, moved.region_id, moved.region_names)
        assert mask[lone] == expected and mask[wall] == expected
        assert np.array_equal(mask, _corners_by_definition(moved))


def test_corner_coverage_counts_concrete_at_target_in_the_corners_only(drift):
    def coverage(target_m):
        return whole_surface(drift, metrics.CORNER_COVERAGE_RATIO.name, target_m)

    assert coverage(0.05) == 0.0
    thickness = np.where(drift.corners, 0.06, 0.0)
    drift.set_thickness(thickness)
    assert coverage(0.05) == pytest.approx(1.0)
    assert coverage(0.08) == 0.0
    drift.set_thickness(np.where(drift.corners, 0.0, 0.06))
    assert coverage(0.05) == 0.0
    drift.reset_concrete()
