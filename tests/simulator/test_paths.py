"""The cache folder and the folders inside it follow $SOE_CACHE_DIR and $SOE_STORE_DIR."""

from __future__ import annotations

from pathlib import Path

from simulator import paths


def test_the_cache_folder_defaults_to_the_home_cache(monkeypatch):
    monkeypatch.delenv("SOE_CACHE_DIR", raising=False)
    monkeypatch.delenv("SOE_STORE_DIR", raising=False)
    root = Path.home() / ".cache" / "soe"
    assert paths.cache_root() == root
    assert paths.environments_dir() == root / "environments"
    assert paths.store_dir() == root / "environments" / "by-hash"
    assert paths.numba_dir() == root / "numba"


def test_the_folders_follow_the_environment_variables(tmp_path, monkeypatch):
    monkeypatch.setenv("SOE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("SOE_STORE_DIR", raising=False)
    assert paths.environments_dir() == tmp_path / "cache" / "environments"
    assert paths.store_dir() == tmp_path / "cache" / "environments" / "by-hash"
    assert paths.numba_dir() == tmp_path / "cache" / "numba"
    monkeypatch.setenv("SOE_STORE_DIR", str(tmp_path / "store"))
    assert paths.store_dir() == tmp_path / "store"
    assert paths.environments_dir() == tmp_path / "cache" / "environments"
