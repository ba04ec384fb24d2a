"""A small tunnel for the robot tests (16 m horseshoe, 0.2 m spacing: about 12,000 vertices)."""

from __future__ import annotations

import pytest

from simulator.environment.mesh import Environment
from simulator.environment.procedural import horseshoe_tunnel


@pytest.fixture(scope="module")
def tunnel() -> Environment:
    return Environment.from_surface(horseshoe_tunnel(length=16.0, spacing=0.2, seed=3))


@pytest.fixture
def fresh_tunnel(tunnel) -> Environment:
    env = tunnel.copy()
    env.reset_concrete()
    return env
