"""The peer of ``bench/stations.py``: the station socket with a naive fan-out, per frame.

:class:`NaiveStationConsumer` is :class:`lms.live.station.StationConsumer` except that
``publish_live`` sends every live frame at once, awaited, to the attempt's group and (as a
one-station ``monitor.update``) to the organisation's monitor group: two channel-layer
messages per frame, no coalescing. ``application`` is ``lms.asgi``'s with ``/ws/station/``
routed to it, so ``daphne bench.naive_fanout:application`` serves the same site with the
naive fan-out. Bench-only: nothing in ``lms`` imports this.

``BENCH_PROFILE=PATH`` (here and in ``bench.profiled``) runs the worker under cProfile and
writes its statistics to ``PATH`` when daphne stops.
"""

from __future__ import annotations

import os
from typing import Any

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "lms.settings")

from bench.profiled import start_profile  # noqa: E402

start_profile()

# lms.asgi sets Django up, so it comes before anything that reads the settings or the models.
from lms.asgi import django_asgi_app, http_app  # noqa: E402, I001

from channels.auth import AuthMiddlewareStack  # noqa: E402
from channels.routing import ProtocolTypeRouter, URLRouter  # noqa: E402
from channels.security.websocket import AllowedHostsOriginValidator  # noqa: E402
from django.conf import settings  # noqa: E402
from django.urls import path, re_path  # noqa: E402

from assignments.live_view import KEY_FIGURES  # noqa: E402
from lms.consumers import UnknownPathConsumer  # noqa: E402
from lms.live.station import StationConsumer  # noqa: E402
from lms.middleware import RequestBodyLimit  # noqa: E402
from lms.routing import websocket_urlpatterns  # noqa: E402
from lms.stations.live import attempt_group, monitor_group  # noqa: E402

KEY_FIGURE_NAMES = tuple(metric.name for metric in KEY_FIGURES)


class NaiveStationConsumer(StationConsumer):
    """A station socket whose live frames go to both groups as they come, one by one."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.forwarded: dict[int, int] = {}

    async def publish_live(self, attempt_id: int, frame: dict[str, Any]) -> None:
        n = self.forwarded[attempt_id] = self.forwarded.get(attempt_id, 0) + 1
        await self.channel_layer.group_send(attempt_group(attempt_id),
                                            {"type": "attempt.forward", "frame": {**frame, "fwd": n}})
        live = {"seq": frame["seq"], "time_s": frame["time_s"], "time_left_s": frame["time_left_s"],
                "stats": {name: frame["stats"].get(name) for name in KEY_FIGURE_NAMES},
                "requirements": frame["requirements"]}
        await self.channel_layer.group_send(monitor_group(self.station.organisation_id), {
            "type": "monitor.forward",
            "frame": {"type": "monitor.update", "stations": [{"id": self.station.pk, "live": live}]}})


application = ProtocolTypeRouter(
    {
        "http": RequestBodyLimit(http_app, max_bytes=settings.REQUEST_BODY_MAX_BYTES,
                                 path_limits=settings.REQUEST_BODY_PATH_MAX_BYTES),
        "websocket": URLRouter([
            path("ws/station/", NaiveStationConsumer.as_asgi()),
            re_path(r"^", AllowedHostsOriginValidator(
                AuthMiddlewareStack(
                    URLRouter([*websocket_urlpatterns, re_path(r"^", UnknownPathConsumer.as_asgi())])
                )
            )),
        ]),
    }
)

__all__ = ["NaiveStationConsumer", "application", "django_asgi_app"]
