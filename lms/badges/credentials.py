"""Each certificate as an Open Badges 3.0 ``OpenBadgeCredential``, and the check of one.

:func:`certificate_credential` makes the credential of a certificate (W3C Verifiable
Credentials 2.0 with the Open Badges 3.0.3 context): the issuer's profile, the holder as the
achievement subject (named by an ``IdentityObject`` of type ``name``), the course as the
achievement with its criteria, the validity dates, the certificate's entry in the revocation
status list, and a Data Integrity proof (``eddsa-rdfc-2022``) by the issuer's current key.
What it states is what the certificate keeps from its issue (title, version, passed
assignments), so two downloads say the same things; only the proof's time differs.

:func:`credential_verify` checks a credential as a verifier would, without the network: the
contexts are the shipped ones, every property is defined by them, the proof verifies with a key
the issuer publishes (current or retired), the dates hold, and the status list bit is clear.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime, time
from typing import Any

from django.urls import reverse
from django.utils import timezone
from django.utils.dateparse import parse_datetime

from lms.badges.issuer import issuer_did, issuer_profile, public_url, published_key
from lms.badges.loader import CREDENTIALS_V2, OPEN_BADGES_V3, SHIPPED
from lms.badges.models import STATUS_LIST_SIZE
from lms.badges.multibase import ed25519_multikey_decode
from lms.badges.proofs import proof_of, proof_problems, xsd_datetime
from lms.badges.services import badge_status_entry_for, document_sign
from lms.badges.status import status_entry, status_list_url, status_revoked
from lms.certification.models import Certificate

CONTEXTS = [CREDENTIALS_V2, OPEN_BADGES_V3]
CREDENTIAL_TYPES = ["VerifiableCredential", "OpenBadgeCredential"]


def credential_id(certificate: Certificate) -> str:
    """``urn:uuid:…``, the same for every download of the certificate's credential."""
    return f"urn:uuid:{uuid.uuid5(uuid.NAMESPACE_URL, public_url(f'/certificates/{certificate.code}/'))}"


def _end_of_day(day) -> datetime:
    """The last second of ``day`` in the server's time zone, the day a certificate is last valid."""
    return timezone.make_aware(datetime.combine(day, time(23, 59, 59)))


def _criteria(certificate: Certificate) -> str:
    assignments = [entry["assignment"] for entry in certificate.passed]
    parts = []
    if assignments:
        parts.append("Pass each of these assignments on an SOE shotcrete station, with the attempt "
                     "verified: " + "; ".join(assignments) + ".")
    needed = certificate.course.quiz_score_needed
    if needed is not None:
        parts.append(f"Pass the course's final theory test with at least {needed} %.")
    return " ".join(parts) or "Complete the course."


def certificate_credential(certificate: Certificate) -> dict[str, Any]:
    """The signed OpenBadgeCredential of ``certificate`` (a JSON object)."""
    entry = badge_status_entry_for(certificate=certificate)
    title = certificate.course_title
    document = {
        "@context": CONTEXTS,
        "id": credential_id(certificate),
        "type": CREDENTIAL_TYPES,
        "issuer": issuer_profile(),
        "validFrom": xsd_datetime(certificate.issued_at),
        "validUntil": xsd_datetime(_end_of_day(certificate.valid_until)),
        "name": title,
        "description": f"Certificate {certificate.code}: {certificate.holder_name} completed the course "
                       f"{title} ({certificate.course_version}).",
        "credentialSubject": {
            "type": ["AchievementSubject"],
            "identifier": [{"type": "IdentityObject", "identityType": "name", "hashed": False,
                            "identityHash": certificate.holder_name}],
            "achievement": {
                "id": public_url(reverse("courses:detail", args=[certificate.course_id])),
                "type": ["Achievement"],
                "achievementType": "Certificate",
                "name": title,
                "description": f"Completion of the SOE course {title}, version {certificate.course_version}.",
                "criteria": {"narrative": _criteria(certificate)},
                "version": certificate.course_version,
            },
        },
        "credentialStatus": status_entry(entry.index),
    }
    return document_sign(document=document)


@dataclass
class CredentialCheck:
    """What checking a credential found.

    status   : "valid", "revoked", "expired", "not yet valid" or "invalid"
    problems : why it is not valid, in plain words (empty when valid)
    issuer, holder, course : as the credential states them ("" when it does not)
    """

    status: str
    problems: list[str] = field(default_factory=list)
    issuer: str = ""
    holder: str = ""
    course: str = ""

    @property
    def valid(self) -> bool:
        return self.status == "valid"


