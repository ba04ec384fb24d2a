"""numba's machine code is kept per version of the simulator's sources."""

from __future__ import annotations

import os
import time

import numpy as np

from simulator import compiled_cache


def _tree(root, text):
    (root / "pkg").mkdir(parents=True, exist_ok=True)
    (root / "pkg" / "model.py").write_text(text)
    (root / "pkg" / "kernels.py").write_text("from pkg.model import curve\n")
    return root / "pkg"


def test_a_change_to_any_source_gives_another_cache_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("SOE_NUMBA_BASE", str(tmp_path / "numba"))
    package = _tree(tmp_path, "def curve(x):\n    return x * x\n")
    before = compiled_cache.cache_folder(package)
    assert compiled_cache.cache_folder(package) == before  # stable while nothing changes
    (package / "model.py").write_text("def curve(x):\n    return x * x * x\n")  # only the inlined module
    assert compiled_cache.cache_folder(package) != before
    assert compiled_cache.cache_folder(package).parent == tmp_path / "numba"


def test_installing_prunes_folders_of_other_sources_left_unused(tmp_path, monkeypatch):
    monkeypatch.setenv("SOE_NUMBA_BASE", str(tmp_path / "numba"))
    import numba

    # install() repoints numba; put this process's settings back afterwards
    monkeypatch.setenv("NUMBA_CACHE_DIR", os.environ.get("NUMBA_CACHE_DIR", ""))
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    old, recent = tmp_path / "numba" / "old", tmp_path / "numba" / "recent"
    old.mkdir(parents=True)
    recent.mkdir()
    day_ago = time.time() - compiled_cache.STALE_S - 60
    os.utime(old, (day_ago, day_ago))
    package = _tree(tmp_path, "X = 1\n")
    folder = compiled_cache.install(package)
    assert folder.is_dir() and os.environ["NUMBA_CACHE_DIR"] == str(folder)
    assert not old.exists() and recent.exists()


def test_the_simulators_kernels_cache_in_the_folder_of_its_sources():
    import simulator
    from simulator.environment.geometry import edge_lengths

    folder = compiled_cache.cache_folder(compiled_cache.Path(simulator.__file__).resolve().parent)
    assert os.environ["NUMBA_CACHE_DIR"] == str(folder)
    edge_lengths(np.zeros((2, 3)), np.array([0, 1, 2], dtype=np.int64), np.array([1, 0], dtype=np.int32))
    assert any(folder.rglob("*edge_lengths*.nbi"))
