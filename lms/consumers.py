"""Websocket consumers of the LMS project itself (the apps bring their own)."""

from channels.generic.websocket import AsyncJsonWebsocketConsumer

from lms.health import health


class HealthConsumer(AsyncJsonWebsocketConsumer):
    """Answers each message with the health report: proves the websocket stack end to end."""

    async def connect(self) -> None:
        await self.accept()

    async def receive_json(self, content, **kwargs) -> None:
        await self.send_json({"type": "health", **(await health())})
