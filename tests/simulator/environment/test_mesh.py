"""The Environment: segments, areas and normals, regions, files, repairs of broken meshes."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from simulator.environment import procedural
from simulator.environment.corners import corner_mask
from simulator.environment.geometry import morton_codes
from simulator.environment.mesh import Environment, MeshError
from simulator.environment.npzfile import read_arrays
from simulator.environment.panel import flat_panel
from simulator.environment.selectors import SelectorError
from simulator.environment.surface import Surface


@pytest.fixture(scope="module")
def tunnel_env() -> Environment:
    return Environment.from_surface(procedural.horseshoe_tunnel(length=5.0, spacing=0.15, seed=4),
                                    segment_size=1.5)


def test_segments_partition_vertices_and_triangles_into_contiguous_boxes(tunnel_env):
    env = tunnel_env
    vptr, fptr = env.seg_vertex_ptr, env.seg_face_ptr
    assert vptr[0] == 0 and vptr[-1] == env.n_vertices and (np.diff(vptr) > 0).all()
    assert fptr[0] == 0 and fptr[-1] == env.n_faces and (np.diff(fptr) >= 0).all()
    lo = env.rest_vertices.min(axis=0)
    for s in range(env.n_segments):
        cells = np.floor((env.rest_vertices[vptr[s]:vptr[s + 1]] - lo) / env.segment_size)
        assert (cells == cells[0]).all()  # one grid box per segment
        drawn = env.faces[fptr[s]:fptr[s + 1]]
        # a triangle is drawn by a segment that owns one of its corners
        assert (env.vertex_segment[drawn] == s).any(axis=1).all()
        touching = np.flatnonzero((env.vertex_segment[env.faces] == s).any(axis=1))
        assert np.array_equal(np.sort(env.seg_touch_idx[env.seg_touch_ptr[s]:env.seg_touch_ptr[s + 1]]), touching)
    assert np.array_equal(env.face_segment, np.repeat(np.arange(env.n_segments), np.diff(fptr)))
    # clusters and blocks cut each segment's triangles into consecutive runs
    assert env.cluster_face_ptr[-1] == env.n_faces and env.block_cluster_ptr[-1] == env.n_clusters
    assert np.array_equal(env.face_segment[env.cluster_face_ptr[env.seg_cluster_ptr[:-1]]], np.arange(env.n_segments))


def test_bounds_hold_every_vertex_and_drawn_triangle(tunnel_env):
    env = tunnel_env
    for s in range(env.n_segments):
        own = env.vertices[env.seg_vertex_ptr[s]:env.seg_vertex_ptr[s + 1]]
        drawn = env.vertices[env.faces[env.seg_face_ptr[s]:env.seg_face_ptr[s + 1]].ravel()]
        points = np.vstack([own, drawn])
        assert np.array_equal(env.seg_lo[s], points.min(axis=0))
        assert np.array_equal(env.seg_hi[s], points.max(axis=0))


def test_areas_add_up_to_the_surface_and_normals_point_into_the_tunnel(tunnel_env):
    env = tunnel_env
    p = env.rest_vertices[env.faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    assert env.total_area == pytest.approx(area, rel=1e-12)
    assert (env.vertex_area > 0).all()
    walls = env.region_mask("left_wall+right_wall")
    # wall normals point from the rock towards the tunnel axis (x = 0)
    assert (np.sign(env.rest_normals[walls, 0]) == -np.sign(env.rest_vertices[walls, 0])).mean() > 0.95
    assert (env.rest_normals[env.region_mask("crown"), 2] < 0).mean() > 0.95
    assert np.allclose(np.linalg.norm(env.rest_normals, axis=1), 1.0)


def test_flat_panels_face_the_nozzle_as_a_wall_a_ceiling_or_a_floor():
    wall = Environment.from_surface(flat_panel(1.0, 0.5, 0.05, "wall"))
    ceiling = Environment.from_surface(flat_panel(1.0, 0.5, 0.05, "overhead"))
    floor = Environment.from_surface(flat_panel(1.0, 0.5, 0.05, "floor"))
    assert np.allclose(wall.rest_normals, [1.0, 0.0, 0.0])
    assert np.allclose(ceiling.rest_normals, [0.0, 0.0, -1.0])
    assert np.allclose(floor.rest_normals, [0.0, 0.0, 1.0])
    assert wall.total_area == pytest.approx(0.5) and ceiling.total_area == pytest.approx(0.5)
    assert floor.total_area == pytest.approx(0.5)
    with pytest.raises(ValueError):
        flat_panel(1.0, 1.0, 0.05, "slope")


def test_region_selectors_union_intersection_and_chainage(tunnel_env):
    env = tunnel_env
    left, crown = env.region_mask("left_wall"), env.region_mask("crown")
    assert left.any() and crown.any() and not (left & crown).any()
    assert np.array_equal(env.region_mask("left_wall+crown"), left | crown)
    band = (env.chainage >= 1.0) & (env.chainage <= 3.0)
    assert np.array_equal(env.region_mask("chainage:1-3"), band)
    assert np.array_equal(env.region_mask("left_wall&chainage:1-3"), left & band)
    assert np.array_equal(env.region_mask("crown+left_wall&chainage:1-3"), crown | (left & band))
    assert env.region_mask(None).all() and env.region_mask("all").all()
    with pytest.raises(SelectorError, match="left_wall"):
        env.region_mask("left_wal")
    with pytest.raises(SelectorError, match="reversed"):
        env.region_mask("chainage:5-2")


def test_save_and_load_round_trip_with_the_concrete(tunnel_env, tmp_path):
    env = tunnel_env.copy()
    env.set_thickness(np.linspace(0.0, 0.1, env.n_vertices))
    path = env.save(tmp_path / "tunnel")
    assert path.suffix == ".npz"
    loaded = Environment.load(path)
    assert loaded.content_hash == env.content_hash
    for name in ("rest_vertices", "faces", "region_id", "chainage", "girth", "thickness", "vertices",
                 "seg_vertex_ptr", "seg_face_ptr", "seg_lo", "seg_hi"):
        assert np.array_equal(getattr(loaded, name), getattr(env, name)), name
    assert loaded.region_names == env.region_names and loaded.meta == env.meta
    # the hash is of the rock: concrete on it does not change it
    assert loaded.content_hash == tunnel_env.content_hash


_DERIVED = ("rest_normals", "vertex_area", "vf_ptr", "vf_idx", "vv_ptr", "vv_idx", "seg_touch_ptr",
            "seg_touch_idx")
_BOUNDS = ("cluster_lo", "cluster_hi", "block_lo", "block_hi", "seg_lo", "seg_hi")


def test_a_cache_file_carries_the_derived_structures_and_loads_the_same_environment(tunnel_env, tmp_path):
    plain = Environment.load(tunnel_env.save(tmp_path / "plain.npz"))
    cached = Environment.load(tunnel_env.save(tmp_path / "cached.npz", derived=True))
    assert cached.derived_from_file and not plain.derived_from_file
    for name in (*_DERIVED, *_BOUNDS, "vertices", "normals", "corners"):
        assert np.array_equal(getattr(cached, name), getattr(plain, name)), name
        assert getattr(cached, name).dtype == getattr(plain, name).dtype, name
    assert cached.edge_length == plain.edge_length
    # the corner strips come from the file too, as the geometry gives them
    assert cached._corners is not None and not cached.corners.flags.writeable
    assert cached.corners.any() and np.array_equal(cached.corners, corner_mask(plain.rest_vertices, plain.region_id, plain.region_names))
    assert not cached.vv_idx.flags.writeable
    # the bare rock's bounds come from the file, and stay the concrete engine's to update
    with np.load(tunnel_env.save(tmp_path / "cached.npz", derived=True)) as data:
        assert all(np.array_equal(data["rest_" + name], getattr(plain, name)) for name in _BOUNDS)
    assert cached.cluster_lo.flags.writeable and cached.seg_hi.flags.writeable
    cached.set_thickness(0.05)
    plain.set_thickness(0.05)
    for name in (*_BOUNDS, "vertices", "normals"):
        assert np.array_equal(getattr(cached, name), getattr(plain, name)), name


def test_a_cache_file_with_concrete_carries_no_rest_bounds_and_loads_its_own(tunnel_env, tmp_path):
    env = tunnel_env.copy()
    env.set_thickness(np.linspace(0.0, 0.1, env.n_vertices))
    path = env.save(tmp_path / "sprayed.npz", compress=False, derived=True)
    with np.load(path) as data:
        assert not any("rest_" + name in data.files for name in _BOUNDS)
    loaded = Environment.load(path)
    assert loaded.derived_from_file
    for name in (*_BOUNDS, "vertices", "normals", "thickness"):
        assert np.array_equal(getattr(loaded, name), getattr(env, name)), name


@pytest.mark.parametrize("edit", ["out of range", "torn", "stale code", "wrong dtype", "bounds reversed",
                                  "bounds torn", "bounds not finite", "bounds wrong dtype", "bounds missing one",
                                  "corners torn", "corners wrong dtype", "corners missing"])
def test_derived_structures_that_are_damaged_or_stale_are_rebuilt(tunnel_env, tmp_path, edit):
    path = tunnel_env.save(tmp_path / "cached.npz", derived=True)
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    header = json.loads(arrays["header"].tobytes())
    if edit == "out of range":
        arrays["vv_idx"] = arrays["vv_idx"].copy()
        arrays["vv_idx"][3] = tunnel_env.n_vertices  # would index past the vertices
    elif edit == "torn":
        arrays["vf_idx"] = arrays["vf_idx"][:-5]
    elif edit == "stale code":
        header["derived"]["key"] = "0" * 64
    elif edit == "wrong dtype":
        arrays["vertex_area"] = arrays["vertex_area"].astype(np.float32)
    elif edit == "bounds reversed":
        arrays["rest_cluster_lo"], arrays["rest_cluster_hi"] = arrays["rest_cluster_hi"], arrays["rest_cluster_lo"]
    elif edit == "bounds torn":
        arrays["rest_block_hi"] = arrays["rest_block_hi"][:-1]
    elif edit == "bounds not finite":
        arrays["rest_seg_lo"] = arrays["rest_seg_lo"].copy()
        arrays["rest_seg_lo"][0, 1] = np.nan
    elif edit == "bounds wrong dtype":
        arrays["rest_seg_hi"] = arrays["rest_seg_hi"].astype(np.float32)
    elif edit == "corners torn":
        arrays["corners"] = arrays["corners"][:-1]
    elif edit == "corners wrong dtype":
        arrays["corners"] = arrays["corners"].astype(np.uint8)
    elif edit == "corners missing":
        del arrays["corners"]
    else:
        del arrays["rest_block_lo"]
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    loaded = Environment.load(path)
    assert not loaded.derived_from_file
    for name in (*_DERIVED, *_BOUNDS, "corners"):
        assert np.array_equal(getattr(loaded, name), getattr(tunnel_env, name)), name


@pytest.mark.parametrize("compress", [False, True])
def test_files_read_as_numpy_reads_them(tunnel_env, tmp_path, compress):
    path = tunnel_env.save(tmp_path / "env.npz", compress=compress, derived=True)
    arrays = read_arrays(path)
    with np.load(path) as data:
        assert sorted(arrays) == sorted(data.files)
        for name in data.files:
            assert arrays[name].dtype == data[name].dtype and np.array_equal(arrays[name], data[name]), name


def _data_offsets(path):
    """Each member's array data's offset in the file: its local header, name, extra field and
    .npy header skipped."""
    raw = path.read_bytes()
    offsets = {}
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            at = info.header_offset
            start = at + 30 + int.from_bytes(raw[at + 26:at + 28], "little") + int.from_bytes(raw[at + 28:at + 30], "little")
            with archive.open(info) as member:
                np.lib.format.read_magic(member)
                np.lib.format.read_array_header_1_0(member)
                offsets[info.filename] = start + member.tell()
    return offsets


def test_an_uncompressed_file_lays_its_arrays_on_64_byte_boundaries_and_loads_them_where_they_lie(tunnel_env, tmp_path):
    path = tunnel_env.save(tmp_path / "cached.npz", compress=False, derived=True)
    offsets = _data_offsets(path)
    assert len(offsets) > 15 and all(at % 64 == 0 for at in offsets.values()), offsets
    with zipfile.ZipFile(path) as archive:
        assert archive.testzip() is None
    arrays = read_arrays(path)
    assert not any(array.flags.owndata for array in arrays.values())  # views of the mapped file
    # a file numpy wrote itself, its arrays wherever they fall, loads the same
    plain = tmp_path / "plain.npz"
    with np.load(path) as data:
        np.savez(plain, **{key: data[key] for key in data.files})
    assert any(at % 8 for at in _data_offsets(plain).values())
    again = read_arrays(plain)
    for name, array in arrays.items():
        assert np.array_equal(again[name], array) and again[name].flags.aligned, name
    assert Environment.load(plain).derived_from_file


def test_changing_a_loaded_environment_leaves_its_file_as_it_was(tunnel_env, tmp_path):
    path = tunnel_env.save(tmp_path / "cached.npz", compress=False, derived=True)
    before = path.read_bytes()
    env = Environment.load(path)
    env.cluster_lo[:] = -1.0  # the bare rock's bounds, read from the file, are the engine's to update
    env.thickness[:5] = 0.02
    env.set_thickness(0.01)
    assert path.read_bytes() == before
    again = Environment.load(path)
    assert np.array_equal(again.cluster_lo, tunnel_env.cluster_lo) and not again.thickness.any()


@pytest.mark.parametrize("damage", ["flipped byte", "cut short", "member cut short"])
def test_a_cache_file_with_a_damaged_member_is_refused(tunnel_env, tmp_path, damage):
    path = tunnel_env.save(tmp_path / "cached.npz", compress=False, derived=True)
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("vertex_area.npy")  # a derived array: no content hash covers it
    local = info.header_offset  # the member's local header: 30 bytes, its name, its extra field
    end = local + 30 + sum(int.from_bytes(raw[at:at + 2], "little") for at in (local + 26, local + 28)) + info.file_size
    if damage == "flipped byte":
        raw[end - 3] ^= 0x10  # in the last values
    elif damage == "cut short":
        raw = raw[: len(raw) // 2]
    else:  # the zip directory gives the member fewer bytes than its .npy header describes
        entry = raw.find(b"PK\x01\x02")
        while raw[entry + 46:entry + 46 + len(info.filename)] != info.filename.encode():
            entry = raw.find(b"PK\x01\x02", entry + 1)  # the next central directory entry
        for at in (entry + 20, entry + 24):  # its compressed and uncompressed sizes
            raw[at:at + 4] = (info.file_size - 8).to_bytes(4, "little")
    path.write_bytes(bytes(raw))
    with pytest.raises(MeshError, match="not a readable"):
        Environment.load(path)


def test_morton_codes_interleave_the_quantised_coordinates():
    rng = np.random.default_rng(3)
    points = rng.uniform(-5.0, 5.0, size=(500, 3))
    points[:3] = [[-5.0, -5.0, -5.0], [5.0, 5.0, 5.0], [-7.0, 0.0, 9.0]]  # the box's corners and outside it
    lo, hi = np.full(3, -5.0), np.full(3, 5.0)
    codes = morton_codes(points, lo, hi)
    assert codes.dtype == np.uint64
    top = 2**21 - 1
    q = np.clip(np.floor((points - lo) / (hi - lo) * top), 0, top).astype(np.int64)
    for point, code in zip(q, codes.tolist(), strict=True):
        expect = sum(((int(point[axis]) >> bit) & 1) << (3 * bit + axis) for bit in range(21) for axis in range(3))
        assert code == expect


def test_a_corrupted_or_foreign_file_is_refused(tunnel_env, tmp_path):
    path = tunnel_env.save(tmp_path / "tunnel.npz")
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    arrays["rest_vertices"] = arrays["rest_vertices"].copy()
    arrays["rest_vertices"][7, 2] += 0.01
    edited = tmp_path / "edited.npz"
    np.savez(edited, **arrays)
    with pytest.raises(MeshError, match="content hash"):
        Environment.load(edited)
    header = json.loads(arrays["header"].tobytes())
    header["version"] = 99
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(edited, **arrays)
    with pytest.raises(MeshError, match="version"):
        Environment.load(edited)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(MeshError, match="not a readable"):
        Environment.load(junk)
    with zipfile.ZipFile(tmp_path / "other.npz", "w") as handle:
        handle.writestr("x.npy", b"")
    with pytest.raises(MeshError):
        Environment.load(tmp_path / "other.npz")


def _grid_surface(extra_vertices=(), extra_faces=(), flip=()):
    """A 5 x 5 vertex wall with optional defects appended."""
    base = flat_panel(0.4, 0.4, 0.1, "wall")
    vertices = np.vstack([base.vertices, np.array(extra_vertices, dtype=float).reshape(-1, 3)])
    faces = np.vstack([base.faces, np.array(extra_faces, dtype=np.int64).reshape(-1, 3)])
    for f in flip:
        faces[f] = faces[f][::-1]
    n = len(vertices)
    return Surface(vertices, faces, np.zeros(n, dtype=np.int32), ("panel",), np.zeros(n), np.zeros(n))


@pytest.mark.parametrize("defect, words", [
    (dict(extra_vertices=[[np.nan, 0, 0]], extra_faces=[[25, 0, 1]]), "NaN"),
    (dict(extra_faces=[[0, 0, 1]]), "degenerate"),
    (dict(extra_vertices=[[0.0, 0.5, 0.5], [0.0, 0.6, 0.6]], extra_faces=[[25, 26, 26]]), "degenerate"),
    (dict(extra_faces=[[1, 6, 0]]), "duplicate"),
    (dict(extra_vertices=[[5.0, 5.0, 5.0]]), "unreferenced"),
    (dict(extra_vertices=[[0.3, 0.0, 0.1], [-0.3, 0.0, 0.1]], extra_faces=[[6, 7, 25], [7, 6, 26]]), "non-manifold"),
    (dict(flip=[7]), "winding"),
])
def test_broken_meshes_load_with_a_report_of_the_repair(defect, words):
    surface = _grid_surface(**defect)
    env = Environment.from_surface(surface)
    assert any(words in line for line in env.repairs), env.repairs
    assert np.isfinite(env.rest_vertices).all()
    assert np.allclose(env.rest_normals, [1.0, 0.0, 0.0])  # every triangle faces the same way again
    assert env.total_area == pytest.approx(0.16)


def test_a_clean_mesh_reports_no_repairs():
    assert Environment.from_surface(_grid_surface()).repairs == []


@pytest.mark.parametrize("surface, words", [
    (_grid_surface(extra_faces=[[0, 1, 99]]), "only 25 vertices"),
    (Surface(np.zeros((4, 2)), np.zeros((1, 3)), np.zeros(4), ("a",), np.zeros(4), np.zeros(4)), "shape"),
    (Surface(np.zeros((3, 3)), np.zeros((0, 3)), np.zeros(3), ("a",), np.zeros(3), np.zeros(3)), "empty"),
    (Surface(np.eye(3), [[0, 1, 2]], [0, 0, 5], ("a",), np.zeros(3), np.zeros(3)), "region id"),
    (Surface(np.eye(3), [[0, 1, 1]], np.zeros(3), ("a",), np.zeros(3), np.zeros(3)), "too broken"),
])
def test_meshes_that_cannot_be_repaired_are_refused_clearly(surface, words):
    with pytest.raises(MeshError, match=words):
        Environment.from_surface(surface)


def test_copies_have_their_own_concrete_and_reset_goes_back_to_rest():
    env = Environment.from_surface(flat_panel(1.0, 1.0, 0.1, "wall"))
    other = env.copy()
    before = env.seg_version.copy()
    other.set_thickness(0.05)
    assert not env.thickness.any() and np.array_equal(env.vertices, env.rest_vertices)
    assert np.allclose(other.vertices[:, 0], 0.05) and (other.seg_version > before).all()
    assert other.concrete_volume() == pytest.approx(0.05)
    other.reset_concrete()
    assert np.array_equal(other.vertices, other.rest_vertices) and other.concrete_volume() == 0.0
    with pytest.raises(ValueError):
        other.set_thickness(-0.01)


def test_saving_over_a_loaded_file_leaves_the_loaded_environment_whole(tunnel_env, tmp_path):
    path = tunnel_env.save(tmp_path / "cached.npz", compress=False, derived=True)
    loaded = Environment.load(path)  # its arrays lie in the mapped file
    other = tunnel_env.copy()
    other.set_thickness(0.03)
    other.save(path, compress=False, derived=True)  # a new file renamed over the old one
    assert np.array_equal(loaded.rest_vertices, tunnel_env.rest_vertices)
    assert np.array_equal(loaded.vv_idx, tunnel_env.vv_idx) and not loaded.thickness.any()
    assert Environment.load(path).thickness.max() == 0.03
    assert [p.name for p in tmp_path.iterdir()] == ["cached.npz"]  # no partial file left


def test_each_cluster_lists_its_triangles_corners_once_and_each_corner_finds_itself_there(tunnel_env):
    env = tunnel_env
    ptr, listed, corners = env.cluster_vertex_ptr, env.cluster_vertex, env.face_corner
    assert ptr[0] == 0 and ptr[-1] == len(listed) and corners.shape == env.faces.shape
    assert np.array_equal(listed[ptr[env.face_cluster][:, None] + corners], env.faces)
    for c in range(env.n_clusters):
        own = listed[ptr[c]:ptr[c + 1]]
        drawn = env.faces[env.cluster_face_ptr[c]:env.cluster_face_ptr[c + 1]]
        assert len(np.unique(own)) == len(own) and set(own.tolist()) == set(drawn.ravel().tolist())
    assert not listed.flags.writeable and not corners.flags.writeable
