"""Keyboard and gamepad devices through pygame/SDL with the dummy video driver."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
pygame = pytest.importorskip("pygame")

from simulator.controls.gamepad import Gamepad, GamepadError  # noqa: E402
from simulator.controls.keyboard import Keyboard  # noqa: E402
from simulator.controls.state import ControlState  # noqa: E402


@pytest.fixture
def sdl():
    pygame.display.init()
    pygame.joystick.init()
    pygame.event.clear()
    yield pygame


def test_keyboard_events_from_sdl_give_controls(sdl):
    keyboard = Keyboard()
    for key in (pygame.K_w, pygame.K_SPACE, pygame.K_a):
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=key))
    pygame.event.post(pygame.event.Event(pygame.KEYUP, key=pygame.K_a))
    for event in pygame.event.get():
        keyboard.handle_pygame_event(event)
    state = keyboard.poll()
    assert state.axis("boom_lift") == 1.0 and state.axis("boom_slew") == 0.0
    assert state.button("spray")


def test_keyboard_fine_mode_and_focus_loss_release(sdl):
    keyboard = Keyboard()
    keyboard.key_down("s")
    keyboard.key_down("left shift")
    keyboard.key_down("space")
    state = keyboard.poll()
    assert state.axis("boom_lift") == pytest.approx(-1 / 3, abs=1e-4) and state.button("spray")
    pygame.event.post(pygame.event.Event(pygame.WINDOWFOCUSLOST))
    for event in pygame.event.get():
        keyboard.handle_pygame_event(event)
    assert keyboard.poll() == ControlState.neutral()


def test_no_gamepad_gives_a_clear_error(sdl):
    if pygame.joystick.get_count():
        pytest.skip("a real joystick is attached to this machine")
    with pytest.raises(GamepadError, match="no gamepad found"):
        Gamepad()


class _Pad:
    """Stands in for pygame.joystick.Joystick where no pad is attached (CI)."""

    def __init__(self, instance_id: int) -> None:
        self.instance_id = instance_id
        self.axes = [0.0] * 6
        self.buttons = [False] * 11
        self.hat = (0, 0)

    def get_instance_id(self):
        return self.instance_id

    def get_name(self):
        return "stand-in pad"

    def get_numaxes(self):
        return len(self.axes)

    def get_axis(self, i):
        return self.axes[i]

    def get_numbuttons(self):
        return len(self.buttons)

    def get_button(self, i):
        return self.buttons[i]

    def get_numhats(self):
        return 1

    def get_hat(self, i):
        return self.hat


def test_gamepad_default_mapping_and_hotplug_through_sdl_events(sdl):
    pads = iter([_Pad(7), _Pad(8)])
    current = {}

    def open_pad(index):
        current["pad"] = next(pads)
        return current["pad"]

    gamepad = Gamepad(open_joystick=open_pad)
    pad = current["pad"]
    pad.axes[1] = -1.0  # left stick pushed away: boom up
    pad.axes[5] = 1.0  # right trigger: spray
    pad.axes[0] = 0.05  # stick noise inside the dead zone
    pad.hat = (1, 0)
    state = gamepad.poll()
    assert state.axis("boom_lift") == 1.0 and state.button("spray")
    assert state.axis("boom_slew") == 0.0 and state.axis("boom2_telescope") == 1.0

    pygame.event.post(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=7))
    state = gamepad.poll()
    assert state.device_lost and not state.button("spray") and gamepad.lost
    assert "unplugged" in gamepad.message
    assert gamepad.loss_reason == "unplugged; plug it in again"  # what the station's banner says

    pygame.event.post(pygame.event.Event(pygame.JOYDEVICEADDED, device_index=0))
    assert not gamepad.poll().device_lost and gamepad.loss_reason is None
    assert current["pad"].instance_id == 8
    current["pad"].buttons[0] = True  # A: drive forward
    assert gamepad.poll().axis("drive") == 1.0
