"""The fan-out of live frames: from a station's socket to the pages watching, coalesced.

A station sends ~10 live frames a second. Forwarding each one to every group that watches it
would cost the channel layer two messages per frame per station and flood the monitor, which
watches every station of an organisation at once. So each ASGI worker keeps one
:class:`Fanout` for its event loop:

* **the attempt page** gets at most :data:`ATTEMPT_HZ` frames a second per attempt. A frame is
  forwarded at once when the last one went out at least ``1 / ATTEMPT_HZ`` ago (so the page
  sees it without delay); otherwise it waits, and a newer frame replaces it. The waiting frame
  goes out when its turn comes, so the last state always arrives.
* **the monitor** gets one message per organisation every ``1 / MONITOR_HZ`` seconds from each
  worker, holding the latest key figures of each of its stations that sent anything since.

channels_redis drops a message when the receiving channel is full and expires it after a
minute, silently; the live stream can afford that (the next frame replaces a lost one) and
nothing graded or stored rides on it. Each forwarded frame carries ``fwd``, a count per
attempt, so a watcher can tell frames that were lost from frames that were coalesced.
"""

from __future__ import annotations

import asyncio
import logging
import weakref
from dataclasses import dataclass, field
from typing import Any

from channels.layers import get_channel_layer

from assignments.live_view import KEY_FIGURES
from lms.stations.live import attempt_group, monitor_group

logger = logging.getLogger(__name__)

ATTEMPT_HZ = 5.0
MONITOR_HZ = 2.0
TICK_S = 0.05  # how often waiting frames are looked at: well under both intervals
KEY_FIGURE_NAMES = tuple(metric.name for metric in KEY_FIGURES)


@dataclass
class _AttemptSlot:
    sent_at: float = -1e9
    waiting: dict[str, Any] | None = None
    forwarded: int = 0


@dataclass
class Fanout:
    """The coalescing fan-out of one event loop (one ASGI worker)."""

    attempt_hz: float = ATTEMPT_HZ
    monitor_hz: float = MONITOR_HZ
    attempts: dict[int, _AttemptSlot] = field(default_factory=dict)
    monitors: dict[int, dict[int, dict[str, Any]]] = field(default_factory=dict)
    monitor_sent_at: float = 0.0
    _ticker: asyncio.Task | None = None
    _sends: set[asyncio.Task] = field(default_factory=set)

    def live(self, *, organisation_id: int, station_id: int, attempt_id: int, frame: dict[str, Any]) -> None:
        """Take a station's live frame (the browser's form: ``{"type": "live", "seq": ...}``)."""
        loop = asyncio.get_running_loop()
        now = loop.time()
        slot = self.attempts.setdefault(attempt_id, _AttemptSlot())
        if now - slot.sent_at >= 1.0 / self.attempt_hz:
            self._forward(attempt_id, slot, frame, now)
        else:
            slot.waiting = frame
        figures = {name: frame["stats"].get(name) for name in KEY_FIGURE_NAMES}
        self.monitors.setdefault(organisation_id, {})[station_id] = {
            "id": station_id,
            "live": {"seq": frame["seq"], "time_s": frame["time_s"], "time_left_s": frame["time_left_s"],
                     "stats": figures, "requirements": frame["requirements"]},
        }
        if self._ticker is None or self._ticker.done():
            self._ticker = loop.create_task(self._tick())

    def forget(self, attempt_id: int) -> None:
        """The attempt's session is over: send what waits, then keep nothing for it."""
        slot = self.attempts.pop(attempt_id, None)
        if slot is not None and slot.waiting is not None:
            self._forward(attempt_id, slot, slot.waiting, asyncio.get_running_loop().time())

    def _forward(self, attempt_id: int, slot: _AttemptSlot, frame: dict[str, Any], now: float) -> None:
        slot.forwarded += 1
        slot.sent_at = now
        slot.waiting = None
        self._send(attempt_group(attempt_id), {"type": "attempt.forward", "frame": {**frame, "fwd": slot.forwarded}})

    def _send(self, group: str, message: dict[str, Any]) -> None:
        task = asyncio.get_running_loop().create_task(self._group_send(group, message))
        self._sends.add(task)
        task.add_done_callback(self._sends.discard)

    @staticmethod
    async def _group_send(group: str, message: dict[str, Any]) -> None:
        try:
            await get_channel_layer().group_send(group, message)
        except Exception:  # a lost live frame is replaced by the next; the link goes on
            logger.warning("live frame to %s not sent", group, exc_info=True)

    async def _tick(self) -> None:
        loop = asyncio.get_running_loop()
        while self.attempts or self.monitors:
            await asyncio.sleep(TICK_S)
            now = loop.time()
            for attempt_id, slot in list(self.attempts.items()):
                if slot.waiting is not None and now - slot.sent_at >= 1.0 / self.attempt_hz:
                    self._forward(attempt_id, slot, slot.waiting, now)
            if now - self.monitor_sent_at >= 1.0 / self.monitor_hz and self.monitors:
                self.monitor_sent_at = now
                batches, self.monitors = self.monitors, {}
                for organisation_id, stations in batches.items():
                    frame = {"type": "monitor.update", "stations": list(stations.values())}
                    self._send(monitor_group(organisation_id), {"type": "monitor.forward", "frame": frame})
            # An attempt that stopped sending without ending (its station dropped) is kept
            # until it is forgotten or idle for a while, so that its last frame still goes out.
            for attempt_id, slot in list(self.attempts.items()):
                if slot.waiting is None and now - slot.sent_at > 10.0:
                    del self.attempts[attempt_id]


_FANOUTS: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, Fanout] = weakref.WeakKeyDictionary()


def fanout() -> Fanout:
    """The fan-out of the running event loop."""
    loop = asyncio.get_running_loop()
    hub = _FANOUTS.get(loop)
    if hub is None:
        hub = _FANOUTS[loop] = Fanout()
    return hub
