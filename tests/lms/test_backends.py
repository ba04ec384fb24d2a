"""The configured database and channel layer really work, and are the ones this run expects."""

from __future__ import annotations

import asyncio

import pytest
from channels.layers import get_channel_layer
from django.contrib.sessions.backends.db import SessionStore
from django.db import connection

pytestmark = pytest.mark.django_db


def test_database_row_round_trip(expected_backends):
    store = SessionStore()
    store["attempt"] = {"adhesion_ratio": 0.87}
    store.create()

    again = SessionStore(session_key=store.session_key)
    assert again["attempt"] == {"adhesion_ratio": 0.87}
    assert connection.vendor == ("postgresql" if expected_backends == "services" else "sqlite")


async def test_channel_layer_round_trip(expected_backends):
    layer = get_channel_layer()
    expected = "RedisChannelLayer" if expected_backends == "services" else "InMemoryChannelLayer"
    assert type(layer).__name__ == expected

    channel = await layer.new_channel("test.")
    await layer.send(channel, {"type": "stats.update", "sprayed_m3": 1.25})
    message = await layer.receive(channel)
    assert message == {"type": "stats.update", "sprayed_m3": 1.25}

    await layer.group_add("monitor.test", channel)
    await layer.group_send("monitor.test", {"type": "station.online", "station": 3})
    assert (await layer.receive(channel))["station"] == 3
    await layer.group_discard("monitor.test", channel)


async def test_a_channel_receive_outlasts_a_quiet_channel(expected_backends):
    """A consumer waits on its channel for as long as nothing comes: a receive on a quiet Redis
    channel is still waiting after the blocking read's 5 s, and gets what comes after."""
    layer = get_channel_layer()
    channel = await layer.new_channel()
    receiving = asyncio.ensure_future(layer.receive(channel))
    await asyncio.sleep(7.0)
    assert not receiving.done(), receiving.exception()
    await layer.send(channel, {"type": "late.hello"})
    assert (await asyncio.wait_for(receiving, 5.0))["type"] == "late.hello"
