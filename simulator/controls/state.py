"""The control state every device produces and the session consumes, with its log encoding.

A :class:`ControlState` is one sample of the operator's controls: named axes in [-1, 1] and
named buttons (held or not), plus a flag saying the device that produced it is lost. The order
of :data:`AXES` and :data:`BUTTONS` is fixed here, in one place, because session logs store
states positionally (:meth:`ControlState.encode`): names are only ever appended, never
reordered or removed, and :data:`LAYOUT_VERSION` changes when they grow.

Axis values are quantised to the 16-bit grid of the log encoding when the state is built, so
a state replayed from a log is bit-for-bit the state the live session saw.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator, Mapping
from typing import Protocol

import numpy as np

# (name, label, what a positive value does). Machine axes first, then the view.
_AXIS_TABLE: tuple[tuple[str, str, str], ...] = (
    ("drive", "carrier drive", "forward"),
    ("steer", "carrier steering", "left"),
    ("boom_slew", "boom slew", "left"),
    ("boom_lift", "boom lift", "up"),
    ("boom_telescope", "boom telescope", "out"),
    ("boom2_fold", "second boom", "up"),
    ("boom2_telescope", "second telescope", "out"),
    ("nozzle_rotate", "nozzle rotation", "clockwise, seen from behind the nozzle"),
    ("nozzle_tilt", "nozzle tilt", "up"),
    ("camera_pan", "camera pan", "left"),
    ("camera_tilt", "camera tilt", "up"),
    ("camera_zoom", "camera zoom", "in"),
)

# (name, label). Held buttons act while held; the toggles act on the press.
_BUTTON_TABLE: tuple[tuple[str, str], ...] = (
    ("spray", "spray (concrete to the nozzle while held)"),
    ("pump_up", "pump output up"),
    ("pump_down", "pump output down"),
    ("accelerator_up", "accelerator dosage up"),
    ("accelerator_down", "accelerator dosage down"),
    ("air_up", "nozzle air up"),
    ("air_down", "nozzle air down"),
    ("water", "water through the nozzle while held (washing the rock)"),
    ("oscillation", "nozzle oscillation on/off"),
    ("lights", "boom lights on/off"),
    ("camera", "next camera mode"),
    ("end", "end the session"),
)

AXES: tuple[str, ...] = tuple(name for name, _, _ in _AXIS_TABLE)
BUTTONS: tuple[str, ...] = tuple(name for name, _ in _BUTTON_TABLE)
MACHINE_AXES: tuple[str, ...] = AXES[: AXES.index("camera_pan")]
AXIS_LABELS: dict[str, tuple[str, str]] = {name: (label, positive) for name, label, positive in _AXIS_TABLE}
BUTTON_LABELS: dict[str, str] = dict(_BUTTON_TABLE)

LAYOUT_VERSION = 1

_AXIS_INDEX = {name: i for i, name in enumerate(AXES)}
_BUTTON_INDEX = {name: i for i, name in enumerate(BUTTONS)}
_QUANTUM = 32767
# axes as int16, buttons as a uint16 bitfield, one flags byte (bit 0: device lost)
_RECORD = struct.Struct(f"<{len(AXES)}hHB")
RECORD_SIZE = _RECORD.size
# the same record as a numpy dtype, to check a block of records at once
_RECORD_DTYPE = np.dtype([("axes", "<i2", (len(AXES),)), ("buttons", "<u2"), ("flags", "u1")])
assert _RECORD_DTYPE.itemsize == RECORD_SIZE
_CORRUPT = "corrupt control record (unknown buttons, flags or axis values)"
_CENTRED = (0,) * len(AXES)


def _quantise(value: float) -> int:
    if value != value:  # NaN from a broken device reads as centred
        return 0
    return int(round(max(-1.0, min(1.0, float(value))) * _QUANTUM))


# the frozenset of each button bitfield seen, built once (there are few distinct ones)
_HELD: dict[int, frozenset[str]] = {}


def button_bit(name: str) -> int:
    """The bit of button ``name`` in :attr:`ControlState.button_bits`; ValueError for an
    unknown name."""
    return 1 << _button_index(name)


def held_buttons(bits: int) -> frozenset[str]:
    """The names of the buttons whose bits (:attr:`ControlState.button_bits`) are set."""
    held = _HELD.get(bits)
    if held is None:
        held = _HELD[bits] = frozenset(name for i, name in enumerate(BUTTONS) if bits >> i & 1)
    return held


def held_in_records(data: bytes, name: str) -> np.ndarray:
    """(k,) bool: whether button ``name`` is held in each of the consecutive control records
    ``data`` (len(data) a multiple of :data:`RECORD_SIZE`), without decoding them."""
    return (np.frombuffer(data, dtype=_RECORD_DTYPE)["buttons"] & button_bit(name)) != 0


def axis_indices(names: Iterable[str]) -> tuple[int, ...]:
    """The positions of axes ``names`` in :data:`AXES`, for :meth:`ControlState.axis_values`;
    ValueError for an unknown name."""
    return tuple(_axis_index(name) for name in names)


class ControlState:
    """One immutable sample of the controls.

    axes     : mapping axis name -> value in [-1, 1] (clamped; missing axes are 0)
    buttons  : names of the buttons held
    device_lost : True when the device stopped answering; such a state has the spray off
                  and every axis centred, whatever was passed

    Unknown names raise ValueError listing the valid ones.
    """

    __slots__ = ("_axes", "_buttons", "_lost")

    def __init__(
        self,
        axes: Mapping[str, float] | None = None,
        buttons: Iterable[str] = (),
        device_lost: bool = False,
    ) -> None:
        raw = [0] * len(AXES)
        bits = 0
        if not device_lost:
            for name, value in (axes or {}).items():
                raw[_axis_index(name)] = _quantise(value)
            for name in buttons:
                bits |= 1 << _button_index(name)
        self._axes = tuple(raw)
        self._buttons = bits
        self._lost = bool(device_lost)

    @classmethod
    def neutral(cls) -> ControlState:
        """Every axis centred, no button held."""
        return cls()

    @classmethod
    def lost(cls) -> ControlState:
        """The state a device reports once it is lost: everything off."""
        return cls(device_lost=True)

    def axis(self, name: str) -> float:
        """The value of axis ``name`` in [-1, 1]."""
        return self._axes[_axis_index(name)] / _QUANTUM

    def button(self, name: str) -> bool:
        """Whether button ``name`` is held."""
        return bool(self._buttons >> _button_index(name) & 1)

    @property
    def device_lost(self) -> bool:
        return self._lost

    @property
    def axes(self) -> dict[str, float]:
        """Every axis by name, in :data:`AXES` order."""
        return {name: raw / _QUANTUM for name, raw in zip(AXES, self._axes, strict=True)}

    @property
    def buttons(self) -> frozenset[str]:
        """The names of the buttons held."""
        return held_buttons(self._buttons)

    @property
    def button_bits(self) -> int:
        """The buttons held as bits (bit i: :data:`BUTTONS` [i]), for cheap comparisons."""
        return self._buttons

    def axis_values(self, indices: tuple[int, ...]) -> list[float]:
        """The values of the axes at ``indices`` into :data:`AXES` (see :func:`axis_indices`)."""
        axes = self._axes
        return [axes[i] / _QUANTUM for i in indices]

    def replace(
        self,
        axes: Mapping[str, float] | None = None,
        buttons: Mapping[str, bool] | None = None,
    ) -> ControlState:
        """A copy with some axes set and some buttons pressed (True) or released (False)."""
        if self._lost:
            return self
        merged = self.axes
        for name, value in (axes or {}).items():
            _axis_index(name)
            merged[name] = value
        held = set(self.buttons)
        for name, down in (buttons or {}).items():
            _button_index(name)
            (held.add if down else held.discard)(name)
        return ControlState(merged, held)

    def encode(self) -> bytes:
        """The fixed-size log record (:data:`RECORD_SIZE` bytes, little-endian)."""
        return _RECORD.pack(*self._axes, self._buttons, 1 if self._lost else 0)

    @classmethod
    def decode(cls, record: bytes) -> ControlState:
        """Inverse of :meth:`encode`; ValueError on a record of the wrong size or content."""
        if len(record) != RECORD_SIZE:
            raise ValueError(
                f"a control record is {RECORD_SIZE} bytes (layout {LAYOUT_VERSION}), not {len(record)}"
            )
        states, problem = cls.decode_block(record)
        if problem is not None:
            raise ValueError(problem)
        return states[0]

    @classmethod
    def decode_all(cls, data: bytes) -> Iterator[ControlState]:
        """The states of consecutive records (len(data) a multiple of :data:`RECORD_SIZE`), in
        order; a record equal to the one before it gives the same (immutable) object again.
        ValueError where :meth:`decode` would refuse a record (the one after the last state
        yielded)."""
        states, problem = cls.decode_block(data)
        yield from states
        if problem is not None:
            raise ValueError(problem)

    @classmethod
    def decode_block(cls, data: bytes) -> tuple[list[ControlState], str | None]:
        """The states of consecutive records, as :meth:`decode_all` gives them, at once: those
        before the first record :meth:`decode` would refuse, and why it refuses that one (None
        when every record is good). ValueError when len(data) is not a multiple of
        :data:`RECORD_SIZE`."""
        if len(data) % RECORD_SIZE:
            raise ValueError(f"{len(data)} bytes are not whole control records of {RECORD_SIZE} bytes")
        records = np.frombuffer(data, dtype=_RECORD_DTYPE)
        # int16 holds one value below -_QUANTUM; nothing above it
        bad = ((records["buttons"] >> len(BUTTONS)) != 0) | ((records["flags"] & 0xFE) != 0)
        bad |= (records["axes"] < -_QUANTUM).any(axis=1)
        problem = None
        if bad.any():
            first = int(np.argmax(bad))
            data, problem = data[: first * RECORD_SIZE], _CORRUPT
        states: list[ControlState] = []
        append, new = states.append, object.__new__
        previous = state = None
        for fields in _RECORD.iter_unpack(data):
            if fields != previous:
                previous = fields
                state = new(cls)
                if fields[-1]:
                    state._axes, state._buttons, state._lost = _CENTRED, 0, True
                else:
                    state._axes, state._buttons, state._lost = fields[:-2], fields[-2], False
            append(state)
        return states, problem

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ControlState):
            return NotImplemented
        return (self._axes, self._buttons, self._lost) == (other._axes, other._buttons, other._lost)

    def __hash__(self) -> int:
        return hash((self._axes, self._buttons, self._lost))

    def __repr__(self) -> str:
        if self._lost:
            return "ControlState(device_lost=True)"
        moved = {name: round(value, 4) for name, value in self.axes.items() if value}
        return f"ControlState(axes={moved}, buttons={sorted(self.buttons)})"


class ControlDevice(Protocol):
    """What every input device offers the station: a fresh state each frame."""

    def poll(self) -> ControlState:
        """The controls now; never raises for device trouble (a lost device says so instead)."""
        ...

    def close(self) -> None:
        """Release the device."""
        ...


def _axis_index(name: str) -> int:
    try:
        return _AXIS_INDEX[name]
    except KeyError:
        raise ValueError(f"unknown control axis {name!r}; axes are: {', '.join(AXES)}") from None


def _button_index(name: str) -> int:
    try:
        return _BUTTON_INDEX[name]
    except KeyError:
        raise ValueError(f"unknown control button {name!r}; buttons are: {', '.join(BUTTONS)}") from None
