"""The station's HTTP side: result uploads out of the outbox, environment downloads into the store.

Every request carries the station key in the ``Authorization: Station KEY`` header
(:data:`protocol.KEY_HEADER`) and nowhere else, and goes only to the server's own origin
(``scheme://host:port`` from ``--server``): a path the server sends is joined to it, and an
absolute URL of another origin is refused, so the key never leaves for another host. Redirects
are not followed for the same reason.

An upload (:func:`upload`) is ``POST ORIGIN + upload_url`` with multipart/form-data parts
``result`` (the exact bytes of ``result.json``) and the files ``log``, ``field`` and ``map``,
and the header ``X-SOE-Result-SHA256`` (the sha256 of those bytes) that makes it idempotent.
The answer decides the item's fate (:class:`Outcome`): 201 (stored) and 200 (already stored)
deliver it; 400, 403, 404, 409, 410 and 413 refuse it for good; anything else (401: the key
refused, 5xx, a timeout, no network) leaves it for a later try. :func:`deliver` works through
an outbox oldest first, one item at a time, and stops at the first item to try again later,
so results reach the server in the order the attempts ended.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import uuid
from dataclasses import dataclass
from pathlib import Path
from urllib import error as urlerror
from urllib import parse, request

from simulator.station import protocol
from simulator.station.outbox import Item, Outbox

log = logging.getLogger("soe.station")

DIGEST_HEADER = "X-SOE-Result-SHA256"
TIMEOUT_S = 60.0
DELIVERED = "delivered"
RETRY = "retry"
FAILED = "failed"
_PERMANENT = frozenset({400, 403, 404, 409, 410, 413})
_DELIVERED = frozenset({200, 201})


class DownloadError(RuntimeError):
    """An environment file could not be fetched (HTTP error, network, too big, other origin)."""


@dataclass(frozen=True)
class Outcome:
    """What an upload came to: ``kind`` (DELIVERED, RETRY or FAILED) and why, for the log."""

    kind: str
    detail: str


class _NoRedirect(request.HTTPRedirectHandler):
    def redirect_request(self, req, fp, code, msg, headers, newurl):  # noqa: ANN001 (urllib's signature)
        return None  # a 3xx comes back as an HTTPError: the key is not sent on to another place


_OPENER = request.build_opener(_NoRedirect)


def same_origin_url(origin: str, url: str) -> str:
    """The full URL of ``url`` (a path, or an absolute URL of ``origin``); ValueError otherwise."""
    if url.startswith("/") and not url.startswith("//"):
        return origin + url
    parts, base = parse.urlsplit(url), parse.urlsplit(origin)
    if (parts.scheme, parts.netloc) != (base.scheme, base.netloc):
        raise ValueError(f"{url[:200]!r} is not on the server {origin}")
    return url


def _detail(error: urlerror.HTTPError) -> str:
    """What the server said about a refusal: the JSON body's ``detail``/``error``, or its text."""
    try:
        body = error.read(4096).decode("utf-8", "replace")
    except OSError:
        return error.reason or ""
    try:
        document = json.loads(body)
    except ValueError:
        return body.strip()[:300]
    if isinstance(document, dict):
        for name in ("detail", "error", "reason", "message"):
            if isinstance(document.get(name), str):
                return document[name][:300]
    return body.strip()[:300]


def multipart(fields: list[tuple[str, str, str, bytes]]) -> tuple[bytes, str]:
    """A multipart/form-data body of ``(name, filename, content type, data)`` parts; the body
    and its Content-Type header value."""
    boundary = f"soe-{uuid.uuid4().hex}"
    chunks = []
    for name, filename, content_type, data in fields:
        chunks.append(f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; "
                      f"filename=\"{filename}\"\r\nContent-Type: {content_type}\r\n\r\n".encode())
        chunks.append(data)
        chunks.append(b"\r\n")
    chunks.append(f"--{boundary}--\r\n".encode())
    return b"".join(chunks), f"multipart/form-data; boundary={boundary}"


