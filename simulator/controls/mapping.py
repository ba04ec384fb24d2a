"""Control mappings: which lever, stick, key or bit drives which control, and how it responds.

A mapping is a TOML file (format in ``docs/serial-protocol.md`` and ``docs/robot.md``). Each
axis of :data:`~simulator.controls.state.AXES` may be bound either to an analog source
(a serial channel, a gamepad axis or hat) with its calibration ``min``/``center``/``max``, a
``dead_zone`` (share of the half range read as zero, the rest rescaled so there is no jump),
a response ``expo`` (0 = linear, 1 = cubic: ``v' = (1 - expo) v + expo v^3``) and ``invert``;
or to a ``positive`` / ``negative`` pair of digital sources (keys, buttons, bits). Each button
of :data:`~simulator.controls.state.BUTTONS` is bound to one digital source; an analog source
with a threshold (``"axis:5>0.5"``) works as a button too (gamepad triggers).

Source strings: ``channel:N`` and ``bit:N`` (serial remote), ``axis:N``, ``button:N``,
``hat:N:x``/``hat:N:y`` and ``hat:N:up|down|left|right`` (gamepad), ``key:NAME`` (keyboard,
pygame key names such as ``key:space`` or ``key:left shift``).

The default mappings shipped with the simulator live next to this module
(``serial-default.toml``, ``gamepad-default.toml``, ``keyboard-default.toml``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from simulator.controls.state import AXES, BUTTONS, ControlState

DEVICES = ("serial", "gamepad", "keyboard")
DEFAULTS_DIR = Path(__file__).resolve().parent

# source kinds each device offers, analog (read as a number) and digital (pressed or not)
_ANALOG = {"serial": {"channel"}, "gamepad": {"axis", "hat"}, "keyboard": set()}
_DIGITAL = {"serial": {"bit"}, "gamepad": {"button", "hat"}, "keyboard": {"key"}}
_HAT_DIRECTIONS = {"up": (1, 1), "down": (1, -1), "left": (0, -1), "right": (0, 1)}
MAX_INDEX = 63


class MappingError(ValueError):
    """A mapping file or binding that cannot be used; the message says where and why."""


@dataclass(frozen=True)
class Source:
    """One input of a device.

    kind      : "channel", "bit", "axis", "button", "hat" or "key"
    index     : channel / bit / axis / button / hat number (0 for keys)
    part      : hat component ("x", "y") or direction ("up", ...); key name for keys
    threshold : for an analog source used as a button: pressed when value > threshold
                (or < threshold when ``below``)
    """

    kind: str
    index: int = 0
    part: str = ""
    threshold: float | None = None
    below: bool = False

    @classmethod
    def parse(cls, text: str) -> Source:
        """Parse ``"channel:3"``, ``"axis:5>0.5"``, ``"hat:0:up"``, ``"key:left shift"``."""
        if not isinstance(text, str) or ":" not in text:
            raise MappingError(f"bad source {text!r}: expected KIND:INDEX, e.g. 'channel:3' or 'key:space'")
        kind, _, rest = text.partition(":")
        if kind == "key":
            if not rest:
                raise MappingError(f"bad source {text!r}: no key name")
            return cls("key", 0, rest)
        threshold = None
        below = False
        for op in (">", "<"):
            if op in rest:
                rest, _, limit = rest.partition(op)
                try:
                    threshold = float(limit)
                except ValueError:
                    raise MappingError(f"bad source {text!r}: threshold {limit!r} is not a number") from None
                below = op == "<"
        index_text, _, part = rest.partition(":")
        try:
            index = int(index_text)
        except ValueError:
            raise MappingError(f"bad source {text!r}: {index_text!r} is not a number") from None
        if not 0 <= index <= MAX_INDEX:
            raise MappingError(f"bad source {text!r}: index out of range 0..{MAX_INDEX}")
        if kind not in ("channel", "bit", "axis", "button", "hat"):
            raise MappingError(f"bad source {text!r}: unknown kind {kind!r}")
        if kind == "hat" and part not in ("x", "y", *_HAT_DIRECTIONS):
            raise MappingError(f"bad source {text!r}: a hat needs :x, :y, :up, :down, :left or :right")
        if kind != "hat" and part:
            raise MappingError(f"bad source {text!r}: unexpected {part!r}")
        return cls(kind, index, part, threshold, below)

    def __str__(self) -> str:
        if self.kind == "key":
            return f"key:{self.part}"
        text = f"{self.kind}:{self.index}" + (f":{self.part}" if self.part else "")
        if self.threshold is not None:
            text += f"{'<' if self.below else '>'}{self.threshold:g}"
        return text

    @property
    def analog(self) -> bool:
        """Whether this source gives a number (as opposed to pressed / not pressed)."""
        return (self.kind in ("channel", "axis") or (self.kind == "hat" and self.part in ("x", "y"))) and (
            self.threshold is None
        )


@dataclass
class RawInput:
    """One reading of a device, before mapping.

    channels : serial channel values, raw 16-bit integers
    bits     : serial button bitfield
    axes     : gamepad axes, floats in [-1, 1]
    buttons  : gamepad buttons, pressed or not
    hats     : gamepad hats, (x, y) each -1, 0 or 1
    keys     : names of the keyboard keys held
    """

    channels: Sequence[int] = ()
    bits: int = 0
    axes: Sequence[float] = ()
    buttons: Sequence[bool] = ()
    hats: Sequence[tuple[int, int]] = ()
    keys: frozenset[str] = frozenset()

    def value(self, source: Source) -> float | None:
        """The number an analog source reads; None where the device has no such input (a
        channel beyond those the remote's frames carry, an axis or hat the pad lacks)."""
        if source.kind == "hat":
            if source.index >= len(self.hats):
                return None
            return float(self.hats[source.index][0 if source.part == "x" else 1])
        values: Sequence[float] = self.channels if source.kind == "channel" else self.axes
        return float(values[source.index]) if source.index < len(values) else None

    def pressed(self, source: Source) -> bool:
        """Whether a digital source (or an analog one with a threshold) is pressed."""
        if source.threshold is not None:
            value = self.value(source)
            if value is None:  # an input the device lacks is never pressed
                return False
            return value < source.threshold if source.below else value > source.threshold
        if source.kind == "bit":
            return bool(self.bits >> source.index & 1)
        if source.kind == "button":
            return source.index < len(self.buttons) and bool(self.buttons[source.index])
        if source.kind == "key":
            return source.part in self.keys
        if source.kind == "hat":
            component, sign = _HAT_DIRECTIONS[source.part]
            return source.index < len(self.hats) and self.hats[source.index][component] == sign
        return False


@dataclass(frozen=True)
class AxisBinding:
    """How one control axis is produced.

    source          : analog source, or None for a positive/negative pair
    positive, negative : digital sources giving +1 / -1 (either may be None)
    minimum, center, maximum : calibration of the analog source, in its raw units
    dead_zone       : share of each half range read as zero, [0, 0.9]
    expo            : response curve, 0 linear .. 1 cubic
    invert          : flip the sign
    """

    source: Source | None = None
    positive: Source | None = None
    negative: Source | None = None
    minimum: float = -1.0
    center: float = 0.0
    maximum: float = 1.0
    dead_zone: float = 0.0
    expo: float = 0.0
    invert: bool = False

    def read(self, raw: RawInput) -> float:
        """The axis value in [-1, 1] for this reading."""
        if self.source is None:
            value = float(raw.pressed(self.positive)) if self.positive else 0.0
            value -= float(raw.pressed(self.negative)) if self.negative else 0.0
        else:
            reading = raw.value(self.source)
            # An input the device lacks reads as the lever at rest. A raw 0 would be one end of
            # a serial channel's range: full speed for as long as the frames stay short.
            value = 0.0 if reading is None else self.shape(reading)
        return -value if self.invert else value

    def shape(self, reading: float) -> float:
        """Calibration, dead zone and response curve of an analog reading (no inversion)."""
        if reading >= self.center:
            span = self.maximum - self.center
        else:
            span = self.center - self.minimum
        value = (reading - self.center) / span if span > 0 else 0.0
        value = max(-1.0, min(1.0, value))
        magnitude = abs(value)
        if magnitude <= self.dead_zone:
            return 0.0
        magnitude = (magnitude - self.dead_zone) / (1.0 - self.dead_zone)
        magnitude = (1.0 - self.expo) * magnitude + self.expo * magnitude**3
        return math.copysign(magnitude, value)


@dataclass
class Mapping:
    """A device's bindings: control axis / button name -> binding.

    device  : "serial", "gamepad" or "keyboard"
    name    : free text (the remote's make, who learned it and when)
    baudrate : serial line speed (serial mappings only)
    """

    device: str
    axes: dict[str, AxisBinding] = field(default_factory=dict)
    buttons: dict[str, Source] = field(default_factory=dict)
    name: str = ""
    baudrate: int = 115200

    def apply(self, raw: RawInput) -> ControlState:
        """The control state for one device reading."""
        axes = {name: binding.read(raw) for name, binding in self.axes.items()}
        held = [name for name, source in self.buttons.items() if raw.pressed(source)]
        return ControlState(axes, held)

    def absent(self, raw: RawInput) -> list[str]:
        """The controls bound to an analog input that ``raw`` lacks (read as centred, or as
        released for a button), in :data:`AXES` then :data:`BUTTONS` order."""
        names = [name for name in AXES if name in self.axes and self.axes[name].source is not None
                 and raw.value(self.axes[name].source) is None]
        return names + [name for name in BUTTONS if name in self.buttons
                        and self.buttons[name].threshold is not None and raw.value(self.buttons[name]) is None]

    def to_toml(self) -> str:
        """The mapping as TOML text, readable by :func:`load_mapping`."""
        lines = ["# SOE control mapping (see docs/serial-protocol.md and docs/robot.md)",
                 f"device = {_toml(self.device)}", f"name = {_toml(self.name)}"]
        if self.device == "serial":
            lines.append(f"baudrate = {self.baudrate}")
        for axis in AXES:
            binding = self.axes.get(axis)
            if binding is None:
                continue
            lines += ["", f"[axes.{axis}]"]
            if binding.source is not None:
                lines.append(f"source = {_toml(str(binding.source))}")
                if binding.source.kind != "hat":
                    lines += [f"min = {_toml(binding.minimum)}", f"center = {_toml(binding.center)}",
                              f"max = {_toml(binding.maximum)}"]
                lines += [f"dead_zone = {_toml(binding.dead_zone)}", f"expo = {_toml(binding.expo)}"]
            for side in ("positive", "negative"):
                source = getattr(binding, side)
                if source is not None:
                    lines.append(f"{side} = {_toml(str(source))}")
            lines.append(f"invert = {_toml(binding.invert)}")
        if self.buttons:
            lines += ["", "[buttons]"]
            lines += [f"{name} = {_toml(str(self.buttons[name]))}" for name in BUTTONS if name in self.buttons]
        return "\n".join(lines) + "\n"


def parse_mapping(doc: dict, where: str = "mapping") -> Mapping:
    """Validate a mapping document (parsed TOML) and build the :class:`Mapping`."""
    device = doc.get("device")
    if device not in DEVICES:
        raise MappingError(f"{where}: 'device' must be one of {', '.join(DEVICES)}, not {device!r}")
    unknown = set(doc) - {"device", "name", "baudrate", "axes", "buttons"}
    if unknown:
        raise MappingError(f"{where}: unknown keys {', '.join(sorted(unknown))}")
    baudrate = doc.get("baudrate", 115200)
    if not isinstance(baudrate, int) or isinstance(baudrate, bool) or baudrate <= 0:
        raise MappingError(f"{where}: 'baudrate' must be a positive whole number")
    mapping = Mapping(device, name=str(doc.get("name", "")), baudrate=baudrate)
    axes = doc.get("axes", {})
    if not isinstance(axes, dict):
        raise MappingError(f"{where}: [axes] must be a table")
    for axis, table in axes.items():
        if axis not in AXES:
            raise MappingError(f"{where}: unknown axis {axis!r}; axes are: {', '.join(AXES)}")
        mapping.axes[axis] = _parse_axis(table, device, f"{where}: axes.{axis}")
    buttons = doc.get("buttons", {})
    if not isinstance(buttons, dict):
        raise MappingError(f"{where}: [buttons] must be a table")
    for button, text in buttons.items():
        if button not in BUTTONS:
            raise MappingError(f"{where}: unknown button {button!r}; buttons are: {', '.join(BUTTONS)}")
        mapping.buttons[button] = _digital(text, device, f"{where}: buttons.{button}")
    return mapping


def load_mapping(path: str | Path) -> Mapping:
    """Read a mapping file; a bare name (``"gamepad-default.toml"``) finds a shipped default."""
    path = Path(path)
    if not path.exists() and (DEFAULTS_DIR / path.name).exists() and path.parent == Path("."):
        path = DEFAULTS_DIR / path.name
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MappingError(f"mapping file {str(path)!r} not found") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise MappingError(f"cannot read mapping {str(path)!r}: {error}") from None
    return parse_mapping(doc, str(path))


def mapping_for_device(path: str | Path, device_spec: str) -> Mapping:
    """The mapping file ``path`` for the device a command line names (``keyboard``, ``gamepad``
    or ``serial:PORT``): MappingError when it cannot be read, or when it maps another device
    (a serial remote's learned file given to a gamepad) or the device is an operator."""
    device = device_spec.split(":", 1)[0]
    if device not in DEVICES:
        raise MappingError(f"a mapping file is for a control device (keyboard, gamepad or serial:PORT), "
                           f"not {device_spec!r}")
    mapping = load_mapping(path)
    if mapping.device != device:
        kind = {"serial": "serial remote", "gamepad": "gamepad", "keyboard": "keyboard"}
        raise MappingError(f"{str(path)!r} is a {kind[mapping.device]} mapping, and this runs with a "
                           f"{kind[device]}")
    return mapping


def default_mapping(device: str) -> Mapping:
    """The shipped default mapping of ``device`` ("serial", "gamepad", "keyboard")."""
    if device not in DEVICES:
        raise MappingError(f"unknown device {device!r}; devices are: {', '.join(DEVICES)}")
    return load_mapping(DEFAULTS_DIR / f"{device}-default.toml")


def save_mapping(mapping: Mapping, path: str | Path) -> None:
    """Write ``mapping`` as TOML (validated by reading it back first)."""
    text = mapping.to_toml()
    parse_mapping(tomllib.loads(text), str(path))
    Path(path).write_text(text, encoding="utf-8")


def _parse_axis(table: object, device: str, where: str) -> AxisBinding:
    if not isinstance(table, dict):
        raise MappingError(f"{where}: must be a table")
    known = {"source", "positive", "negative", "min", "center", "max", "dead_zone", "expo", "invert"}
    unknown = set(table) - known
    if unknown:
        raise MappingError(f"{where}: unknown keys {', '.join(sorted(unknown))}")
    invert = table.get("invert", False)
    if not isinstance(invert, bool):
        raise MappingError(f"{where}: 'invert' must be true or false")
    if "source" in table:
        if "positive" in table or "negative" in table:
            raise MappingError(f"{where}: give either 'source' or 'positive'/'negative', not both")
        source = Source.parse(table["source"]) if isinstance(table["source"], str) else None
        if source is None or not source.analog or source.kind not in _ANALOG[device]:
            raise MappingError(
                f"{where}: 'source' must be an analog input of a {device} device "
                f"({', '.join(sorted(_ANALOG[device])) or 'none'}), not {table['source']!r}"
            )
        default_min, default_max = (-1.0, 1.0)
        minimum = _number(table, "min", default_min, where)
        center = _number(table, "center", (minimum + _number(table, "max", default_max, where)) / 2, where)
        maximum = _number(table, "max", default_max, where)
        if not minimum <= center <= maximum or minimum >= maximum:
            raise MappingError(f"{where}: calibration needs min <= center <= max and min < max")
        dead_zone = _number(table, "dead_zone", 0.0, where)
        expo = _number(table, "expo", 0.0, where)
        if not 0.0 <= dead_zone <= 0.9:
            raise MappingError(f"{where}: 'dead_zone' must be within 0..0.9")
        if not 0.0 <= expo <= 1.0:
            raise MappingError(f"{where}: 'expo' must be within 0..1")
        return AxisBinding(source, None, None, minimum, center, maximum, dead_zone, expo, invert)
    positive = _digital(table["positive"], device, f"{where}.positive") if "positive" in table else None
    negative = _digital(table["negative"], device, f"{where}.negative") if "negative" in table else None
    if positive is None and negative is None:
        raise MappingError(f"{where}: needs 'source', or 'positive' and/or 'negative'")
    return AxisBinding(None, positive, negative, invert=invert)


def _digital(text: object, device: str, where: str) -> Source:
    source = Source.parse(text) if isinstance(text, str) else None
    if source is None:
        raise MappingError(f"{where}: a source must be text such as 'bit:0', not {text!r}")
    if source.threshold is not None:
        if source.kind not in _ANALOG[device]:
            raise MappingError(f"{where}: a {device} device has no analog input {source.kind!r}")
    elif source.analog or source.kind not in _DIGITAL[device]:
        raise MappingError(
            f"{where}: must be a button input of a {device} device "
            f"({', '.join(sorted(_DIGITAL[device]))}, or an analog input with a threshold), not {text!r}"
        )
    return source


def _number(table: dict, key: str, default: float, where: str) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MappingError(f"{where}: {key!r} must be a finite number")
    return float(value)


def _toml(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    text = str(value).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{text}"'
