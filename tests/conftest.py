"""Shared fixtures of the whole suite."""

from __future__ import annotations

import os

import pytest


@pytest.fixture
def expected_backends() -> str:
    """Which backends this run must use: "embedded" (SQLite + in-memory) or "services"."""
    return os.environ.get("SOE_EXPECT_BACKENDS", "embedded")
