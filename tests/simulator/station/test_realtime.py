"""Real time in the practice and station loops: the simulation keeps to the wall clock in fixed
steps whatever the frame rate, and says so on the HUD when frames drop or it falls behind.

No window: the loops run with a fake frame clock, a renderer that takes as long as the test
says (it moves the clock on), a session that counts its fixed steps, and stand-ins for the
scene and cameras."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from simulator.controls.state import ControlState
from simulator.render.hud import HudState
from simulator.render.scene import WARNING_TEXT
from simulator.station import practice
from simulator.station.practice import (
    CATCH_UP_S,
    FramePacer,
    PracticeApp,
    PracticeOptions,
    catch_up_steps,
)
from simulator.station.window import StationWindow

DT = 1 / 60  # the default scenario's step


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Result:
    def __init__(self, ended: bool) -> None:
        self.ended = ended


class CountingSession:
    """Fixed steps of DT; ends itself at ``end_s``; remembers the wall time of each step."""

    env = assessed = None
    scenario = SimpleNamespace(assessed_region="left_wall")  # what the thickness overlay judges

    def __init__(self, clock: Clock, end_s: float) -> None:
        self.dt, self.steps, self.clock, self.end_s = DT, 0, clock, end_s
        self.ended = False
        self.stepped_at: list[float] = []

    @property
    def time_s(self) -> float:
        return self.steps * self.dt

    def step(self, controls: ControlState) -> Result:
        assert isinstance(controls, ControlState)
        self.steps += 1
        self.stepped_at.append(self.clock.now)
        self.ended = self.time_s >= self.end_s - 1e-9
        return Result(self.ended)

    def close(self) -> None:
        pass


class View:
    def __init__(self, session, particles_seed=0) -> None:
        pass

    def observe(self, result, device_lost=False) -> None:
        pass

    def focus(self) -> None:
        return None


class Rig:
    drives_camera = False

    def __init__(self, mode: str = "tracking") -> None:
        self.mode, self.aspect = mode, 1.0

    def settle(self, focus, seconds) -> None:
        pass

    def next_mode(self) -> None:
        pass


class Renderer:
    def set_environment(self, env, assessed) -> None:
        pass


class LostRemote:
    loss_reason = "/dev/ttyUSB0 unplugged or failed; reconnecting"

    def poll(self) -> ControlState:
        return ControlState.lost()

    def close(self) -> None:
        pass


@pytest.fixture(autouse=True)
def no_scene(monkeypatch):
    monkeypatch.setattr(practice, "SessionView", View)
    monkeypatch.setattr(practice, "CameraRig", Rig)


def _windowless(app, clock: Clock, frame_s: float, device=None):
    """Make ``app`` run without a window: every frame drawn takes ``frame_s`` on ``clock``."""
    app.clock = clock
    app.frames_drawn = 0

    def open_() -> None:
        app.pygame, app.renderer = None, Renderer()
        app.device = device if device is not None else LostRemote()

    def draw(frame_dt, controls, capture=None) -> None:
        app.frames_drawn += 1
        clock.now += frame_s

    app.open, app.draw, app.events = open_, draw, lambda: True
    app.close = lambda: None
    return app


class SlowPractice(PracticeApp):
    def _finish(self) -> None:
        self.results = {}


def _practice(clock: Clock, frame_s: float, end_s: float):
    app = SlowPractice(lambda: CountingSession(clock, end_s), "none",
                       PracticeOptions(results_s=0.0))
    return _windowless(app, clock, frame_s)


@pytest.mark.parametrize("frame_s", [0.01, 1 / 7, 0.5, CATCH_UP_S])
def test_practice_keeps_real_time_with_a_slow_renderer(frame_s):
    clock = Clock()
    app = _practice(clock, frame_s, end_s=6.0)
    started = clock.now
    assert app.run() == 0
    session = app.session
    assert session.time_s == pytest.approx(6.0)
    # every step ran no later than real time asked for it, and at most one frame late
    for i, wall in enumerate(session.stepped_at, start=1):
        assert wall - started == pytest.approx(i * DT, abs=frame_s + DT)
    assert app.pacer.behind_s == 0.0 and not app.pacer.too_slow
    assert app.frames_drawn == pytest.approx(6.0 / frame_s, abs=2)  # slow frames: fewer, not slower
    notes = app.hud_notes(HudState())
    if frame_s > DT:
        assert app.pacer.dropped_frames == pytest.approx(session.steps - app.frames_drawn, abs=1)
        assert notes.extra == (f"frames      {1 / frame_s:.0f}/s", f"dropped     {app.pacer.dropped_frames}")
    else:
        assert app.pacer.dropped_frames == 0 and notes.extra == ()
    assert not any("too slow" in text for text in notes.warnings)


def test_frames_slower_than_the_catch_up_cap_fall_behind_in_the_open():
    clock = Clock()
    frame_s = 2 * CATCH_UP_S  # half the frame rate the cap keeps real time at
    app = _practice(clock, frame_s, end_s=6.0)
    started = clock.now
    app.run()
    wall = app.session.stepped_at[-1] - started
    assert app.session.time_s == pytest.approx(6.0)
    assert wall == pytest.approx(2 * 6.0, abs=frame_s + DT)  # half real time
    assert app.pacer.behind_s == pytest.approx(wall - app.session.time_s, abs=CATCH_UP_S + DT)
    assert app.pacer.too_slow
    warnings = app.hud_notes(HudState()).warnings
    assert any(text.startswith("too slow for real time") for text in warnings)


def test_the_lost_remote_banner_says_why():
    clock = Clock()
    app = _practice(clock, 0.05, end_s=0.2)
    app.run()
    hud = HudState(warnings=(WARNING_TEXT["device_lost"],))
    assert app.hud_notes(hud).warnings == (
        f"{WARNING_TEXT['device_lost']}; /dev/ttyUSB0 unplugged or failed; reconnecting",)


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_the_station_window_keeps_real_time_times_its_speed_with_a_slow_renderer(speed):
    clock = Clock()
    window = _windowless(StationWindow("none", size=(320, 240), speed=speed, on_quit=lambda: None),
                         clock, 1 / 7)
    window.open()
    session = CountingSession(clock, 4.0)
    started = clock.now
    assert window.run_session(session, controls=ControlState.neutral, step=session.step,
                              poll=lambda: None) is None
    assert session.time_s == pytest.approx(4.0)
    assert session.stepped_at[-1] - started == pytest.approx(4.0 / speed, abs=1 / 7 + DT)
    assert window.pacer.behind_s == 0.0


def test_a_stall_is_caught_up_and_a_display_a_little_slow_is_no_news():
    pacer = FramePacer(DT, catch_up_steps(DT))
    steps = sum(pacer.due(1 / 60) for _ in range(60)) + pacer.due(0.4)  # a 0.4 s hitch
    steps += sum(pacer.due(1 / 60) for _ in range(60))
    assert steps * DT == pytest.approx(pacer.wall_s, abs=DT)  # all of it caught up
    assert pacer.behind_s == 0.0 and not pacer.too_slow
    display = FramePacer(DT, catch_up_steps(DT))
    for _ in range(60 * 30):  # 30 s on a 59.94 Hz display
        display.due(1 / 59.94)
    assert 0 < display.dropped_frames <= 2 and not display.dropping


def test_speed_zero_runs_its_steps_every_frame_unpaced():
    pacer = FramePacer(DT, 20, speed=0.0)
    assert [pacer.due(dt) for dt in (0.0, 0.5, 0.001)] == [20, 20, 20]
    assert pacer.behind_s == 0.0 and pacer.dropped_frames == 0 and not pacer.dropping
