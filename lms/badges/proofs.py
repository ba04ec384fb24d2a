"""Data Integrity proofs with the ``eddsa-rdfc-2022`` cryptosuite (W3C vc-di-eddsa 1.0).

To sign, the document without its proof and the proof's options (the proof without
``proofValue``, under the document's ``@context``) are each canonicalised with RDFC-1.0 and
hashed with SHA-256; the Ed25519 signature of the proof options' hash followed by the
document's hash is ``proofValue``, in base58btc. Verifying repeats the hashing and checks the
signature with the public key the proof's ``verificationMethod`` names. Everything is computed
on the RDF the document means, so reordering keys or reformatting the JSON changes nothing,
while changing any value a context defines breaks the signature; a property no context defines
means nothing in RDF and would be unsigned, so :func:`proof_problems` refuses documents with one.
"""

from __future__ import annotations

import hashlib
from datetime import UTC, datetime
from typing import Any

from nacl.exceptions import CryptoError
from nacl.signing import SigningKey as Ed25519Key
from nacl.signing import VerifyKey
from pyld.jsonld import JsonLdError

from lms.badges.loader import canonical_nquads, terms_dropped
from lms.badges.multibase import multibase_base58btc, multibase_base58btc_decode

PROOF_TYPE = "DataIntegrityProof"
CRYPTOSUITE = "eddsa-rdfc-2022"
PROOF_PURPOSE = "assertionMethod"


def xsd_datetime(moment: datetime) -> str:
    """``2026-05-04T09:30:00Z``: UTC, whole seconds."""
    return moment.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _hash_data(unsecured: dict[str, Any], options: dict[str, Any]) -> bytes:
    options = {**options, "@context": unsecured["@context"]}
    return (hashlib.sha256(canonical_nquads(options).encode("utf-8")).digest()
            + hashlib.sha256(canonical_nquads(unsecured).encode("utf-8")).digest())


def proof_add(document: dict[str, Any], *, private_key: Ed25519Key, verification_method: str,
              created: datetime) -> dict[str, Any]:
    """A copy of ``document`` (which has no proof) with a Data Integrity proof by ``private_key``.

    ``proof`` is a list of the one proof: Data Integrity allows a set, and 1EdTech's Open Badges
    JSON Schema requires one."""
    unsecured = {key: value for key, value in document.items() if key != "proof"}
    options = {"type": PROOF_TYPE, "cryptosuite": CRYPTOSUITE, "created": xsd_datetime(created),
               "verificationMethod": verification_method, "proofPurpose": PROOF_PURPOSE}
    signature = private_key.sign(_hash_data(unsecured, options)).signature
    return {**unsecured, "proof": [{**options, "proofValue": multibase_base58btc(signature)}]}


def proof_of(document: dict[str, Any]) -> dict[str, Any] | None:
    """The document's one proof (an object, or a list of one), else None."""
    proof = document.get("proof")
    if isinstance(proof, list) and len(proof) == 1:
        proof = proof[0]
    return proof if isinstance(proof, dict) else None


def proof_problems(document: dict[str, Any], *, public_key: bytes | None) -> list[str]:
    """What is wrong with ``document``'s proof, in plain words; empty when it verifies with
    ``public_key`` (32 bytes; None: the key could not be found, which is reported by the caller)."""
    proof = proof_of(document)
    if proof is None:
        return ["It has no proof (signature), or more than one."]
    problems = []
    if proof.get("type") != PROOF_TYPE or proof.get("cryptosuite") != CRYPTOSUITE:
        problems.append(f"Its proof is not a {PROOF_TYPE} with the {CRYPTOSUITE} cryptosuite.")
    if proof.get("proofPurpose") != PROOF_PURPOSE:
        problems.append("Its proof is not made for assertions (proofPurpose assertionMethod).")
    try:
        dropped = terms_dropped(document)
    except JsonLdError:
        return [*problems, "It cannot be read as JSON-LD with the contexts it names."]
    if dropped:
        problems.append("It has properties no context defines, which a signature would not cover: "
                        + ", ".join(dropped) + ".")
    if problems or public_key is None:
        return problems
    try:
        signature = multibase_base58btc_decode(proof.get("proofValue", ""))
        unsecured = {key: value for key, value in document.items() if key != "proof"}
        options = {key: value for key, value in proof.items() if key != "proofValue"}
        VerifyKey(public_key).verify(_hash_data(unsecured, options), signature)
    except (ValueError, CryptoError, JsonLdError, TypeError):
        return ["Its signature does not match its content: it was changed after it was signed, "
                "or it was not signed by this key."]
    return []
