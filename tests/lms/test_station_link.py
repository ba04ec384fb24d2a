"""The station socket, the result upload and the live sockets, through the whole ASGI
application (Channels' communicator; the real daphne and station process are in
``tests/e2e/test_stations.py``): authentication, the protocol's refusals, launches, live
frames reaching the right watchers only, and results stored once."""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import json

import pytest
from asgiref.sync import sync_to_async
from channels.testing import WebsocketCommunicator
from django.test import Client

from assignments import services
from assignments.models import Attempt, AttemptStatus, Result
from lms.asgi import application
from lms.stations.models import Station
from lms.stations.services import station_key_rotate, station_presence_set, station_revoke
from simulator import metrics
from simulator.station import protocol
from tests.lms.factories import GOOD_STATS, png_bytes
from tests.lms.test_websockets import BROWSER, session_cookie

pytestmark = pytest.mark.django_db(transaction=True)

# Every socket a test opens, ended before its event loop closes: a consumer left waiting on the
# Redis layer would hold the layer's receive lock into the next test's loop.
OPENED: list[WebsocketCommunicator] = []


@pytest.fixture(autouse=True)
async def _end_every_socket():
    yield
    while OPENED:
        communicator = OPENED.pop()
        with contextlib.suppress(Exception):
            await communicator.disconnect(timeout=5)


class StationClient:
    """A station speaking the protocol through a communicator."""

    def __init__(self, key: str | None, *, header: bool = True) -> None:
        headers = [(b"authorization", protocol.key_header_value(key).encode())] if key and header else []
        self.key = key
        self.socket = WebsocketCommunicator(application, "/ws/station/", headers=headers)
        OPENED.append(self.socket)
        self.seq = 0

    async def connect(self) -> tuple[bool, int | None]:
        return await self.socket.connect(timeout=5)

    async def send(self, kind: str, payload: dict | None = None, *, id: str | None = None) -> None:
        self.seq += 1
        await self.socket.send_to(text_data=protocol.encode("station", kind, payload, id=id, seq=self.seq))

    async def send_raw(self, text: str) -> None:
        await self.socket.send_to(text_data=text)

    async def receive(self, timeout: float = 5) -> dict:
        output = await self.socket.receive_output(timeout=timeout)
        if output["type"] == "websocket.close":
            # The consumer is told its socket is gone, as the server tells it, and ends now.
            await self.socket.disconnect(code=output["code"], timeout=5)
            return {"closed": output["code"]}
        return json.loads(output["text"])

    async def until(self, kind: str, timeout: float = 5) -> dict:
        while True:
            frame = await self.receive(timeout)
            if frame.get("type") == kind or "closed" in frame:
                return frame

    async def hello(self, *, running: int | None = None, outbox: list[int] | None = None, key: str | None = None) -> dict:
        payload = {"station_version": "test", "build": "b" * 16, "protocol": 1, "capabilities": ["autopilot"],
                   "boot": "boot-1", "running": running, "outbox": outbox or []}
        if key:
            payload["key"] = key
        await self.send("hello", payload, id="hello-1")
        return await self.receive()

    async def close(self) -> None:
        await self.socket.disconnect()


async def watcher(path: str, user) -> WebsocketCommunicator:
    cookie = await sync_to_async(session_cookie)(user)
    socket = WebsocketCommunicator(application, path, headers=[*BROWSER, (b"cookie", cookie)])
    OPENED.append(socket)
    return socket


def key_of(station: Station) -> str:
    return station_key_rotate(station=station)


@pytest.fixture
def keyed(world):
    """The world, with a fresh key for each company's station."""
    world.a.key = key_of(world.a.station)
    world.b.key = key_of(world.b.station)
    return world


def live_payload(attempt_id: int, t: float = 1.0) -> dict:
    return {"attempt": attempt_id, "time_s": t, "time_left_s": None,
            "stats": {metrics.TIME_S.name: t, metrics.ADHESION_RATIO.name: 0.8},
            "requirements": [{"state": "not_yet", "value": 0.8}, {"state": "not_yet", "value": None}],
            "nozzle": {"position": [0, 0, 1], "direction": [1, 0, 0]}, "spraying": True}


