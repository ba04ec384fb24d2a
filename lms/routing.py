"""Websocket routes of the LMS (Channels)."""

from django.urls import path

from lms.consumers import HealthConsumer

websocket_urlpatterns = [
    path("ws/health/", HealthConsumer.as_asgi()),
]
