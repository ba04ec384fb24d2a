"""The station program's window: the idle screen, the launch card, the session and its results.

One window for the life of the program, a :class:`~simulator.station.practice.PracticeApp`
that the station program (:mod:`simulator.station.program`) drives phase by phase from its
main thread: :meth:`StationWindow.idle` draws one frame of the idle screen (the station's name
and organisation, the server, the link's state in words, "waiting for an attempt"),
:meth:`~StationWindow.card` the student and assignment of a launch,
:meth:`~StationWindow.run_session` runs a session with practice mode's loop pieces (its fixed
steps paced by the wall clock times the program's speed with practice mode's bounded catch-up,
the device or the operator at the controls, the HUD) and
:meth:`~StationWindow.results_screen` shows practice mode's results screen for
:data:`RESULTS_S` or until a key is pressed. Pause (P) and reset (F5) are practice keys only: an attempt is graded.

Closing the window, or Esc twice on the idle screen, calls ``on_quit`` (the program stops as on
SIGTERM). With ``SOE_STATION_SCREENSHOTS=DIR`` in the environment the window saves what it
shows there as PNGs: ``idle-N.png`` (the Nth idle screen, rewritten when its text changes),
``launch-N.png``, ``session-N.png`` (a frame after :data:`SESSION_SHOT_S` of session time) and
``results-N.png``; the tests and the people checking the layout read them.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from PIL import Image, ImageDraw

from simulator.controls.mapping import Mapping
from simulator.controls.state import ControlState
from simulator.render.hud import DIM, STATE_COLOURS, TEXT, font
from simulator.station.link import (
    CLOSE_REASONS,
    CONNECTING,
    KEY_REFUSED,
    OFFLINE,
    ONLINE,
    LinkState,
)
from simulator.station.practice import (
    FramePacer,
    PracticeApp,
    PracticeError,
    PracticeOptions,
    catch_up_steps,
)

RESULTS_S = 10.0  # how long the results screen stays without a key press
QUIT_PRESS_S = 2.0  # two Esc presses this close together on the idle screen quit
IDLE_FRAME_S = 0.05  # the idle screen's frame time: 20 Hz keeps the window responsive
FAST_STEPS_PER_FRAME = 20  # --speed 0: steps between two frames
SESSION_SHOT_S = 0.5
SCREENSHOTS_ENV = "SOE_STATION_SCREENSHOTS"
CARD_BACKGROUND = (14, 17, 22)
TITLE_COLOUR = (250, 250, 250, 255)
LINE_COLOURS = {"text": TEXT, "dim": DIM, "good": STATE_COLOURS["met"], "wait": STATE_COLOURS["pending"],
                "bad": STATE_COLOURS["failed"]}

Line = tuple[str, str]  # (text, a key of LINE_COLOURS)


def link_line(state: LinkState, now: float | None = None) -> list[Line]:
    """The link's state in words, for people: connecting / online / offline, retrying in N s /
    key refused (with what to do)."""
    if state.phase == ONLINE:
        return [("online", "good")]
    if state.phase == CONNECTING:
        return [("connecting…", "wait")]
    if state.phase == OFFLINE and state.detail == CLOSE_REASONS[KEY_REFUSED]:
        return [("key refused: get a new key from your instructor", "bad")]
    if state.phase == OFFLINE:
        words = "offline"
        if state.retry_at is not None:
            left = max(0.0, state.retry_at - (time.monotonic() if now is None else now))
            words += f", retrying in {math.ceil(left):.0f} s"
        return [(words, "bad")] + ([(state.detail, "dim")] if state.detail else [])
    return [(state.phase, "dim")]


def idle_card(state: LinkState, station: dict[str, Any] | None, server: str, *,
              quit_armed: bool = False, now: float | None = None) -> tuple[str, list[Line]]:
    """(title, lines) of the idle screen: ``station`` is the last ``accepted`` answer's
    station (id, name, organisation), or None before the first."""
    if station:
        title = str(station.get("name", ""))
        lines: list[Line] = [(str(station.get("organisation", "")), "text")]
    else:
        title, lines = "SOE station", [("not connected yet", "dim")]
    lines += [("", "dim"), (f"server  {server}", "dim")] + link_line(state, now)
    lines += [("", "dim"), ("waiting for an attempt", "text")]
    lines.append(("press Esc again to quit" if quit_armed else "Esc twice: quit", "dim"))
    return title, lines


def _wrapped(text: str, size: int, width: int) -> list[str]:
    """``text`` broken at spaces into lines at most ``width`` px wide in the HUD's font."""
    words, lines, line = text.split(" "), [], ""
    for word in words:
        candidate = f"{line} {word}" if line else word
        if line and font(size).getlength(candidate) > width:
            lines.append(line)
            line = word
        else:
            line = candidate
    return lines + [line]


