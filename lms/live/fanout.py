"""The fan-out of live frames: from a station's socket to the pages watching, coalesced.

A station sends ~10 live frames a second. Forwarding each one to every group that watches it
costs the channel layer several Redis commands per frame per group (channels_redis's
``group_send`` is three round trips, its receive one more), and the monitor watches every
station of an organisation at once. So each ASGI worker keeps one :class:`Fanout` for its
event loop, and the live stream goes through it:

* **Coalesced per attempt.** The attempt page gets at most about :data:`ATTEMPT_HZ` frames a
  second per attempt. A frame is forwarded at once when the last one went out at least
  ``1 / ATTEMPT_HZ`` ago (less :data:`JITTER_S`, so that a station's 10 Hz stream, which
  arrives unevenly, keeps every other frame); otherwise it is held, and a newer frame replaces
  it. A held frame goes out only when no newer one has come for :data:`TRAILING_S` (the
  station paused or ended), so the last state always arrives and no forwarded frame waited
  for a slot.
* **Batched per worker.** A worker whose pages watch an attempt tells the attempt's station
  consumer (``station.watch`` to the station's group, again every :data:`ANNOUNCE_S`, and at
  once when a station asks, ``attempt.who``). The station's worker then sends the frames
  forwarded within :data:`FLUSH_S` as *one* message to each watching worker's own channel,
  whatever the number of attempts in it; that worker hands each frame to its local pages in
  process. A page on the station's own worker gets its frames without the channel layer.
* **The monitor** gets one message per organisation every ``1 / MONITOR_HZ`` seconds from each
  worker, holding the latest key figures of each of its stations that sent anything since.

channels_redis drops a message when the receiving channel is full and expires it after a
minute, silently; the live stream can afford that (the next frame replaces a lost one), and
nothing graded or stored rides on it. Each forwarded frame carries ``fwd``, a count per
attempt, so a watcher can tell frames that were lost from frames that were coalesced.
"""

from __future__ import annotations

import asyncio
import json
import logging
import weakref
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

from channels.exceptions import ChannelFull
from channels.layers import get_channel_layer

from assignments.live_view import KEY_FIGURES
from lms.stations.live import monitor_group, station_group

logger = logging.getLogger(__name__)

ATTEMPT_HZ = 5.0
JITTER_S = 0.03    # how much earlier than 1 / ATTEMPT_HZ a frame may still go out at once
TRAILING_S = 0.25  # a held frame with nothing newer after it for this long goes out
MONITOR_HZ = 2.0
FLUSH_S = 0.02     # frames forwarded this close together go to a worker as one message
ANNOUNCE_S = 20.0  # how often a worker says again which attempts its pages watch
WATCH_TTL_S = 3 * ANNOUNCE_S  # a watching worker not heard from for this long is forgotten
IDLE_S = 10.0      # an attempt whose station stopped sending is forgotten after this long
KEY_FIGURE_NAMES = tuple(metric.name for metric in KEY_FIGURES)

Deliver = Callable[[str], Awaitable[None]]


@dataclass
class _AttemptSlot:
    sent_at: float = -1e9
    waiting: dict[str, Any] | None = None
    timer: asyncio.TimerHandle | None = None
    forwarded: int = 0


