"""Websocket routes of the LMS (Channels).

``station_urlpatterns`` are for station programs: they send no Origin and no cookies and
authenticate with their key (``lms.live.station``). ``websocket_urlpatterns`` are for browsers:
``lms.asgi`` checks their Origin against ALLOWED_HOSTS and carries the Django session, and adds
a catch-all after them that refuses any other path cleanly (``lms.consumers.UnknownPathConsumer``).
"""

from django.urls import path

from lms.consumers import HealthConsumer
from lms.live.station import StationConsumer
from lms.live.watch import AttemptWatchConsumer, MonitorConsumer

station_urlpatterns = [
    path("ws/station/", StationConsumer.as_asgi()),
]

websocket_urlpatterns = [
    path("ws/health/", HealthConsumer.as_asgi()),
    path("ws/attempts/<int:attempt_id>/", AttemptWatchConsumer.as_asgi()),
    path("ws/monitor/", MonitorConsumer.as_asgi()),
]
