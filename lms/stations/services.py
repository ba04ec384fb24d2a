"""Writes of stations: registration with a fresh key, key rotation, revocation, presence."""

from __future__ import annotations

import secrets

from django.core.exceptions import ValidationError
from django.db import transaction
from django.utils import timezone

from lms.accounts.models import Organisation
from lms.stations.live import station_poke
from lms.stations.models import Station, station_key_hash

KEY_PREFIX_BYTES = 6    # 12 hex characters: the part stored in clear, to find the row
KEY_SECRET_BYTES = 32   # 256 bits of secret


def _new_key() -> tuple[str, str]:
    prefix = secrets.token_hex(KEY_PREFIX_BYTES)
    return prefix, f"soe_{prefix}_{secrets.token_urlsafe(KEY_SECRET_BYTES)}"


@transaction.atomic
def station_register(*, name: str, organisation: Organisation) -> tuple[Station, str]:
    """Register a station; returns it and its key, which is never shown again."""
    prefix, key = _new_key()
    station = Station(name=name.strip(), organisation=organisation, key_prefix=prefix,
                      key_hash=station_key_hash(key))
    if not station.name:
        raise ValidationError({"name": "A station needs a name."})
    station.full_clean()
    station.save()
    return station, key


@transaction.atomic
def station_key_rotate(*, station: Station) -> str:
    """Give ``station`` a new key (the old one stops working at once, on an open socket too)
    and lift a revocation; returns the new key."""
    prefix, key = _new_key()
    station.key_prefix = prefix
    station.key_hash = station_key_hash(key)
    station.online = False
    station.revoked_at = None
    station.save(update_fields=["key_prefix", "key_hash", "online", "revoked_at"])
    station_poke(station.pk, reason="key rotated")
    return key


@transaction.atomic
def station_revoke(*, station: Station) -> Station:
    """Revoke ``station``: its key is refused from now on, its open socket is closed; a new key
    (:func:`station_key_rotate`) brings it back."""
    if station.revoked_at is None:
        station.revoked_at = timezone.now()
    station.online = False
    station.save(update_fields=["revoked_at", "online"])
    station_poke(station.pk, reason="revoked")
    return station


@transaction.atomic
def station_presence_set(*, station: Station, online: bool, software_version: str | None = None,
                         build: str | None = None) -> Station:
    """Mark ``station`` online or offline, and seen now; a hello also records the software it
    runs (``software_version``, ``build``)."""
    station.online = online
    station.last_seen_at = timezone.now()
    fields = ["online", "last_seen_at"]
    if software_version is not None:
        station.software_version = software_version[:40]
        fields.append("software_version")
    if build is not None:
        station.build = build[:80]
        fields.append("build")
    station.save(update_fields=fields)
    return station


def station_seen(*, station: Station) -> None:
    """``station`` was heard from outside its socket (an upload): seen now, its flag unchanged."""
    station.last_seen_at = timezone.now()
    Station.objects.filter(pk=station.pk).update(last_seen_at=station.last_seen_at)