def card_image(title: str, lines: list[Line], size: tuple[int, int]) -> Image.Image:
    """An RGB image ``size`` (w, h) px of a title and lines, centred, in the HUD's font, sized
    to the window (long lines wrap)."""
    width, height = size
    body = max(9, min(int(height / 24), int(width / 36)))
    big = int(body * 1.8)
    margin = max(8, width // 20)
    image = Image.new("RGB", size, CARD_BACKGROUND)
    draw = ImageDraw.Draw(image)
    rows: list[tuple[str, int, tuple]] = [(t, big, TITLE_COLOUR) for t in _wrapped(title, big, width - 2 * margin)]
    for text, colour in lines:
        for part in _wrapped(text, body, width - 2 * margin):
            rows.append((part, body, LINE_COLOURS[colour]))
    total = sum(int(s * 1.45) for _, s, _ in rows)
    y = max(margin // 2, (height - total) // 2)
    for text, text_size, colour in rows:
        length = font(text_size).getlength(text)
        draw.text(((width - length) / 2, y), text, font=font(text_size), fill=colour[:3])
        y += int(text_size * 1.45)
    return image


class StationWindow(PracticeApp):
    """The station's window (module docstring). ``device_spec``: keyboard, gamepad,
    serial:PORT, or "none" when an operator drives; ``on_quit()``: the program is to stop;
    ``mapping``: the device's mapping (None: the shipped one)."""

    def __init__(self, device_spec: str, *, size: tuple[int, int], speed: float,
                 on_quit: Callable[[], None], mapping: Mapping | None = None) -> None:
        super().__init__(None, device_spec, PracticeOptions(size=size, results_s=RESULTS_S, mapping=mapping))
        self.speed = speed
        self.on_quit = on_quit
        self.closed = False
        self._esc_at = -math.inf
        self._texture = None
        self._shown: tuple | None = None
        folder = os.environ.get(SCREENSHOTS_ENV)
        self.screenshots = Path(folder) if folder else None
        self._counts: dict[str, int] = {}
        self._idle_phase = False

    # --- set-up ----------------------------------------------------------------------------
    def open(self) -> None:
        """Open the window and the device; PracticeError when either cannot be had."""
        spec = self.device_spec
        if spec.startswith("serial:") and spec[len("serial:"):].startswith("/dev/") \
                and not Path(spec[len("serial:"):]).exists():
            raise PracticeError(f"no serial port {spec[len('serial:'):]}: is the remote's receiver plugged in?")
        super().open()
        pygame = self.pygame
        pygame.display.set_caption("SOE station")

    def _app_key(self, key: int) -> bool:
        if key in (self.pygame.K_p, self.pygame.K_F5):  # an attempt is neither paused nor restarted
            return False
        return super()._app_key(key)

    def _shot(self, kind: str, new: bool) -> Path | None:
        """Where to save this frame of ``kind`` (a new one: the next number), or None."""
        if self.screenshots is None:
            return None
        if new or kind not in self._counts:
            self._counts[kind] = self._counts.get(kind, 0) + 1
        return self.screenshots / f"{kind}-{self._counts[kind]}.png"

    # --- the cards -------------------------------------------------------------------------
    def _show_card(self, title: str, lines: list[Line], shot: Path | None) -> None:
        import moderngl

        key = (title, tuple(lines))
        if key != self._shown:
            image = card_image(title, lines, self.options.size)
            if self._texture is None:
                self._texture = self.ctx.texture(self.options.size, 3)
                self._framebuffer = self.ctx.framebuffer([self._texture])
            self._texture.write(image.transpose(Image.Transpose.FLIP_TOP_BOTTOM).tobytes())
            self._shown = key
            if shot is not None:
                shot.parent.mkdir(parents=True, exist_ok=True)
                partial = shot.with_suffix(".part")
                image.save(partial, format="PNG")
                partial.replace(shot)  # whole files only, for whoever watches the folder
        self.ctx.screen.use()
        self.ctx.copy_framebuffer(self.ctx.screen, self._framebuffer)
        self.ctx.disable(moderngl.BLEND)
        self.pygame.display.flip()
        self.options.frames += 1

    def _card_events(self, *, esc_quits: bool) -> bool:
        """Take the events of a card; True when Esc was pressed once (the quit is armed)."""
        pygame = self.pygame
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                self._quit()
            elif event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE and esc_quits:
                now = time.monotonic()
                if now - self._esc_at <= QUIT_PRESS_S:
                    self._quit()
                self._esc_at = now
        return time.monotonic() - self._esc_at <= QUIT_PRESS_S

    def _quit(self) -> None:
        self.closed = True
        self.on_quit()

    def idle(self, state: LinkState, station: dict[str, Any] | None, server: str) -> None:
        """Draw one frame of the idle screen (about :data:`IDLE_FRAME_S` apart)."""
        armed = self._card_events(esc_quits=True)
        title, lines = idle_card(state, station, server, quit_armed=armed)
        self._show_card(title, lines, self._shot("idle", new=not self._idle_phase))
        self._idle_phase = True

    def card(self, title: str, lines: list[Line], *, until: float | None = None) -> None:
        """Show a card (a launch, a launch that failed) until time.monotonic() reaches
        ``until`` (once when None), taking the window's events meanwhile."""
        self._idle_phase = False
        shot = self._shot("launch", new=True)
        while True:
            self._card_events(esc_quits=False)
            self._show_card(title, lines, shot)
            shot = None
            if until is None or self.closed or time.monotonic() >= until:
                return
            time.sleep(IDLE_FRAME_S)

    # --- a session -------------------------------------------------------------------------
    def make_pacer(self, session: Any) -> FramePacer:
        """Real time times the program's speed (catching up as far as practice mode does, at
        that speed), or :data:`FAST_STEPS_PER_FRAME` steps a frame at speed 0."""
        if self.speed > 0:
            return FramePacer(session.dt, catch_up_steps(session.dt, self.speed), self.speed)
        return FramePacer(session.dt, FAST_STEPS_PER_FRAME, 0.0)

    def run_session(self, session: Any, *, controls: Callable[[], ControlState | None] | None,
                step: Callable[[ControlState], Any], poll: Callable[[], str | None]) -> str | None:
        """Run ``session`` in the window until it ends; ``controls()`` gives each step's
        controls (None: the device's), ``step(controls)`` runs one step, ``poll()`` says when
        to stop it from outside. The reason ``poll()`` gave (the session is left to the
        caller to stop), or None when the session ended by itself or its driver finished."""
        self._idle_phase = False
        self._shown = None
        self.start_session(session)
        if self.device is not None and hasattr(self.device, "release_all"):
            self.device.release_all()  # no key held over from the cards
        shot = self._shot("session", new=True)
        self.reset_clock()
        while True:
            frame_dt, _ = self.tick()
            if not self.events():
                self._quit()
            reason = poll()
            if reason is not None:
                return reason
            if self.ended:
                return None
            used = self.advance(frame_dt, controls=controls, step=step)
            capture = None
            if shot is not None and session.time_s >= SESSION_SHOT_S:
                capture, shot = shot, None
                capture.parent.mkdir(parents=True, exist_ok=True)
            self.draw(frame_dt, used, capture=capture)

    def results_screen(self, results: dict[str, Any], *, interrupt: Callable[[], bool]) -> None:
        """Practice mode's results screen (``results``: stats, evaluation as a dict,
        thickness_map) for :data:`RESULTS_S`, until a key is pressed, or until ``interrupt()``
        (the server wants something) or the window is closed."""
        self.show_results(results)
        shot = self._shot("results", new=True)
        if shot is not None:
            shot.parent.mkdir(parents=True, exist_ok=True)
        self.reset_clock()
        shown_at = time.monotonic()
        while not self.closed and time.monotonic() - shown_at < RESULTS_S and not interrupt():
            frame_dt, _ = self.tick()
            if not self.events():
                if self.quit_seen:
                    self._quit()
                break
            self.draw(frame_dt, None, capture=shot)
            shot = None
        self.session = None  # the program closes its sessions itself