def upload(item: Item, origin: str, key: str, *, timeout_s: float = TIMEOUT_S) -> Outcome:
    """Upload one outbox item to the server at ``origin``; what came of it (never raises for
    the network or the server's answer)."""
    try:
        document = item.document
        url = same_origin_url(origin, item.upload_url)
        parts = [(protocol.UPLOAD_DOCUMENT, "result.json", "application/json", document)]
        for name in protocol.UPLOAD_FILES:
            path = item.part(name)
            if path is not None:
                parts.append((name, path.name, "application/octet-stream", path.read_bytes()))
    except (OSError, ValueError, KeyError) as error:
        return Outcome(FAILED, f"the outbox item is unusable: {error}")
    body, content_type = multipart(parts)
    if len(body) > protocol.MAX_UPLOAD_BYTES:
        return Outcome(FAILED, f"the upload is {len(body)} bytes; the server takes at most "
                               f"{protocol.MAX_UPLOAD_BYTES}")
    headers = {protocol.KEY_HEADER: protocol.key_header_value(key), "Content-Type": content_type,
               DIGEST_HEADER: hashlib.sha256(document).hexdigest()}
    req = request.Request(url, data=body, headers=headers, method="POST")
    try:
        with _OPENER.open(req, timeout=timeout_s) as response:
            status = response.status
    except urlerror.HTTPError as error:
        status, detail = error.code, _detail(error)
        if status in _PERMANENT:
            return Outcome(FAILED, f"HTTP {status}: {detail}")
        if status == 401:
            return Outcome(RETRY, f"HTTP 401: the server refused this station's key ({detail})")
        return Outcome(RETRY, f"HTTP {status}: {detail}")
    except (urlerror.URLError, OSError) as error:  # no network, refused, timed out
        reason = getattr(error, "reason", error)
        return Outcome(RETRY, f"the server could not be reached: {reason}")
    if status in _DELIVERED:
        return Outcome(DELIVERED, "stored" if status == 201 else "already stored")
    return Outcome(RETRY, f"HTTP {status}: unexpected answer")


def deliver(outbox: Outbox, origin: str, key: str, *, timeout_s: float = TIMEOUT_S) -> bool:
    """Upload the outbox's items oldest first, one at a time; True when none is left to try
    again later (delivered and refused ones are done), False at the first one to retry."""
    for item in outbox.pending():
        outcome = upload(item, origin, key, timeout_s=timeout_s)
        if outcome.kind == DELIVERED:
            outbox.delivered(item)
            log.info("results of attempt %d delivered (%s)", item.attempt, outcome.detail)
        elif outcome.kind == FAILED:
            moved = outbox.failed(item, outcome.detail)
            log.error("the server refused the results of attempt %d for good: %s; kept in %s",
                      item.attempt, outcome.detail, moved.path)
        else:
            log.warning("results of attempt %d not delivered yet: %s", item.attempt, outcome.detail)
            return False
    return True


def download(url: str, origin: str, key: str, target: Path, *, max_bytes: int = 2**31,
             timeout_s: float = TIMEOUT_S) -> Path:
    """Fetch ``url`` (a path on the server or an absolute URL of ``origin``) into the file
    ``target`` (written under a temporary name, then renamed); raises DownloadError."""
    try:
        full = same_origin_url(origin, url)
    except ValueError as error:
        raise DownloadError(str(error)) from None
    req = request.Request(full, headers={protocol.KEY_HEADER: protocol.key_header_value(key)})
    partial = target.with_name(f".{target.name}.{os.getpid()}.part")
    try:
        with _OPENER.open(req, timeout=timeout_s) as response, open(partial, "wb") as file:
            copied = 0
            while block := response.read(1 << 20):
                copied += len(block)
                if copied > max_bytes:
                    raise DownloadError(f"the environment file is larger than {max_bytes} bytes")
                file.write(block)
        os.replace(partial, target)
    except urlerror.HTTPError as error:
        raise DownloadError(f"HTTP {error.code}: {_detail(error)}") from None
    except (urlerror.URLError, OSError) as error:
        raise DownloadError(f"the download failed: {getattr(error, 'reason', error)}") from None
    finally:
        if partial.exists():
            partial.unlink()
    return target

