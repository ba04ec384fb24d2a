"""The keyboard as a control device: key events in, a :class:`ControlState` out.

Keys are named as pygame names them (``"space"``, ``"left shift"``, ``"up"``, ``"[4]"`` for
keypad 4). Whatever window library delivers the events calls :meth:`Keyboard.key_down` and
:meth:`Keyboard.key_up` with those names; :meth:`Keyboard.handle_pygame_event` does it for
pygame events. A key gives an axis full speed; holding the fine key (left shift by default)
scales every axis down for precise work. Losing the window focus releases every key, so the
spray never sticks on.
"""

from __future__ import annotations

from simulator.controls.mapping import Mapping, MappingError, RawInput, default_mapping
from simulator.controls.state import ControlState

FINE_SCALE = 1.0 / 3.0  # axis scale while the fine key is held


class Keyboard:
    """Keyboard device.

    mapping  : key -> control mapping (device "keyboard"); the shipped default if None
    fine_key : key that scales the axes by ``fine_scale`` while held (None: no fine mode)
    """

    def __init__(
        self,
        mapping: Mapping | None = None,
        fine_key: str | None = "left shift",
        fine_scale: float = FINE_SCALE,
    ) -> None:
        self.mapping = mapping if mapping is not None else default_mapping("keyboard")
        if self.mapping.device != "keyboard":
            raise MappingError(f"a keyboard needs a keyboard mapping, not a {self.mapping.device} one")
        self.fine_key = fine_key
        self.fine_scale = fine_scale
        self._held: set[str] = set()

    def key_down(self, name: str) -> None:
        """A key was pressed (pygame key name, any case)."""
        self._held.add(name.lower())

    def key_up(self, name: str) -> None:
        """A key was released."""
        self._held.discard(name.lower())

    def release_all(self) -> None:
        """Forget every held key (the window lost the focus)."""
        self._held.clear()

    def handle_pygame_event(self, event) -> bool:
        """Feed one pygame event; True when it was a keyboard or focus event."""
        import pygame

        if event.type == pygame.KEYDOWN:
            self.key_down(pygame.key.name(event.key))
        elif event.type == pygame.KEYUP:
            self.key_up(pygame.key.name(event.key))
        elif event.type == pygame.WINDOWFOCUSLOST:
            self.release_all()
        else:
            return False
        return True

    def poll(self) -> ControlState:
        """The controls for the keys held now."""
        state = self.mapping.apply(RawInput(keys=frozenset(self._held)))
        if self.fine_key is not None and self.fine_key in self._held:
            state = state.replace(axes={name: value * self.fine_scale for name, value in state.axes.items()})
        return state

    def close(self) -> None:
        """Nothing to release but the held keys."""
        self.release_all()
