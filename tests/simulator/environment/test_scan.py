"""Laser scans to surfaces: accuracy against the truth, closure, spacing, regions, formats."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.environment import regions, scan, synthetic
from tests.simulator.environment import scans
from tests.simulator.environment.helpers import boundary_loops, edge_lengths, is_manifold


@pytest.fixture(scope="module")
def straight():
    scanned = scans.straight_scan()
    surface, report = scan.reconstruct(scanned.points, spacing=scans.SPACING)
    return scanned, surface, report


def in_truth_frame(scanned, surface) -> np.ndarray:
    to_source = np.array(surface.meta["to_source"])
    return scanned.to_truth(surface.vertices @ to_source[:3, :3].T + to_source[:3, 3])


def test_scan_rebuilds_the_rock_within_centimetres_both_ways(straight):
    scanned, surface, _ = straight
    truth = scanned.truth
    rebuilt = in_truth_frame(scanned, surface)
    to_truth = scans.surface_distances(rebuilt, surface.faces, truth.vertices, truth.faces)
    # Truth to surface over the stretch the scan covers (the portal end is scanned thinly).
    keep = np.all((truth.vertices[truth.faces][:, :, 1] > rebuilt[:, 1].min()), axis=1)
    to_surface = scans.surface_distances(truth.vertices, truth.faces[keep], rebuilt, surface.faces)
    for distance in (to_truth, to_surface):
        assert distance.mean() < 0.02
        assert np.percentile(distance, 95) < 0.04
        assert np.percentile(distance, 99.5) < 0.1
    assert rebuilt[:, 1].min() < 0.3 and rebuilt[:, 1].max() > 11.9


def test_the_rebuilt_tunnel_is_closed_except_the_portal(straight):
    _, surface, report = straight
    assert report.face
    assert is_manifold(surface.faces)
    loops = boundary_loops(surface.faces)
    assert len(loops) == 1
    assert np.allclose(surface.chainage[loops[0]], 0.0)


def test_the_rebuilt_tunnel_is_evenly_spaced(straight):
    _, surface, _ = straight
    lengths = edge_lengths(surface.vertices, surface.faces)
    assert np.median(lengths) == pytest.approx(scans.SPACING, rel=0.05)
    assert np.percentile(lengths, 99) < 1.6 * scans.SPACING
    assert lengths.max() < 4.0 * scans.SPACING


def test_regions_cover_every_vertex_and_match_the_truth(straight):
    scanned, surface, _ = straight
    assert len(surface.region_id) == len(surface.vertices)
    assert set(np.unique(surface.region_id)) == set(range(len(regions.REGION_NAMES)))
    rebuilt = regions.region_areas(surface.vertices, surface.faces, surface.region_id, surface.region_names)
    truth = scanned.truth
    expected = regions.region_areas(truth.vertices, truth.faces, truth.region_id, truth.region_names)
    for name in ("invert", "left_wall", "crown", "right_wall", "face"):
        assert rebuilt[name] == pytest.approx(expected[name], rel=0.1), name


def test_the_result_is_in_the_simulator_frame(straight):
    scanned, surface, _ = straight
    lo, hi = surface.vertices.min(axis=0), surface.vertices.max(axis=0)
    true_lo, true_hi = scanned.truth.vertices.min(axis=0), scanned.truth.vertices.max(axis=0)
    # Survey coordinates (easting 512 km, bearing 37°) are gone: across x, along y, floor at 0.
    assert (lo[0], hi[0]) == pytest.approx((true_lo[0], true_hi[0]), abs=0.1)
    assert lo[1] == pytest.approx(0.0, abs=1e-6) and hi[1] == pytest.approx(true_hi[1], abs=0.4)
    assert lo[2] == pytest.approx(true_lo[2], abs=0.1) and hi[2] == pytest.approx(true_hi[2], abs=0.1)
    left = surface.region_id == regions.LEFT_WALL
    assert np.all(surface.vertices[left, 0] < 0.0)


def test_the_report_accounts_for_noise_equipment_and_holes(straight):
    scanned, _, report = straight
    assert report.points_in == len(scanned.points)
    # 0.5 % dust and 0.1 % multipath were added, and the duct's points.
    assert 0.003 * report.points_in < report.points_noise < 0.05 * report.points_in
    assert report.points_equipment > 0
    assert report.points_face > 0
    assert report.holes > 0 and report.holes_area_m2 > 0.5  # tripod holes and the duct shadow


def test_curved_scan_finds_its_curve_and_rebuilds_it():
    scanned = scans.curved_scan()
    surface, report = scan.reconstruct(scanned.points, spacing=scans.SPACING)
    assert report.axis == "curved" and not report.face
    assert report.radius_m == pytest.approx(40.0, rel=0.1)  # positive: it turns right
    assert len(boundary_loops(surface.faces)) == 2
    rebuilt = in_truth_frame(scanned, surface)
    distance = scans.surface_distances(rebuilt, surface.faces, scanned.truth.vertices, scanned.truth.faces)
    assert distance.mean() < 0.03
    assert np.percentile(distance, 95) < 0.06


@pytest.mark.parametrize("suffix", [".ply", ".xyz", ".csv", ".las", ".laz"])
def test_every_point_cloud_format_reads_the_same_points(tmp_path, suffix):
    points = scans.straight_scan().points[:5000]
    path = scans.write(points, tmp_path / f"cloud{suffix}")
    loaded = scan.load_points(path)
    assert loaded.shape == points.shape
    assert np.abs(loaded - points).max() < 0.002


@pytest.mark.parametrize("suffix", [".laz", ".ply", ".xyz"])
def test_a_file_read_in_chunks_rebuilds_the_tunnel_its_points_read_whole_do(tmp_path, monkeypatch, suffix):
    # A small sample and small chunks, so that the sample is drawn across many chunks.
    monkeypatch.setattr(scan, "SAMPLE", 40_000)
    path = scans.write(scans.straight_scan().points, tmp_path / f"cloud{suffix}")
    whole, whole_report = scan.reconstruct(scan.load_points(path), spacing=scans.SPACING)
    monkeypatch.setattr(scan, "CHUNK", 7_001)
    chunked, report = scan.reconstruct(scan.open_points(path), spacing=scans.SPACING)
    assert report == whole_report and report.face and report.points_equipment > 0
    assert np.array_equal(chunked.vertices, whole.vertices)
    assert np.array_equal(chunked.faces, whole.faces)
    assert np.array_equal(chunked.region_id, whole.region_id)
    assert chunked.meta["to_source"] == whole.meta["to_source"]


def test_a_scan_drawn_into_a_file_batch_by_batch_rebuilds_like_one_drawn_in_memory(tmp_path):
    truth = scans.straight_scan().truth
    path = tmp_path / "drawn.laz"
    written = synthetic.write_scan(truth, path, points=160_000, setup_every=6.0, seed=5, batch=50_000)
    assert len(scan.load_points(path)) == 160_000
    surface, report = scan.reconstruct(scan.open_points(path), spacing=scans.SPACING)
    assert report.face and report.points_equipment > 0
    rebuilt = in_truth_frame(written, surface)
    distance = scans.surface_distances(rebuilt, surface.faces, truth.vertices, truth.faces)
    assert distance.mean() < 0.02
    assert np.percentile(distance, 95) < 0.04


def test_a_cloud_that_changes_between_its_two_readings_is_refused():
    points = scans.straight_scan().points
    readings = []

    def chunks():
        readings.append(1)
        yield points if len(readings) == 1 else points[:-1000]

    with pytest.raises(scan.ScanError, match="changed while"):
        scan.reconstruct(scan.PointSource(chunks, "cloud.laz"), spacing=scans.SPACING)
    assert len(readings) == 2


def test_units_scale_the_points(tmp_path):
    points = scans.straight_scan().points[:2000]
    path = scans.write(points * 1000.0, tmp_path / "cloud.csv")
    assert np.abs(scan.load_points(path, units="mm") - points).max() < 1e-3


def test_some_nan_points_are_dropped_and_counted():
    points = scans.straight_scan().points.copy()
    points[::50, 1] = np.nan
    _, report = scan.reconstruct(points, spacing=0.2)
    assert report.points_invalid == len(points[::50])


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda rng: np.full((5000, 3), np.nan), "valid points"),
        (lambda rng: rng.uniform(-5, 5, (20000, 3)) * [1, 4, 1], "not a tunnel"),
        (lambda rng: np.column_stack([rng.uniform(0, 30, 20000), rng.uniform(0, 6, 20000),
                                      rng.normal(0, 0.01, 20000)]), "not a tunnel|only"),
        (lambda rng: scans.straight_scan().points[:40000] * 1000.0, "millimetres"),
        (lambda rng: rng.normal(0, 3, (20000, 3)), "long|not a tunnel"),
    ],
    ids=["all-nan", "blob", "plane", "millimetres", "ball"],
)
def test_clouds_that_are_not_tunnels_are_refused_with_a_reason(make, message):
    with pytest.raises(scan.ScanError, match=message):
        scan.reconstruct(make(np.random.default_rng(0)), spacing=0.1)