def records() -> tuple:
    """What a refused message must not change."""
    return (tuple(Attempt.objects.order_by("pk").values_list("pk", "status")), Result.objects.count(),
            tuple(Station.objects.order_by("pk").values_list("pk", "key_hash", "revoked_at")))


async def test_hello_with_the_key_header_is_accepted_and_marks_the_station_online(keyed):
    station = StationClient(keyed.a.key)
    assert (await station.connect())[0]
    accepted = await station.hello()
    assert accepted["type"] == "accepted" and accepted["id"] == "hello-1"
    assert accepted["payload"]["station"]["name"] == "Station A"
    assert accepted["payload"]["heartbeat_s"] >= 1
    row = await Station.objects.aget(pk=keyed.a.station.pk)
    assert row.is_online and row.software_version == "test"
    await station.close()
    row = await Station.objects.aget(pk=keyed.a.station.pk)
    assert not row.online


async def test_the_key_may_come_in_hello_instead(keyed):
    station = StationClient(keyed.a.key, header=False)
    assert (await station.connect())[0]
    assert (await station.hello(key=keyed.a.key))["type"] == "accepted"
    await station.close()


@pytest.mark.parametrize("key", ["", "soe_nothere_x", "not-a-key", None])
async def test_a_bad_key_is_refused(keyed, key):
    if key is None:  # the right shape, an old key: rotated since
        key = keyed.a.key
        await sync_to_async(key_of)(keyed.a.station)
    before = await sync_to_async(records)()
    if key:
        station = StationClient(key)
        connected, code = await station.connect()
        assert (connected, code) == (False, 4401)
    station = StationClient(None)
    assert (await station.connect())[0]
    answer = await station.hello(key=key or "soe_x_y")
    assert answer["type"] == "rejected"
    assert (await station.receive())["closed"] == 4401
    assert await sync_to_async(records)() == before


async def test_nothing_is_taken_before_hello(keyed):
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.send("heartbeat", id="h1")
    frame = await station.receive()
    assert frame["type"] == "error" and frame["payload"]["code"] == "not_accepted" and frame["id"] == "h1"
    assert (await station.hello())["type"] == "accepted"
    await station.close()


def _huge() -> str:
    return json.dumps({"v": 1, "type": "event", "seq": 99, "payload": {"message": "x" * 40_000}})


MALFORMED = [
    ("not JSON", lambda seq, a: "{not json", "bad_json"),
    ("not an object", lambda seq, a: "[1, 2]", "bad_message"),
    ("wrong version", lambda seq, a: json.dumps({"v": 9, "type": "heartbeat", "id": "x", "seq": seq}), "unsupported_version"),
    ("unknown type", lambda seq, a: json.dumps({"v": 1, "type": "launch.rockets", "seq": seq, "payload": {}}), "unknown_type"),
    ("wrong types", lambda seq, a: json.dumps({"v": 1, "type": "live", "seq": seq,
                                               "payload": {**live_payload(a), "time_s": "soon"}}), "bad_message"),
    ("unknown statistic", lambda seq, a: json.dumps({"v": 1, "type": "live", "seq": seq, "payload": {
        **live_payload(a), "stats": {"happiness": 1.0}}}), "bad_message"),
    ("call without id", lambda seq, a: json.dumps({"v": 1, "type": "heartbeat", "seq": seq, "payload": {}}), "bad_message"),
    ("no seq", lambda seq, a: json.dumps({"v": 1, "type": "heartbeat", "id": "q", "payload": {}}), "bad_message"),
    ("replayed seq", lambda seq, a: protocol.encode("station", "heartbeat", id="r", seq=1), "stale_seq"),
    ("hello again", lambda seq, a: protocol.encode("station", "hello", {
        "station_version": "t", "build": "b", "protocol": 1, "capabilities": [], "boot": "b2", "running": None,
        "outbox": []}, id="h2", seq=seq), "wrong_state"),
    ("ended, never launched", lambda seq, a: protocol.encode("station", "attempt.ended", {
        "attempt": 999_999, "reason": "done", "stopped": None}, id="e", seq=seq), "unknown_attempt"),
    ("started, not launched here", lambda seq, a: protocol.encode("station", "attempt.started", {"attempt": a},
                                                                 id="s", seq=seq), "unknown_attempt"),
    ("live for a finished attempt", lambda seq, a: protocol.encode("station", "live", live_payload(a), seq=seq),
     "unknown_attempt"),
]


