"""A consumer's channel-layer groups outlive channels_redis's group expiry: they are joined
again while the socket is open, and left when it closes."""

from __future__ import annotations

import asyncio

from channels.layers import InMemoryChannelLayer

from lms.live import groups as groups_module
from lms.live.groups import Groups


async def test_groups_are_joined_again_until_left(monkeypatch):
    monkeypatch.setattr(groups_module, "REJOIN_S", 0.05)
    layer = InMemoryChannelLayer(group_expiry=1)
    channel = await layer.new_channel()
    member = Groups(layer, channel)
    await member.join(["monitor.1", "monitor.2"])
    await asyncio.sleep(1.3)  # past the layer's group expiry: still a member, it joined again
    await layer.group_send("monitor.2", {"type": "monitor.forward", "frame": {}})
    assert (await asyncio.wait_for(layer.receive(channel), 1))["type"] == "monitor.forward"
    await member.leave()
    await layer.group_send("monitor.1", {"type": "monitor.forward", "frame": {}})
    await asyncio.sleep(0.1)
    assert layer.channels.get(channel) is None or layer.channels[channel].empty()
