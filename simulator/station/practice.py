"""Practice mode: a free session in a real window, with the HUD, pause, reset and a results screen.

The window is an SDL2 window through pygame (the library the keyboard and gamepad devices read
their events from) with an OpenGL 3.3 core context that moderngl draws into. The session runs
in fixed steps of ``session.dt`` against the wall clock whatever the frame rate
(:class:`FramePacer`): each frame runs the steps the time since the last frame asks for, so
slow frames mean fewer frames drawn, never a slower simulation, up to :data:`CATCH_UP_S` of
simulated time per frame. Below that frame rate the session falls behind real time and the
HUD says so ("too slow"); the HUD also shows the frame rate while frames are dropped. When
the session ends — its own ending
conditions, the remote's end button (Esc on the keyboard), ``--duration`` — the results screen
shows the statistics and the thickness map until a key is pressed.

Keys besides the device's own: P pause, F5 reset (a fresh session), F1 thickness overlay,
F2 next stereo mode, Tab next fixed viewpoint; the device's camera button (C) cycles the
camera modes. Hold the right mouse button to fly the free camera (mouse look, W A S D, Q / E
down / up: those keys leave the machine alone meanwhile); in map mode drag to look and click
the floor to walk there.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from simulator.controls.mapping import Mapping
from simulator.controls.state import MACHINE_AXES, ControlState
from simulator.i18n import gettext as _
from simulator.render.cameras import CameraRig, ViewInput
from simulator.render.gl import RenderError, check_errors
from simulator.render.hud import HudState
from simulator.render.renderer import Renderer
from simulator.render.scene import WARNING_TEXT, SessionView, overlay_region
from simulator.render.stereo import StereoMode
from simulator.station.results import results_lines, results_screen, write_results

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

# The most simulated time one frame may run, s: 60 steps of 1/60 s. Real time holds down to
# 1 / CATCH_UP_S = 1 frame per second, which a software-rendered window on a busy CPU-only
# machine can fall to; below it the session is judged too slow, as nobody steers a boom at
# less. The cap keeps a stall, or steps dearer than real time, from growing into ever longer
# frames.
CATCH_UP_S = 1.0
SHOW_S = 3.0  # the HUD shows dropped frames / falling behind for this long (wall s) after the last
DROPPING_SHARE = 0.9  # frames count as dropping below this share of the step rate
FLY_KEYS = {"w": (1, 0, 0), "s": (-1, 0, 0), "d": (0, 1, 0), "a": (0, -1, 0), "e": (0, 0, 1),
            "q": (0, 0, -1)}
CLICK_SLOP_PX = 4  # a press and release closer than this is a click, not a drag
GL_BACK_LEFT, GL_BACK_RIGHT = 0x0402, 0x0403


class PracticeError(RuntimeError):
    """Practice mode cannot start (no display, no device, no OpenGL 3.3)."""


@dataclass(frozen=True)
class KeyPress:
    """A scripted key hold: ``key`` (pygame name) down at ``start_s``, up at ``end_s`` (session time)."""

    key: str
    start_s: float
    end_s: float

    @classmethod
    def parse(cls, text: str) -> KeyPress:
        """``KEY@START:END`` (seconds), e.g. ``space@0.5:3``."""
        try:
            key, span = text.rsplit("@", 1)
            start, end = (float(v) for v in span.split(":"))
        except ValueError:
            raise ValueError(f"bad key press {text!r}; write KEY@START:END, e.g. space@0.5:3") from None
        if not key or not 0 <= start < end:
            raise ValueError(f"bad key press {text!r}: needs a key and 0 <= START < END")
        return cls(key, start, end)


@dataclass
class PracticeOptions:
    """Window and session options of practice mode.

    size : window (width, height) px; stereo : presentation mode; camera : starting camera mode;
    duration_s : end the session after this much simulated time (None: its own conditions);
    results_s : close the results screen by itself after this many seconds (None: wait for a
    key); presses : scripted key holds (demos, tests); out_dir : where the results go
    (results.json, thickness_map.png and results_screen.png, the window as the results screen
    showed it; None: a temporary folder); seed : session seed; mapping : the device's mapping
    (of the device's kind; None: the shipped one).
    """

    size: tuple[int, int] = (1280, 720)
    stereo: StereoMode = StereoMode.MONO
    camera: str = "tracking"
    duration_s: float | None = None
    results_s: float | None = None
    presses: tuple[KeyPress, ...] = ()
    out_dir: Path | None = None
    seed: int = 0
    overlay: bool = True
    eye_separation_m: float | None = None
    focal_m: float | None = None
    mapping: Mapping | None = None
    frames: int = field(default=0, init=False)  # frames drawn so far


def _draw_buffer_function():
    """glDrawBuffer from the system's libGL (for quad-buffer stereo), or None."""
    name = ctypes.util.find_library("GL") or "libGL.so.1"
    try:
        function = ctypes.CDLL(name).glDrawBuffer
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_uint]
    return function