@pytest.mark.parametrize(("name", "make", "code"), MALFORMED, ids=[m[0] for m in MALFORMED])
async def test_a_malformed_message_gets_an_error_frame_and_changes_nothing(keyed, name, make, code):
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello()
    station.seq = 10
    before = await sync_to_async(records)()
    foreign = keyed.b.attempt.pk if "not launched here" in name else keyed.a.attempt.pk
    await station.send_raw(make(station.seq + 1, foreign))
    frame = await station.receive()
    assert frame["type"] == "error" and frame["payload"]["code"] == code, frame
    assert await sync_to_async(records)() == before
    # the socket is still open and in order
    station.seq = 50
    await station.send("heartbeat", id="after")
    assert (await station.until("result"))["id"] == "after"
    await station.close()


async def test_a_huge_frame_closes_the_socket_and_changes_nothing(keyed):
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello()
    before = await sync_to_async(records)()
    await station.send_raw(_huge())
    assert (await station.receive())["closed"] == 4413
    assert await sync_to_async(records)() == before


def launch(world) -> Attempt:
    station = Station.objects.get(pk=world.a.station.pk)
    if not station.is_online:  # as if its program had said hello
        station_presence_set(station=station, online=True)
    return services.attempt_launch(student=world.a.student, assignment=world.a.assignment, station=station)


async def test_a_launch_reaches_the_station_and_its_live_frames_reach_the_student_only(keyed):
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello()
    attempt = await sync_to_async(launch)(keyed)
    call = await station.until("attempt.launch")
    assert call["payload"]["attempt"] == attempt.pk and call["payload"]["seed"] == attempt.seed
    assert call["payload"]["upload_url"] == f"/station-api/attempts/{attempt.pk}/result"
    assert call["payload"]["scenario"]["environment"] == "drift"
    await station.send("result", {"data": {}}, id=call["id"])

    mine = await watcher(f"/ws/attempts/{attempt.pk}/", keyed.a.student)
    assert (await mine.connect())[0]
    state = await mine.receive_json_from()
    assert state["type"] == "attempt.state" and state["attempt"]["status"] == "launched"
    assert len(state["attempt"]["requirements"]) == 2
    instructor = await watcher(f"/ws/attempts/{attempt.pk}/", keyed.a.instructor)
    assert (await instructor.connect())[0]
    await instructor.receive_json_from()

    await station.send("attempt.started", {"attempt": attempt.pk}, id="st")
    assert (await station.until("result"))["id"] == "st"
    status = await mine.receive_json_from()
    assert status["type"] == "attempt.status" and status["attempt"]["status"] == "running"
    seqs = []
    for step in range(6):
        await station.send("live", live_payload(attempt.pk, t=step * 0.1))
        seqs.append(station.seq)
        await asyncio.sleep(0.1)
    await station.send("event", {"attempt": attempt.pk, "time_s": 0.6, "kind": "requirement_met",
                                 "message": "adhesion reached"})
    frames = []
    while True:
        frame = await mine.receive_json_from(timeout=3)
        frames.append(frame)
        if frame["type"] == "event":
            break
    live = [f for f in frames if f["type"] == "live"]
    assert live, frames
    assert [f["seq"] for f in live] == sorted(f["seq"] for f in live)  # in order
    assert set(f["seq"] for f in live) <= set(seqs) and live[-1]["stats"][metrics.ADHESION_RATIO.name] == 0.8
    assert frames[-1]["kind"] == "requirement_met"

    await station.send("attempt.ended", {"attempt": attempt.pk, "reason": "time is up", "stopped": None}, id="end")
    assert (await station.until("result"))["id"] == "end"
    while (frame := await mine.receive_json_from(timeout=3))["type"] != "attempt.status":
        pass
    assert frame["attempt"]["ended_reason"] == "time is up"
    for socket in (mine, instructor):
        await socket.disconnect()
    await station.close()


