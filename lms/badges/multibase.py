"""Multibase and multikey encodings used by credentials: base58btc (``z…``), base64url (``u…``).

``proofValue`` and ``publicKeyMultibase`` are base58btc with the ``z`` prefix; a Bitstring
Status List's ``encodedList`` is base64url without padding with the ``u`` prefix. An Ed25519
public key as a Multikey is the multicodec prefix ``0xed 0x01`` and the 32 key bytes, in
base58btc: ``z6Mk…``. Sources: the W3C Controlled Identifiers 1.0 (Multibase, Multikey) and
the multicodec table.
"""

from __future__ import annotations

import base64

BASE58_ALPHABET = "123456789ABCDEFGHJKLMNPQRSTUVWXYZabcdefghijkmnopqrstuvwxyz"
_BASE58_INDEX = {char: index for index, char in enumerate(BASE58_ALPHABET)}
ED25519_PUBLIC_PREFIX = b"\xed\x01"


def base58btc_encode(data: bytes) -> str:
    """``data`` in base58 (Bitcoin alphabet), each leading zero byte as a ``1``; no prefix."""
    number = int.from_bytes(data, "big")
    digits = []
    while number:
        number, remainder = divmod(number, 58)
        digits.append(BASE58_ALPHABET[remainder])
    zeros = len(data) - len(data.lstrip(b"\0"))
    return "1" * zeros + "".join(reversed(digits))


def base58btc_decode(text: str) -> bytes:
    """The bytes of base58 ``text`` (no prefix); ValueError for a character outside the alphabet."""
    number = 0
    for char in text:
        if char not in _BASE58_INDEX:
            raise ValueError(f"{char!r} is not a base58 character")
        number = number * 58 + _BASE58_INDEX[char]
    zeros = len(text) - len(text.lstrip("1"))
    body = number.to_bytes((number.bit_length() + 7) // 8, "big") if number else b""
    return b"\0" * zeros + body


def multibase_base58btc(data: bytes) -> str:
    return "z" + base58btc_encode(data)


def multibase_base58btc_decode(text: str) -> bytes:
    """ValueError unless ``text`` is ``z`` and base58."""
    if not isinstance(text, str) or not text.startswith("z"):
        raise ValueError("not a base58btc multibase value (it must start with z)")
    return base58btc_decode(text[1:])


def multibase_base64url(data: bytes) -> str:
    return "u" + base64.urlsafe_b64encode(data).rstrip(b"=").decode("ascii")


def multibase_base64url_decode(text: str) -> bytes:
    """ValueError unless ``text`` is ``u`` and base64url."""
    if not isinstance(text, str) or not text.startswith("u"):
        raise ValueError("not a base64url multibase value (it must start with u)")
    body = text[1:]
    try:
        return base64.urlsafe_b64decode(body + "=" * (-len(body) % 4))
    except (ValueError, TypeError) as error:
        raise ValueError("not base64url") from error


def ed25519_multikey(public_key: bytes) -> str:
    """The 32-byte Ed25519 public key as a Multikey ``publicKeyMultibase`` (``z6Mk…``)."""
    if len(public_key) != 32:
        raise ValueError("an Ed25519 public key has 32 bytes")
    return multibase_base58btc(ED25519_PUBLIC_PREFIX + public_key)


def ed25519_multikey_decode(multikey: str) -> bytes:
    """The 32 key bytes of an Ed25519 Multikey; ValueError for anything else."""
    data = multibase_base58btc_decode(multikey)
    if not data.startswith(ED25519_PUBLIC_PREFIX) or len(data) != 34:
        raise ValueError("not an Ed25519 Multikey")
    return data[2:]
