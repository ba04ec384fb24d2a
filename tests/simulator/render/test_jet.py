"""The spray jet as a trainee sees it: a cone of concrete, rebound splashing back, dust (headless)."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.controls.state import ControlState
from simulator.render.camera import Camera
from simulator.render.lights import SpotLight
from simulator.render.particles import (
    DUST,
    JET,
    LOOKS,
    MIST,
    REBOUND,
    REBOUND_LUMPS,
    Particles,
    SprayView,
)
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
# behind the nozzle and off to the side: the lit panel is behind all of the jet
OBLIQUE = Camera(position=(2.6, 0.8, 0.3)).looking_at(np.array([0.7, 0.0, 0.0]))
FLOOD = SpotLight(position=(2.5, 0.0, 1.0), direction=(-1.0, 0.0, -0.3), intensity=5.0, inner_deg=60.0,
                  outer_deg=80.0, range_m=20.0, shadows=False)


def _spray(pump_m3h: float = 20.0, rebound: float = 0.2, spraying: bool = True, aggregate_m: float = 0.008,
           axis=AXIS, nozzle=NOZZLE) -> SprayView:
    return SprayView(nozzle=nozzle, jet_dir=axis, half_angle_deg=6.0, spraying=spraying, hit_point=HIT,
                     hit_normal=NORMAL, rebound_fraction=rebound, pump_m3h=pump_m3h, aggregate_m=aggregate_m)


def _sprayed(pump_m3h: float = 20.0, rebound: float = 0.2, steps: int = 30, seed: int = 1, capacity: int = 8000,
             floor_z: float = 0.0, **spray) -> Particles:
    particles = Particles(capacity=capacity, seed=seed)
    particles.floor_z = floor_z
    for _ in range(steps):
        particles.step(DT, _spray(pump_m3h, rebound, **spray))
    return particles


@pytest.fixture(scope="module")
def renderer(ctx, panel_env):
    """One renderer of the (never sprayed) panel for the tests that only add particles."""
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel_env)
    return renderer


def _shot(renderer, camera, particles) -> np.ndarray:
    """(h, w) luminance of the panel seen by ``camera`` with ``particles`` (or none)."""
    renderer.render(Frame(camera=camera, lights=[FLOOD], particles=particles))
    return luminance(renderer.image())


def _pump_off() -> Particles:
    """The trigger held for half a second with the pump stopped."""
    return _sprayed(pump_m3h=0.0)


def _along(changed: np.ndarray, camera, a, b, shares) -> list[bool]:
    """For each share s of the way from a to b (3,) m: does the jet cover the pixels there (at
    least half of the 5 x 5 around it)?"""
    hits = []
    for s in shares:
        row, col = project(camera, np.asarray(a) + s * (np.asarray(b) - np.asarray(a)))
        hits.append(bool(changed[row - 2:row + 3, col - 2:col + 3].mean() >= 0.5))
    return hits


def _window(image: np.ndarray, camera, point, half: int = 3) -> np.ndarray:
    row, col = project(camera, point)
    return image[row - half:row + half + 1, col - half:col + half + 1]


def test_nothing_is_drawn_while_the_pump_is_off(renderer):
    off = _pump_off()
    assert not off.alive.any() and off.spray is None
    assert np.array_equal(_shot(renderer, OBLIQUE, off), _shot(renderer, OBLIQUE, None))
    assert not renderer.jet.volume_drawn and renderer.jet.sprites_drawn == 0


def test_the_jet_shows_all_the_way_from_the_nozzle_to_the_rock(renderer):
    off = _shot(renderer, OBLIQUE, _pump_off())
    changed = np.abs(_shot(renderer, OBLIQUE, _sprayed()) - off) > 6.0
    shares = np.linspace(0.05, 0.95, 24)
    along = _along(changed, OBLIQUE, NOZZLE, HIT, shares)
    assert all(along), f"gaps in the jet at {[round(s, 2) for s, hit in zip(shares, along, strict=True) if not hit]}"


def test_the_faint_volume_alone_shows_the_cone_denser_with_the_pump_rate(renderer):
    """With no lumps at all (a pool of none), the volume still shows the stream over the rock,
    darker at a higher pump rate, and never hides the rock behind it."""
    off = _shot(renderer, OBLIQUE, _pump_off())
    shares = np.linspace(0.05, 0.95, 24)
    darkening = {}
    for pump in (10.0, 25.0):
        volume = _sprayed(pump_m3h=pump, steps=2, capacity=0)
        assert not volume.alive.any() and volume.spray is not None
        image = _shot(renderer, OBLIQUE, volume)
        assert renderer.jet.volume_drawn and renderer.jet.sprites_drawn == 0
        along = _along(np.abs(image - off) > 6.0, OBLIQUE, NOZZLE, HIT, shares)
        assert sum(along) >= 22, f"the volume shows on {sum(along)} of 24 points at {pump:g} m³/h"
        points = [NOZZLE + s * (HIT - NOZZLE) for s in (0.3, 0.6, 0.85)]
        darkening[pump] = np.array([(_window(off, OBLIQUE, p) - _window(image, OBLIQUE, p)).mean() for p in points])
        behind = np.array([_window(off, OBLIQUE, p).mean() for p in points])
        assert (darkening[pump] < 0.85 * behind).all(), "the volume hides the rock like a solid"
    assert (darkening[25.0] > 1.2 * darkening[10.0]).all() and (darkening[10.0] > 0).all()


def test_the_lumps_show_in_front_of_the_volume(renderer):
    """Close by, the stream is grainy with lumps of concrete, not a smooth veil: the lumps in
    the cone are drawn over the volume, not hidden behind its front."""
    lumps, veil = _shot(renderer, SIDE, _sprayed(pump_m3h=25.0)), _shot(renderer, SIDE, _sprayed(pump_m3h=25.0, capacity=0))
    for s in (0.3, 0.5, 0.7):
        point = NOZZLE + s * (HIT - NOZZLE)
        speckle = np.abs(_window(lumps, SIDE, point, 4) - _window(veil, SIDE, point, 4))
        assert speckle.mean() > 8.0 and (speckle > 15.0).mean() > 0.2, \
            f"no lumps to be seen {s:.0%} of the way to the rock"


def test_the_cone_widens_from_the_nozzle_to_the_rock(renderer):
    changed = np.abs(_shot(renderer, SIDE, _sprayed()) - _shot(renderer, SIDE, _pump_off())) > 6.0

    def across(point) -> int:  # changed pixels in the picture's column through point
        row, col = project(SIDE, point)
        return int(changed[max(row - 40, 0):row + 40, col].sum())

    near, far = across(NOZZLE + 0.25 * (HIT - NOZZLE)), across(NOZZLE + 0.75 * (HIT - NOZZLE))
    # the cone's 6° half-angle and the 50 mm bore: 0.13 m across a quarter of the way, 0.3 m at three quarters
    assert far > 1.8 * near > 0


def test_more_pump_rate_draws_more_bigger_lumps_and_hides_more_of_the_rock(renderer):
    low, high = _sprayed(pump_m3h=8.0), _sprayed(pump_m3h=24.0)
    assert high.count(JET) / low.count(JET) == pytest.approx(3.0, rel=0.1)

    def jet_sizes(particles):
        return particles.draw_arrays()[1][particles.kind[particles.alive] == JET]

    assert jet_sizes(high).mean() / jet_sizes(low).mean() == pytest.approx(3.0 ** (1 / 3), rel=0.02)
    # seen against the lit panel, concrete in the way hides the rock, more of it the more there is
    bare = _shot(renderer, OBLIQUE, _pump_off())
    points = [NOZZLE + s * (HIT - NOZZLE) for s in (0.45, 0.6, 0.75, 0.9)]
    darkening = []
    for particles in (low, high):
        image = _shot(renderer, OBLIQUE, particles)
        darkening.append(np.array([np.abs(_window(image, OBLIQUE, p) - _window(bare, OBLIQUE, p)).mean()
                                   for p in points]))
    assert (darkening[1] > 1.3 * darkening[0]).all() and (darkening[0] > 0).all()


def test_lumps_are_the_size_of_the_aggregate_and_as_many_as_its_volume_makes():
    fine, coarse = _sprayed(aggregate_m=0.008), _sprayed(aggregate_m=0.016)
    for particles in (fine, coarse):
        jet = particles.kind[particles.alive] == JET
        size = particles.draw_arrays()[1][jet]
        aggregate = particles.spray.aggregate_m
        # each lump is its stone in a coat of paste: bigger than the stone, not twice as big
        assert (size > aggregate).all() and (size < 2.0 * aggregate).all()
    # twice the aggregate: eight times the volume a lump stands for, so an eighth as many
    assert fine.count(JET) / coarse.count(JET) == pytest.approx(8.0, rel=0.15)
    with pytest.raises(ValueError, match="aggregate_m"):
        _spray(aggregate_m=8.0)  # millimetres, not metres


def test_rebound_splashes_back_off_the_rock_at_the_rebound_share():
    none = _sprayed(rebound=0.0)
    assert none.count(REBOUND) == 0
    # the invert far below, so that no lump lands in the third of a second counted
    some, more = (_sprayed(rebound=share, steps=20, floor_z=-10.0) for share in (0.1, 0.3))
    assert more.count(REBOUND) / some.count(REBOUND) == pytest.approx(3.0, rel=0.05)
    # the lumps in the air stand for the reported share of what the pump sent
    pumped_m3 = 20.0 / 3600.0 * 20 * DT
    splashed_m3 = more.count(REBOUND) * REBOUND_LUMPS * more.spray.lump_m3
    assert splashed_m3 == pytest.approx(0.3 * pumped_m3, rel=0.05)
    rebound = more.alive & (more.kind == REBOUND)
    new = rebound & (more.age == 0.0)  # emitted this step, where they start
    assert new.any() and (np.linalg.norm(more.position[new] - HIT, axis=1) < 0.2).all(), \
        "rebound starts away from the hit"
    assert (more.velocity[rebound] @ NORMAL > 0.0).all(), "a rebound lump flies into the rock"
    before = more.position @ NORMAL
    more.step(DT, None)
    still = rebound & more.alive
    assert still.sum() > 0.8 * rebound.sum()
    assert (more.position[still] @ NORMAL > before[still]).all(), "rebound lumps do not move away from the rock"


def test_a_glancing_jet_splashes_on_away_from_the_nozzle():
    """At 45° to the rock, rebound glances off forwards (around the mirrored jet), not back
    at the nozzle."""
    axis = np.array([-1.0, 1.0, 0.0]) / np.sqrt(2.0)
    particles = _sprayed(rebound=0.3, steps=20, axis=axis, nozzle=HIT - 1.6 * axis, floor_z=-10.0)
    rebound = particles.alive & (particles.kind == REBOUND)
    velocity = particles.velocity[rebound]
    assert rebound.sum() > 100
    assert (velocity @ NORMAL > 0.0).all()
    # the nozzle is towards -y: most of the splash goes on towards +y
    assert velocity[:, 1].mean() > 0.3 * np.abs(velocity[:, 1]).mean(), "rebound heads back towards the nozzle"


def test_dust_puffs_up_at_the_impact_and_fades_away(renderer):
    """A haze of dust and mist rises around the hit point while spraying and fades out over a
    few seconds after the spray stops: seen from the side against the dark beyond the panel."""
    particles = _sprayed(rebound=0.0)
    haze = particles.alive & ((particles.kind == DUST) | (particles.kind == MIST))
    assert haze.sum() > 10
    assert np.median(np.linalg.norm(particles.position[haze] - HIT, axis=1)) < 0.5
    assert (particles.position[haze] @ NORMAL > 0.0).mean() > 0.9, "the haze is inside the rock"
    bare = _shot(renderer, SIDE, None)
    haze_seen = []  # how much the picture changes, the jet and its volume gone
    for seconds in (0.5, 2.0, 6.0):
        while particles.time_s < 0.5 + seconds:
            particles.step(DT, None)
        haze_seen.append(float(np.abs(_shot(renderer, SIDE, particles) - bare).mean()))
        assert particles.count(JET) == 0 and not renderer.jet.volume_drawn
    assert haze_seen[0] > 1.5 * haze_seen[1] > 0.0, f"the haze does not fade: {haze_seen}"
    assert haze_seen[2] == 0.0 and not particles.alive.any()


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
