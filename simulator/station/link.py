"""The station's link to the LMS: the websocket, the heartbeat, the send buffer and the deliveries.

A :class:`Link` runs the network side in a thread of its own with its own asyncio loop, so the
session and the window keep the main thread; the two sides meet only in thread-safe buffers:
the main thread :meth:`~Link.call`\\ s, :meth:`~Link.send`\\ s, :meth:`~Link.live`\\ s and
:meth:`~Link.reply`\\ s, and takes the server's calls (``attempt.launch``, ``attempt.end``)
from :attr:`Link.inbox`.

The conversation is the one :mod:`simulator.station.protocol` writes down: connect to
``ws(s)://HOST/ws/station/`` with the key in the handshake's ``Authorization`` header, send
``hello`` first and wait for ``accepted`` (or ``rejected``), then a ``heartbeat`` call every
``heartbeat_s`` the server set; no answer, or no frame at all, for twice that long means the
link is dead and it is closed. Every message the station sends carries ``seq``, one counter
for the whole run that goes on across reconnects. On any close or network error the link
reconnects after an exponential backoff with full jitter (:func:`backoff_delay`: 0.5 s doubling
to 30 s, reset by an accepted hello); after the server refused the key (close code 4401, or
HTTP 401/403 on the handshake) it keeps trying, at the cap.

While the link is down, what the station sends waits in a bounded buffer: only the newest live
frame is kept (they are expendable), events and calls are kept in order (at most
:data:`MAX_QUEUED`; past that the oldest event is dropped, never a call) and go out after the
next accepted hello, before anything newer. The attempt calls (``attempt.started``,
``attempt.failed``, ``attempt.ended``) are sent again with their ids after a reconnect until
answered, as OCPP does with transaction messages; answers to server calls of an earlier
connection are dropped (the server sends the call again). A frame from the server that is not
a valid message is logged and ignored (answered with an error frame when it had an id).

Results are delivered (:func:`simulator.station.uploader.deliver`, in an executor thread, one
pass at a time) at start, after every accepted hello, when the program adds an item
(:meth:`Link.deliver_soon`) and, while some are left to retry, again after a backoff.
"""

from __future__ import annotations

import asyncio
import collections
import itertools
import logging
import queue
import random
import secrets
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from simulator.station import protocol, uploader
from simulator.station.outbox import Outbox

log = logging.getLogger("soe.station")

BACKOFF_BASE_S = 0.5
BACKOFF_CAP_S = 30.0
HELLO_TIMEOUT_S = 15.0  # for the server's answer to hello
OPEN_TIMEOUT_S = 15.0  # for the websocket handshake
MAX_QUEUED = 2000  # events and calls waiting for the link: minutes of a busy attempt
DELIVERY_RETRY_BASE_S = 5.0
DELIVERY_RETRY_CAP_S = 300.0
#: calls sent again after a reconnect until the server answers them
RESENT_CALLS = frozenset({"attempt.started", "attempt.failed", "attempt.ended"})
#: what the server's close codes mean, for the log
CLOSE_REASONS = {
    4401: "the server refused this station's key: get a new key from your instructor",
    4403: "the server does not allow this station",
    4409: "replaced by a newer connection of this station",
    4413: "the server found a message too big",
    4415: "the server found a message it could not read",
    4429: "the server found the station sending too many messages",
}
KEY_REFUSED = 4401

CONNECTING, ONLINE, OFFLINE, STOPPED = "connecting", "online", "offline", "stopped"


def backoff_delay(failures: int, rng: random.Random, *, base_s: float = BACKOFF_BASE_S,
                  cap_s: float = BACKOFF_CAP_S) -> float:
    """Seconds to wait before the next try after ``failures`` failed tries in a row (full
    jitter: uniform between 0 and ``min(cap, base * 2**failures)``)."""
    return rng.uniform(0.0, min(cap_s, base_s * 2.0 ** min(failures, 30)))


