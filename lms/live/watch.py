"""The browser's live sockets: one attempt (``/ws/attempts/<id>/``) and the monitor (``/ws/monitor/``).

Both are for signed-in people on this site only (``lms.asgi`` checks the Origin and carries
the session) and only send: a frame from the browser is refused like any unknown message.

* The attempt socket is for the attempt's student and the instructors of the student's
  organisation (``assignments.selectors.attempt_watchable_by``); anyone else is closed with
  4403, a missing attempt with 4404. On connect it sends ``attempt.state`` (the records), then
  the station's live frames (coalesced, :mod:`lms.live.fanout`), events and status changes.
* The monitor socket is for instructors (and superusers): it watches every station of the
  organisations they teach, sends ``monitor.state`` on connect and ``monitor.update`` with
  the stations that changed. Students and company admins are closed with 4403: they see no
  live data.
"""

from __future__ import annotations

import json
from typing import Any

from channels.db import database_sync_to_async

from assignments.live import attempt_info, station_info
from assignments.models import OPEN_STATUSES, Attempt
from assignments.selectors import attempt_watchable_by
from lms.accounts.models import Role
from lms.accounts.selectors import organisations_with_role
from lms.consumers import CloseCode, GuardedJsonConsumer
from lms.live.fanout import fanout
from lms.live.groups import Groups
from lms.stations.live import attempt_group, monitor_group
from lms.stations.models import Station


async def _forward(consumer: GuardedJsonConsumer, event: dict[str, Any]) -> None:
    """Send a forwarded frame: ``text`` already serialised (the fan-out's live frames), or
    ``frame`` (the services' status changes)."""
    text = event.get("text")
    await consumer.send(text_data=text if isinstance(text, str) else json.dumps(event["frame"]))


class AttemptWatchConsumer(GuardedJsonConsumer):
    """The attempt page's socket; see the module docstring."""

    message_rate_per_s = 1.0
    message_burst = 5
    memberships: Groups | None = None

    attempt_id: int | None = None

    def _allowed(self, user: Any, attempt_id: int) -> tuple[dict[str, Any] | None, int | None, CloseCode | None]:
        attempt = (Attempt.objects.select_related("version__assignment", "station", "student")
                   .filter(pk=attempt_id).first())
        if attempt is None:
            return None, None, CloseCode.NOT_FOUND
        if not attempt_watchable_by(attempt, user):
            return None, None, CloseCode.FORBIDDEN
        return attempt_info(attempt), attempt.station_id, None

    async def connect(self) -> None:
        user = self.scope.get("user")
        if user is None or not user.is_authenticated:
            await self.close(code=int(CloseCode.FORBIDDEN))
            return
        attempt_id = int(self.scope["url_route"]["kwargs"]["attempt_id"])
        info, station_id, refusal = await database_sync_to_async(self._allowed)(user, attempt_id)
        if refusal is not None:
            await self.close(code=int(refusal))
            return
        self.memberships = Groups(self.channel_layer, self.channel_name)
        await self.memberships.join([attempt_group(attempt_id)])
        await self.accept()
        await self.send_json({"type": "attempt.state", "attempt": info, "live": None})
        if station_id is not None and info["status"] in OPEN_STATUSES:
            self.attempt_id = attempt_id
            await fanout().watch(attempt_id, station_id, self, self._deliver)

    async def _deliver(self, text: str) -> None:
        await self.send(text_data=text)

    async def disconnect(self, code: int) -> None:
        if self.attempt_id is not None:
            await fanout().unwatch(self.attempt_id, self)
        if self.memberships is not None:
            await self.memberships.leave()

    async def attempt_forward(self, event: dict[str, Any]) -> None:
        await _forward(self, event)

    async def attempt_who(self, event: dict[str, Any]) -> None:
        """The attempt's station (just connected, or just started) asks who watches it."""
        if self.attempt_id is not None:
            await fanout().announce(self.attempt_id)


class MonitorConsumer(GuardedJsonConsumer):
    """The instructor's monitor socket; see the module docstring."""

    message_rate_per_s = 1.0
    message_burst = 5
    memberships: Groups | None = None

    def _stations(self, user: Any) -> tuple[list[int], list[dict[str, Any]]]:
        organisations = list(organisations_with_role(user, Role.INSTRUCTOR).values_list("pk", flat=True))
        stations = Station.objects.filter(organisation__in=organisations).select_related("organisation")
        open_attempts = {a.station_id: a for a in Attempt.objects.filter(station__in=stations, status__in=OPEN_STATUSES)
                         .select_related("student", "version__assignment")}
        return organisations, [station_info(s, open_attempts.get(s.pk)) for s in stations]

    async def connect(self) -> None:
        user = self.scope.get("user")
        if user is None or not user.is_authenticated:
            await self.close(code=int(CloseCode.FORBIDDEN))
            return
        organisations, stations = await database_sync_to_async(self._stations)(user)
        if not organisations:
            await self.close(code=int(CloseCode.FORBIDDEN))
            return
        self.memberships = Groups(self.channel_layer, self.channel_name)
        await self.memberships.join(monitor_group(pk) for pk in organisations)
        await self.accept()
        await self.send_json({"type": "monitor.state", "stations": stations})

    async def disconnect(self, code: int) -> None:
        if self.memberships is not None:
            await self.memberships.leave()

    async def monitor_forward(self, event: dict[str, Any]) -> None:
        await _forward(self, event)
