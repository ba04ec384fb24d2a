"""The station protocol: every message between a station and the LMS, and its one validator.

Both sides import this module: the station program checks what the server sends, the LMS's
station consumer checks what stations send, and each checks what it is about to send itself, so
a shape is written down once (``docs/station-protocol.md`` describes it for people). The shape
follows OCPP, which chargers and their backends use for the same problem: a versioned JSON
envelope; ``hello`` answered ``accepted`` or ``rejected`` before anything else; a heartbeat at
an interval the server sets; every *call* carries an ``id`` and is answered by a ``result`` or
an ``error`` with that ``id``; live frames and events are fire-and-forget.

An envelope is a JSON object ``{"v": 1, "type": T, "id": ID, "seq": N, "payload": {...}}``:

v       : :data:`PROTOCOL_VERSION`
type    : one of :data:`STATION_MESSAGES` (station to server) or :data:`SERVER_MESSAGES`
id      : on a call and its answer, 1-64 characters of ``A-Z a-z 0-9 . _ : -``
seq     : on everything a station sends: a whole number that grows with each message of a
          station's run (it goes on across reconnects, so an old frame sent again is known)
payload : the message's fields, checked by the table below

:func:`parse` turns text into a :class:`Message` or raises :class:`ProtocolError` (with the code
of the error frame to answer, and the ``id`` when the message had one); :func:`encode` checks
and writes one. Nothing here does input or output.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from simulator import metrics

PROTOCOL_VERSION = 1

# A live frame holds ~100 statistics (~6 kB); the rest is small. Bigger is a fault, not data.
MAX_STATION_FRAME_BYTES = 32_768
# attempt.launch carries the scenario document (targets and regions included).
MAX_SERVER_FRAME_BYTES = 262_144
MAX_ID_CHARS = 64
MAX_TEXT_CHARS = 500
MAX_STATS = 400
MAX_REQUIREMENTS = 64
MAX_SEQ = 2**53  # what a JSON number holds exactly in every client
MAX_CAPABILITIES = 32

_ID = re.compile(r"^[A-Za-z0-9._:-]{1,64}$")

# Error codes of an error frame (payload ``code``).
BAD_JSON = "bad_json"
BAD_MESSAGE = "bad_message"
TOO_BIG = "too_big"
UNKNOWN_TYPE = "unknown_type"
UNSUPPORTED_VERSION = "unsupported_version"
STALE_SEQ = "stale_seq"
NOT_ACCEPTED = "not_accepted"
UNKNOWN_ATTEMPT = "unknown_attempt"
WRONG_STATE = "wrong_state"
BUSY = "busy"
INTERNAL = "internal"

# Events of an attempt a station reports (``event`` payload ``kind``); the session's own names.
EVENT_KINDS = ("requirement_met", "requirement_failed", "collision", "fall_out", "target_popped",
               "ended", "adjusted", "warning")
REQUIREMENT_STATES = ("met", "not_yet", "failed")

# Capabilities a station may announce in hello.
CAPABILITIES = ("autopilot", "sloppy", "keyboard", "gamepad", "serial", "window", "headless")


class ProtocolError(ValueError):
    """A message that breaks the protocol: ``code`` for the error frame, ``detail`` for people,
    ``message_id`` the offending message's ``id`` when it had a valid one."""

    def __init__(self, code: str, detail: str, message_id: str | None = None) -> None:
        super().__init__(detail)
        self.code = code
        self.detail = detail
        self.message_id = message_id


@dataclass(frozen=True)
class Message:
    """One checked message. ``payload`` holds only the fields its type defines."""

    type: str
    payload: dict[str, Any] = field(default_factory=dict)
    id: str | None = None
    seq: int | None = None

    @property
    def is_call(self) -> bool:
        return self.type in CALLS


# --- field checks: each takes the value and returns it cleaned, or raises ValueError --------


Check = Callable[[Any], Any]


def _int(low: int = 0, high: int = MAX_SEQ) -> Check:
    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ValueError(f"must be a whole number from {low} to {high}")
        return value
    return check


