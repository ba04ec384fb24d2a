"""Who issues SOE's credentials: the issuer's did:web identifier, profile and DID document.

The issuer is ``did:web:<host>`` for the host of ``settings.SOE_PUBLIC_URL`` (a port's colon is
written ``%3A``, as did:web requires: ``did:web:127.0.0.1%3A8000``). A wallet or verifier
resolves it by reading ``https://<host>/.well-known/did.json``, which lists every signing key
SOE ever had, current and retired, as a ``Multikey`` verification method ``<did>#key-N`` that
may make assertions (sign credentials). did:web resolves over HTTPS only, so a deployment that
others verify against is served over HTTPS at the root of its host.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import quote, urlsplit

from django.conf import settings

from lms.badges.models import SigningKey

DID_CONTEXTS = ["https://www.w3.org/ns/did/v1", "https://w3id.org/security/multikey/v1"]


def public_url(path: str = "") -> str:
    """The absolute address of ``path`` (``/badges/status/1``) on SOE's public site."""
    return f"{settings.SOE_PUBLIC_URL.rstrip('/')}{path}"


def issuer_did() -> str:
    """``did:web:<host>``, with a port's colon as ``%3A``."""
    netloc = urlsplit(public_url()).netloc
    return "did:web:" + quote(netloc, safe="")


def verification_method_id(key: SigningKey) -> str:
    return f"{issuer_did()}#{key.kid}"


def issuer_profile() -> dict[str, Any]:
    """The issuer as an Open Badges ``Profile``: its DID, its name, its web address."""
    return {"id": issuer_did(), "type": ["Profile"], "name": settings.BADGES_ISSUER_NAME, "url": public_url("/")}


def did_document() -> dict[str, Any]:
    """The issuer's DID document: every key ever used, oldest first."""
    did = issuer_did()
    methods = [{"id": verification_method_id(key), "type": "Multikey", "controller": did,
                "publicKeyMultibase": key.public_key_multibase}
               for key in SigningKey.objects.order_by("created_at", "pk")]
    return {"@context": DID_CONTEXTS, "id": did, "verificationMethod": methods,
            "assertionMethod": [method["id"] for method in methods]}


def published_key(verification_method: str) -> SigningKey | None:
    """Our key named by ``verification_method`` (``<our did>#key-N``), current or retired; None
    when it names another issuer's key or one we never had."""
    did, _, kid = str(verification_method).partition("#")
    if did != issuer_did() or not kid:
        return None
    return SigningKey.objects.filter(kid=kid).first()
