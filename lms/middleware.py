"""HTTP hardening of the LMS: response headers (Django middleware) and the request size limit
(ASGI middleware, outside Django).

* :class:`PermissionsPolicyMiddleware` turns off the browser features no page uses
  (``settings.PERMISSIONS_POLICY``).
* :class:`PrivateCacheMiddleware` marks every response to a logged-in user
  ``Cache-Control: private, no-store``: a shared proxy or the browser's back button must not
  show one person's results to the next person at the same training-centre computer.
* :class:`ProfileLanguageMiddleware` speaks the language a logged-in user chose in their profile
  (``lms.accounts.models.Profile``); without one, Django's ``LocaleMiddleware`` has already
  chosen from the browser's ``Accept-Language``.
* :class:`RequestBodyLimit` refuses an HTTP request body larger than
  ``settings.REQUEST_BODY_MAX_BYTES`` (or the larger limit of a path in
  ``settings.REQUEST_BODY_PATH_MAX_BYTES``: the stations' result uploads) with 413 before the
  application reads any of it.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from django.conf import settings
from django.http import HttpRequest, HttpResponse
from django.utils import translation
from django.utils.cache import patch_cache_control
from django.utils.deprecation import MiddlewareMixin

from lms.accounts.selectors import profile_language

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def permissions_policy_header(policy: dict[str, list[str]]) -> str:
    """The ``Permissions-Policy`` header value of ``{feature: [origins]}``; ``[]`` turns a
    feature off everywhere (``camera=()``), ``["self"]`` allows it for this site only."""
    parts = []
    for feature, origins in policy.items():
        allowed = " ".join("self" if origin == "self" else f'"{origin}"' for origin in origins)
        parts.append(f"{feature}=({allowed})")
    return ", ".join(parts)


class PermissionsPolicyMiddleware(MiddlewareMixin):
    """Sends ``Permissions-Policy`` (from ``settings.PERMISSIONS_POLICY``) on every response."""

    def process_response(self, request: HttpRequest, response: HttpResponse) -> HttpResponse:
        response.setdefault("Permissions-Policy", permissions_policy_header(settings.PERMISSIONS_POLICY))
        return response


class PrivateCacheMiddleware(MiddlewareMixin):
    """Marks responses to authenticated users ``Cache-Control: private, no-store``."""

    def process_response(self, request: HttpRequest, response: HttpResponse) -> HttpResponse:
        user = getattr(request, "user", None)
        if user is not None and user.is_authenticated:
            patch_cache_control(response, private=True, no_store=True)
        return response


class ProfileLanguageMiddleware(MiddlewareMixin):
    """Activates the logged-in user's profile language, over the browser's (after
    ``LocaleMiddleware``, which sets ``Content-Language`` from it on the way out)."""

    def process_request(self, request: HttpRequest) -> None:
        user = getattr(request, "user", None)
        if user is None or not user.is_authenticated:
            return
        language = profile_language(user)
        if language:
            translation.activate(language)
            request.LANGUAGE_CODE = language


class RequestBodyLimit:
    """ASGI middleware: an HTTP request whose body is larger than ``max_bytes`` gets 413.

    A declared ``Content-Length`` over the limit is answered at once, before the application
    reads a byte of the body; a body without one (chunked) is counted as it arrives and cut
    off when it passes the limit: the application sees a client disconnect and the client gets
    413. A ``Content-Length`` that is not a whole number gets 400. Other scopes (websockets,
    lifespan) pass through untouched.
    """

    def __init__(self, app: ASGIApp, *, max_bytes: int, path_limits: dict[str, int] | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.path_limits = dict(path_limits or {})

    def limit_for(self, path: str) -> int:
        """The limit for a request to ``path``: that of the longest prefix in ``path_limits``
        that it starts with, else ``max_bytes``."""
        prefixes = [prefix for prefix in self.path_limits if path.startswith(prefix)]
        return self.path_limits[max(prefixes, key=len)] if prefixes else self.max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        max_bytes = self.limit_for(scope.get("path", ""))
        declared = [value for name, value in scope.get("headers", []) if name.lower() == b"content-length"]
        if declared:
            try:
                length = int(declared[0])
            except ValueError:
                length = -1
            if length < 0 or len(set(declared)) > 1:
                await self._refuse(send, 400, "Bad Request: the Content-Length header is not valid.")
                return
            if length > max_bytes:
                await self._refuse(send, 413, self._too_large_text(max_bytes))
                return

        received = 0
        cut_off = False
        response_started = False

        async def limited_receive() -> Message:
            nonlocal received, cut_off
            if cut_off:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > max_bytes:
                    # Django stops reading at a disconnect and sends nothing; the 413 is ours.
                    cut_off = True
                    return {"type": "http.disconnect"}
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal response_started
            if message["type"] == "http.response.start":
                response_started = True
            await send(message)

        await self.app(scope, limited_receive, tracking_send)
        if cut_off and not response_started:
            await self._refuse(send, 413, self._too_large_text(max_bytes))

    @staticmethod
    def _too_large_text(max_bytes: int) -> str:
        return f"Request Entity Too Large: a request body may be at most {max_bytes:,} bytes."

    @staticmethod
    async def _refuse(send: Send, status: int, text: str) -> None:
        body = (text + "\n").encode()
        await send({
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"text/plain; charset=utf-8"),
                (b"content-length", str(len(body)).encode()),
                (b"x-content-type-options", b"nosniff"),
                (b"connection", b"close"),
            ],
        })
        await send({"type": "http.response.body", "body": body})
