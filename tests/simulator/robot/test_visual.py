"""The robot's visual meshes, built at load from the sizes the URDF gives."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.robot.spec import load_spec
from simulator.robot.visual import BUILDERS, mesh_triangles


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_each_mesh_fills_its_size_and_faces_outwards(name):
    # round about z: diameter, diameter, length; pipes along y: diameter, length, diameter
    size = {"turret": (0.5, 0.5, 0.6), "wheel": (0.5, 0.5, 0.6), "wheel_rim": (0.5, 0.5, 0.6),
            "rotator": (0.5, 0.5, 0.6), "nozzle": (0.5, 2.0, 0.5), "lift_ram": (0.5, 2.0, 0.5)}.get(name, (0.5, 2.0, 0.6))
    positions, normals = mesh_triangles(name, size)
    assert len(positions) % 3 == 0 and positions.shape == normals.shape
    extent = positions.max(axis=0) - positions.min(axis=0)
    assert np.all(extent > 0.4 * np.array(size))  # the cab glass is a band of the cab
    assert np.all(extent < 2.0 * np.array(size))  # (the turret's cheeks rise above it)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    corners = positions.reshape(-1, 3, 3)
    wound = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    # counter-clockwise seen from outside: the winding agrees with the corner normals ...
    assert (np.einsum("tj,tj->t", wound, normals.reshape(-1, 3, 3).mean(axis=1)) > 0).all()
    # ... and the triangles enclose their volume wound outwards (a positive signed volume)
    volume = np.einsum("tj,tj->t", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])).sum() / 6
    assert volume > 0.2 * np.prod(size)


def test_a_tyre_is_round_and_a_boom_section_has_hard_edges():
    positions, normals = mesh_triangles("wheel", (1.2, 1.2, 0.45))
    tread = np.abs(normals[:, 2]) < 0.2
    radius = np.linalg.norm(positions[tread, :2], axis=1)
    assert radius.max() == pytest.approx(0.6, abs=1e-6) and radius.min() > 0.5
    directions = {tuple(np.round(n, 1)) for n in normals[tread]}
    assert len(directions) >= 20  # smooth all round, not a box
    _, normals = mesh_triangles("boom_section", (0.45, 4.9, 0.5))
    faces = np.round(normals, 3)
    assert {(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, -1.0)} <= set(map(tuple, faces + 0.0))


def test_a_bad_mesh_request_says_what_is_wrong():
    with pytest.raises(KeyError, match="boom_section"):
        mesh_triangles("banana", (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="positive"):
        mesh_triangles("wheel", (1.0, -1.0, 1.0))


def test_the_shipped_models_build_all_their_meshes():
    for name in ("potenza", "mamba"):
        for shape in load_spec(name).visuals:
            if shape.kind == "mesh":
                positions, _ = mesh_triangles(shape.mesh, shape.size)
                assert len(positions) >= 36
