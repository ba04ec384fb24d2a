"""Certificate codes: 100 random bits, written as five groups of four base32 letters and digits.

``K7QF-3MZP-W2AD-T6XB-QH4R``: RFC 4648's base32 alphabet (A–Z and 2–7, so no 0/O or 1/I to
confuse), grouped so that it can be read aloud and typed from paper. The bits come from
:mod:`secrets`, never from a counter or the clock: knowing one code says nothing about
another, and 2¹⁰⁰ codes are far too many to try at the verification page's rate limit.
"""

from __future__ import annotations

import base64
import re
import secrets

CODE_BITS = 100
GROUP = 4
GROUPS = CODE_BITS // 5 // GROUP  # a base32 character carries 5 bits
ALPHABET = "ABCDEFGHIJKLMNOPQRSTUVWXYZ234567"
_CODE_CHARACTERS = re.compile(f"[{ALPHABET}]{{{GROUP * GROUPS}}}")
_SEPARATORS = re.compile(r"[\s\-‐‑‒–—]+")


def code_new() -> str:
    """A fresh random code, grouped (``XXXX-XXXX-XXXX-XXXX-XXXX``)."""
    characters = base64.b32encode(secrets.token_bytes(13)).decode("ascii")[:GROUP * GROUPS]
    return _grouped(characters)


def code_normalise(text: str) -> str | None:
    """``text`` as a stored code: case, spaces and dashes do not matter; None when it cannot be
    one (wrong length, a character outside the alphabet)."""
    if not isinstance(text, str) or len(text) > 64:
        return None
    characters = _SEPARATORS.sub("", text).upper()
    if not _CODE_CHARACTERS.fullmatch(characters):
        return None
    return _grouped(characters)


def _grouped(characters: str) -> str:
    return "-".join(characters[i:i + GROUP] for i in range(0, len(characters), GROUP))