def catch_up_steps(dt: float, speed: float = 1.0) -> int:
    """The most fixed steps of ``dt`` s one frame may run: :data:`CATCH_UP_S` of wall time at
    ``speed`` simulated seconds per wall-clock second."""
    return max(1, int(CATCH_UP_S * speed / dt + 1e-9))


@dataclass
class FramePacer:
    """How many fixed steps each frame runs so that simulated time keeps to the wall clock.

    dt : the session's fixed step, s; max_steps : the most steps one frame may run (the
    catch-up cap); speed : simulated seconds per wall-clock second (0: ``max_steps`` every
    frame, as fast as the machine goes, nothing paced).

    The steps are always whole steps of ``dt`` fed to the session one by one, so the session
    stays a pure function of its controls per step whatever the frame rate. Time the wall
    clock asks for beyond ``max_steps`` (and one frame's carry) is not run: the session falls
    behind real time by ``behind_s``, and :attr:`too_slow` says so for :data:`SHOW_S`.

    Figures: ``frames`` paced, ``steps`` asked for, ``dropped_frames`` (steps that got no
    frame of their own: frames a display at the step rate would have shown), ``behind_s``
    (simulated s the session has fallen behind real time), ``fps`` (recent frame rate).
    """

    dt: float
    max_steps: int
    speed: float = 1.0
    owed_s: float = 0.0
    frames: int = 0
    steps: int = 0
    dropped_frames: int = 0
    behind_s: float = 0.0
    fps: float = 0.0
    wall_s: float = 0.0
    _dropped_at: float = field(default=-float("inf"), init=False, repr=False)
    _behind_at: float = field(default=-float("inf"), init=False, repr=False)

    def due(self, wall_dt: float) -> int:
        """The steps to run in a frame that follows the last one by ``wall_dt`` s."""
        self.frames += 1
        self.wall_s += wall_dt
        if wall_dt > 0:
            rate = 1.0 / wall_dt
            self.fps = rate if self.frames <= 2 else 0.9 * self.fps + 0.1 * rate
        if self.speed <= 0:
            self.steps += self.max_steps
            return self.max_steps
        self.owed_s += wall_dt * self.speed
        steps = min(int(self.owed_s / self.dt + 1e-9), self.max_steps)
        self.owed_s -= steps * self.dt
        # What is still owed may be caught up in the next frame, up to one frame's cap; beyond
        # that the machine cannot keep real time and the rest is given up, in the open.
        carry = self.max_steps * self.dt
        if self.owed_s > carry + 1e-9:
            self.behind_s += self.owed_s - carry
            self.owed_s = carry
            self._behind_at = self.wall_s
        if steps > 1:
            self.dropped_frames += steps - 1
            self._dropped_at = self.wall_s
        self.steps += steps
        return steps

    @property
    def dropping(self) -> bool:
        """Frames are being dropped: a frame ran several steps in the last :data:`SHOW_S`, and
        the frame rate is below :data:`DROPPING_SHARE` of the step rate (a display a little
        slower than the step rate drops a frame now and then: no news)."""
        recent = self.wall_s - self._dropped_at <= SHOW_S
        return recent and self.fps * self.dt < DROPPING_SHARE * self.speed

    @property
    def too_slow(self) -> bool:
        """The session fell behind real time in the last :data:`SHOW_S`."""
        return self.wall_s - self._behind_at <= SHOW_S


