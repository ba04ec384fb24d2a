"""The revocation status list: a Bitstring Status List credential (W3C Bitstring Status List 1.0).

Every credential names its certificate's bit in list 1 (``credentialStatus``, a
``BitstringStatusListEntry`` with ``statusPurpose`` ``revocation``). The list is published at
``/badges/status/1`` as a ``BitstringStatusListCredential`` signed like the credentials: its
``encodedList`` is the GZIP-compressed bitstring of :data:`STATUS_LIST_SIZE` bits in multibase
base64url, bit 0 the most significant bit of the first byte. A bit is set when its
certificate is revoked, so a verifier that reads the list learns of a revocation without
asking about any one certificate. Only revocation sets a bit: a certificate superseded by a
renewal was not withdrawn, and its credential ends at its own ``validUntil``. The list is made
afresh on each request, from the database, so it is never out of date.
"""

from __future__ import annotations

import gzip
from datetime import datetime
from typing import Any

from django.urls import reverse
from django.utils import timezone

from lms.badges.issuer import issuer_did, public_url
from lms.badges.loader import CREDENTIALS_V2
from lms.badges.models import STATUS_LIST_SIZE, BadgeStatusEntry
from lms.badges.multibase import multibase_base64url, multibase_base64url_decode
from lms.badges.proofs import xsd_datetime
from lms.badges.services import document_sign

STATUS_PURPOSE = "revocation"
LIST_NUMBER = 1


def status_list_url() -> str:
    return public_url(reverse("badges:status_list", args=[LIST_NUMBER]))


def revoked_indexes() -> list[int]:
    """The indexes of the revoked certificates that have a credential, ascending."""
    return sorted(BadgeStatusEntry.objects.filter(certificate__revoked_at__isnull=False)
                  .values_list("index", flat=True))


def status_bitstring(indexes: list[int]) -> bytes:
    """:data:`STATUS_LIST_SIZE` bits, those of ``indexes`` set; bit 0 leftmost in byte 0."""
    bits = bytearray(STATUS_LIST_SIZE // 8)
    for index in indexes:
        bits[index // 8] |= 0x80 >> (index % 8)
    return bytes(bits)


def encoded_list(bitstring: bytes) -> str:
    # mtime=0: the same bits always encode the same way.
    return multibase_base64url(gzip.compress(bitstring, mtime=0))


def encoded_list_bit(encoded: str, index: int) -> bool:
    """Whether bit ``index`` of an ``encodedList`` is set; ValueError for a list that is not one."""
    try:
        bitstring = gzip.decompress(multibase_base64url_decode(encoded))
    except (OSError, EOFError) as error:
        raise ValueError("the status list is not GZIP-compressed") from error
    if not 0 <= index < len(bitstring) * 8:
        raise ValueError("the index is outside the status list")
    return bool(bitstring[index // 8] & (0x80 >> (index % 8)))


def status_list_credential(*, now: datetime | None = None) -> dict[str, Any]:
    """The signed BitstringStatusListCredential of list 1, as it stands now."""
    now = now or timezone.now()
    url = status_list_url()
    document = {
        "@context": [CREDENTIALS_V2],
        "id": url,
        "type": ["VerifiableCredential", "BitstringStatusListCredential"],
        "issuer": issuer_did(),
        "validFrom": xsd_datetime(now),
        "credentialSubject": {"id": f"{url}#list", "type": "BitstringStatusList",
                              "statusPurpose": STATUS_PURPOSE,
                              "encodedList": encoded_list(status_bitstring(revoked_indexes()))},
    }
    return document_sign(document=document, now=now)


def status_entry(index: int) -> dict[str, Any]:
    """The ``credentialStatus`` of the certificate at ``index``."""
    url = status_list_url()
    return {"id": f"{url}#{index}", "type": "BitstringStatusListEntry", "statusPurpose": STATUS_PURPOSE,
            "statusListIndex": str(index), "statusListCredential": url}


def status_revoked(index: int) -> bool:
    """Whether the list says the certificate at ``index`` is revoked."""
    return BadgeStatusEntry.objects.filter(index=index, certificate__revoked_at__isnull=False).exists()
