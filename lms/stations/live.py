"""Notifications about stations over the channel layer: the group names and the one sender.

A service writes first and then notifies (after the transaction commits, so nobody hears of a
change that was rolled back). The channel layer may drop a message (a full channel, an expired
message, a worker restarting), so a notification only hurries along what the station
consumer also checks on every heartbeat: a revoked key, a launched attempt, an end request.
"""

from __future__ import annotations

from typing import Any

from asgiref.sync import async_to_sync
from channels.layers import get_channel_layer
from django.db import transaction


def station_group(station_id: int) -> str:
    """The group of a station's open socket (its consumer, at most one at a time)."""
    return f"station.{station_id}"


def monitor_group(organisation_id: int) -> str:
    """The group of the monitors watching an organisation's stations."""
    return f"monitor.{organisation_id}"


def attempt_group(attempt_id: int) -> str:
    """The group of the pages watching one attempt live."""
    return f"attempt.{attempt_id}"


def publish(group: str, message: dict[str, Any]) -> None:
    """Send ``message`` (a channel-layer event: ``{"type": handler, ...}``) to ``group`` once
    the current transaction commits (at once outside one)."""
    def send() -> None:
        layer = get_channel_layer()
        if layer is not None:
            async_to_sync(layer.group_send)(group, message)
    transaction.on_commit(send)


def station_poke(station_id: int, *, reason: str) -> None:
    """Ask a station's consumer to look at the station's records now (a new launch, an end
    request, a changed key) instead of at its next heartbeat."""
    publish(station_group(station_id), {"type": "station.poke", "reason": reason})