@pytest.mark.parametrize("who", ["student_b", "instructor_b", "admin_a", "admin_b"])
async def test_nobody_else_watches_an_attempt(keyed, who):
    user = {"student_b": keyed.b.student, "instructor_b": keyed.b.instructor,
            "admin_a": keyed.a.admin, "admin_b": keyed.b.admin}[who]
    socket = await watcher(f"/ws/attempts/{keyed.a.attempt.pk}/", user)
    assert await socket.connect(timeout=5) == (False, 4403)


async def test_an_attempt_socket_needs_a_session_and_this_site_as_origin(keyed):
    anonymous = WebsocketCommunicator(application, f"/ws/attempts/{keyed.a.attempt.pk}/", headers=BROWSER)
    OPENED.append(anonymous)
    assert await anonymous.connect(timeout=5) == (False, 4403)
    cookie = await sync_to_async(session_cookie)(keyed.a.student)
    foreign = WebsocketCommunicator(application, f"/ws/attempts/{keyed.a.attempt.pk}/",
                                    headers=[(b"origin", b"http://evil.example"), (b"host", b"localhost"),
                                             (b"cookie", cookie)])
    OPENED.append(foreign)
    connected, _ = await foreign.connect(timeout=5)
    assert not connected
    missing = await watcher("/ws/attempts/999999/", keyed.a.student)
    assert await missing.connect(timeout=5) == (False, 4404)


@pytest.mark.parametrize("who", ["student_a", "admin_a"])
async def test_only_instructors_open_the_monitor(keyed, who):
    socket = await watcher("/ws/monitor/", {"student_a": keyed.a.student, "admin_a": keyed.a.admin}[who])
    assert await socket.connect(timeout=5) == (False, 4403)


async def test_the_monitor_shows_its_organisations_stations_only_and_updates(keyed):
    socket = await watcher("/ws/monitor/", keyed.a.instructor)
    assert (await socket.connect(timeout=5))[0]
    state = await socket.receive_json_from()
    assert [s["name"] for s in state["stations"]] == ["Station A"]
    assert state["stations"][0]["state"] == "offline"  # its key was just rotated
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello()
    update = await socket.receive_json_from(timeout=5)
    assert update["type"] == "monitor.update" and update["stations"][0]["state"] == "online"
    other = StationClient(keyed.b.key)
    await other.connect()
    await other.hello()
    attempt = await sync_to_async(launch)(keyed)
    call = await station.until("attempt.launch")
    await station.send("attempt.started", {"attempt": attempt.pk}, id="st")
    await station.until("result")
    await station.send("live", live_payload(attempt.pk))
    seen = []
    while not any(s.get("live") for s in seen):
        frame = await socket.receive_json_from(timeout=5)
        assert frame["type"] == "monitor.update"
        seen.extend(frame["stations"])
    assert {s["id"] for s in seen} == {keyed.a.station.pk}  # never Station B
    live = next(s for s in seen if s.get("live"))["live"]
    assert live["stats"][metrics.ADHESION_RATIO.name] == 0.8 and call
    for client in (station, other):
        await client.close()
    await socket.disconnect()


async def test_a_rotated_key_or_a_revoked_station_is_refused_on_an_open_socket(keyed):
    for change in (station_key_rotate, station_revoke):
        station_row = await Station.objects.aget(pk=keyed.a.station.pk)
        key = await sync_to_async(key_of)(station_row)
        station = StationClient(key)
        await station.connect()
        assert (await station.hello())["type"] == "accepted"
        await sync_to_async(change)(station=station_row)
        assert (await station.until("never", timeout=5))["closed"] == 4401
        assert not (await Station.objects.aget(pk=keyed.a.station.pk)).is_online


