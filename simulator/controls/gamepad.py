"""A gamepad as a control device, through SDL's joystick API (pygame).

:class:`Gamepad` reads the sticks, buttons and hats of one joystick every frame and maps them
with a gamepad :class:`~simulator.controls.mapping.Mapping` (the shipped default fits the
common Xbox-style layout). Unplugging is seen through SDL's hot-plug events: the pad then
reads as lost (spray off, axes centred) until a pad is plugged in again. pygame is imported
when a gamepad is opened, so the rest of the simulator does not need it.
"""

from __future__ import annotations

from collections.abc import Callable

from simulator.controls.mapping import Mapping, MappingError, RawInput, default_mapping
from simulator.controls.state import ControlState


class GamepadError(RuntimeError):
    """No gamepad could be opened; the message says what to check."""


def _init_pygame():
    import os

    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    if not pygame.display.get_init():
        pygame.display.init()  # SDL's event queue, which joystick hot-plug needs
    if not pygame.joystick.get_init():
        pygame.joystick.init()
    return pygame


class Gamepad:
    """One gamepad.

    mapping       : gamepad mapping; the shipped default if None
    index         : which joystick to open (SDL device index)
    open_joystick : factory ``index -> joystick`` (pygame.joystick.Joystick by default; tests
                    pass a stand-in with the same methods)
    pump_events   : whether :meth:`poll` drains SDL's joystick events itself; set False when
                    the station's own pygame event loop calls :meth:`handle_pygame_event`
    """

    def __init__(
        self,
        mapping: Mapping | None = None,
        index: int = 0,
        open_joystick: Callable[[int], object] | None = None,
        pump_events: bool = True,
    ) -> None:
        self.mapping = mapping if mapping is not None else default_mapping("gamepad")
        if self.mapping.device != "gamepad":
            raise MappingError(f"a gamepad needs a gamepad mapping, not a {self.mapping.device} one")
        self._pygame = _init_pygame()
        self._open = open_joystick or self._pygame.joystick.Joystick
        self.index = index
        self.pump_events = pump_events
        self.message = ""
        self._joystick = None
        if open_joystick is None and self._pygame.joystick.get_count() <= index:
            raise GamepadError(
                f"no gamepad found (SDL sees {self._pygame.joystick.get_count()} joystick(s)); "
                "plug one in, or use the keyboard or the serial remote"
            )
        self._attach()
        if self._joystick is None:
            raise GamepadError(f"cannot open gamepad {index}: {self.message}")

    @property
    def lost(self) -> bool:
        """True while no pad is attached."""
        return self._joystick is None

    @property
    def loss_reason(self) -> str | None:
        """Why the pad is lost, for the station's banner; None while one is attached."""
        if self._joystick is not None:
            return None
        return self.message.removeprefix("gamepad lost: ") or "no gamepad attached"

    @property
    def name(self) -> str:
        return self._joystick.get_name() if self._joystick is not None else ""

    def handle_pygame_event(self, event) -> bool:
        """Feed one pygame event; True when it was a joystick hot-plug event."""
        pygame = self._pygame
        if event.type == pygame.JOYDEVICEREMOVED:
            if self._joystick is not None and event.instance_id == self._joystick.get_instance_id():
                self._joystick = None
                self.message = "gamepad lost: unplugged; plug it in again"
            return True
        if event.type == pygame.JOYDEVICEADDED:
            if self._joystick is None:
                self.index = event.device_index
                self._attach()
            return True
        return False

    def poll(self) -> ControlState:
        """The controls now, or the lost state while no pad is attached."""
        if self.pump_events:
            pygame = self._pygame
            for event in pygame.event.get(eventtype=[pygame.JOYDEVICEADDED, pygame.JOYDEVICEREMOVED]):
                self.handle_pygame_event(event)
        pad = self._joystick
        if pad is None:
            return ControlState.lost()
        try:
            raw = RawInput(
                axes=[pad.get_axis(i) for i in range(pad.get_numaxes())],
                buttons=[bool(pad.get_button(i)) for i in range(pad.get_numbuttons())],
                hats=[tuple(pad.get_hat(i)) for i in range(pad.get_numhats())],
            )
        except self._pygame.error as error:  # the pad vanished between events
            self._joystick = None
            self.message = f"gamepad lost: {error}"
            return ControlState.lost()
        return self.mapping.apply(raw)

    def close(self) -> None:
        """Release the joystick."""
        if self._joystick is not None and hasattr(self._joystick, "quit"):
            self._joystick.quit()
        self._joystick = None

    def _attach(self) -> None:
        try:
            pad = self._open(self.index)
            if hasattr(pad, "init"):
                pad.init()
        except self._pygame.error as error:
            self.message = f"gamepad lost: {error}"
            return
        self._joystick = pad
        self.message = f"gamepad OK: {pad.get_name()}"