@dataclass(frozen=True)
class LinkState:
    """Where the link stands: ``phase`` (connecting, online, offline, stopped); for offline the
    time of the next try (``retry_at``, time.monotonic()) and why; online, the station as the
    server knows it (``station``: id, name, organisation)."""

    phase: str
    detail: str = ""
    retry_at: float | None = None
    station: dict[str, Any] | None = None

    def describe(self, now: float | None = None) -> str:
        """One line for people: ``online as NAME (ORG)``, ``offline, retrying in 4 s (why)``."""
        if self.phase == ONLINE and self.station:
            return f"online as {self.station['name']} ({self.station['organisation']})"
        if self.phase == OFFLINE and self.retry_at is not None:
            left = max(0.0, self.retry_at - (time.monotonic() if now is None else now))
            return f"offline, retrying in {left:.1f} s ({self.detail})"
        return f"{self.phase} ({self.detail})" if self.detail else self.phase


@dataclass(frozen=True)
class Inbound:
    """A call from the server, and the connection it came on (its answer goes back on that
    connection or nowhere)."""

    message: protocol.Message
    connection: int


@dataclass
class _Queued:
    kind: str
    payload: dict[str, Any]
    id: str | None = None
    connection: int | None = None  # an answer: only for this connection


class _Outgoing:
    """The send buffer (module docstring), shared by the main thread and the loop's thread."""

    def __init__(self, max_queued: int) -> None:
        self._lock = threading.Lock()
        self._queue: collections.deque[_Queued] = collections.deque()
        self._live: _Queued | None = None
        self.max_queued = max_queued
        self.dropped_events = 0

    def put(self, item: _Queued) -> None:
        with self._lock:
            if len(self._queue) >= self.max_queued:
                oldest_event = next((q for q in self._queue if q.kind == "event"), None)
                if oldest_event is not None:
                    self._queue.remove(oldest_event)
                    self.dropped_events += 1
                    if self.dropped_events % 500 == 1:  # said once, then now and then: not per event
                        log.warning("the link has been down long: %d event(s) dropped so far "
                                    "(results are safe in the outbox)", self.dropped_events)
            self._queue.append(item)

    def put_live(self, item: _Queued) -> None:
        with self._lock:
            self._live = item

    def first(self) -> _Queued | None:
        with self._lock:
            return self._queue[0] if self._queue else self._live

    def done(self, item: _Queued) -> None:
        """``item`` (what :meth:`first` gave) went out."""
        with self._lock:
            if self._queue and self._queue[0] is item:
                self._queue.popleft()
            elif self._live is item:
                self._live = None

    def empty(self) -> bool:
        with self._lock:
            return not self._queue and self._live is None


