"""Writes of Open Badges: the signing keys and their rotation, status list entries, signing.

A key's private seed is written to ``settings.BADGES_KEY_DIR/<kid>.ed25519`` (32 bytes, mode
0600, the folder 0700) in the same transaction that records its public half: when the file
cannot be written, the key is not recorded. Rotating makes a new current key and retires the
old one, which stays published so that what it signed still verifies.
"""

from __future__ import annotations

import logging
import os
import secrets
from datetime import datetime
from pathlib import Path

from django.conf import settings
from django.core.exceptions import ImproperlyConfigured, ValidationError
from django.db import IntegrityError, transaction
from django.utils import timezone
from nacl.signing import SigningKey as Ed25519Key

from lms.badges.issuer import verification_method_id
from lms.badges.models import STATUS_LIST_SIZE, BadgeStatusEntry, SigningKey
from lms.badges.multibase import ed25519_multikey
from lms.badges.proofs import proof_add
from lms.certification.models import Certificate

logger = logging.getLogger(__name__)


def _seed_path(kid: str) -> Path:
    return Path(settings.BADGES_KEY_DIR) / f"{kid}.ed25519"


def _seed_write(kid: str, seed: bytes) -> None:
    folder = Path(settings.BADGES_KEY_DIR)
    folder.mkdir(parents=True, exist_ok=True, mode=0o700)
    temporary = folder / f".{kid}.{secrets.token_hex(4)}.tmp"
    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "wb") as file:
        file.write(seed)
        file.flush()
        os.fsync(file.fileno())
    os.replace(temporary, _seed_path(kid))


def signing_key_private(key: SigningKey) -> Ed25519Key:
    """The private half of ``key``, read from its file; ImproperlyConfigured when the file is
    missing or does not match the published public key (a restore without the key folder)."""
    path = _seed_path(key.kid)
    try:
        seed = path.read_bytes()
    except FileNotFoundError as error:
        raise ImproperlyConfigured(
            f"The badge signing key {key.kid} has no private key file at {path}; restore the key "
            "folder (SOE_BADGES_KEY_DIR) from its backup, or rotate to a new key.") from error
    private = Ed25519Key(seed)
    if ed25519_multikey(bytes(private.verify_key)) != key.public_key_multibase:
        raise ImproperlyConfigured(f"The file {path} does not hold the private half of {key.kid}.")
    return private


def _key_create(*, now: datetime) -> SigningKey:
    number = SigningKey.objects.count() + 1
    private = Ed25519Key.generate()
    key = SigningKey.objects.create(kid=f"key-{number}", created_at=now,
                                    public_key_multibase=ed25519_multikey(bytes(private.verify_key)))
    _seed_write(key.kid, bytes(private))
    return key


def badges_key_current(*, now: datetime | None = None) -> SigningKey:
    """The key that signs new credentials; the first one is made on first use."""
    key = SigningKey.objects.filter(current=True).first()
    if key is not None:
        return key
    try:
        with transaction.atomic():
            key = _key_create(now=now or timezone.now())
    except IntegrityError:  # another process made the first key at the same moment: use it
        key = SigningKey.objects.get(current=True)
    else:
        logger.info("badge signing key %s created", key.kid)
    return key


@transaction.atomic
def badges_key_rotate(*, now: datetime | None = None) -> SigningKey:
    """Retire the current key (it stays published) and make a new current one; returns the new."""
    now = now or timezone.now()
    old = SigningKey.objects.select_for_update().filter(current=True).first()
    if old is not None:
        old.current = False
        old.retired_at = now
        old.save(update_fields=["current", "retired_at"])
    key = _key_create(now=now)
    logger.info("badge signing key %s replaces %s", key.kid, old.kid if old else "none")
    return key


def badge_status_entry_for(*, certificate: Certificate) -> BadgeStatusEntry:
    """The certificate's entry in the status list, allocated on first use at a random free
    index (so that an index tells nothing of when or in what order certificates were issued)."""
    entry = BadgeStatusEntry.objects.filter(certificate=certificate).first()
    if entry is not None:
        return entry
    taken = BadgeStatusEntry.objects.count()
    if taken >= STATUS_LIST_SIZE:
        raise ValidationError("The badge status list is full; no more credentials can be issued.")
    for _ in range(64):
        try:
            with transaction.atomic():
                return BadgeStatusEntry.objects.create(certificate=certificate,
                                                       index=secrets.randbelow(STATUS_LIST_SIZE))
        except IntegrityError:
            existing = BadgeStatusEntry.objects.filter(certificate=certificate).first()
            if existing is not None:  # made for the same certificate at the same moment
                return existing
    raise ValidationError("No free place in the badge status list was found; try again.")


def document_sign(*, document: dict, now: datetime | None = None) -> dict:
    """A copy of ``document`` with a Data Integrity proof (eddsa-rdfc-2022) by the current key."""
    now = now or timezone.now()
    key = badges_key_current(now=now)
    return proof_add(document, private_key=signing_key_private(key),
                     verification_method=verification_method_id(key), created=now)
