"""The contact check's patches follow the concrete engine's log of moved vertices, with the
answers of a comparison of every patch in the changed segments."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.model import SpraySettings
from simulator.robot.contact import VertexChunks, _chunk_sphere, _group_sphere, refresh_groups


def _refresh(chunks: VertexChunks, env, full: bool) -> None:
    if full:
        chunks.cursor[1] = -1  # as if the log had been lost: compare every group of the changed segments
    while True:
        count = refresh_groups(env.seg_version, chunks.version, chunks.seg_group_ptr, chunks.group_chunk_ptr,
                               chunks.chunk_start, env.vertices, env.thickness, chunks.seen, chunks.center,
                               chunks.radius, chunks.chunk_box, chunks.group_center, chunks.group_radius, chunks.moved_log,
                               chunks.moved_count, env.touched_log, env.touched_total, env.touched_epoch,
                               chunks.cursor, chunks.vertex_group, chunks.group_mark, chunks.candidates)
        if count >= 0:
            chunks.count[0] = count
            return
        chunks.grow()


def _same(a: VertexChunks, b: VertexChunks) -> None:
    assert a.moved_count == b.moved_count
    np.testing.assert_array_equal(a.moved_log[:a.moved_count], b.moved_log[:b.moved_count])
    for name in ("seen", "version", "center", "radius", "chunk_box", "group_center", "group_radius"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _fits_every_chunk_afresh(chunks: VertexChunks, env) -> None:
    """The spheres a refresh kept (refitting only the chunks that moved) are those of fitting
    every chunk and every group again on the surface as it is now."""
    center, radius, box = chunks.center.copy(), chunks.radius.copy(), chunks.chunk_box.copy()
    group_center, group_radius = chunks.group_center.copy(), chunks.group_radius.copy()
    for c in range(len(radius)):
        _chunk_sphere(c, chunks.chunk_start, env.vertices, center, radius, box)
    for g in range(len(group_radius)):
        _group_sphere(g, chunks.group_chunk_ptr, center, radius, box, group_center, group_radius)
    for name, value in (("center", center), ("radius", radius), ("chunk_box", box),
                        ("group_center", group_center), ("group_radius", group_radius)):
        np.testing.assert_array_equal(getattr(chunks, name), value, err_msg=name)


@pytest.mark.parametrize("log_entries", [None, 4])
def test_refreshing_from_the_log_finds_the_groups_a_full_comparison_finds(fresh_tunnel, log_entries):
    env = fresh_tunnel
    if log_entries is not None:
        env.touched_log = np.zeros(log_entries, dtype=np.int32)  # overflows: the full comparison takes over
    logged, full = VertexChunks(env), VertexChunks(env)
    engine = ConcreteEngine(env, rays=256, seed=2)
    settings = SpraySettings(pump_m3h=20.0)
    for step in range(150):
        nozzle = np.array([-1.0, 2.0 + 0.04 * step, 1.2 + 0.01 * step])
        engine.step(nozzle, np.array([-1.0, 0.1 * np.sin(0.1 * step), 0.3]), settings, 1 / 30, step % 7 != 6, 0.05)
        if step == 80:
            env.set_thickness(env.thickness * 0.5)  # moves everything outside the log: a new epoch
        if step % 3 == 0:  # the robot does not look at every step
            _refresh(logged, env, full=False)
            _refresh(full, env, full=True)
            _same(logged, full)
    assert full.moved_count > 0 and env.touched_total[0] > 0
    refreshes_from_the_log = logged.cursor[2]
    _refresh(logged, env, full=False)  # the last steps' concrete in too
    _fits_every_chunk_afresh(logged, env)
    if log_entries is None:
        assert refreshes_from_the_log > 30
    else:
        assert refreshes_from_the_log < 10  # three steps of spray move more than four vertices


def test_a_copy_of_the_environment_keeps_its_own_log(fresh_tunnel):
    env = fresh_tunnel
    engine = ConcreteEngine(env, rays=128, seed=1)
    engine.step(np.array([-1.0, 4.0, 1.5]), np.array([-1.0, 0.0, 0.2]), SpraySettings(), 1 / 30, True, 0.05)
    twin = env.copy()
    total = int(env.touched_total[0])
    ConcreteEngine(twin, rays=128, seed=1).step(np.array([-1.0, 5.0, 1.5]), np.array([-1.0, 0.0, 0.2]),
                                                SpraySettings(), 1 / 30, True, 0.05)
    assert twin.touched_total[0] > total and env.touched_total[0] == total


def test_each_logged_vertex_brings_its_own_group_in(fresh_tunnel):
    env = fresh_tunnel
    logged, full = VertexChunks(env), VertexChunks(env)
    _refresh(logged, env, full=False)
    _refresh(full, env, full=True)
    start = logged.moved_count
    # one vertex in each of three groups moves, as the engine moves them: thickness, position,
    # the log and the segment's version
    groups = np.unique(logged.vertex_group)[[3, len(logged.group_radius) // 2, -4]]
    for g in groups:
        v = int(np.flatnonzero(logged.vertex_group == g)[0])
        env.thickness[v] = 0.02
        env.vertices[v] = env.rest_vertices[v] + 0.02 * env.rest_normals[v]
        env.touched_log[env.touched_total[0] % len(env.touched_log)] = v
        env.touched_total[0] += 1
        env.seg_version[env.vertex_segment[v]] += 1
    _refresh(logged, env, full=False)
    _refresh(full, env, full=True)
    _same(logged, full)
    assert logged.moved_log[start:logged.moved_count].tolist() == sorted(groups.tolist())
