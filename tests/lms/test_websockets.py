"""Websockets refuse what they cannot take, cleanly: unknown paths, strangers, foreign origins,
binary and oversized frames, malformed JSON and floods. Nothing a client sends ends in a
traceback in the server's log, through Channels' test communicator and through a real daphne."""

from __future__ import annotations

import base64
import contextlib
import json
import logging
import os
import subprocess
import sys
import time

import pytest
from channels.testing import WebsocketCommunicator
from django.contrib.auth import get_user_model
from django.test import Client
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from lms.accounts.models import Role
from lms.accounts.services import organisation_create, user_create
from lms.asgi import application
from lms.consumers import CloseCode, GuardedJsonConsumer, HealthConsumer, MessageError, TokenBucket
from tests.live_server import ROOT, daphne

pytestmark = pytest.mark.django_db(transaction=True)

BROWSER = [(b"origin", b"http://localhost"), (b"host", b"localhost")]


def session_cookie(user) -> bytes:
    client = Client()
    client.force_login(user)
    return f"sessionid={client.cookies['sessionid'].value}".encode()


@pytest.fixture
def staff_headers(transactional_db) -> list[tuple[bytes, bytes]]:
    staff = get_user_model().objects.create_user("ops", password="ops-password-1", is_staff=True)
    return [*BROWSER, (b"cookie", session_cookie(staff))]


@pytest.fixture
def student_headers(transactional_db) -> list[tuple[bytes, bytes]]:
    organisation = organisation_create(name="Company A")
    student = user_create(username="student", organisation=organisation, role=Role.STUDENT, password="pw-12345678")
    return [*BROWSER, (b"cookie", session_cookie(student))]


@pytest.fixture
def no_tracebacks(caplog):
    """Fails the test when anything is logged at ERROR or with a traceback."""
    caplog.set_level(logging.INFO)
    yield
    bad = [record for record in caplog.records if record.levelno >= logging.ERROR or record.exc_info]
    assert not bad, "\n".join(f"{record.name}: {record.getMessage()}" for record in bad)


async def open_health(headers) -> WebsocketCommunicator:
    communicator = WebsocketCommunicator(application, "/ws/health/", headers=headers)
    connected, code = await communicator.connect(timeout=5)
    assert connected, code
    return communicator


async def closed_with(communicator: WebsocketCommunicator, timeout: float = 5) -> tuple[int, int]:
    """Read until the server closes: its close code, and how many frames came before it. Then
    the consumer is told its socket is gone, as the server tells it, and ends before the test
    does: a consumer left waiting on the Redis layer when the test's loop closes logs an error."""
    frames = 0
    while True:
        output = await communicator.receive_output(timeout=timeout)
        if output["type"] == "websocket.close":
            await communicator.disconnect(code=output["code"], timeout=5)
            return output["code"], frames
        frames += 1


# ---------------------------------------------------------------- paths, people and origins

@pytest.mark.parametrize("path", ["/ws/nothing/", "/ws/health/extra/", "/", "/admin/"])
async def test_an_unknown_path_is_refused_without_a_traceback(path, no_tracebacks):
    communicator = WebsocketCommunicator(application, path, headers=BROWSER)
    assert await communicator.connect(timeout=5) == (False, CloseCode.NOT_FOUND)


async def test_the_health_socket_refuses_anonymous_visitors(no_tracebacks):
    communicator = WebsocketCommunicator(application, "/ws/health/", headers=BROWSER)
    assert await communicator.connect(timeout=5) == (False, CloseCode.FORBIDDEN)


async def test_the_health_socket_refuses_students(student_headers, no_tracebacks):
    communicator = WebsocketCommunicator(application, "/ws/health/", headers=student_headers)
    assert await communicator.connect(timeout=5) == (False, CloseCode.FORBIDDEN)


async def test_the_health_socket_answers_staff(staff_headers, no_tracebacks):
    communicator = await open_health(staff_headers)
    await communicator.send_json_to({"type": "ping"})
    reply = await communicator.receive_json_from(timeout=5)
    assert reply["type"] == "health" and reply["status"] == "ok", reply
    await communicator.disconnect()


@pytest.mark.parametrize("origin", [None, b"http://evil.example", b"http://localhost.evil.example",
                                    b"null"])
