"""Websocket consumers of the LMS project: the guarded base every consumer builds on, the
health socket, and the answer to a path that has no consumer.

:class:`GuardedJsonConsumer` takes the frames apart before a subclass sees them, so that no
input a client can send ends in a traceback:

=========================================  ==============================================
the client sends                           the server answers
=========================================  ==============================================
a binary frame                             close 4415 (unsupported data)
a frame over ``max_message_bytes``         close 4413 (message too big)
more than the rate allows                  close 4429 (too many messages)
text that is not JSON, or nested too deep  error frame ``bad_json``; the socket stays open
JSON that is not ``{"type": "...", ...}``  error frame ``bad_message``
a ``type`` the consumer does not take      error frame ``unknown_type``
a message the consumer refuses             error frame with the consumer's code (:class:`MessageError`)
=========================================  ==============================================

An error frame is ``{"type": "error", "code": CODE, "detail": TEXT}``, with the ``id`` of the
message it answers when that message had one.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from enum import IntEnum
from typing import Any

from channels.consumer import get_handler_name
from channels.generic.websocket import AsyncWebsocketConsumer

from lms.health import health


class CloseCode(IntEnum):
    """Websocket close codes the LMS sends: 4000 + the HTTP status of the same meaning.

    Private-use codes (4000-4999), because daphne lets a server close only with 1000 or
    3000-4999: RFC 6455's own 1003, 1008 and 1009 would fail there with a traceback.
    """

    UNAUTHORIZED = 4401
    FORBIDDEN = 4403
    NOT_FOUND = 4404
    TIMEOUT = 4408
    CONFLICT = 4409
    MESSAGE_TOO_BIG = 4413
    UNSUPPORTED_DATA = 4415
    UPGRADE_REQUIRED = 4426
    TOO_MANY_MESSAGES = 4429


class MessageError(Exception):
    """A message a consumer refuses: answered with an error frame, the socket stays open."""

    def __init__(self, code: str, detail: str) -> None:
        super().__init__(detail)
        self.code = code
        self.detail = detail


class TokenBucket:
    """A token bucket: holds up to ``capacity`` tokens, refilled at ``rate_per_s`` tokens per
    second; a message may pass when it can take one."""

    def __init__(self, *, rate_per_s: float, capacity: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.rate_per_s = rate_per_s
        self.capacity = capacity
        self.clock = clock
        self.tokens = float(capacity)
        self.updated = clock()

    def take(self) -> bool:
        """Take one token if there is one; whether there was."""
        now = self.clock()
        self.tokens = min(self.capacity, self.tokens + (now - self.updated) * self.rate_per_s)
        self.updated = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class GuardedJsonConsumer(AsyncWebsocketConsumer):
    """A JSON websocket consumer that validates, size-limits and rate-limits every frame.

    Subclasses name the message types they take in ``message_types``, implement
    :meth:`receive_message` (which gets a ``dict`` with a string ``type``) and raise
    :class:`MessageError` to refuse a message. Limits are per connection.
    """

    #: the largest text frame taken, in bytes of UTF-8
    max_message_bytes: int = 16_384
    #: sustained messages per second, and how many may come at once on top of that
    message_rate_per_s: float = 5.0
    message_burst: int = 10
    message_types: frozenset[str] = frozenset()

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.bucket = TokenBucket(rate_per_s=self.message_rate_per_s, capacity=self.message_burst)
        self.closing = False

    async def dispatch(self, message: dict[str, Any]) -> None:
        """Hand ``message`` to its handler, without Channels' ``aclose_old_connections()``.

        Channels 4.2+ runs ``close_old_connections`` in the one thread-sensitive sync thread
        before every message a consumer handles, so every frame from a station and every
        frame forwarded to a page waited its turn on that thread (a thread hop, and behind
        whatever database call it was running) where nothing touched the database. These
        consumers reach the database only through ``database_sync_to_async``, which closes
        stale connections itself, before and after each call; so the extra hop is skipped
        (``bench/stations.py``: at 50 stations it held the p99 to the watchers above 1 s).
        """
        handler = getattr(self, get_handler_name(message), None)
        if handler is None:
            raise ValueError(f"No handler for message type {message['type']}")
        await handler(message)

    async def receive(self, text_data: str | None = None, bytes_data: bytes | None = None) -> None:
        if self.closing:
            return  # frames already on their way when the socket was closed
        if not self.bucket.take():
            await self._close_for(CloseCode.TOO_MANY_MESSAGES, "too many messages")
            return
        if text_data is None:
            await self._close_for(CloseCode.UNSUPPORTED_DATA, "only JSON text frames are accepted")
            return
        await self.receive_text(text_data)

    async def receive_text(self, text_data: str) -> None:
        """Take one text frame that passed the rate limit: size, JSON, type, then
        :meth:`receive_message`. A consumer with a protocol of its own overrides this."""
        if len(text_data.encode("utf-8")) > self.max_message_bytes:
            await self._close_for(CloseCode.MESSAGE_TOO_BIG, f"a message may be at most {self.max_message_bytes} bytes")
            return
        try:
            message = json.loads(text_data)
        except (ValueError, RecursionError):
            await self.send_error("bad_json", "the message is not valid JSON")
            return
        if not isinstance(message, dict) or not isinstance(message.get("type"), str):
            await self.send_error("bad_message", 'a message is a JSON object with a string "type"')
            return
        message_id = message.get("id")
        if message["type"] not in self.message_types:
            await self.send_error(
                "unknown_type", f"unknown message type; this socket takes: {', '.join(sorted(self.message_types))}",
                message_id=message_id,
            )
            return
        try:
            await self.receive_message(message)
        except MessageError as error:
            await self.send_error(error.code, error.detail, message_id=message_id)

    async def receive_message(self, message: dict[str, Any]) -> None:
        """Handle one valid message (``message["type"]`` is one of ``message_types``)."""
        raise NotImplementedError

    async def send_json(self, content: dict[str, Any]) -> None:
        await self.send(text_data=json.dumps(content))

    async def send_error(self, code: str, detail: str, *, message_id: Any = None) -> None:
        """Send an error frame (see the module docstring)."""
        frame: dict[str, Any] = {"type": "error", "code": code, "detail": detail}
        if isinstance(message_id, (str, int)) and not isinstance(message_id, bool):
            frame["id"] = message_id
        await self.send_json(frame)

    async def _close_for(self, code: CloseCode, reason: str) -> None:
        self.closing = True
        await self.close(code=int(code), reason=reason)  # daphne takes a plain int only


class HealthConsumer(GuardedJsonConsumer):
    """Answers ``{"type": "ping"}`` with the health report; staff only (``/healthz`` is the
    open check): proves the websocket stack end to end."""

    message_types = frozenset({"ping"})
    # each answer queries the database and the channel layer
    message_rate_per_s = 1.0
    message_burst = 5

    async def connect(self) -> None:
        user = self.scope.get("user")
        if user is None or not (user.is_active and user.is_staff):
            await self.close(code=int(CloseCode.FORBIDDEN))
            return
        await self.accept()

    async def receive_message(self, message: dict[str, Any]) -> None:
        await self.send_json({"type": "health", **(await health())})


class UnknownPathConsumer(AsyncWebsocketConsumer):
    """Refuses a websocket to a path that has no consumer (close 4404, before the handshake
    completes) instead of letting the router fail with a traceback."""

    async def connect(self) -> None:
        await self.close(code=int(CloseCode.NOT_FOUND))
