"""The issuer's signing keys, and each certificate's place in the revocation status list.

A :class:`SigningKey` is one Ed25519 key pair of the issuer. Its public half is here, as a
Multikey (``z6Mk…``), and is published in the issuer's DID document for as long as SOE runs:
keys are retired, never deleted, so that a credential signed with an old key still verifies.
Its private half (the 32-byte seed) is a file in ``settings.BADGES_KEY_DIR`` readable by the
server's user alone, never in the database, so that a database dump or backup does not carry
what signs credentials. One key at a time is *current* (not retired): the database's partial
unique constraint ``badges_one_current_key`` keeps it so.

A :class:`BadgeStatusEntry` gives a certificate its index in the Bitstring Status List
(``lms.badges.status``): allocated when its first credential is made, then never changed, so
that every copy of its credential points at the same bit.
"""

from __future__ import annotations

from django.db import models
from django.db.models import Q
from django.utils import timezone

# One status list of 131,072 entries: 16 KiB, the minimum size the W3C Bitstring Status List
# recommends so that one entry hides among many (herd privacy).
STATUS_LIST_SIZE = 131_072


class SigningKey(models.Model):
    """kid                   : ``key-1``, ``key-2``, … (the fragment of its verification method id)
    public_key_multibase  : the Ed25519 public key as a Multikey, ``z6Mk…``
    retired_at            : when a newer key replaced it; it still verifies what it signed"""

    kid = models.CharField(max_length=20, unique=True)
    public_key_multibase = models.CharField(max_length=60, unique=True)
    created_at = models.DateTimeField(default=timezone.now)
    retired_at = models.DateTimeField(null=True, blank=True)
    # Kept beside retired_at because a unique constraint on a NULL column does not make it one.
    current = models.BooleanField(default=True, editable=False)

    class Meta:
        ordering = ["created_at", "pk"]
        constraints = [
            models.UniqueConstraint(fields=["current"], condition=Q(current=True), name="badges_one_current_key"),
            models.CheckConstraint(condition=Q(current=True, retired_at__isnull=True)
                                   | Q(current=False, retired_at__isnull=False),
                                   name="badges_current_until_retired"),
        ]

    def __str__(self) -> str:
        return self.kid if self.retired_at is None else f"{self.kid} (retired)"


class BadgeStatusEntry(models.Model):
    """index : the certificate's bit in status list 1, 0 ≤ index < STATUS_LIST_SIZE"""

    certificate = models.OneToOneField("certification.Certificate", on_delete=models.PROTECT,
                                       related_name="badge_status")
    index = models.PositiveIntegerField(unique=True)

    class Meta:
        constraints = [
            models.CheckConstraint(condition=Q(index__lt=STATUS_LIST_SIZE), name="badges_status_index_in_list"),
        ]

    def __str__(self) -> str:
        return f"{self.certificate_id} → {self.index}"
