"""The engine's thread count: any number of threads gives the serial engine's bits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.concrete.engine import MAX_THREADS, ConcreteEngine, _ThreadGuard
from simulator.concrete.model import AdhesionModel, SpraySettings

from .meshes import panel, tunnel

# a thin, accelerator-free sag limit so layers fall out during the run
SAGGY = AdhesionModel(sag_limit_wall_m=0.01, sag_limit_overhead_m=0.004)
HEAVY = SpraySettings(accelerator_pct=0.0, pump_m3h=30.0)


def _pose(i: int) -> tuple[np.ndarray, np.ndarray]:
    """A nozzle sweeping the tunnel's left wall and crown, now and then aimed down the tunnel
    (rays that miss) or from behind the wall (rays on the back of the surface)."""
    nozzle = np.array([-1.2 + 0.4 * math.sin(0.05 * i), 1.0 + 0.02 * i, 1.5 + 0.8 * math.sin(0.03 * i)])
    aim = np.array([-1.0, 0.2 * math.cos(0.07 * i), 0.6 * math.sin(0.02 * i)])
    if i % 50 == 17:
        aim = np.array([0.0, 1.0, 0.0])
    if i % 50 == 33:
        nozzle = np.array([-4.0, 3.0, 1.5])
        aim = np.array([-1.0, 0.0, 0.0])
    return nozzle, aim


def _run(threads, steps=300, rays=1024, switch_at=None):
    env = tunnel()
    engine = ConcreteEngine(env, SAGGY, rays=rays, seed=5, threads=threads)
    assessed = env.rest_vertices[:, 1] > 2.0
    splits = []
    for i in range(steps):
        if i == switch_at:
            engine.threads = 1 if engine.threads > 1 else MAX_THREADS
        nozzle, aim = _pose(i)
        spraying = i % 40 != 39  # a pause now and then
        splits.append(engine.step(nozzle, aim, HEAVY, 1 / 20, spraying, 0.02, assessed))
    return env, engine, splits


def _same(run_a, run_b):
    (env_a, engine_a, splits_a), (env_b, engine_b, splits_b) = run_a, run_b
    for name in ("thickness", "vertices", "normals", "seg_lo", "seg_hi", "seg_version", "cluster_lo",
                 "cluster_hi", "block_lo", "block_hi"):
        assert np.array_equal(getattr(env_a, name), getattr(env_b, name)), name
    assert np.array_equal(engine_a.fresh, engine_b.fresh)
    assert engine_a.totals == engine_b.totals
    for a, b in zip(splits_a, splits_b, strict=True):
        assert repr(a) == repr(b)  # every figure, the hit point and the fall-out events, to the bit


def test_threaded_spraying_is_bit_identical_to_one_thread():
    serial = _run(1)
    env, engine, splits = serial
    # the run exercises what the kernels do: hits, misses, back hits, fall-out, pauses
    assert engine.totals.spray_steps > 250 and engine.totals.fallout_events > 0
    assert engine.totals.missed_rays > 0 and engine.totals.blocked_rays > 0
    assert env.thickness.max() > 0.005
    threaded = _run(MAX_THREADS)
    assert threaded[1].threaded_steps >= 16  # at least its first trial ran on threads
    _same(serial, threaded)
    # the count may change between steps, as a session's pass-through would
    _same(serial, _run(MAX_THREADS, switch_at=120))


def test_threads_keep_the_bits_when_the_deposit_workspace_overflows(monkeypatch):
    import simulator.concrete.engine as engine_module

    # room for three triangles at a time: the deposit flushes and starts over many times a step
    monkeypatch.setattr(engine_module, "POOL_TRIANGLES", 3)
    _same(_run(1, steps=60, rays=256), _run(MAX_THREADS, steps=60, rays=256))


@pytest.mark.parametrize("threads", [0, -1, MAX_THREADS + 1, 1.0, True, "2", None])
def test_a_bad_thread_count_is_refused(threads):
    with pytest.raises(ValueError, match="threads"):
        ConcreteEngine(panel(), threads=threads)
    engine = ConcreteEngine(panel())
    with pytest.raises(ValueError, match="threads"):
        engine.threads = threads
    assert engine.threads == 1


def test_a_pause_leaves_the_last_jet_and_a_bad_pause_is_refused():
    env = panel()
    engine = ConcreteEngine(env, seed=1)
    assert engine.last_jet is None
    engine.step(np.array([1.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]), SpraySettings(), 1 / 60, True, 0.05)
    jet = engine.last_jet
    engine.step(np.array([1.5, 0.3, 0.0]), np.array([-1.0, 0.2, 0.0]), SpraySettings(), 1 / 60, False, 0.05)
    again = engine.last_jet
    assert all(np.array_equal(a, b) for a, b in zip(jet, again, strict=True))
    again[3][:] = 0.0  # the caller's copy
    assert engine.last_jet[3].any()
    before = engine.totals
    for nozzle, jet_dir, dt in (([np.inf, 0, 0], [-1, 0, 0], 0.1), ([1, 0, 0], [0, 0, 0], 0.1),
                                ([1, 0, 0], [-1, 0, 0], math.nan)):
        with pytest.raises(ValueError):
            engine.step(np.asarray(nozzle, dtype=float), np.asarray(jet_dir, dtype=float), SpraySettings(), dt,
                        False, 0.05)
    assert engine.totals == before and engine.time_s == pytest.approx(2 / 60)


def test_threads_that_are_slower_give_way_to_the_serial_kernel_and_are_tried_again():
    guard = _ThreadGuard()

    def run(threaded_s, serial_s, steps):
        modes = []
        for _ in range(steps):
            modes.append(guard.use_threads)
            guard.record(threaded_s if guard.use_threads else serial_s)
        return modes

    # threads stalled by another process: after the first trial and probe, mostly serial,
    # with the serial stretches doubling between short threaded trials
    modes = run(4e-3, 0.5e-3, 3000)
    assert modes[:16] == [True] * 16 and modes[16:24] == [False] * 8
    assert sum(modes) == 16 * 5 and modes[24:40] == [True] * 16 and not any(modes[40:40 + 256])
    # a core comes free: the next trial wins, and threads run with a short serial probe now and then
    modes = run(0.3e-3, 0.5e-3, 3000)
    assert sum(modes[-2000:]) > 0.9 * 2000
