"""Websockets refuse what they cannot take, cleanly: unknown paths, strangers, foreign origins,
binary and oversized frames, malformed JSON and floods. Nothing a client sends ends in a
traceback in the server's log, through Channels' test communicator and through a real daphne."""

from __future__ import annotations

import base64
import json
import logging
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from channels.testing import WebsocketCommunicator
from django.contrib.auth import get_user_model
from django.test import Client

from lms.accounts.models import Role
from lms.accounts.services import organisation_create, user_create
from lms.asgi import application
from lms.consumers import CloseCode, GuardedJsonConsumer, HealthConsumer, MessageError, TokenBucket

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


async def closed_with(communicator: WebsocketCommunicator) -> int:
    """Read until the server closes; its close code."""
    while True:
        output = await communicator.receive_output(timeout=5)
        if output["type"] == "websocket.close":
            return output["code"]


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
    assert await closed_with(communicator) == CloseCode.UNSUPPORTED_DATA


async def test_a_one_megabyte_frame_is_refused(staff_headers, no_tracebacks):
    communicator = await open_health(staff_headers)
    await communicator.send_to(text_data=json.dumps({"type": "ping", "pad": "x" * 1_000_000}))
    assert await closed_with(communicator) == CloseCode.MESSAGE_TOO_BIG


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
    answers = 0
    while True:
        output = await communicator.receive_output(timeout=10)
        if output["type"] == "websocket.close":
            break
        answers += 1
    elapsed = time.monotonic() - started
    assert output["code"] == CloseCode.TOO_MANY_MESSAGES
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

ROOT = Path(__file__).resolve().parents[2]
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


class RawWebsocket:
    """Just enough of an RFC 6455 client to send what a browser library would not."""

    def __init__(self, port: int, path: str, cookie: str) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\nOrigin: http://127.0.0.1:{port}\r\n"
            f"Cookie: sessionid={cookie}\r\n\r\n"
        ).encode())
        head = b""
        while b"\r\n\r\n" not in head:
            data = self.sock.recv(4096)
            if not data:
                break
            head += data
        self.status = int(head.split(b" ", 2)[1]) if head else 0
        self.buffer = head.split(b"\r\n\r\n", 1)[1] if b"\r\n\r\n" in head else b""

    def send(self, payload: bytes, opcode: int = 0x1) -> None:
        mask = os.urandom(4)
        header = bytes([0x80 | opcode])
        if len(payload) < 126:
            header += bytes([0x80 | len(payload)])
        elif len(payload) < 65_536:
            header += bytes([0x80 | 126]) + struct.pack("!H", len(payload))
        else:
            header += bytes([0x80 | 127]) + struct.pack("!Q", len(payload))
        self.sock.sendall(header + mask + bytes(byte ^ mask[i % 4] for i, byte in enumerate(payload)))

    def _read(self, count: int) -> bytes:
        while len(self.buffer) < count:
            data = self.sock.recv(65_536)
            if not data:
                raise ConnectionError("the server closed the connection without a close frame")
            self.buffer += data
        taken, self.buffer = self.buffer[:count], self.buffer[count:]
        return taken

    def receive(self) -> tuple[int, bytes]:
        """The next frame: (opcode, payload)."""
        first, second = self._read(2)
        length = second & 0x7F
        if length == 126:
            length = struct.unpack("!H", self._read(2))[0]
        elif length == 127:
            length = struct.unpack("!Q", self._read(8))[0]
        return first & 0x0F, self._read(length)

    def close_code(self) -> int:
        """Read frames until the close frame; its code."""
        while True:
            opcode, payload = self.receive()
            if opcode == 0x8:
                return struct.unpack("!H", payload[:2])[0]

    def close(self) -> None:
        self.sock.close()


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_daphne_closes_bad_input_cleanly_and_logs_no_traceback(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL", "DJANGO_SETTINGS_MODULE")}
    env.update(DJANGO_SETTINGS_MODULE="lms.settings", DEBUG="0", SOE_DATA_DIR=str(tmp_path),
               SECRET_KEY="daphne-test-" + base64.b64encode(os.urandom(48)).decode(), ALLOWED_HOSTS="127.0.0.1")
    setup = subprocess.run([sys.executable, "-c", SETUP], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert setup.returncode == 0, setup.stderr
    cookie = setup.stdout.strip().splitlines()[-1]

    port = free_port()
    log_path = tmp_path / "daphne.log"
    with open(log_path, "w") as log:
        server = subprocess.Popen([sys.executable, "-m", "daphne", "-b", "127.0.0.1", "-p", str(port), "lms.asgi:application"],
                                  cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert server.poll() is None, log_path.read_text()
                assert time.monotonic() < deadline, "daphne did not listen within 60 s"
                time.sleep(0.2)

        unknown = RawWebsocket(port, "/ws/nothing/", cookie)
        assert unknown.status == 403  # refused at the handshake, not a 500
        unknown.close()
        stranger = RawWebsocket(port, "/ws/health/", "not-a-session")
        assert stranger.status == 403
        stranger.close()

        socket_ = RawWebsocket(port, "/ws/health/", cookie)
        assert socket_.status == 101
        socket_.send(b'{"type": "ping"}')
        assert json.loads(socket_.receive()[1])["status"] == "ok"
        socket_.send(b"{not json")
        assert json.loads(socket_.receive()[1])["code"] == "bad_json"
        socket_.send(b"\x00\xff", opcode=0x2)
        assert socket_.close_code() == CloseCode.UNSUPPORTED_DATA
        socket_.close()

        big = RawWebsocket(port, "/ws/health/", cookie)
        big.send(b'{"type": "ping", "pad": "' + b"x" * 1_000_000 + b'"}')
        assert big.close_code() == CloseCode.MESSAGE_TOO_BIG
        big.close()

        flood = RawWebsocket(port, "/ws/health/", cookie)
        for _ in range(100):
            flood.send(b'{"type": "ping"}')
        assert flood.close_code() == CloseCode.TOO_MANY_MESSAGES
        flood.close()
        time.sleep(0.5)  # let daphne write what it logs about the closed sockets
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
            raise
    log = log_path.read_text()
    assert "Traceback" not in log and " ERROR " not in log, log