async def test_a_socket_from_another_origin_is_refused(staff_headers, origin, no_tracebacks):
    headers = [(name, value) for name, value in staff_headers if name != b"origin"]
    if origin is not None:
        headers.append((b"origin", origin))
    communicator = WebsocketCommunicator(application, "/ws/health/", headers=headers)
    connected, _ = await communicator.connect(timeout=5)
    assert not connected


# ---------------------------------------------------------------- frames

async def test_a_binary_frame_closes_the_socket_cleanly(staff_headers, no_tracebacks):
    communicator = await open_health(staff_headers)
    await communicator.send_to(bytes_data=b"\x00\x01binary")
    assert (await closed_with(communicator))[0] == CloseCode.UNSUPPORTED_DATA


async def test_a_one_megabyte_frame_is_refused(staff_headers, no_tracebacks):
    communicator = await open_health(staff_headers)
    await communicator.send_to(text_data=json.dumps({"type": "ping", "pad": "x" * 1_000_000}))
    assert (await closed_with(communicator))[0] == CloseCode.MESSAGE_TOO_BIG


async def test_a_frame_at_the_limit_is_taken(staff_headers, no_tracebacks):
    communicator = await open_health(staff_headers)
    frame = json.dumps({"type": "ping", "pad": ""})
    frame = frame.replace('""', '"' + "é" * ((HealthConsumer.max_message_bytes - len(frame)) // 2) + '"')
    assert len(frame.encode()) <= HealthConsumer.max_message_bytes
    await communicator.send_to(text_data=frame)
    assert (await communicator.receive_json_from(timeout=5))["type"] == "health"
    await communicator.disconnect()


@pytest.mark.parametrize("text, code", [
    ("{not json", "bad_json"),
    ("[" * 10_000, "bad_json"),  # deeper than the JSON parser's recursion
    ('{"type": "ping"', "bad_json"),
    ("[1, 2]", "bad_message"),
    ('"ping"', "bad_message"),
    ('{"type": 3}', "bad_message"),
    ('{"kind": "ping"}', "bad_message"),
])
async def test_malformed_json_gets_an_error_frame_and_the_socket_stays_open(staff_headers, text, code, no_tracebacks):
    communicator = await open_health(staff_headers)
    await communicator.send_to(text_data=text)
    error = await communicator.receive_json_from(timeout=5)
    assert error["type"] == "error" and error["code"] == code, error
    assert error["detail"]
    await communicator.send_json_to({"type": "ping"})
    assert (await communicator.receive_json_from(timeout=5))["type"] == "health"
    await communicator.disconnect()


async def test_an_unknown_message_type_is_answered_with_its_id(staff_headers, no_tracebacks):
    communicator = await open_health(staff_headers)
    await communicator.send_json_to({"type": "drop_tables", "id": 17})
    error = await communicator.receive_json_from(timeout=5)
    assert error == {"type": "error", "code": "unknown_type", "id": 17,
                     "detail": "unknown message type; this socket takes: ping"}
    await communicator.disconnect()


async def test_a_flood_is_closed_after_the_burst(staff_headers, no_tracebacks):
    communicator = await open_health(staff_headers)
    started = time.monotonic()
    for _ in range(200):
        await communicator.send_json_to({"type": "ping"})
    code, answers = await closed_with(communicator, timeout=10)
    elapsed = time.monotonic() - started
    assert code == CloseCode.TOO_MANY_MESSAGES
    # the burst, plus what the rate refilled while they were answered
    assert HealthConsumer.message_burst <= answers <= HealthConsumer.message_burst + elapsed * HealthConsumer.message_rate_per_s + 1


class Refusing(GuardedJsonConsumer):
    """A consumer that refuses one kind of message, as a station consumer would."""

    message_types = frozenset({"stats"})

    async def connect(self) -> None:
        await self.accept()

    async def receive_message(self, message):
        if not isinstance(message.get("sprayed_m3"), (int, float)):
            raise MessageError("bad_field", "sprayed_m3 must be a number of cubic metres")
        await self.send_json({"type": "ack", "id": message.get("id")})


async def test_a_subclass_refuses_a_message_with_an_error_frame(no_tracebacks):
    communicator = WebsocketCommunicator(Refusing.as_asgi(), "/ws/stats/")
    assert (await communicator.connect(timeout=5))[0]
    await communicator.send_json_to({"type": "stats", "id": "a1", "sprayed_m3": "lots"})
    assert await communicator.receive_json_from(timeout=5) == {
        "type": "error", "code": "bad_field", "id": "a1", "detail": "sprayed_m3 must be a number of cubic metres"}
    await communicator.send_json_to({"type": "stats", "id": "a2", "sprayed_m3": 1.5})
    assert await communicator.receive_json_from(timeout=5) == {"type": "ack", "id": "a2"}
    await communicator.disconnect()


def test_the_token_bucket_allows_a_burst_then_the_rate():
    now = [100.0]
    bucket = TokenBucket(rate_per_s=2.0, capacity=3, clock=lambda: now[0])
    assert [bucket.take() for _ in range(4)] == [True, True, True, False]
    now[0] += 0.5  # one token back
    assert [bucket.take(), bucket.take()] == [True, False]
    now[0] += 60.0  # never more than the capacity
    assert sum(bucket.take() for _ in range(10)) == 3


# ---------------------------------------------------------------- through a real daphne

SETUP = """
import django; django.setup()
from django.contrib.auth import get_user_model
from django.contrib.sessions.backends.db import SessionStore
from django.core.management import call_command
call_command("migrate", verbosity=0)
user = get_user_model().objects.create_user("ops", password="ops-password-1", is_staff=True)
session = SessionStore()
session["_auth_user_id"] = str(user.pk)
session["_auth_user_backend"] = "django.contrib.auth.backends.ModelBackend"
session["_auth_user_hash"] = user.get_session_auth_hash()
session.create()
print(session.session_key)
"""


def open_socket(port: int, path: str, cookie: str):
    """A websocket to the server on ``port``, as a logged-in browser page opens one (its origin
    and session cookie), without compression so that every frame goes as sent."""
    return connect(f"ws://127.0.0.1:{port}{path}", origin=f"http://127.0.0.1:{port}",
                   additional_headers={"Cookie": f"sessionid={cookie}"}, compression=None, proxy=None,
                   open_timeout=10, max_size=None)


def refused_status(port: int, path: str, cookie: str) -> int:
    """The HTTP status the server refuses a websocket handshake with."""
    with pytest.raises(InvalidStatus) as refused:
        open_socket(port, path, cookie)
    return refused.value.response.status_code


def close_code(socket_) -> int:
    """Read until the server closes the socket; the code it closed with."""
    try:
        while True:
            socket_.recv(timeout=10)
    except ConnectionClosed as closed:
        assert closed.rcvd is not None, "the server dropped the connection without a close frame"
        return closed.rcvd.code


def test_daphne_closes_bad_input_cleanly_and_logs_no_traceback(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL", "DJANGO_SETTINGS_MODULE")}
    env.update(DJANGO_SETTINGS_MODULE="lms.settings", DEBUG="0", SOE_DATA_DIR=str(tmp_path),
               SECRET_KEY="daphne-test-" + base64.b64encode(os.urandom(48)).decode(), ALLOWED_HOSTS="127.0.0.1")
    setup = subprocess.run([sys.executable, "-c", SETUP], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert setup.returncode == 0, setup.stderr
    cookie = setup.stdout.strip().splitlines()[-1]

    log_path = tmp_path / "daphne.log"
    with daphne(env, log_path) as port:
        assert refused_status(port, "/ws/nothing/", cookie) == 403  # refused at the handshake, not a 500
        assert refused_status(port, "/ws/health/", "not-a-session") == 403

        with open_socket(port, "/ws/health/", cookie) as socket_:
            socket_.send('{"type": "ping"}')
            assert json.loads(socket_.recv(timeout=10))["status"] == "ok"
            socket_.send("{not json")
            assert json.loads(socket_.recv(timeout=10))["code"] == "bad_json"
            socket_.send(b"\x00\xff")  # a binary frame
            assert close_code(socket_) == CloseCode.UNSUPPORTED_DATA

        with open_socket(port, "/ws/health/", cookie) as big:
            big.send('{"type": "ping", "pad": "' + "x" * 1_000_000 + '"}')
            assert close_code(big) == CloseCode.MESSAGE_TOO_BIG

        with open_socket(port, "/ws/health/", cookie) as flood:
            with contextlib.suppress(ConnectionClosed):  # closed for the flood while still sending
                for _ in range(100):
                    flood.send('{"type": "ping"}')
            assert close_code(flood) == CloseCode.TOO_MANY_MESSAGES
        time.sleep(0.5)  # let daphne write what it logs about the closed sockets
    log = log_path.read_text()
    assert "Traceback" not in log and " ERROR " not in log, log
