"""Regions from geometry: the 45° split of walls, crown and invert; areas and chainage extents."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.environment import procedural, regions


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