async def test_revoking_a_station_ends_its_running_session_then_closes_its_socket(keyed):
    attempt = await sync_to_async(_running)(keyed)
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello(running=attempt.pk)
    row = await Station.objects.aget(pk=keyed.a.station.pk)
    await sync_to_async(station_revoke)(station=row)
    call = await station.until("attempt.end")
    assert call["payload"] == {"attempt": attempt.pk, "reason": services.REVOKED_NOTE}
    assert (await station.until("never"))["closed"] == 4401
    await attempt.arefresh_from_db()
    assert attempt.status == AttemptStatus.CANCELLED and attempt.note == services.REVOKED_NOTE


async def test_a_rotated_key_ends_nothing_the_session_goes_on(keyed):
    attempt = await sync_to_async(_running)(keyed)
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello(running=attempt.pk)
    row = await Station.objects.aget(pk=keyed.a.station.pk)
    await sync_to_async(station_key_rotate)(station=row)
    assert (await station.until("attempt.end"))["closed"] == 4401  # closed, and no end before it
    await attempt.arefresh_from_db()
    assert attempt.status == AttemptStatus.RUNNING


async def test_a_second_connection_of_a_station_replaces_the_first(keyed):
    first = StationClient(keyed.a.key)
    await first.connect()
    await first.hello()
    second = StationClient(keyed.a.key)
    await second.connect()
    assert (await second.hello())["type"] == "accepted"
    assert (await first.until("never"))["closed"] == 4409
    assert (await Station.objects.aget(pk=keyed.a.station.pk)).is_online
    await second.close()


def _running(world) -> Attempt:
    attempt = launch(world)
    return services.attempt_start(attempt=attempt)


@pytest.mark.parametrize(("running", "outbox", "lost"), [(None, [], True), ("it", [], False), (None, ["it"], False)])
async def test_a_station_that_restarts_without_its_session_loses_the_attempt(keyed, running, outbox, lost):
    attempt = await sync_to_async(_running)(keyed)
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello(running=attempt.pk if running else None, outbox=[attempt.pk] if outbox else [])
    await station.send("heartbeat", id="h")
    await station.until("result")
    await attempt.arefresh_from_db()
    assert attempt.status == (AttemptStatus.CANCELLED if lost else AttemptStatus.RUNNING)
    if lost:
        assert "the session was lost" in attempt.note
    await station.close()


async def test_an_instructors_end_request_reaches_the_station(keyed):
    attempt = await sync_to_async(_running)(keyed)
    station = StationClient(keyed.a.key)
    await station.connect()
    await station.hello(running=attempt.pk)
    await sync_to_async(services.attempt_end_request)(attempt=attempt, by=keyed.a.instructor, reason="unsafe")
    call = await station.until("attempt.end")
    assert call["payload"] == {"attempt": attempt.pk, "reason": "unsafe"}
    await station.close()


# --- the result upload --------------------------------------------------------------------


def upload_parts(attempt_id: int, stats=GOOD_STATS) -> tuple[bytes, str, dict[str, bytes]]:
    files = {"log": b"SOELOG fake log bytes", "map": png_bytes()}
    document = json.dumps({"attempt": attempt_id, "stats": stats, "reason": "2 m3 sprayed", "stopped": None,
                           "files": {n: hashlib.sha256(b).hexdigest() for n, b in files.items()},
                           "station_version": "test", "build": "b" * 16}).encode()
    return document, hashlib.sha256(document).hexdigest(), files


def post(attempt_id: int, key: str | None, document: bytes, sha256: str, files: dict[str, bytes]):
    from django.core.files.uploadedfile import SimpleUploadedFile

    data = {"result": SimpleUploadedFile("result.json", document, "application/json")}
    data.update({name: SimpleUploadedFile(name, body) for name, body in files.items()})
    headers = {"HTTP_X_SOE_RESULT_SHA256": sha256}
    if key:
        headers["HTTP_AUTHORIZATION"] = protocol.key_header_value(key)
    return Client().post(f"/station-api/attempts/{attempt_id}/result", data, **headers)