class Link:
    """The station's link (module docstring).

    ws_url      : ``ws(s)://host:port/ws/station/``;  origin : ``http(s)://host:port`` (uploads)
    key         : the station key (sent in the Authorization header only; never logged)
    outbox      : the outbox to deliver and to list in hello
    capabilities: what hello announces (:data:`protocol.CAPABILITIES`)
    station_version, build : what hello says this station runs
    """

    def __init__(self, ws_url: str, origin: str, key: str, outbox: Outbox, *,
                 capabilities: Sequence[str], station_version: str, build: str,
                 rng: random.Random | None = None, max_queued: int = MAX_QUEUED) -> None:
        self.ws_url, self.origin, self._key = ws_url, origin, key
        self.outbox = outbox
        self.capabilities = list(capabilities)
        self.station_version, self.build = station_version, build
        self.boot = secrets.token_hex(8)  # tells the server this is a new run of the program
        self.inbox: queue.Queue[Inbound] = queue.Queue()
        #: the attempt being simulated (set by the program; hello reports it)
        self.running: int | None = None
        self._rng = rng or random.Random()
        self._out = _Outgoing(max_queued)
        self._ids = itertools.count(1)
        self._ids_lock = threading.Lock()
        self._seq = 0
        self._unanswered: dict[str, _Queued] = {}  # attempt calls sent, by id (loop thread only)
        self._connection = 0
        self._state = LinkState(STOPPED)  # until the thread starts: its first try is a change
        self._state_lock = threading.Lock()
        self._state_listeners: list[Callable[[LinkState], None]] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="soe-station-upload")

    # --- the main thread's side ---------------------------------------------------------------
    def start(self) -> None:
        """Start the network thread (it connects and delivers on its own from now on)."""
        self._thread = threading.Thread(target=self._thread_main, name="soe-station-link", daemon=True)
        self._thread.start()
        self._ready.wait()

    def stop(self, flush_s: float = 2.0) -> None:
        """Send what is buffered (for at most ``flush_s`` while online), then close the link."""
        if self._loop is None or self._thread is None:
            return
        future = asyncio.run_coroutine_threadsafe(self._shutdown(flush_s), self._loop)
        try:
            future.result(timeout=flush_s + 10)
        except Exception:  # noqa: BLE001 (closing: nothing more to do about a failure)
            log.debug("the link did not close cleanly", exc_info=True)
        self._thread.join(timeout=10)
        self._executor.shutdown(wait=False, cancel_futures=True)
        self._set_state(LinkState(STOPPED))

    @property
    def state(self) -> LinkState:
        with self._state_lock:
            return self._state

    def on_state(self, listener: Callable[[LinkState], None]) -> None:
        """Call ``listener(state)`` (in the network thread) on every change of state."""
        self._state_listeners.append(listener)

    def call(self, kind: str, payload: dict[str, Any]) -> str:
        """Queue a call to the server; its id."""
        with self._ids_lock:
            call_id = f"s-{next(self._ids)}"
        self._out.put(_Queued(kind, payload, call_id))
        self._wake()
        return call_id

    def send(self, kind: str, payload: dict[str, Any]) -> None:
        """Queue a fire-and-forget message (``event``), kept in order while offline."""
        self._out.put(_Queued(kind, payload))
        self._wake()

    def live(self, payload: dict[str, Any]) -> None:
        """Offer a live frame; it replaces one not sent yet."""
        self._out.put_live(_Queued("live", payload))
        self._wake()

    def reply(self, inbound: Inbound, kind: str, payload: dict[str, Any]) -> None:
        """Answer a server call (``result`` or ``error``) on the connection it came on."""
        self._out.put(_Queued(kind, payload, inbound.message.id, inbound.connection))
        self._wake()

    def deliver_soon(self) -> None:
        """Start a delivery pass of the outbox (after one running now)."""
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._delivery_wanted.set)

    def flushed(self) -> bool:
        """Whether the send buffer is empty."""
        return self._out.empty()

    def _wake(self) -> None:
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._wakeup.set)

    # --- the network thread -------------------------------------------------------------------
    def _set_state(self, state: LinkState) -> None:
        with self._state_lock:
            changed = (state.phase, state.detail, state.station) != (
                self._state.phase, self._state.detail, self._state.station) or state.retry_at != self._state.retry_at
            self._state = state
        if changed:
            for listener in self._state_listeners:
                listener(state)

    def _thread_main(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._wakeup = asyncio.Event()
        self._delivery_wanted = asyncio.Event()
        self._delivery_wanted.set()  # at start
        self._tasks = [asyncio.create_task(self._connections()), asyncio.create_task(self._deliveries())]
        self._ready.set()
        await asyncio.gather(*self._tasks, return_exceptions=True)

    async def _shutdown(self, flush_s: float) -> None:
        deadline = time.monotonic() + flush_s
        while not self._out.empty() and self.state.phase == ONLINE and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        for task in self._tasks:
            task.cancel()

    async def _deliveries(self) -> None:
        failures = 0
        while True:
            timeout = None if failures == 0 else min(DELIVERY_RETRY_CAP_S, DELIVERY_RETRY_BASE_S * 2 ** (failures - 1))
            try:
                await asyncio.wait_for(self._delivery_wanted.wait(), timeout)
            except TimeoutError:
                pass
            self._delivery_wanted.clear()
            try:
                done = await self._loop.run_in_executor(
                    self._executor, uploader.deliver, self.outbox, self.origin, self._key)
            except Exception as error:  # noqa: BLE001 (a disk error: try again later, keep going)
                log.error("delivering results failed: %s", error)
                done = False
            failures = 0 if done else failures + 1

    async def _connections(self) -> None:
        from websockets.asyncio.client import connect
        from websockets.exceptions import InvalidHandshake, InvalidStatus, InvalidURI

        failures = 0
        quiet = logging.getLogger("soe.station.websockets")
        quiet.setLevel(logging.WARNING)  # its debug lines would print the handshake's headers
        while True:
            self._set_state(LinkState(CONNECTING))
            key_refused = False
            why = ""
            try:
                async with connect(self.ws_url, additional_headers={
                        protocol.KEY_HEADER: protocol.key_header_value(self._key)},
                        open_timeout=OPEN_TIMEOUT_S, max_size=2 * protocol.MAX_SERVER_FRAME_BYTES,
                        user_agent_header=f"soe-station/{self.station_version}", logger=quiet) as ws:
                    if await self._converse(ws):
                        failures = 0
                code = ws.close_code
                key_refused = code == KEY_REFUSED
                why = CLOSE_REASONS.get(code) or f"closed, code {code}"
                if ws.close_reason and code not in CLOSE_REASONS:
                    why += f": {ws.close_reason[:200]}"
            except InvalidStatus as error:
                status = error.response.status_code
                key_refused = status in (401, 403)
                why = CLOSE_REASONS[KEY_REFUSED] if key_refused else f"the server answered HTTP {status}"
            except (OSError, TimeoutError, InvalidHandshake, InvalidURI) as error:
                why = f"cannot connect: {error}" if str(error) else f"cannot connect: {type(error).__name__}"
            except Exception as error:  # noqa: BLE001 (the link must outlive any surprise)
                log.exception("the link failed unexpectedly")
                why = f"failed: {type(error).__name__}"
            delay = BACKOFF_CAP_S if key_refused else backoff_delay(failures, self._rng)
            failures += 1
            if key_refused:
                log.error("%s", CLOSE_REASONS[KEY_REFUSED])
            self._set_state(LinkState(OFFLINE, why, time.monotonic() + delay))
            await asyncio.sleep(delay)

    async def _send(self, ws: Any, item: _Queued) -> None:
        """Send one message with the next seq; a message this side cannot encode is logged and
        dropped (a bug here must not stop the link)."""
        self._seq += 1
        try:
            text = protocol.encode("station", item.kind, item.payload, id=item.id, seq=self._seq)
        except protocol.ProtocolError as error:
            log.error("dropped a %s this station could not send: %s", item.kind, error.detail)
            self._seq -= 1
            return
        await ws.send(text)
        if item.kind in RESENT_CALLS and item.id is not None:
            self._unanswered[item.id] = item

    async def _converse(self, ws: Any) -> bool:
        """One connection: hello, then reading, writing and the heartbeat until it closes;
        whether the server accepted the hello."""
        from websockets.exceptions import ConnectionClosed

        self._connection += 1
        with self._ids_lock:
            hello_id = f"s-{next(self._ids)}"
        hello = {"station_version": self.station_version, "build": self.build, "protocol": protocol.PROTOCOL_VERSION,
                 "capabilities": self.capabilities, "boot": self.boot, "running": self.running,
                 "outbox": self.outbox.attempts()[:1000]}
        try:
            await self._send(ws, _Queued("hello", hello, hello_id))
            accepted = await self._await_hello(ws, hello_id)
            if accepted is None:
                return False
            heartbeat_s = accepted.payload["heartbeat_s"]
            self._last_frame = time.monotonic()
            self._set_state(LinkState(ONLINE, station=accepted.payload["station"]))
            self._delivery_wanted.set()
            tasks = [asyncio.create_task(self._reader(ws)), asyncio.create_task(self._writer(ws)),
                     asyncio.create_task(self._heartbeat(ws, heartbeat_s))]
            try:
                done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            finally:
                for task in tasks:
                    task.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)
            for task in done:
                if task.exception() is not None and not isinstance(task.exception(), ConnectionClosed):
                    raise task.exception()
            return True
        except ConnectionClosed:
            return False
        finally:
            await ws.close()

    async def _await_hello(self, ws: Any, hello_id: str) -> protocol.Message | None:
        deadline = time.monotonic() + HELLO_TIMEOUT_S
        while True:
            raw = await asyncio.wait_for(ws.recv(), max(0.0, deadline - time.monotonic()))
            message = await self._parse(ws, raw)
            if message is None or message.id != hello_id:
                if message is not None:
                    log.warning("ignored %s from the server before it answered hello", message.type)
                continue
            if message.type == "accepted":
                return message
            if message.type == "rejected":
                log.error("the server rejected this station: %s", message.payload["reason"])
                try:
                    await asyncio.wait_for(ws.wait_closed(), 5.0)
                except TimeoutError:
                    pass
                return None
            log.warning("the server answered hello with %s", message.type)
            return None

    async def _parse(self, ws: Any, raw: str | bytes) -> protocol.Message | None:
        """The server's frame as a Message; a bad one is logged, answered and None."""
        self._last_frame = time.monotonic()
        try:
            return protocol.parse("server", raw)
        except protocol.ProtocolError as error:
            log.warning("ignored a bad frame from the server (%s: %s)", error.code, error.detail[:200])
            if error.message_id is not None:
                self._seq += 1
                await ws.send(protocol.error_frame("station", error.code, error.detail,
                                                   id=error.message_id, seq=self._seq))
            return None

    async def _reader(self, ws: Any) -> None:
        async for raw in ws:
            message = await self._parse(ws, raw)
            if message is None:
                continue
            if message.type in ("result", "error"):
                if message.id == self._heartbeat_id:
                    self._heartbeat_id = None
                    continue
                call = self._unanswered.pop(message.id, None)
                if message.type == "error":
                    what = call.kind if call else "a call"
                    log.warning("the server answered %s with an error (%s: %s)", what,
                                message.payload["code"], message.payload["detail"][:200])
            elif message.is_call:
                self.inbox.put(Inbound(message, self._connection))
            else:
                log.warning("ignored %s from the server after hello", message.type)

    async def _writer(self, ws: Any) -> None:
        for item in list(self._unanswered.values()):  # sent before the link went: not answered
            await self._send(ws, item)
        self._wakeup.set()
        while True:
            await self._wakeup.wait()
            self._wakeup.clear()
            while (item := self._out.first()) is not None:
                if item.connection is None or item.connection == self._connection:
                    await self._send(ws, item)
                self._out.done(item)

    async def _heartbeat(self, ws: Any, interval_s: float) -> None:
        self._heartbeat_id = None
        sent_at = time.monotonic()
        while True:
            await asyncio.sleep(min(1.0, interval_s / 4))
            now = time.monotonic()
            silent = now - self._last_frame
            unanswered = self._heartbeat_id is not None and now - sent_at > 2 * interval_s
            if unanswered or silent > 2 * interval_s:
                log.warning("no answer from the server for %.0f s: reconnecting", min(silent, now - sent_at))
                await ws.close()
                return
            if self._heartbeat_id is None and now - sent_at >= interval_s:
                with self._ids_lock:
                    self._heartbeat_id = f"s-{next(self._ids)}"
                sent_at = now
                await self._send(ws, _Queued("heartbeat", {}, self._heartbeat_id))
