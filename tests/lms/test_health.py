"""/healthz reports the database and the channel layer; the websocket stack answers staff too."""

from __future__ import annotations

import pytest
from channels.testing import WebsocketCommunicator
from django.db import connection
from django.test import AsyncClient

from lms.asgi import application

pytestmark = pytest.mark.django_db(transaction=True)


async def test_healthz_ok():
    response = await AsyncClient().get("/healthz")
    assert response.status_code == 200
    body = response.json()
    assert body["status"] == "ok"
    assert body["database"]["ok"] and body["channel_layer"]["ok"]
    assert body["database"]["vendor"] == connection.vendor


async def test_healthz_503_when_channel_layer_fails(settings):
    settings.CHANNEL_LAYERS = {
        "default": {
            "BACKEND": "channels_redis.core.RedisChannelLayer",
            # nothing listens on port 9 (discard) of loopback: connections are refused
            "CONFIG": {"hosts": ["redis://127.0.0.1:9/0"]},
        }
    }
    from channels.layers import channel_layers

    channel_layers.backends.clear()
    try:
        response = await AsyncClient().get("/healthz")
    finally:
        channel_layers.backends.clear()
    assert response.status_code == 503
    body = response.json()
    assert body["status"] == "degraded"
    assert body["channel_layer"]["ok"] is False
    assert body["database"]["ok"] is True


def test_healthz_503_when_database_fails(client, monkeypatch):
    from django.db import OperationalError

    from lms import health

    class BrokenConnection:
        vendor = connection.vendor

        def cursor(self):
            raise OperationalError("server closed the connection unexpectedly")

        def close(self):
            pass

    monkeypatch.setattr(health, "connection", BrokenConnection())
    response = client.get("/healthz")
    assert response.status_code == 503
    body = response.json()
    assert body["database"]["ok"] is False
    assert "closed the connection" in body["database"]["error"]
    assert body["channel_layer"]["ok"] is True


@pytest.fixture
def staff_cookie(transactional_db) -> bytes:
    from django.contrib.auth import get_user_model
    from django.test import Client

    client = Client()
    client.force_login(get_user_model().objects.create_user("ops", is_staff=True))
    return f"sessionid={client.cookies['sessionid'].value}".encode()


async def test_health_websocket_answers_staff(staff_cookie):
    communicator = WebsocketCommunicator(
        application, "/ws/health/",
        headers=[(b"origin", b"http://localhost"), (b"host", b"localhost"), (b"cookie", staff_cookie)],
    )
    connected, _ = await communicator.connect()
    assert connected
    await communicator.send_json_to({"type": "ping"})
    reply = await communicator.receive_json_from(timeout=5)
    assert reply["type"] == "health" and reply["status"] == "ok", reply
    await communicator.disconnect()


async def test_health_websocket_is_closed_to_anonymous_visitors():
    """The database and channel-layer report is for staff; /healthz is the open check."""
    communicator = WebsocketCommunicator(
        application, "/ws/health/", headers=[(b"origin", b"http://localhost"), (b"host", b"localhost")]
    )
    connected, _ = await communicator.connect()
    assert not connected


async def test_websocket_from_foreign_origin_is_refused():
    communicator = WebsocketCommunicator(
        application, "/ws/health/", headers=[(b"origin", b"http://evil.example"), (b"host", b"localhost")]
    )
    connected, _ = await communicator.connect()
    assert not connected
