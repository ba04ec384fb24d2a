"""The station socket (``/ws/station/``): a station's link to the LMS, in the protocol of
:mod:`simulator.station.protocol` (``docs/station-protocol.md``).

A station authenticates with its key in the handshake's ``Authorization: Station KEY`` header
(or, where its client cannot set headers, in ``hello``'s ``key``); a refused key closes the
socket with 4401. Nothing but ``hello`` is taken before the server has answered it
``accepted``. After that the consumer:

* keeps the station's presence (online, last seen, software) and closes the socket at once
  when the key is rotated or the station revoked (a poke over the channel layer, and a check
  of the key on every heartbeat in case the poke was lost);
* sends ``attempt.launch`` for the attempt launched on the station, ``attempt.end`` when an
  instructor ends it — both read from the records, on connect, on every poke and on every
  heartbeat, so a lost notification only delays them;
* takes ``attempt.started``, ``attempt.failed`` and ``attempt.ended`` (calls, answered with
  ``result`` or ``error``), and ``live`` and ``event`` frames (fire-and-forget) for the
  attempt running on the station only, handing live frames to the coalescing fan-out.

A frame that is malformed, too big, of an unknown type, out of order (a ``seq`` not above the
last one) or about an attempt that is not this station's gets an error frame and a log line,
and changes nothing. A newer connection of the same station replaces an older one (4409).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

from channels.db import database_sync_to_async
from django.conf import settings
from django.core.exceptions import ValidationError
from django.utils import timezone

from assignments import services
from assignments.live import attempt_status_publish, station_status_publish
from assignments.models import FINISHED_STATUSES, Attempt, AttemptStatus
from lms.consumers import CloseCode, GuardedJsonConsumer
from lms.live.fanout import fanout
from lms.live.groups import Groups
from lms.stations import services as station_services
from lms.stations.live import attempt_group, station_group
from lms.stations.models import Station
from lms.stations.selectors import station_authenticate
from simulator.station import protocol

logger = logging.getLogger(__name__)

HELLO_TIMEOUT_S = 10.0


class StationConsumer(GuardedJsonConsumer):
    """One station's socket; see the module docstring."""

    max_message_bytes = protocol.MAX_STATION_FRAME_BYTES
    # 10 live frames a second plus events and calls, with room for a burst after a reconnect
    # (the station sends what it buffered while the link was down).
    message_rate_per_s = 40.0
    message_burst = 400

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.key: str | None = None
        self.station: Station | None = None
        self.accepted = False
        self.replaced = False
        self.last_seq = 0
        self.running_id: int | None = None     # the attempt this station runs now
        self.launch_sent: set[int] = set()     # attempts whose launch this connection sent
        self.end_sent: set[int] = set()
        self.calls = 0
        self.hello_timer: asyncio.Task | None = None

    # --- the socket ---------------------------------------------------------------------------

    async def connect(self) -> None:
        headers = dict(self.scope.get("headers", []))
        header = headers.get(protocol.KEY_HEADER.lower().encode(), b"").decode("latin-1")
        if header:
            self.key = protocol.key_from_header(header)
            station = await database_sync_to_async(station_authenticate)(self.key) if self.key else None
            if station is None:
                logger.warning("station socket refused: a key that is not valid")
                await self.close(code=int(CloseCode.UNAUTHORIZED))
                return
            self.station = station
        await self.accept()
        self.hello_timer = asyncio.get_running_loop().create_task(self._hello_deadline())

    async def disconnect(self, code: int) -> None:
        if self.hello_timer is not None:
            self.hello_timer.cancel()
        if self.station is None or not self.accepted:
            return
        await self.memberships.leave()
        if self.running_id is not None:
            fanout().forget(self.running_id)
        if not self.replaced:
            await database_sync_to_async(self._presence)(online=False)
        logger.info("station %s (%s) disconnected (%s)", self.station.pk, self.station.name, code)

    async def _hello_deadline(self) -> None:
        await asyncio.sleep(HELLO_TIMEOUT_S)
        if not self.accepted and not self.closing:
            await self._close_for(CloseCode.TIMEOUT, "no hello in time")

    async def receive_text(self, text_data: str) -> None:
        """One frame in the station protocol (the base class has taken binary frames and floods)."""
        try:
            message = protocol.parse("station", text_data)
        except protocol.ProtocolError as error:
            if error.code == protocol.TOO_BIG:
                await self._close_for(CloseCode.MESSAGE_TOO_BIG, error.detail)
                return
            await self._refuse(error.code, error.detail, error.message_id)
            return
        if message.seq <= self.last_seq:
            await self._refuse(protocol.STALE_SEQ, f"seq {message.seq} is not above the last one ({self.last_seq})",
                               message.id)
            return
        self.last_seq = message.seq
        if not self.accepted and message.type != "hello":
            await self._refuse(protocol.NOT_ACCEPTED, "send hello first and wait for accepted", message.id)
            return
        handler = getattr(self, "on_" + message.type.replace(".", "_"), None)
        try:
            await handler(message)
        except protocol.ProtocolError as error:
            await self._refuse(error.code, error.detail, message.id)

    async def _refuse(self, code: str, detail: str, message_id: str | None) -> None:
        name = self.station.name if self.station else "unauthenticated station"
        logger.warning("station socket (%s): %s: %s", name, code, detail)
        await self.send(text_data=protocol.error_frame("server", code, detail, id=message_id))

    async def _answer(self, message: protocol.Message, data: dict[str, Any] | None = None) -> None:
        await self.send(text_data=protocol.encode("server", "result", {"data": data or {}}, id=message.id))

    async def _call(self, kind: str, payload: dict[str, Any]) -> None:
        self.calls += 1
        await self.send(text_data=protocol.encode("server", kind, payload, id=f"srv-{self.calls}"))

    # --- hello and presence -------------------------------------------------------------------

    def _presence(self, *, online: bool, hello: dict[str, Any] | None = None,
                  station: Station | None = None) -> None:
        station = station or Station.objects.select_related("organisation").get(pk=self.station.pk)
        was_online = station.is_online
        station_services.station_presence_set(
            station=station, online=online,
            software_version=hello["station_version"] if hello else None, build=hello["build"] if hello else None)
        # The monitors hear of a change (a hello, a goodbye, a station back from silence), not of
        # every heartbeat: hundreds of stations beat every few seconds.
        if hello is not None or station.is_online != was_online:
            station_status_publish(station)

    def _heartbeat(self) -> tuple[bool, list[dict[str, Any]], list[dict[str, Any]]]:
        """A heartbeat's work in one visit to the database: the key still valid, the station
        seen now, what it is owed; ``(key valid, launches, ends)``."""
        station = station_authenticate(self.key or "")
        if station is None or station.pk != self.station.pk:
            return False, [], []
        self._presence(online=True, station=station)
        return (True, *self._pending())

    async def on_hello(self, message: protocol.Message) -> None:
        if self.accepted:
            raise protocol.ProtocolError(protocol.WRONG_STATE, "hello was answered already")
        hello = message.payload
        if self.station is None:
            self.key = hello.get("key")
            self.station = await database_sync_to_async(station_authenticate)(self.key) if self.key else None
            if self.station is None:
                await self.send(text_data=protocol.encode("server", "rejected", {
                    "reason": "this station's key is not valid (rotated, revoked or mistyped)"}, id=message.id))
                await self._close_for(CloseCode.UNAUTHORIZED, "key refused")
                return
        if hello["protocol"] != protocol.PROTOCOL_VERSION:
            await self.send(text_data=protocol.encode("server", "rejected", {
                "reason": f"this server speaks station protocol {protocol.PROTOCOL_VERSION}, "
                          f"the station {hello['protocol']}: update the station program"}, id=message.id))
            await self._close_for(CloseCode.UPGRADE_REQUIRED, "protocol version")
            return
        group = station_group(self.station.pk)
        # An older socket of this station (a dead link not yet noticed) gives way to this one.
        await self.channel_layer.group_send(group, {"type": "station.replaced", "by": self.channel_name})
        self.memberships = Groups(self.channel_layer, self.channel_name)
        await self.memberships.join([group])
        self.accepted = True
        if self.hello_timer is not None:
            self.hello_timer.cancel()
        await database_sync_to_async(self._presence)(online=True, hello=hello)
        self.running_id = hello["running"]
        if self.running_id is not None:
            await self._ask_watchers(self.running_id)
        await self.send(text_data=protocol.encode("server", "accepted", {
            "station": {"id": self.station.pk, "name": self.station.name,
                        "organisation": self.station.organisation.name},
            "heartbeat_s": settings.STATION_HEARTBEAT_S,
            "server_time": timezone.now().isoformat(),
        }, id=message.id))
        logger.info("station %s (%s) online, version %s, build %s", self.station.pk, self.station.name,
                    hello["station_version"], hello["build"])
        lost = await database_sync_to_async(services.attempts_lost_on_station)(
            station=self.station, running=hello["running"], holding=hello["outbox"])
        for attempt in lost:
            logger.warning("station %s: attempt %s was lost with the station's session", self.station.pk, attempt.pk)
        await self._reconcile()

    async def on_heartbeat(self, message: protocol.Message) -> None:
        valid, launches, ends = await database_sync_to_async(self._heartbeat)()
        if not valid:
            await self._refuse_key()
            return
        await self._answer(message, {"server_time": timezone.now().isoformat()})
        await self._send_owed(launches, ends)

    async def _key_still_valid(self) -> bool:
        station = await database_sync_to_async(station_authenticate)(self.key or "")
        if station is None or station.pk != self.station.pk:
            await self._refuse_key()
            return False
        return True

    async def _refuse_key(self) -> None:
        # A revoked station's running attempt was closed (assignments.services.attempts_close_lost):
        # tell the station to end the session before the socket goes. A rotated key ends
        # nothing: the session goes on and its result waits for the new key.
        await database_sync_to_async(services.attempts_close_lost)()
        launches, ends = await database_sync_to_async(self._pending)()
        await self._send_owed([], ends)
        logger.warning("station %s: key rotated or station revoked; closing its socket", self.station.pk)
        await self._close_for(CloseCode.UNAUTHORIZED, "key refused")

    # --- what the records ask of the station --------------------------------------------------

    def _pending(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """The launches and ends this connection owes the station, from the records."""
        launches, ends = [], []
        known = self.launch_sent | ({self.running_id} if self.running_id is not None else set())
        attempts = (Attempt.objects.filter(station_id=self.station.pk)
                    .filter(pk__in=known) | Attempt.objects.filter(
                        station_id=self.station.pk, status__in=[AttemptStatus.LAUNCHED, AttemptStatus.RUNNING]))
        for attempt in attempts.select_related("version__assignment", "student").distinct():
            if attempt.status == AttemptStatus.LAUNCHED and attempt.pk not in self.launch_sent:
                launches.append(self._launch_payload(attempt))
            elif attempt.status in (AttemptStatus.CANCELLED, AttemptStatus.EXPIRED) and attempt.pk not in self.end_sent:
                ends.append({"attempt": attempt.pk,
                             "reason": (attempt.note or "the attempt was cancelled")[:protocol.MAX_TEXT_CHARS]})
            elif (attempt.status == AttemptStatus.RUNNING and attempt.end_requested_at is not None
                  and attempt.pk not in self.end_sent):
                ends.append({"attempt": attempt.pk,
                             "reason": (attempt.end_reason or "ended by an instructor")[:protocol.MAX_TEXT_CHARS]})
        return launches, ends

    def _launch_payload(self, attempt: Attempt) -> dict[str, Any]:
        scenario = attempt.version.scenario
        environment = scenario.get("environment", "")
        url = None
        if len(environment) == 64:
            url = f"/station-api/environments/{environment}.npz"
        student = attempt.student.get_full_name() or attempt.student.get_username()
        return {"attempt": attempt.pk, "scenario": scenario, "seed": attempt.seed,
                "environment": {"ref": environment, "url": url, "bytes": None},
                "upload_url": f"/station-api/attempts/{attempt.pk}/result",
                "student": student, "assignment": attempt.version.assignment.title}

    async def _reconcile(self) -> None:
        if self.closing or not self.accepted:
            return
        launches, ends = await database_sync_to_async(self._pending)()
        await self._send_owed(launches, ends)

    async def _send_owed(self, launches: list[dict[str, Any]], ends: list[dict[str, Any]]) -> None:
        if self.closing:
            return
        for payload in launches:
            self.launch_sent.add(payload["attempt"])
            logger.info("station %s: launching attempt %s", self.station.pk, payload["attempt"])
            await self._call("attempt.launch", payload)
        for payload in ends:
            self.end_sent.add(payload["attempt"])
            logger.info("station %s: ending attempt %s (%s)", self.station.pk, payload["attempt"], payload["reason"])
            await self._call("attempt.end", payload)

    async def station_poke(self, event: dict[str, Any]) -> None:
        if self.accepted and await self._key_still_valid():
            await self._reconcile()

    async def station_watch(self, event: dict[str, Any]) -> None:
        """A worker's pages watch one of this station's attempts: its live frames go there."""
        fanout().watched(event["attempt"], event["channel"])

    async def _ask_watchers(self, attempt_id: int) -> None:
        await self.channel_layer.group_send(attempt_group(attempt_id), {"type": "attempt.who"})

    async def station_replaced(self, event: dict[str, Any]) -> None:
        if event["by"] != self.channel_name and not self.closing:
            self.replaced = True
            await self._close_for(CloseCode.CONFLICT, "replaced by a newer connection of this station")

    # --- the attempt --------------------------------------------------------------------------

    def _for_station(self, service: Callable[..., Any], attempt_id: int, **options: Any) -> None:
        """Run an attempt service on behalf of this station; its refusals as protocol errors."""
        try:
            service(attempt_id=attempt_id, station=self.station, **options)
        except services.UploadRefused as refusal:
            raise protocol.ProtocolError(protocol.UNKNOWN_ATTEMPT, refusal.detail) from None
        except ValidationError as error:
            raise protocol.ProtocolError(protocol.WRONG_STATE, " ".join(error.messages)) from None

    async def on_attempt_started(self, message: protocol.Message) -> None:
        attempt_id = message.payload["attempt"]
        await database_sync_to_async(self._for_station)(services.attempt_start_on_station, attempt_id)
        self.running_id = attempt_id
        await self._answer(message)
        await self._ask_watchers(attempt_id)
        logger.info("station %s: attempt %s started", self.station.pk, attempt_id)

    async def on_attempt_failed(self, message: protocol.Message) -> None:
        attempt_id = message.payload["attempt"]
        await database_sync_to_async(self._for_station)(services.attempt_fail_on_station, attempt_id,
                                                        reason=message.payload["reason"])
        self.end_sent.add(attempt_id)
        if self.running_id == attempt_id:
            self.running_id = None
        await self._answer(message)
        logger.warning("station %s could not run attempt %s: %s", self.station.pk, attempt_id,
                       message.payload["reason"])

    def _ended(self, attempt_id: int, reason: str) -> None:
        attempt = (Attempt.objects.select_related("version__assignment", "station")
                   .filter(pk=attempt_id, station_id=self.station.pk).first())
        if attempt is None:
            raise protocol.ProtocolError(protocol.UNKNOWN_ATTEMPT, f"attempt {attempt_id} was not launched on this station")
        if attempt.status in FINISHED_STATUSES:
            return  # said again after a reconnect, and its result is in already
        if attempt.status != AttemptStatus.RUNNING:
            raise protocol.ProtocolError(protocol.WRONG_STATE, f"attempt {attempt_id} is {attempt.status}, not running")
        attempt_status_publish(attempt, ended_reason=reason)

    async def on_attempt_ended(self, message: protocol.Message) -> None:
        attempt_id = message.payload["attempt"]
        await database_sync_to_async(self._ended)(attempt_id, message.payload["reason"])
        fanout().forget(attempt_id)
        if self.running_id == attempt_id:
            self.running_id = None
        await self._answer(message)
        logger.info("station %s: attempt %s ended (%s); its result follows over HTTP", self.station.pk,
                    attempt_id, message.payload["reason"])

    def _check_running(self, attempt_id: int) -> None:
        if attempt_id != self.running_id:
            raise protocol.ProtocolError(protocol.UNKNOWN_ATTEMPT, f"attempt {attempt_id} is not running on this station")

    async def on_live(self, message: protocol.Message) -> None:
        payload = message.payload
        self._check_running(payload["attempt"])
        frame = {"type": "live", "seq": message.seq, **{k: v for k, v in payload.items() if k != "attempt"}}
        await self.publish_live(payload["attempt"], frame)

    async def publish_live(self, attempt_id: int, frame: dict[str, Any]) -> None:
        """Hand a live frame (the browsers' form) to the watchers: through the coalescing
        fan-out, never one channel-layer message per frame per group."""
        fanout().live(organisation_id=self.station.organisation_id, station_id=self.station.pk,
                      attempt_id=attempt_id, frame=frame)

    async def on_event(self, message: protocol.Message) -> None:
        payload = message.payload
        self._check_running(payload["attempt"])
        frame = {"type": "event", "seq": message.seq, "time_s": payload["time_s"], "kind": payload["kind"],
                 "message": payload["message"]}
        await self.channel_layer.group_send(attempt_group(payload["attempt"]),
                                            {"type": "attempt.forward", "frame": frame})

    async def on_result(self, message: protocol.Message) -> None:
        """The station took one of the server's calls (a launch, an end)."""

    async def on_error(self, message: protocol.Message) -> None:
        logger.warning("station %s refused the server's call %s: %s: %s", self.station.pk, message.id,
                       message.payload["code"], message.payload["detail"])
