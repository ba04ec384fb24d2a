"""Health checks of the services the LMS depends on: the database and the channel layer."""

from __future__ import annotations

import asyncio
import uuid
from typing import Any

from asgiref.sync import sync_to_async
from channels.layers import get_channel_layer
from django.db import connection

CHANNEL_TIMEOUT_S = 2.0


def database_check() -> dict[str, Any]:
    """Run ``SELECT 1`` on the default database; report the vendor and whether it worked."""
    try:
        with connection.cursor() as cursor:
            cursor.execute("SELECT 1")
            ok = cursor.fetchone() == (1,)
        return {"ok": ok, "vendor": connection.vendor}
    except Exception as error:  # any driver error means the database is not usable
        return {"ok": False, "vendor": connection.vendor, "error": str(error)}
    finally:
        connection.close()


async def channel_layer_check() -> dict[str, Any]:
    """Send a message to a fresh channel of the configured layer and receive it back."""
    layer = get_channel_layer()
    backend = type(layer).__name__ if layer is not None else None
    if layer is None:
        return {"ok": False, "backend": None, "error": "no channel layer configured"}
    try:
        # A plain (not process-local "!") channel: a consumer of this process may already be
        # blocked reading the process-local queue, and must not swallow the health message.
        token = uuid.uuid4().hex
        channel = f"health.check.{token}"
        await layer.send(channel, {"type": "health.ping", "token": token})
        message = await asyncio.wait_for(layer.receive(channel), CHANNEL_TIMEOUT_S)
        return {"ok": message.get("token") == token, "backend": backend}
    except Exception as error:  # connection refused, timeout, ...
        return {"ok": False, "backend": backend, "error": str(error) or type(error).__name__}


async def health() -> dict[str, Any]:
    """The state of every dependency; ``ok`` only when all of them work."""
    database = await sync_to_async(database_check, thread_sensitive=False)()
    channels = await channel_layer_check()
    return {
        "status": "ok" if database["ok"] and channels["ok"] else "degraded",
        "database": database,
        "channel_layer": channels,
    }
