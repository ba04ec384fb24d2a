"""A station: a registered simulator machine of one organisation.

A station authenticates with a key that is shown once, when it is registered or rotated, and
stored only as a SHA-256 hash. The key is ``soe_<prefix>_<secret>``: the prefix is stored in
clear to find the row, the whole key is compared by hash in constant time. Presence (online,
last seen, software version) is kept here for the instructor's monitor and the launch of attempts; the live link
updates it, and :attr:`Station.is_online` reads it.
"""

from __future__ import annotations

import hashlib
from datetime import timedelta

from django.db import models
from django.utils import timezone

# A station not heard from for this long is offline, whatever its flag says: the flag is set by
# the live link, which cannot clear it when a station loses power or its network. Three
# heartbeats at the longest interval the server sets (30 s), so that one or two messages lost
# on a poor network do not drop a station that is still there.
PRESENCE_TIMEOUT = timedelta(seconds=90)


def station_key_hash(key: str) -> str:
    """The stored form of a station key (SHA-256 hex; keys are random, so no salt is needed)."""
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


class Station(models.Model):
    name = models.CharField(max_length=100)
    organisation = models.ForeignKey("accounts.Organisation", on_delete=models.CASCADE, related_name="stations")
    key_prefix = models.CharField(max_length=16, unique=True, editable=False)
    key_hash = models.CharField(max_length=64, editable=False)
    online = models.BooleanField(default=False)
    last_seen_at = models.DateTimeField(null=True, blank=True)
    software_version = models.CharField(max_length=40, blank=True, editable=False,
                                        help_text="The station program's version, from its last hello.")
    build = models.CharField(max_length=80, blank=True, editable=False,
                             help_text="The simulation build the station runs (a fingerprint of its code).")
    revoked_at = models.DateTimeField(null=True, blank=True, editable=False,
                                      help_text="When the station was revoked: its key is refused until it is given a new one.")
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["organisation__name", "name"]
        constraints = [
            models.UniqueConstraint(fields=["organisation", "name"], name="station_name_unique_in_organisation"),
            models.CheckConstraint(condition=models.Q(key_hash__regex=r"^[0-9a-f]{64}$"), name="station_key_hash_is_sha256"),
        ]

    def __str__(self) -> str:
        return f"{self.name} ({self.organisation})"

    @property
    def is_online(self) -> bool:
        """Marked online and seen within :data:`PRESENCE_TIMEOUT`."""
        return (self.online and self.revoked_at is None and self.last_seen_at is not None
                and timezone.now() - self.last_seen_at <= PRESENCE_TIMEOUT)