def _number(low: float = -math.inf, high: float = math.inf) -> Check:
    def check(value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or not low <= value <= high:
            raise ValueError(f"must be a finite number from {low:g} to {high:g}")
        return float(value)
    return check


def _text(max_chars: int = MAX_TEXT_CHARS, *, pattern: re.Pattern[str] | None = None) -> Check:
    def check(value: Any) -> str:
        if not isinstance(value, str) or len(value) > max_chars:
            raise ValueError(f"must be text of at most {max_chars} characters")
        if pattern is not None and not pattern.match(value):
            raise ValueError(f"must match {pattern.pattern}")
        return value
    return check


def _bool(value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError("must be true or false")
    return value


def _optional(check: Check) -> Check:
    def optional(value: Any) -> Any:
        return None if value is None else check(value)
    return optional


def _one_of(*choices: str) -> Check:
    def check(value: Any) -> str:
        if value not in choices:
            raise ValueError(f"must be one of {', '.join(choices)}")
        return value
    return check


def _list(item: Check, max_items: int) -> Check:
    def check(value: Any) -> list[Any]:
        if not isinstance(value, list) or len(value) > max_items:
            raise ValueError(f"must be a list of at most {max_items} items")
        return [item(v) for v in value]
    return check


def _vector3(value: Any) -> list[float]:
    if not isinstance(value, list) or len(value) != 3:
        raise ValueError("must be [x, y, z]")
    return [_number(-1e6, 1e6)(v) for v in value]


def _object(value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError("must be an object")
    return value


# Statistic keys already found to be metric names: every live frame of every station repeats
# the same few dozen, and this check runs on each (bounded, so that a flood of new keys, which
# the check refuses anyway, cannot grow it).
_KNOWN_STATS: set[str] = set()
_KNOWN_STATS_MAX = 20_000


def _stats(value: Any) -> dict[str, float | None]:
    """Statistics keyed by :mod:`simulator.metrics` names (``metric@region`` per region):
    finite numbers, or null for a statistic with no value yet (no sample, nothing sprayed)."""
    if not isinstance(value, dict) or len(value) > MAX_STATS:
        raise ValueError(f"must be an object of at most {MAX_STATS} statistics")
    isfinite = math.isfinite
    for key, number in value.items():
        if key not in _KNOWN_STATS:
            try:
                metrics.split_qualified(key)
            except (KeyError, ValueError, TypeError):
                raise ValueError(f"names an unknown statistic {str(key)[:80]!r}") from None
            if len(_KNOWN_STATS) < _KNOWN_STATS_MAX:
                _KNOWN_STATS.add(key)
        kind = type(number)  # exact types: a bool is an int to isinstance, not a number here
        if not (number is None or (kind is float and isfinite(number)) or kind is int):
            raise ValueError(f"has {str(key)[:80]!r} that is not a finite number")
    return value


def _requirement(value: Any) -> dict[str, Any]:
    return _fields(value, {"state": _one_of(*REQUIREMENT_STATES), "value": _optional(_number())}, "requirement")


def _nozzle(value: Any) -> dict[str, Any]:
    return _fields(value, {"position": _vector3, "direction": _vector3}, "nozzle")


def _environment(value: Any) -> dict[str, Any]:
    return _fields(value, {"ref": _text(128), "url": _optional(_text(500)),
                           "bytes": _optional(_int(0, 2**40))}, "environment")


def _station(value: Any) -> dict[str, Any]:
    return _fields(value, {"id": _int(1), "name": _text(100), "organisation": _text(200)}, "station")


def _fields(value: Any, spec: Mapping[str, Check], where: str, optional: frozenset[str] = frozenset()) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"{where} must be an object")
    unknown = sorted(set(value) - set(spec))
    if unknown:
        raise ValueError(f"{where} has unknown field {unknown[0][:40]!r}")
    clean = {}
    for name, check in spec.items():
        if name not in value:
            if name in optional:
                continue
            raise ValueError(f"{where} lacks {name!r}")
        try:
            clean[name] = check(value[name])
        except ValueError as error:
            raise ValueError(f"{where}.{name} {error}") from None
    return clean


@dataclass(frozen=True)
class Schema:
    """A message type: its payload fields (``fields``; ``optional`` may be left out)."""

    fields: Mapping[str, Check]
    optional: frozenset[str] = frozenset()


_ATTEMPT = _int(1, 2**63 - 1)

#: what a station sends
STATION_MESSAGES: dict[str, Schema] = {
    "hello": Schema({
        "key": _text(200), "station_version": _text(40), "build": _text(80),
        "protocol": _int(1, 1000), "capabilities": _list(_one_of(*CAPABILITIES), MAX_CAPABILITIES),
        "boot": _text(MAX_ID_CHARS, pattern=_ID), "running": _optional(_ATTEMPT),
        "outbox": _list(_ATTEMPT, 1000),
    }, optional=frozenset({"key"})),
    "heartbeat": Schema({}),
    "attempt.started": Schema({"attempt": _ATTEMPT}),
    "attempt.failed": Schema({"attempt": _ATTEMPT, "reason": _text()}),
    "attempt.ended": Schema({"attempt": _ATTEMPT, "reason": _text(), "stopped": _optional(_text())}),
    "live": Schema({
        "attempt": _ATTEMPT, "time_s": _number(0, 1e7), "time_left_s": _optional(_number(0, 1e7)),
        "stats": _stats, "requirements": _list(_requirement, MAX_REQUIREMENTS), "nozzle": _nozzle,
        "spraying": _bool,
    }),
    "event": Schema({"attempt": _ATTEMPT, "time_s": _number(0, 1e7), "kind": _one_of(*EVENT_KINDS),
                     "message": _text()}),
    "result": Schema({"data": _object}, optional=frozenset({"data"})),
    "error": Schema({"code": _text(40), "detail": _text()}),
}

#: what the server sends
SERVER_MESSAGES: dict[str, Schema] = {
    "accepted": Schema({"station": _station, "heartbeat_s": _int(1, 3600), "server_time": _text(40)}),
    "rejected": Schema({"reason": _text()}),
    "attempt.launch": Schema({
        "attempt": _ATTEMPT, "scenario": _object, "seed": _int(0, 2**32 - 1), "environment": _environment,
        "upload_url": _text(500), "student": _text(200), "assignment": _text(200),
    }),
    "attempt.end": Schema({"attempt": _ATTEMPT, "reason": _text()}),
    "result": Schema({"data": _object}, optional=frozenset({"data"})),
    "error": Schema({"code": _text(40), "detail": _text()}),
}

#: messages that need an answer (``result``/``error``, or ``accepted``/``rejected`` for hello)
CALLS = frozenset({"hello", "heartbeat", "attempt.started", "attempt.failed", "attempt.ended",
                   "attempt.launch", "attempt.end"})
#: answers: they carry the ``id`` of the call they answer (an ``error`` about a message that
#: had no id, such as a live frame or text that is not JSON, carries none)
ANSWERS = frozenset({"result", "error", "accepted", "rejected"})


def _schemas(sender: str) -> dict[str, Schema]:
    if sender == "station":
        return STATION_MESSAGES
    if sender == "server":
        return SERVER_MESSAGES
    raise ValueError(f"sender is 'station' or 'server', not {sender!r}")


def _max_bytes(sender: str) -> int:
    return MAX_STATION_FRAME_BYTES if sender == "station" else MAX_SERVER_FRAME_BYTES


def check(sender: str, document: Any) -> Message:
    """Check a decoded envelope sent by ``sender`` ("station" or "server"); the clean Message.

    Raises ProtocolError: ``bad_message`` (not an envelope, a bad field), ``unsupported_version``,
    ``unknown_type``.
    """
    schemas = _schemas(sender)
    if not isinstance(document, dict):
        raise ProtocolError(BAD_MESSAGE, "a message is a JSON object")
    message_id = document.get("id")
    if message_id is not None and not (isinstance(message_id, str) and _ID.match(message_id)):
        raise ProtocolError(BAD_MESSAGE, f"id must be 1-{MAX_ID_CHARS} characters of A-Z a-z 0-9 . _ : -")
    unknown = sorted(set(document) - {"v", "type", "id", "seq", "payload"})
    if unknown:
        raise ProtocolError(BAD_MESSAGE, f"the envelope has unknown field {str(unknown[0])[:40]!r}", message_id)
    if document.get("v") != PROTOCOL_VERSION:
        raise ProtocolError(UNSUPPORTED_VERSION, f"this side speaks protocol version {PROTOCOL_VERSION}",
                            message_id)
    kind = document.get("type")
    if not isinstance(kind, str):
        raise ProtocolError(BAD_MESSAGE, 'a message has a string "type"', message_id)
    schema = schemas.get(kind)
    if schema is None:
        raise ProtocolError(UNKNOWN_TYPE, f"unknown message type {kind[:40]!r}; known: {', '.join(sorted(schemas))}",
                            message_id)
    if (kind in CALLS or kind in ANSWERS) and kind != "error" and message_id is None:
        raise ProtocolError(BAD_MESSAGE, f"{kind} needs an id")
    seq = document.get("seq")
    if sender == "station":
        if isinstance(seq, bool) or not isinstance(seq, int) or not 1 <= seq <= MAX_SEQ:
            raise ProtocolError(BAD_MESSAGE, "a station's message has a whole-number seq of 1 or more", message_id)
    elif seq is not None:
        raise ProtocolError(BAD_MESSAGE, "the server's messages carry no seq", message_id)
    try:
        payload = _fields(document.get("payload", {}), schema.fields, "payload", schema.optional)
    except ValueError as error:
        raise ProtocolError(BAD_MESSAGE, f"{kind}: {error}", message_id) from None
    return Message(kind, payload, message_id, seq)


def parse(sender: str, text: str | bytes) -> Message:
    """Decode and check one frame from ``sender``; raises ProtocolError (``too_big``,
    ``bad_json`` or one of :func:`check`'s codes)."""
    if isinstance(text, bytes):
        raise ProtocolError(BAD_MESSAGE, "messages are JSON text frames, not binary")
    if len(text.encode("utf-8")) > _max_bytes(sender):
        raise ProtocolError(TOO_BIG, f"a message may be at most {_max_bytes(sender)} bytes")
    try:
        document = json.loads(text)
    except (ValueError, RecursionError):
        raise ProtocolError(BAD_JSON, "the message is not valid JSON") from None
    return check(sender, document)


def encode(sender: str, kind: str, payload: Mapping[str, Any] | None = None, *, id: str | None = None,
           seq: int | None = None) -> str:
    """One frame from ``sender``, checked as the other side will check it (ProtocolError if not)."""
    document: dict[str, Any] = {"v": PROTOCOL_VERSION, "type": kind, "payload": dict(payload or {})}
    if id is not None:
        document["id"] = id
    if seq is not None:
        document["seq"] = seq
    check(sender, document)
    text = json.dumps(document, separators=(",", ":"), allow_nan=False)
    if len(text.encode("utf-8")) > _max_bytes(sender):
        raise ProtocolError(TOO_BIG, f"{kind} would be {len(text)} bytes; at most {_max_bytes(sender)}")
    return text


def error_frame(sender: str, code: str, detail: str, *, id: str | None = None, seq: int | None = None) -> str:
    """The error frame answering a call (or a broken message) with ``code`` and ``detail``."""
    return encode(sender, "error", {"code": code, "detail": detail[:MAX_TEXT_CHARS]}, id=id, seq=seq)


# --- the HTTP side: uploads and environment downloads ----------------------------------------

#: the header that carries a station's key, on the websocket handshake and on every HTTP request
KEY_HEADER = "Authorization"
KEY_SCHEME = "Station"
#: the most a result upload may hold, in bytes (log + thickness field + map + statistics)
MAX_UPLOAD_BYTES = 64 * 1024 * 1024
#: the parts of a result upload (multipart/form-data): the statistics document, then files
UPLOAD_DOCUMENT = "result"
UPLOAD_FILES = ("log", "field", "map")
UPLOAD_FILES_REQUIRED = ("log",)
# The upload document's fields (JSON).
RESULT_DOCUMENT = Schema({
    "attempt": _ATTEMPT, "stats": _stats, "series": _object, "reason": _text(),
    "stopped": _optional(_text()), "files": _object, "station_version": _text(40), "build": _text(80),
}, optional=frozenset({"series", "stopped"}))
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


def key_header_value(key: str) -> str:
    """The value of :data:`KEY_HEADER` for ``key``."""
    return f"{KEY_SCHEME} {key}"


def key_from_header(value: str | None) -> str | None:
    """The key in a :data:`KEY_HEADER` value, or None when it is not ``Station KEY``."""
    if not value or not isinstance(value, str):
        return None
    scheme, _, key = value.strip().partition(" ")
    return key.strip() or None if scheme == KEY_SCHEME else None


def check_result_document(document: Any) -> dict[str, Any]:
    """Check a result upload's statistics document; raises ProtocolError (``bad_message``).

    ``files`` maps each uploaded part's name (:data:`UPLOAD_FILES`) to its sha256 (hex).
    """
    try:
        clean = _fields(document, RESULT_DOCUMENT.fields, "result", RESULT_DOCUMENT.optional)
    except ValueError as error:
        raise ProtocolError(BAD_MESSAGE, str(error)) from None
    files = clean["files"]
    for name, digest in files.items():
        if name not in UPLOAD_FILES:
            raise ProtocolError(BAD_MESSAGE, f"result.files names an unknown part {str(name)[:40]!r}")
        if not isinstance(digest, str) or not _SHA256.match(digest):
            raise ProtocolError(BAD_MESSAGE, f"result.files.{name} must be a sha256 in hex")
    for name in UPLOAD_FILES_REQUIRED:
        if name not in files:
            raise ProtocolError(BAD_MESSAGE, f"result.files lacks {name!r}")
    return clean
