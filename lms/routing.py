"""Websocket routes of the LMS (Channels). ``lms.asgi`` adds a catch-all after them that
refuses any other path cleanly (``lms.consumers.UnknownPathConsumer``)."""

from django.urls import path

from lms.consumers import HealthConsumer

websocket_urlpatterns = [
    path("ws/health/", HealthConsumer.as_asgi()),
]
