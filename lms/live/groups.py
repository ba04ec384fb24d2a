"""Channel-layer group membership that lasts as long as the socket.

channels_redis forgets a group's member after ``group_expiry`` (a day by default) whether or
not its socket is still open, and a monitor on a wall screen or a station left on over a weekend
stays connected longer than that. :class:`Groups` joins a consumer to its groups and joins them
again every :data:`REJOIN_S` until the socket closes.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Iterable
from typing import Any

# Well inside channels_redis's default group_expiry (86,400 s) and cheap (one ZADD a group).
REJOIN_S = 3600.0


class Groups:
    """The groups one consumer belongs to (``layer`` and ``channel`` are its own)."""

    def __init__(self, layer: Any, channel: str) -> None:
        self.layer = layer
        self.channel = channel
        self.names: tuple[str, ...] = ()
        self._task: asyncio.Task | None = None

    async def join(self, names: Iterable[str]) -> None:
        self.names = tuple(dict.fromkeys([*self.names, *names]))
        for name in self.names:
            await self.layer.group_add(name, self.channel)
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._rejoin())

    async def leave(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        for name in self.names:
            await self.layer.group_discard(name, self.channel)
        self.names = ()

    async def _rejoin(self) -> None:
        while True:
            await asyncio.sleep(REJOIN_S)
            for name in self.names:
                await self.layer.group_add(name, self.channel)
