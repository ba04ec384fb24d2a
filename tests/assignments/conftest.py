"""Fixtures of the assignments tests that need the LMS's world of two companies."""

from __future__ import annotations

import pytest

from tests.lms.factories import World, two_companies


@pytest.fixture
def world(db, settings, tmp_path) -> World:
    settings.MEDIA_ROOT = tmp_path / "media"
    return two_companies()