class PracticeApp:
    """Practice mode (module docstring). ``make_session()`` builds a fresh Session (reset)."""

    def __init__(self, make_session, device_spec: str, options: PracticeOptions) -> None:
        self.make_session = make_session
        self.device_spec = device_spec
        self.options = options
        self.results: dict | None = None
        self.shown_results = False
        self.quit_seen = False  # the window's close button was pressed
        self.clock = time.perf_counter  # the frame clock, s

    # --- set-up -------------------------------------------------------------------------------
    def _open_window(self):
        import pygame

        try:
            pygame.display.init()
        except pygame.error as error:
            raise PracticeError(f"no display for the practice window ({error}); set DISPLAY, "
                                "or run under Xvfb") from None
        pygame.display.set_caption("SOE practice")
        for attribute, value in ((pygame.GL_CONTEXT_MAJOR_VERSION, 3), (pygame.GL_CONTEXT_MINOR_VERSION, 3),
                                 (pygame.GL_CONTEXT_PROFILE_MASK, pygame.GL_CONTEXT_PROFILE_CORE),
                                 (pygame.GL_DEPTH_SIZE, 24), (pygame.GL_DOUBLEBUFFER, 1)):
            pygame.display.gl_set_attribute(attribute, value)
        self.quad_buffer = False
        flags = pygame.OPENGL | pygame.DOUBLEBUF
        if self.options.stereo is StereoMode.QUAD_BUFFER:
            pygame.display.gl_set_attribute(pygame.GL_STEREO, 1)
            try:
                pygame.display.set_mode(self.options.size, flags)
                self.quad_buffer = bool(pygame.display.gl_get_attribute(pygame.GL_STEREO))
            except pygame.error:
                pygame.display.gl_set_attribute(pygame.GL_STEREO, 0)
            if not self.quad_buffer:
                print("quad-buffer stereo is not offered by this display driver; showing "
                      "side-by-side instead")
                self.options.stereo = StereoMode.SIDE_BY_SIDE
        try:
            if not pygame.display.get_surface():
                pygame.display.set_mode(self.options.size, flags)
        except pygame.error as error:
            raise PracticeError(f"cannot open an OpenGL 3.3 window: {error}") from None
        import moderngl

        try:
            self.ctx = moderngl.create_context(require=330)
        except Exception as error:  # moderngl raises plain Exception for an old driver
            raise PracticeError(f"the window has no OpenGL 3.3 core context: {error}") from None
        self._draw_buffer = _draw_buffer_function() if self.quad_buffer else None
        self.pygame = pygame

    def _open_device(self):
        spec = self.device_spec
        if spec == "keyboard":
            from simulator.controls.keyboard import Keyboard

            return Keyboard(mapping=self.options.mapping)
        if spec == "gamepad":
            from simulator.controls.gamepad import Gamepad, GamepadError

            try:
                return Gamepad(mapping=self.options.mapping, pump_events=False)
            except GamepadError as error:
                raise PracticeError(str(error)) from None
        if spec.startswith("serial:") and len(spec) > len("serial:"):
            from simulator.controls.serial import SerialRemote

            return SerialRemote(spec.split(":", 1)[1], self.options.mapping)
        raise PracticeError(f"unknown device {spec!r}; use keyboard, gamepad or serial:PORT")

    def start_session(self, session) -> None:
        """Show ``session`` from now on (a fresh camera, no results)."""
        self.session = session
        self.view = SessionView(self.session, particles_seed=self.options.seed)
        self.renderer.set_environment(self.session.env, overlay_region(self.session))
        self.rig = CameraRig(mode=self.options.camera)
        self.rig.aspect = self.options.size[0] / self.options.size[1]
        self.rig.settle(self.view.focus(), 2.0)
        self.pacer = self.make_pacer(session)
        self.reset_clock()  # building the session is no frame's time to catch up
        self.paused = False
        self.ended = False
        self.results = None
        self._camera_held = False
        self._captured = False
        self._pending = sorted(
            [(p.start_s, "down", p.key) for p in self.options.presses]
            + [(p.end_s, "up", p.key) for p in self.options.presses])

    def make_pacer(self, session) -> FramePacer:
        """The pacing of ``session``'s steps: real time, catching up to :data:`CATCH_UP_S`."""
        return FramePacer(session.dt, catch_up_steps(session.dt))

    # --- the loop -----------------------------------------------------------------------------
    def run(self) -> int:
        """Open the window, run until the results screen is closed; returns an exit status."""
        try:
            self.open()
            self.start_session(self.make_session())
            results_shown_at = None
            self.reset_clock()
            running = True
            while running:
                frame_dt, now = self.tick()
                if not self.events():
                    break
                controls = None
                if not self.ended and not self.paused:
                    controls = self.advance(frame_dt)
                if self.ended and results_shown_at is None:
                    results_shown_at = now
                    self._finish()
                if (results_shown_at is not None and self.options.results_s is not None
                        and now - results_shown_at >= self.options.results_s):
                    running = False
                self.draw(frame_dt, controls)
            return 0
        finally:
            self.close()

    def open(self) -> None:
        """Open the window, the device (None for ``device_spec`` "none") and the renderer."""
        self._open_window()
        self.device = None if self.device_spec == "none" else self._open_device()
        self.renderer = Renderer(self.ctx, self.options.size)
        self._stereo = self.options.stereo
        self._fly = False
        self._drag_start = None
        self.reset_clock()

    def close(self) -> None:
        """Close the device, the session (if one is open) and the window."""
        device = getattr(self, "device", None)
        if device is not None:
            device.close()
            self.device = None
        session = getattr(self, "session", None)
        if session is not None:
            session.close()
        if getattr(self, "pygame", None) is not None:
            self.pygame.display.quit()

    def reset_clock(self) -> None:
        """Start the frame clock afresh (after a pause in drawing, e.g. a session being built)."""
        self._last = self.clock()

    def tick(self) -> tuple[float, float]:
        """(seconds since the last frame, ``self.clock()`` now)."""
        now = self.clock()
        frame_dt, self._last = now - self._last, now
        return frame_dt, now

    def events(self) -> bool:
        """Take the window's events: the app's keys, the mouse, the device's own; False when the
        window is to close (its close button: ``quit_seen``; any key on the results screen)."""
        pygame = self.pygame
        self._look = [0.0, 0.0]
        self._click = None
        self._next_view = False
        running = True
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                self.quit_seen = True
                running = False
            elif self.ended:
                if event.type == pygame.KEYDOWN:
                    running = False
            elif event.type == pygame.KEYDOWN and self._app_key(event.key):
                self._next_view = self._next_view or event.key == pygame.K_TAB
            elif event.type == pygame.MOUSEMOTION:
                self._look[0] += event.rel[0]
                self._look[1] += event.rel[1]
            elif event.type == pygame.MOUSEBUTTONDOWN and event.button == 3:
                self._set_fly(True)
            elif event.type == pygame.MOUSEBUTTONUP and event.button == 3:
                self._set_fly(False)
            elif event.type == pygame.MOUSEBUTTONDOWN and event.button == 1:
                self._drag_start = event.pos
            elif event.type == pygame.MOUSEBUTTONUP and event.button == 1:
                if self._drag_start is not None and np.hypot(
                        event.pos[0] - self._drag_start[0],
                        event.pos[1] - self._drag_start[1]) < CLICK_SLOP_PX:
                    w, h = self.options.size
                    self._click = (event.pos[0] / w * 2 - 1, 1 - event.pos[1] / h * 2)
                self._drag_start = None
            elif not (self._fly and event.type in (pygame.KEYDOWN, pygame.KEYUP)
                      and pygame.key.name(event.key) in FLY_KEYS):
                handler = getattr(self.device, "handle_pygame_event", None)
                if handler is not None:
                    handler(event)
        return running

    def _app_key(self, key: int) -> bool:
        """Handle the app's own keys; True when ``key`` was one of them."""
        pygame = self.pygame
        if key == pygame.K_p:
            self.paused = not self.paused
        elif key == pygame.K_F5:
            self.session.close()
            self.start_session(self.make_session())
        elif key == pygame.K_F1:
            self.options.overlay = not self.options.overlay
        elif key == pygame.K_F2:
            modes = [StereoMode.MONO, StereoMode.SIDE_BY_SIDE, StereoMode.ANAGLYPH]
            if self.quad_buffer:
                modes.append(StereoMode.QUAD_BUFFER)
            self._stereo = modes[(modes.index(self._stereo) + 1) % len(modes)] if self._stereo in modes \
                else StereoMode.MONO
        elif key == pygame.K_TAB:
            self.rig.set_mode("fixed")
        else:
            return False
        return True

    def _set_fly(self, on: bool) -> None:
        self._fly = on
        if on:
            self.rig.set_mode("free")
            for name in FLY_KEYS:  # the boom must not keep moving on a key now used to fly
                if hasattr(self.device, "key_up"):
                    self.device.key_up(name)

    def _post_scripted_keys(self) -> None:
        pygame = self.pygame
        while self._pending and self._pending[0][0] <= self.session.time_s + 1e-9:
            _at, kind, key = self._pending.pop(0)
            code = pygame.key.key_code(key)
            pygame.event.post(pygame.event.Event(pygame.KEYDOWN if kind == "down" else pygame.KEYUP,
                                                 key=code, mod=0, unicode="", scancode=0))

    def advance(self, frame_dt: float, *, controls=None, step=None) -> ControlState | None:
        """Run the session steps the pacer gives for a frame ``frame_dt`` wall-clock s after the
        last; the last controls used. ``controls()`` gives each step's ControlState (default:
        the device's; None: the driver is done, the session has been stopped) and
        ``step(controls)`` runs it (default ``session.step``; the station program reports each
        step to the LMS)."""
        self._post_scripted_keys()
        source = controls or self.device.poll
        run_step = step or self.session.step
        last = None
        for _step in range(self.pacer.due(frame_dt)):
            controls_now = source()
            if controls_now is None:
                self.ended = True
                break
            pressed = controls_now.button("camera") and not self._camera_held
            self._camera_held = controls_now.button("camera")
            if pressed:
                self.rig.next_mode()
            if self.rig.drives_camera:  # swap: the sticks belong to the camera
                self._sticks = {name: controls_now.axis(name) for name in MACHINE_AXES}
                controls_now = controls_now.replace(axes={name: value for name, value in controls_now.axes.items()
                                                          if name not in MACHINE_AXES})
            last = controls_now
            result = run_step(controls_now)
            self.view.observe(result, controls_now.device_lost)
            duration = self.options.duration_s
            if result.ended or (duration is not None and self.session.time_s >= duration - 1e-9):
                self.ended = True
                break
        return last

    def _finish(self) -> None:
        """End the session and prepare the results screen (and the results files)."""
        session = self.session
        out = self.options.out_dir or Path(os.environ.get("TMPDIR", "/tmp")) / f"soe-practice-{os.getpid()}"
        self.show_results(write_results(session, out))

    def show_results(self, results: dict) -> None:
        """Show the results screen over the view: ``results`` has the session's ``stats``, its
        ``evaluation`` (as a dict) and its ``thickness_map`` (a PNG path, whose folder also gets
        ``results_screen.png`` once the screen is drawn)."""
        self.ended = True
        self.results = results
        self.results_lines = results_lines(results["stats"], self.session.evaluation)
        self.map_path = results["thickness_map"]
        self.shown_results = True

    def hud_notes(self, hud: HudState) -> HudState:
        """``hud`` with what the loop knows: why the device is lost (on its banner), the frame
        rate while frames are dropped, and a warning while the session falls behind real time
        (frames slower than :data:`CATCH_UP_S`)."""
        warnings = list(hud.warnings)
        reason = getattr(self.device, "loss_reason", None)
        if reason:
            lost = WARNING_TEXT["device_lost"]
            warnings = [f"{_(lost)}; {reason}" if text == lost else text for text in warnings]
        pacer, extra = self.pacer, hud.extra
        if pacer.too_slow:
            warnings.append(_("too slow for real time: %(seconds)s s behind") % {"seconds": f"{pacer.behind_s:.1f}"})
        if pacer.dropping:
            extra += (_("frames").ljust(12) + f"{pacer.fps:.0f}/s", _("dropped").ljust(12) + str(pacer.dropped_frames))
        return replace(hud, warnings=tuple(warnings), extra=extra)

    def draw(self, frame_dt: float, controls: ControlState | None, capture: Path | None = None) -> None:
        """Draw the session (and the results screen, when shown) and flip the window;
        ``capture``: also save this frame there as a PNG."""
        pygame = self.pygame
        look, click, next_view = self._look, self._click, self._next_view
        pan_tilt_zoom = (0.0, 0.0, 0.0)
        if controls is not None:
            pan_tilt_zoom = (controls.axis("camera_pan"), controls.axis("camera_tilt"),
                             controls.axis("camera_zoom"))
        held = pygame.key.get_pressed() if self._fly else None
        move = np.zeros(3)
        if held is not None:
            for name, direction in FLY_KEYS.items():
                if held[pygame.key.key_code(name)]:
                    move += direction
        view_input = ViewInput(
            look=(look[0], look[1]) if (self._fly or self._drag_start is not None) else (0.0, 0.0),
            move=tuple(move), camera_axes=pan_tilt_zoom, sticks=getattr(self, "_sticks", {}),
            dragging=self._drag_start is not None, click=click, next_view=next_view)
        camera = self.rig.update(frame_dt, view_input, self.view.focus())
        options = {"stereo": self._stereo}
        if self.options.eye_separation_m is not None:
            options["eye_separation_m"] = self.options.eye_separation_m
        if self.options.focal_m is not None:
            options["focal_m"] = self.options.focal_m
        results = None
        if self.results is not None:
            results = results_screen(self.results["evaluation"], self.results_lines)
        frame = self.view.frame(camera, camera_mode=self.rig.mode, overlay=self.options.overlay,
                                paused=self.paused, results=results, **options)
        if frame.hud is not None:
            frame.hud = self.hud_notes(frame.hud)
        if results is not None and frame.hud is not None:
            frame.hud = replace(frame.hud, results_image=self.map_path)
        select = None
        if self._stereo is StereoMode.QUAD_BUFFER and self._draw_buffer is not None:
            def select(side: int) -> None:
                self._draw_buffer(GL_BACK_LEFT if side < 0 else GL_BACK_RIGHT)
        try:
            self.renderer.render(frame, screen=self.ctx.screen, select_eye=select)
        except RenderError:
            check_errors(self.ctx, "practice frame")
            raise
        paths = [] if capture is None else [capture]
        if results is not None and not self._captured:
            paths.append(Path(self.results["thickness_map"]).parent / "results_screen.png")
            self._captured = True
        if paths:
            # the same frame once more offscreen: the window's own buffer is not read back
            from PIL import Image

            self.renderer.render(frame)
            image = Image.fromarray(self.renderer.image())
            for path in paths:
                image.save(path)
        pygame.display.flip()
        self.options.frames += 1