@pytest.mark.django_db
def test_an_upload_is_graded_and_stored_once(keyed, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path
    attempt = _running(keyed)
    document, sha, files = upload_parts(attempt.pk)
    first = post(attempt.pk, keyed.a.key, document, sha, files)
    assert first.status_code == 201 and first.json()["status"] == "stored" and first.json()["passed"] is True
    again = post(attempt.pk, keyed.a.key, document, sha, files)
    assert again.status_code == 200 and again.json()["status"] == "already_stored"
    assert Result.objects.filter(attempt=attempt).count() == 1
    result = Result.objects.get(attempt=attempt)
    assert result.upload_sha256 == sha and result.session_log.read() == files["log"]
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.FINISHED
    other_document, other_sha, _ = upload_parts(attempt.pk, stats={**GOOD_STATS, metrics.ADHESION_RATIO.name: 0.5})
    conflict = post(attempt.pk, keyed.a.key, other_document, other_sha, files)
    assert conflict.status_code == 409
    assert Result.objects.get(attempt=attempt).final_score == result.final_score


@pytest.mark.django_db
def test_a_session_lost_with_a_silent_station_is_closed_and_its_late_result_still_counts(keyed, settings, tmp_path):
    from datetime import timedelta

    from django.utils import timezone

    from assignments.models import SILENT_STATION_LIMIT

    settings.MEDIA_ROOT = tmp_path
    attempt = _running(keyed)
    Station.objects.filter(pk=keyed.a.station.pk).update(last_seen_at=timezone.now() - timedelta(minutes=5))
    assert services.attempts_close_lost() == 0  # a station offline for minutes: still running
    Station.objects.filter(pk=keyed.a.station.pk).update(
        last_seen_at=timezone.now() - SILENT_STATION_LIMIT - timedelta(minutes=1))
    assert services.attempts_close_lost() == 1
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.CANCELLED and attempt.note == services.SILENT_NOTE
    document, sha, files = upload_parts(attempt.pk)
    response = post(attempt.pk, keyed.a.key, document, sha, files)  # the station was not lost
    assert response.status_code == 201
    attempt.refresh_from_db()
    assert attempt.status == AttemptStatus.FINISHED and attempt.closed_at is None


@pytest.mark.django_db
def test_a_revoked_stations_late_result_is_refused(keyed, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path
    attempt = _running(keyed)
    station_revoke(station=Station.objects.get(pk=keyed.a.station.pk))
    assert services.attempts_close_lost() == 1
    new_key = key_of(Station.objects.get(pk=keyed.a.station.pk))  # brought back with a new key
    document, sha, files = upload_parts(attempt.pk)
    before = records()
    assert post(attempt.pk, new_key, document, sha, files).status_code == 410
    assert records() == before


@pytest.mark.django_db
@pytest.mark.parametrize("fault", ["wrong document hash", "wrong part hash", "missing log", "no key", "old key",
                                   "other station", "no such attempt", "wrong attempt in document", "cancelled"])
def test_a_bad_upload_is_refused_and_changes_nothing(keyed, settings, tmp_path, fault):
    settings.MEDIA_ROOT = tmp_path
    attempt = _running(keyed) if fault != "cancelled" else launch(keyed)
    document, sha, files = upload_parts(attempt.pk)
    key, target = keyed.a.key, attempt.pk
    expected = 400
    if fault == "wrong document hash":
        sha = hashlib.sha256(b"something else").hexdigest()
    elif fault == "wrong part hash":
        files = {**files, "log": b"altered"}
    elif fault == "missing log":
        files = {"map": files["map"]}
    elif fault == "no key":
        key, expected = None, 401
    elif fault == "old key":
        old = keyed.a.key
        key_of(keyed.a.station)
        key, expected = old, 401
    elif fault == "other station":
        key, expected = keyed.b.key, 403
    elif fault == "no such attempt":
        target, expected = 999_999, 404
        document, sha, files = upload_parts(target)
    elif fault == "wrong attempt in document":
        target = attempt.pk
        document, sha, files = upload_parts(keyed.b.attempt.pk)
    elif fault == "cancelled":
        services.attempt_cancel(attempt=attempt, by=keyed.a.student, reason="changed my mind")
        expected = 410
    before = records()
    response = post(target, key, document, sha, files)
    assert response.status_code == expected, response.content
    assert response.json()["detail"]
    assert records() == before