@dataclass
class Fanout:
    """The coalescing fan-out of one event loop (one ASGI worker); see the module docstring."""

    attempt_hz: float = ATTEMPT_HZ
    monitor_hz: float = MONITOR_HZ
    # the station side: attempts streaming through this worker, and who watches them
    attempts: dict[int, _AttemptSlot] = field(default_factory=dict)
    watchers: dict[int, dict[str, float]] = field(default_factory=dict)  # attempt -> {worker channel: until}
    outgoing: dict[str, dict[str, str]] = field(default_factory=dict)    # worker channel -> {attempt: text}
    monitors: dict[int, dict[int, dict[str, Any]]] = field(default_factory=dict)
    # the watching side: this worker's pages and the stations they watch
    local: dict[int, dict[int, Deliver]] = field(default_factory=dict)   # attempt -> {id(page): deliver}
    watched_stations: dict[int, int] = field(default_factory=dict)        # attempt -> station
    channel: str | None = None
    _flush: asyncio.TimerHandle | None = None
    _monitor_timer: asyncio.TimerHandle | None = None
    _tasks: set[asyncio.Task] = field(default_factory=set)
    _receiver: asyncio.Task | None = None
    _announcer: asyncio.Task | None = None

    # --- the station side ---------------------------------------------------------------------

    def live(self, *, organisation_id: int, station_id: int, attempt_id: int, frame: dict[str, Any]) -> None:
        """Take a station's live frame (the browser's form: ``{"type": "live", "seq": ...}``)."""
        loop = asyncio.get_running_loop()
        now = loop.time()
        slot = self.attempts.setdefault(attempt_id, _AttemptSlot())
        if slot.timer is not None:
            slot.timer.cancel()
            slot.timer = None
        if now - slot.sent_at >= 1.0 / self.attempt_hz - JITTER_S:
            self._forward(attempt_id, slot, frame, now)
        else:
            slot.waiting = frame
            slot.timer = loop.call_later(TRAILING_S, self._due, attempt_id)
        figures = {name: frame["stats"].get(name) for name in KEY_FIGURE_NAMES}
        self.monitors.setdefault(organisation_id, {})[station_id] = {
            "id": station_id,
            "live": {"seq": frame["seq"], "time_s": frame["time_s"], "time_left_s": frame["time_left_s"],
                     "stats": figures, "requirements": frame["requirements"]},
        }
        if self._monitor_timer is None:
            self._monitor_timer = loop.call_later(1.0 / self.monitor_hz, self._monitor_flush)

    def watched(self, attempt_id: int, channel: str) -> None:
        """A worker (its own channel ``channel``) has pages watching ``attempt_id``."""
        self.watchers.setdefault(attempt_id, {})[channel] = asyncio.get_running_loop().time() + WATCH_TTL_S

    def forget(self, attempt_id: int) -> None:
        """The attempt's session is over: send what waits, then keep nothing for it."""
        slot = self.attempts.pop(attempt_id, None)
        if slot is None:
            return
        if slot.timer is not None:
            slot.timer.cancel()
        if slot.waiting is not None:
            self._forward(attempt_id, slot, slot.waiting, asyncio.get_running_loop().time())

    def _due(self, attempt_id: int) -> None:
        slot = self.attempts.get(attempt_id)
        if slot is None:
            return
        slot.timer = None
        if slot.waiting is not None:
            self._forward(attempt_id, slot, slot.waiting, asyncio.get_running_loop().time())

    def _forward(self, attempt_id: int, slot: _AttemptSlot, frame: dict[str, Any], now: float) -> None:
        slot.forwarded += 1
        slot.sent_at = now
        slot.waiting = None
        watchers = self.watchers.get(attempt_id)
        if not watchers:
            return
        text = json.dumps({**frame, "fwd": slot.forwarded}, separators=(",", ":"))
        for channel, until in list(watchers.items()):
            if until < now:
                del watchers[channel]
            else:
                self.outgoing.setdefault(channel, {})[str(attempt_id)] = text
        if self.outgoing and self._flush is None:
            self._flush = asyncio.get_running_loop().call_later(FLUSH_S, self._flush_outgoing)

    def _flush_outgoing(self) -> None:
        self._flush = None
        batches, self.outgoing = self.outgoing, {}
        for channel, frames in batches.items():
            if channel == self.channel:
                self._spawn(self._deliver_local(frames))
            else:
                self._spawn(self._send(channel, {"type": "live.batch", "frames": frames}))

    def _monitor_flush(self) -> None:
        self._monitor_timer = None
        self._forget_idle(asyncio.get_running_loop().time())  # here, twice a second, not per frame
        batches, self.monitors = self.monitors, {}
        for organisation_id, stations in batches.items():
            text = json.dumps({"type": "monitor.update", "stations": list(stations.values())}, separators=(",", ":"))
            self._spawn(self._group_send(monitor_group(organisation_id), {"type": "monitor.forward", "text": text}))

    def _forget_idle(self, now: float) -> None:
        for attempt_id, slot in list(self.attempts.items()):
            if slot.waiting is None and now - slot.sent_at > IDLE_S:
                del self.attempts[attempt_id]
                self.watchers.pop(attempt_id, None)

    # --- the watching side --------------------------------------------------------------------

    async def watch(self, attempt_id: int, station_id: int, page: object, deliver: Deliver) -> None:
        """A page of this worker watches ``attempt_id`` (run on ``station_id``): its frames go
        to ``deliver(text)``. Says so to the station's consumer."""
        await self._own_channel()
        self.local.setdefault(attempt_id, {})[id(page)] = deliver
        self.watched_stations[attempt_id] = station_id
        await self.announce(attempt_id)

    async def unwatch(self, attempt_id: int, page: object) -> None:
        pages = self.local.get(attempt_id)
        if pages is not None:
            pages.pop(id(page), None)
            if not pages:
                del self.local[attempt_id]
                self.watched_stations.pop(attempt_id, None)
        if not self.local and self.channel is not None:
            # No page of this worker watches anything: stop receiving (channels_redis holds a
            # lock of this event loop while a receive waits) until one does again.
            tasks = [task for task in (self._receiver, self._announcer) if task is not None]
            self._receiver = self._announcer = None
            self.channel = None
            for task in tasks:
                task.cancel()
            # Wait for them to end, so that the layer's receive lock is free again when the
            # page's consumer has finished.
            await asyncio.gather(*tasks, return_exceptions=True)

    async def announce(self, attempt_id: int) -> None:
        """Tell the station of ``attempt_id`` that this worker watches it."""
        station_id = self.watched_stations.get(attempt_id)
        if station_id is None or self.channel is None:
            return
        await self._group_send(station_group(station_id),
                               {"type": "station.watch", "attempt": attempt_id, "channel": self.channel})

    async def _own_channel(self) -> None:
        if self.channel is None:
            # The default prefix: channels_redis receives every process-specific channel of a
            # worker through one Redis list, and one of another prefix would wait behind it.
            self.channel = await get_channel_layer().new_channel()
            self._receiver = self._spawn(self._receive())
            self._announcer = self._spawn(self._announce_all())

    async def _receive(self) -> None:
        layer = get_channel_layer()
        while True:
            message = await layer.receive(self.channel)
            if message.get("type") == "live.batch":
                await self._deliver_local(message.get("frames") or {})

    async def _deliver_local(self, frames: dict[str, str]) -> None:
        for attempt, text in frames.items():
            for deliver in list(self.local.get(int(attempt), {}).values()):
                try:
                    await deliver(text)
                except Exception:  # a page that went away meanwhile; the others go on
                    logger.debug("live frame to a closed page dropped", exc_info=True)

    async def _announce_all(self) -> None:
        while True:
            await asyncio.sleep(ANNOUNCE_S)
            for attempt_id in list(self.local):
                await self.announce(attempt_id)

    # --- sending ------------------------------------------------------------------------------

    def _spawn(self, coroutine: Awaitable[None]) -> asyncio.Task:
        task = asyncio.get_running_loop().create_task(coroutine)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    @staticmethod
    async def _send(channel: str, message: dict[str, Any]) -> None:
        try:
            await get_channel_layer().send(channel, message)
        except ChannelFull:  # that worker is behind: the next batch replaces this one
            logger.debug("live batch to %s dropped: its channel is full", channel)
        except Exception:
            logger.warning("live batch to %s not sent", channel, exc_info=True)

    @staticmethod
    async def _group_send(group: str, message: dict[str, Any]) -> None:
        try:
            await get_channel_layer().group_send(group, message)
        except Exception:  # a lost live frame is replaced by the next; the link goes on
            logger.warning("live message to %s not sent", group, exc_info=True)


_FANOUTS: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, Fanout] = weakref.WeakKeyDictionary()


def fanout() -> Fanout:
    """The fan-out of the running event loop."""
    loop = asyncio.get_running_loop()
    hub = _FANOUTS.get(loop)
    if hub is None:
        hub = _FANOUTS[loop] = Fanout()
    return hub
