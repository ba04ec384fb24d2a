"""ControlState: names, clamping, immutability, and the log record round trip."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from simulator.controls.state import AXES, BUTTONS, RECORD_SIZE, ControlState, button_bit


def test_named_axes_and_buttons_are_read_back_clamped():
    state = ControlState({"boom_lift": 0.5, "drive": -3.0}, {"spray", "lights"})
    assert state.axis("boom_lift") == pytest.approx(0.5, abs=1e-4)
    assert state.axis("drive") == -1.0
    assert state.axis("steer") == 0.0
    assert state.button("spray") and state.button("lights") and not state.button("end")
    assert state.buttons == {"spray", "lights"}


def test_unknown_names_are_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match="boom_lift"):
        ControlState({"boom_lfit": 1.0})
    with pytest.raises(ValueError, match="spray"):
        ControlState(buttons={"spary"})
    with pytest.raises(ValueError):
        ControlState().axis("nope")


def test_state_is_immutable_and_replace_returns_a_new_one():
    state = ControlState({"boom_lift": 1.0}, {"spray"})
    with pytest.raises(AttributeError):
        state.spray = False
    changed = state.replace(axes={"boom_lift": 0.0}, buttons={"spray": False, "end": True})
    assert state.axis("boom_lift") == 1.0 and state.button("spray")
    assert changed.axis("boom_lift") == 0.0 and changed.buttons == {"end"}


def test_lost_state_has_spray_off_and_everything_centred():
    state = ControlState({"boom_lift": 1.0}, {"spray"}, device_lost=True)
    assert state == ControlState.lost()
    assert state.device_lost and not state.button("spray") and state.axis("boom_lift") == 0.0


@given(axes=st.dictionaries(st.sampled_from(AXES), st.floats(allow_nan=True, allow_infinity=True)),
       buttons=st.sets(st.sampled_from(BUTTONS)), lost=st.booleans())
def test_log_record_round_trip_is_exact(axes, buttons, lost):
    state = ControlState(axes, buttons, device_lost=lost)
    record = state.encode()
    assert len(record) == RECORD_SIZE
    again = ControlState.decode(record)
    assert again == state and hash(again) == hash(state)
    assert again.axes == state.axes  # the live value is already the logged one


def test_record_is_compact_and_bad_records_are_refused():
    assert RECORD_SIZE <= 2 * len(AXES) + 3
    with pytest.raises(ValueError, match="bytes"):
        ControlState.decode(b"\x00" * (RECORD_SIZE - 1))
    with pytest.raises(ValueError, match="corrupt"):
        ControlState.decode(b"\x00" * (RECORD_SIZE - 1) + b"\x80")


@given(states=st.lists(st.builds(ControlState, st.dictionaries(st.sampled_from(AXES), st.floats(-1, 1)),
                                 st.sets(st.sampled_from(BUTTONS)), device_lost=st.booleans()),
                       max_size=20))
def test_a_block_of_records_decodes_as_each_record_alone(states):
    data = b"".join(s.encode() for s in states)
    assert list(ControlState.decode_all(data)) == [ControlState.decode(s.encode()) for s in states]


def test_a_block_refuses_a_corrupt_record_and_a_torn_one():
    good = ControlState({"boom_lift": 0.5}, ["spray"]).encode()
    held = list(ControlState.decode_all(good * 3))
    assert held[0] is held[1] is held[2]  # a steady hold decodes once
    states = ControlState.decode_all(good + b"\x00" * (RECORD_SIZE - 1) + b"\x80")
    assert next(states).button("spray")
    with pytest.raises(ValueError, match="corrupt"):
        next(states)
    with pytest.raises(ValueError, match="whole control records"):
        list(ControlState.decode_all(good + b"\x00"))


# one record no device can produce, of each kind: a button beyond BUTTONS, a flag beyond
# "lost", an axis below -1
_FORGED = [
    (b"\x00" * (2 * len(AXES)) + (1 << len(BUTTONS)).to_bytes(2, "little") + b"\x00"),
    (b"\x00" * (2 * len(AXES)) + b"\x00\x00" + b"\x02"),
    ((-32768).to_bytes(2, "little", signed=True) + b"\x00" * (2 * len(AXES) - 2) + b"\x00\x00\x00"),
]


@given(before=st.integers(0, 5), after=st.integers(0, 3), forged=st.sampled_from(_FORGED))
def test_a_block_gives_the_states_before_a_forged_record_and_why_it_stops(before, after, forged):
    good = [ControlState({"boom_lift": i / 10}, ["spray"] if i % 2 else []) for i in range(before)]
    data = b"".join(s.encode() for s in good) + forged + ControlState().encode() * after
    states, problem = ControlState.decode_block(data)
    assert states == good and "corrupt" in problem
    assert list(ControlState.decode_all(data[: before * RECORD_SIZE])) == good


def test_a_block_of_held_records_shares_one_state_and_a_lost_record_is_centred():
    held = ControlState({"boom_slew": -0.25}, ["water"])
    lost = held.encode()[:-1] + b"\x01"  # what a device that was lost while moving logs
    states, problem = ControlState.decode_block(held.encode() * 2 + lost + held.encode())
    assert problem is None
    assert states[0] is states[1] and states[1] is not states[3] and states[3] == held
    assert states[2] == ControlState.lost() and states[2].axes == ControlState().axes


def test_button_bits_name_the_buttons_held():
    state = ControlState(buttons=["spray", "end"])
    assert state.button_bits == button_bit("spray") | button_bit("end")
    assert all(bool(state.button_bits & button_bit(name)) == state.button(name) for name in BUTTONS)
    with pytest.raises(ValueError, match="spray"):
        button_bit("spary")
