"""Imported meshes: remeshed to an even spacing on the tunnel's axis; holes, units and junk refused."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simulator.environment import importer, procedural, regions
from tests.simulator.environment import scans
from tests.simulator.environment.helpers import boundary_loops, edge_lengths, is_manifold


@pytest.fixture(scope="module")
def model():
    """A coarse, unevenly triangulated tunnel model: the procedural mesh at 0.3 m spacing."""
    return procedural.horseshoe_tunnel(length=10.0, spacing=0.3, overbreak=0.1, seed=4)


def export(surface, path, faces=None, scale=1.0):
    trimesh.Trimesh(surface.vertices * scale, surface.faces if faces is None else faces,
                    process=False).export(path)
    return path


def back_to_source(surface) -> np.ndarray:
    to_source = np.array(surface.meta["to_source"])
    return surface.vertices @ to_source[:3, :3].T + to_source[:3, 3]


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".off", ".glb"])
def test_every_mesh_format_reads_the_same_triangles(tmp_path, model, suffix):
    vertices, faces = importer.load_mesh(export(model, tmp_path / f"model{suffix}"))
    assert len(faces) == len(model.faces)
    assert len(vertices) == len(model.vertices)
    assert np.allclose(np.sort(vertices, axis=0), np.sort(model.vertices, axis=0), atol=1e-5)


def test_a_coarse_model_is_remeshed_evenly_and_stays_closed(tmp_path, model):
    path = export(model, tmp_path / "model.stl")
    surface, report, mesh_report = importer.import_mesh(path, spacing=0.1)
    assert mesh_report.triangles_in == len(model.faces)
    lengths = edge_lengths(surface.vertices, surface.faces)
    assert np.median(lengths) == pytest.approx(0.1, rel=0.05)
    assert np.percentile(lengths, 99) < 0.16
    assert is_manifold(surface.faces) and len(boundary_loops(surface.faces)) == 1
    assert report.face
    assert set(np.unique(surface.region_id)) == set(range(5))
    distance = scans.surface_distances(back_to_source(surface), surface.faces, model.vertices,
                                       model.faces, count=20_000)
    assert np.percentile(distance, 95) < 0.03


def test_a_model_with_a_hole_is_refused_unless_asked_to_fill_it(tmp_path, model):
    centre = model.vertices[model.faces].mean(axis=1)
    hole = (np.abs(centre[:, 1] - 5.0) < 0.5) & (centre[:, 0] < -2.5) & (np.abs(centre[:, 2] - 2.0) < 0.5)
    path = export(model, tmp_path / "holed.obj", faces=model.faces[~hole])
    with pytest.raises(importer.MeshImportError, match="1 hole.*--fill-holes"):
        importer.import_mesh(path, spacing=0.1)
    surface, report, _ = importer.import_mesh(path, spacing=0.1, fill_holes=True)
    assert len(boundary_loops(surface.faces)) == 1
    assert report.holes_area_m2 > 0.3


def test_a_model_in_millimetres_needs_its_units(tmp_path, model):
    path = export(model, tmp_path / "mm.stl", scale=1000.0)
    with pytest.raises(importer.MeshImportError, match="--units mm"):
        importer.import_mesh(path, spacing=0.1)
    surface, _, _ = importer.import_mesh(path, spacing=0.1, units="mm")
    assert np.ptp(surface.vertices[:, 0]) == pytest.approx(np.ptp(model.vertices[:, 0]), abs=0.05)


def test_an_open_tunnel_model_keeps_both_ends_open(tmp_path):
    open_model = procedural.horseshoe_tunnel(length=10.0, spacing=0.3, face=False)
    surface, report, _ = importer.import_mesh(export(open_model, tmp_path / "open.ply"), spacing=0.15)
    assert not report.face
    assert len(boundary_loops(surface.faces)) == 2
    assert not np.any(surface.region_id == regions.FACE)


@pytest.mark.parametrize(
    "content, name, message",
    [
        (b"", "empty.obj", "empty"),
        (b"\x00\x17garbage\xff" * 50, "junk.stl", "not a readable mesh|no triangles"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "points.obj", "no triangles"),
        (b"solid x\nendsolid x\n", "box.txt", "unknown mesh type"),
    ],
)
def test_broken_files_are_refused_with_a_reason(tmp_path, content, name, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(importer.MeshImportError, match=message):
        importer.import_mesh(path)


def test_a_mesh_that_is_not_a_tunnel_is_refused(tmp_path):
    path = tmp_path / "box.stl"
    trimesh.creation.box(extents=(4.0, 4.0, 4.0)).export(path)
    with pytest.raises(importer.MeshImportError, match="tunnel"):
        importer.import_mesh(path, spacing=0.1)
