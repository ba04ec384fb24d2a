"""The verification page's rate limit: lookups per client address in a fixed window.

At most :data:`LOOKUPS_PER_WINDOW` lookups of a code per address in each window of
:data:`WINDOW_S` seconds; past that the page answers 429 until the window ends. The count is
kept in Django's cache (``settings.CACHES``, alias :data:`CACHE_ALIAS`), with ``add`` and
``incr``, which both the in-memory cache and a shared one (Redis, memcached) do atomically. The
in-memory cache is per process: a deployment of several processes that wants one limit for all
of them points the default cache at a shared one. An IPv6 client counts by its /64 network,
which one household or one machine usually holds whole.
"""

from __future__ import annotations

import ipaddress
import time

from django.core.cache import caches
from django.http import HttpRequest, HttpResponse
from django.shortcuts import render

LOOKUPS_PER_WINDOW = 30
WINDOW_S = 600
CACHE_ALIAS = "default"
KEY_PREFIX = "certification:verify:"


def client_bucket(address: str) -> str:
    """What counts as one client: the IPv4 address, or the /64 of an IPv6 one."""
    try:
        ip = ipaddress.ip_address((address or "").strip())
    except ValueError:
        return "unknown"
    if ip.version == 4:
        return str(ip)
    if ip.ipv4_mapped is not None:
        return str(ip.ipv4_mapped)
    return str(ipaddress.ip_network(f"{ip}/64", strict=False))


def verify_lookup_allowed(address: str, *, now: float | None = None) -> int | None:
    """Count one lookup from ``address``; None when it is allowed, else the seconds until the
    next window (for ``Retry-After``)."""
    now = time.time() if now is None else now
    window = int(now // WINDOW_S)
    key = f"{KEY_PREFIX}{client_bucket(address)}:{window}"
    cache = caches[CACHE_ALIAS]
    cache.add(key, 0, timeout=WINDOW_S + 60)
    try:
        count = cache.incr(key)
    except ValueError:  # evicted between add and incr: this is the first lookup again
        cache.set(key, 1, timeout=WINDOW_S + 60)
        count = 1
    if count <= LOOKUPS_PER_WINDOW:
        return None
    return max(1, int((window + 1) * WINDOW_S - now))


def verify_lookup_refused(request: HttpRequest) -> HttpResponse | None:
    """Count one lookup from ``request``'s address; the 429 page (with ``Retry-After``) past the
    limit, else None. Every public lookup (a code, a credential file) goes through it."""
    retry_after = verify_lookup_allowed(request.META.get("REMOTE_ADDR", ""))
    if retry_after is None:
        return None
    response = render(request, "certification/rate_limited.html",
                      {"minutes": max(1, round(retry_after / 60))}, status=429)
    response["Retry-After"] = str(retry_after)
    return response
