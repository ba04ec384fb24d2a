"""The deposit candidates kept from step to step give the deposit of candidates gathered afresh."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.concrete.engine import ConcreteEngine
from simulator.concrete.model import SpraySettings

from .meshes import tunnel


def _spray(entries: int | None, monkeypatch):
    import simulator.concrete.engine as engine_module

    if entries is not None:
        monkeypatch.setattr(engine_module, "CANDIDATE_CACHE", entries)
    env = tunnel()
    engine = ConcreteEngine(env, rays=512, seed=6)
    splits = []
    for i in range(80):
        nozzle = np.array([-1.2, 1.5 + 0.02 * i, 1.4 + 0.3 * math.sin(0.1 * i)])
        splits.append(engine.step(nozzle, np.array([-1.0, 0.05, 0.2]), SpraySettings(pump_m3h=25.0), 1 / 30, True,
                                  0.05))
    return env, engine, splits


@pytest.mark.parametrize("entries", [0, 200])
def test_kept_candidates_deposit_the_same_bits_as_gathering_them_each_step(entries, monkeypatch):
    env, engine, splits = _spray(None, monkeypatch)
    kept = int((engine._cand_start >= 0).sum())
    assert kept > 0 and engine._cand_used[0] < len(engine._cand_pool)
    # no room at all (every triangle gathered afresh each step), or room for a few triangles
    small_env, small, small_splits = _spray(entries, monkeypatch)
    assert int((small._cand_start >= 0).sum()) < kept
    assert np.array_equal(env.thickness, small_env.thickness)
    assert engine.totals == small.totals
    assert [repr(a) for a in splits] == [repr(b) for b in small_splits]
