"""The ASGI application: Django for HTTP, Channels consumers for websockets.

HTTP requests pass the body size limit (``lms.middleware.RequestBodyLimit``,
``settings.REQUEST_BODY_MAX_BYTES``) before Django reads them. Browser websockets are checked
against ALLOWED_HOSTS (origin validation; a socket without an ``Origin`` is refused too) and
carry the Django session; a path without a consumer is refused (close 4404) rather than failing
in the router. Station sockets (``/ws/station/``) come from programs, not browsers: they skip
the Origin check and the session and authenticate with their own key inside their consumer.
"""

import os

from django.core.asgi import get_asgi_application

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "lms.settings")

# Django must be set up before anything imports models (the consumers do).
django_asgi_app = get_asgi_application()

from channels.auth import AuthMiddlewareStack  # noqa: E402
from channels.routing import ProtocolTypeRouter, URLRouter  # noqa: E402
from channels.security.websocket import AllowedHostsOriginValidator  # noqa: E402
from django.conf import settings  # noqa: E402
from django.urls import re_path  # noqa: E402

from lms.consumers import UnknownPathConsumer  # noqa: E402
from lms.middleware import RequestBodyLimit  # noqa: E402
from lms.routing import station_urlpatterns, websocket_urlpatterns  # noqa: E402

http_app = django_asgi_app
if settings.DEBUG:
    # Development only: production serves /static/ from nginx (deploy/nginx.conf).
    from django.contrib.staticfiles.handlers import ASGIStaticFilesHandler

    http_app = ASGIStaticFilesHandler(django_asgi_app)

application = ProtocolTypeRouter(
    {
        "http": RequestBodyLimit(http_app, max_bytes=settings.REQUEST_BODY_MAX_BYTES,
                                 path_limits=settings.REQUEST_BODY_PATH_MAX_BYTES),
        "websocket": URLRouter([
            *station_urlpatterns,
            re_path(r"^", AllowedHostsOriginValidator(
                AuthMiddlewareStack(
                    URLRouter([*websocket_urlpatterns, re_path(r"^", UnknownPathConsumer.as_asgi())])
                )
            )),
        ]),
    }
)
