"""Shared fixtures of the session tests: a small tunnel and scenarios on it."""

from __future__ import annotations

from functools import cache

from simulator.environment.mesh import Environment
from simulator.environment.procedural import horseshoe_tunnel
from simulator.scenario import Scenario, validate_scenario


@cache
def small_tunnel() -> Environment:
    """A 20 m horseshoe drift at 0.15 m spacing (about 22,000 vertices): long enough for the
    robot to stand in it with its boom folded, small enough to spray on quickly."""
    return Environment.from_surface(horseshoe_tunnel(length=20.0, spacing=0.15, seed=3))


def scenario_on(env: Environment, **fields) -> Scenario:
    """A scenario on ``env`` (named by its content hash) with ``fields`` set."""
    return validate_scenario({"environment": env.content_hash, **fields})
