"""Reads of stations: key authentication and the stations a user may see."""

from __future__ import annotations

import hmac

from django.db.models import QuerySet

from lms.accounts.models import Role
from lms.accounts.selectors import AnyUser, organisations_with_role
from lms.stations.models import Station, station_key_hash


def station_authenticate(key: str) -> Station | None:
    """The station whose key is ``key``, or None (wrong, malformed or rotated key, or a revoked
    station)."""
    parts = key.split("_") if isinstance(key, str) else []
    if len(parts) < 3 or parts[0] != "soe":
        return None
    station = Station.objects.filter(key_prefix=parts[1]).select_related("organisation").first()
    if station is None or not hmac.compare_digest(station.key_hash, station_key_hash(key)):
        return None
    if station.revoked_at is not None:
        return None
    return station


def stations_visible_to(user: AnyUser) -> QuerySet[Station]:
    """Stations of the organisations ``user`` belongs to in any role (all for a superuser)."""
    organisations = organisations_with_role(user, *Role)
    return Station.objects.filter(organisation__in=organisations).select_related("organisation")


def stations_managed_by(user: AnyUser) -> QuerySet[Station]:
    """Stations ``user`` may register, rename and re-key: those of the organisations they teach."""
    organisations = organisations_with_role(user, Role.INSTRUCTOR)
    return Station.objects.filter(organisation__in=organisations).select_related("organisation")
