"""Shared fixtures of the whole suite."""

from __future__ import annotations

import os

import pytest


@pytest.fixture
def expected_backends() -> str:
    """Which backends this run must use: "embedded" (SQLite + in-memory) or "services"."""
    return os.environ.get("SOE_EXPECT_BACKENDS", "embedded")


@pytest.fixture(autouse=True, scope="session")
def _own_environment_store(tmp_path_factory):
    """Environments the tests build and store go to a folder of this run, not the station's
    store (the built-in cache is shared: building the tunnels again would cost minutes)."""
    previous = os.environ.get("SOE_STORE_DIR")
    os.environ["SOE_STORE_DIR"] = str(tmp_path_factory.mktemp("environment-store"))
    yield
    if previous is None:
        os.environ.pop("SOE_STORE_DIR", None)
    else:
        os.environ["SOE_STORE_DIR"] = previous


@pytest.fixture(autouse=True)
def _a_channel_layer_per_test():
    """Each test gets channel-layer objects of its own, as each server process has: every async
    test runs in an event loop of its own, and channels_redis's layer keeps one receive lock for
    the loop it was first used in, which a socket left behind by one test would hold into the
    next."""
    from channels.layers import channel_layers

    channel_layers.backends.clear()
    yield
    channel_layers.backends.clear()