def _text(value: Any) -> str:
    return value if isinstance(value, str) else ""


def _facts(document: dict[str, Any]) -> dict[str, str]:
    issuer = document.get("issuer")
    subject = document.get("credentialSubject")
    subject = subject if isinstance(subject, dict) else {}
    names = [item.get("identityHash") for item in subject.get("identifier") or []
             if isinstance(item, dict) and item.get("identityType") == "name" and item.get("hashed") is False]
    achievement = subject.get("achievement") if isinstance(subject.get("achievement"), dict) else {}
    return {"issuer": _text(issuer.get("name") or issuer.get("id")) if isinstance(issuer, dict) else _text(issuer),
            "holder": _text(names[0]) if names else "", "course": _text(achievement.get("name"))}


def _issuer_id(document: dict[str, Any]) -> str:
    issuer = document.get("issuer")
    return _text(issuer.get("id")) if isinstance(issuer, dict) else _text(issuer)


def _moment(value: Any) -> datetime | None:
    moment = parse_datetime(value) if isinstance(value, str) else None
    return moment if moment is not None and moment.tzinfo is not None else None


def _status_index(document: dict[str, Any]) -> tuple[int | None, list[str]]:
    status = document.get("credentialStatus")
    if status is None:
        return None, []
    if not (isinstance(status, dict) and status.get("type") == "BitstringStatusListEntry"
            and status.get("statusPurpose") == "revocation"
            and status.get("statusListCredential") == status_list_url()):
        return None, ["Its status entry is not one of this issuer's revocation list."]
    try:
        index = int(status.get("statusListIndex"))
    except (TypeError, ValueError):
        index = -1
    if not 0 <= index < STATUS_LIST_SIZE:
        return None, ["Its status entry names no place in the revocation list."]
    return index, []


def credential_verify(document: Any, *, now: datetime | None = None) -> CredentialCheck:
    """Check ``document`` (a parsed credential) as a verifier would; never raises for bad input."""
    if not isinstance(document, dict):
        return CredentialCheck("invalid", ["It is not a credential: a credential is a JSON object."])
    facts = _facts(document)
    contexts = document.get("@context")
    if not (isinstance(contexts, list) and contexts and contexts[0] == CREDENTIALS_V2
            and all(isinstance(url, str) and url in SHIPPED for url in contexts)
            and len(set(contexts)) == len(contexts)):
        return CredentialCheck("invalid", ["Its @context is not the W3C credentials v2 context followed by the "
                                           "Open Badges 3.0.3 context, so its terms cannot be read."], **facts)
    problems = []
    types = document.get("type") if isinstance(document.get("type"), list) else [document.get("type")]
    if "VerifiableCredential" not in types:
        problems.append("It is not a verifiable credential (its type lacks VerifiableCredential).")
    if "OpenBadgeCredential" in types and OPEN_BADGES_V3 not in contexts:
        problems.append("It is an Open Badge without the Open Badges context.")
    if _issuer_id(document) != issuer_did():
        problems.append(f"It was issued by {_issuer_id(document) or 'no one it names'}, not by this SOE "
                        f"({issuer_did()}).")
    proof = proof_of(document) or {}
    key = published_key(proof.get("verificationMethod", "")) if proof else None
    if proof and key is None:
        problems.append("It was signed by a key this issuer does not publish.")
    problems += proof_problems(document, public_key=ed25519_multikey_decode(key.public_key_multibase)
                               if key else None)
    index, status_problems = _status_index(document)
    problems += status_problems
    now = now or timezone.now()
    valid_from, valid_until = _moment(document.get("validFrom")), _moment(document.get("validUntil"))
    if valid_from is None:
        problems.append("Its validFrom is not a date and time with a time zone.")
    if "validUntil" in document and valid_until is None:
        problems.append("Its validUntil is not a date and time with a time zone.")
    if problems:
        return CredentialCheck("invalid", problems, **facts)
    if index is not None and status_revoked(index):
        return CredentialCheck("revoked", ["Its issuer has revoked it."], **facts)
    if valid_until is not None and now > valid_until:
        return CredentialCheck("expired", [f"It was valid until {valid_until.astimezone(UTC):%d %B %Y}."], **facts)
    if now < valid_from:
        return CredentialCheck("not yet valid", [f"It is valid from {valid_from.astimezone(UTC):%d %B %Y}."],
                               **facts)
    return CredentialCheck("valid", [], **facts)
