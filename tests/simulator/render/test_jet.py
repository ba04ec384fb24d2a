"""The spray jet as a trainee sees it: a cone of concrete, rebound splashing back, dust (headless)."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.controls.state import ControlState
from simulator.render.camera import Camera
from simulator.render.lights import SpotLight
from simulator.render.particles import JET, LOOKS, REBOUND, Particles, SprayView
from simulator.render.renderer import Frame, Renderer
from simulator.render.scene import SessionView
from simulator.session import Session
from tests.simulator.session_helpers import scenario_on, small_tunnel

from .conftest import SIZE, luminance, project

DT = 1 / 60
NOZZLE = np.array([1.6, 0.0, 0.0])
AXIS = np.array([-1.0, 0.0, 0.0])
HIT = np.zeros(3)
NORMAL = np.array([1.0, 0.0, 0.0])  # the panel faces +x
# beside the jet, 1.2 m off its middle: the cone runs across the picture
SIDE = Camera(position=(0.8, 1.2, 0.3)).looking_at(np.array([0.8, 0.0, 0.0]))
FLOOD = SpotLight(position=(2.5, 0.0, 1.0), direction=(-1.0, 0.0, -0.3), intensity=5.0, inner_deg=60.0,
                  outer_deg=80.0, range_m=20.0, shadows=False)


def _spray(pump_m3h: float = 20.0, rebound: float = 0.2, spraying: bool = True) -> SprayView:
    return SprayView(nozzle=NOZZLE, jet_dir=AXIS, half_angle_deg=6.0, spraying=spraying, hit_point=HIT,
                     hit_normal=NORMAL, rebound_fraction=rebound, pump_m3h=pump_m3h)


def _sprayed(pump_m3h: float = 20.0, rebound: float = 0.2, steps: int = 30, seed: int = 1) -> Particles:
    particles = Particles(seed=seed)
    for _ in range(steps):
        particles.step(DT, _spray(pump_m3h, rebound))
    return particles


def _changed(ctx, env, camera, particles) -> np.ndarray:
    """(h, w) bool: the pixels the jet's particles and volume change in ``camera``'s view."""
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(env)
    renderer.render(Frame(camera=camera, lights=[FLOOD]))
    bare = luminance(renderer.image())
    renderer.render(Frame(camera=camera, lights=[FLOOD], particles=particles))
    return np.abs(luminance(renderer.image()) - bare) > 6.0


def _along(changed: np.ndarray, camera, a, b, shares) -> list[bool]:
    """For each share s of the way from a to b (3,) m: does the jet cover the pixels there (at
    least half of the 5 x 5 around it; lumps of concrete before rock can match its shade)?"""
    hits = []
    for s in shares:
        row, col = project(camera, np.asarray(a) + s * (np.asarray(b) - np.asarray(a)))
        hits.append(bool(changed[row - 2:row + 3, col - 2:col + 3].mean() >= 0.5))
    return hits


def _across(changed: np.ndarray, camera, point) -> int:
    """Changed pixels in the picture's column through ``point`` (3,): the jet's width there."""
    row, col = project(camera, point)
    return int(changed[max(row - 40, 0):row + 40, col].sum())


def test_the_jet_fills_a_widening_cone_from_the_nozzle_to_the_rock(ctx, panel):
    changed = _changed(ctx, panel, SIDE, _sprayed())
    shares = np.linspace(0.08, 0.92, 22)
    along = _along(changed, SIDE, NOZZLE, HIT, shares)
    assert all(along), f"gaps in the jet at {[round(s, 2) for s, hit in zip(shares, along, strict=True) if not hit]}"
    near = _across(changed, SIDE, NOZZLE + 0.25 * (HIT - NOZZLE))
    far = _across(changed, SIDE, NOZZLE + 0.75 * (HIT - NOZZLE))
    # the cone's 6° half-angle: 0.05 m across a quarter of the way, 0.15 m three quarters
    assert far > 1.8 * near > 0


def test_more_pump_rate_draws_more_and_denser_concrete(ctx, panel):
    low, high = _sprayed(pump_m3h=8.0), _sprayed(pump_m3h=24.0)
    assert high.count(JET) > 2.5 * low.count(JET)
    assert high.draw_arrays()[1][high.kind[high.alive] == JET].mean() > \
        low.draw_arrays()[1][low.kind[low.alive] == JET].mean()
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    darkening = []
    for particles in (low, high):
        # seen against the lit panel from behind the nozzle, concrete in the way hides the rock
        camera = Camera(position=(2.6, 0.45, 0.25)).looking_at(np.array([0.0, 0.0, 0.0]))
        renderer.render(Frame(camera=camera, lights=[FLOOD]))
        bare = luminance(renderer.image())
        renderer.render(Frame(camera=camera, lights=[FLOOD], particles=particles))
        row, col = project(camera, NOZZLE + 0.6 * (HIT - NOZZLE))
        window = (slice(row - 3, row + 4), slice(col - 3, col + 4))
        darkening.append(float(np.abs(luminance(renderer.image())[window] - bare[window]).mean()))
    assert darkening[1] > 1.3 * darkening[0] > 0


def test_rebound_splashes_back_off_the_rock_at_the_rebound_rate():
    none = _sprayed(rebound=0.0)
    assert none.count(REBOUND) == 0
    some, more = _sprayed(rebound=0.1, steps=20), _sprayed(rebound=0.3, steps=20)
    assert 2.4 < more.count(REBOUND) / some.count(REBOUND) < 3.6
    rebound = more.alive & (more.kind == REBOUND)
    assert (more.velocity[rebound] @ NORMAL > 0.0).all(), "a rebound lump flies into the rock"
    before = more.position @ NORMAL
    more.step(DT, None)
    still = rebound & more.alive
    assert still.sum() > 0.8 * rebound.sum()
    assert (more.position[still] @ NORMAL > before[still]).all(), "rebound lumps do not move away from the rock"


def test_everything_is_gone_a_lifetime_after_the_spray_stops():
    particles = _sprayed(rebound=0.3)
    assert particles.count(JET) and particles.count(REBOUND)
    for _ in range(int(0.5 / DT)):
        particles.step(DT, _spray(spraying=False))
    assert particles.count(JET) == 0 and particles.spray is None
    longest = max(look.life_s for look in LOOKS.values()) * 1.4  # a puff lives up to 1.4 looks
    for _ in range(int(longest / DT)):
        particles.step(DT, None)
    assert not particles.alive.any()


def test_the_same_seed_gives_the_same_particles():
    a, b = _sprayed(seed=5), _sprayed(seed=5)
    for x, y in zip(a.draw_arrays(), b.draw_arrays(), strict=True):
        assert np.array_equal(x, y)
    assert not np.array_equal(a.draw_arrays()[0], _sprayed(seed=6).draw_arrays()[0])


@pytest.fixture(scope="module")
def spraying_session():
    """A session on the small tunnel, boom lifted towards the face, spraying for a second."""
    env = small_tunnel()
    session = Session(scenario_on(env, target_thickness_mm=30), environment=env)
    view = SessionView(session)
    for _ in range(90):
        view.observe(session.step(ControlState(axes={"boom_lift": 0.5})))
    results = [session.step(ControlState(buttons={"spray"})) for _ in range(60)]
    for result in results:
        view.observe(result)
    yield session, view, results[-1]
    session.close()


def test_a_spraying_session_shows_its_jet_and_its_real_rebound(ctx, spraying_session):
    session, view, last = spraying_session
    split = last.split
    spray = view.particles.spray
    assert spray is not None and spray.pump_m3h == session.settings.pump_m3h
    off_rock = (split.rebound_m3 - split.missed_m3 - split.blocked_m3) / split.sprayed_m3
    assert spray.rebound_fraction == pytest.approx(off_rock) and off_rock > 0.0
    assert np.asarray(spray.hit_normal) @ np.asarray(last.jet_dir) < 0.0  # the rock faces the nozzle
    nozzle, hit = view.latest.nozzle, view.latest.hit
    middle = (nozzle + hit) / 2
    side = np.cross(view.latest.jet_dir, (0.0, 0.0, 1.0))
    camera = Camera(position=tuple(middle + 2.0 * side / np.linalg.norm(side))).looking_at(middle)
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(session.env, session.assessed)
    frame = view.frame(camera, hud=False, overlay=False)
    renderer.render(Frame(**{**vars(frame), "particles": None}))
    bare = luminance(renderer.image())
    renderer.render(frame)
    changed = np.abs(luminance(renderer.image()) - bare) > 6.0
    along = _along(changed, camera, nozzle, hit, np.linspace(0.1, 0.85, 16))
    assert sum(along) >= 15, f"the jet shows on {sum(along)} of 16 points from the nozzle to the rock"
    assert view.particles.count(REBOUND) > 0


def test_stopping_the_spray_clears_the_jet_and_its_splash(ctx, spraying_session):
    session, view, _ = spraying_session
    for _ in range(int(2.5 / session.dt)):
        view.observe(session.step(ControlState()))
    assert view.particles.count(JET) == 0 and view.particles.count(REBOUND) == 0
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(session.env, session.assessed)
    camera = Camera(position=tuple(view.latest.nozzle + (0.0, -1.0, 0.5))).looking_at(view.latest.nozzle)
    renderer.render(view.frame(camera, hud=False))
    assert not renderer.jet.volume_drawn
