"""The JSON-LD document loader of credentials: the shipped contexts, and nothing from the network.

Expanding or canonicalising a credential needs the documents its ``@context`` names. SOE ships
them (``lms/badges/contexts/``, provenance in ``PROVENANCE.md``) and serves them here for their
published URLs; any other URL is refused with :class:`ContextRefused`, so that processing a
credential never reaches the network and a credential naming some other context cannot be
verified by us (its terms could mean anything). :func:`terms_dropped` lists the properties a
document uses that no shipped context defines: JSON-LD silently drops those, so they would be
neither signed nor checked.
"""

from __future__ import annotations

import copy
import json
from functools import cache
from pathlib import Path
from typing import Any

from pyld import jsonld

CONTEXTS_DIR = Path(__file__).resolve().parent / "contexts"
CREDENTIALS_V2 = "https://www.w3.org/ns/credentials/v2"
OPEN_BADGES_V3 = "https://purl.imsglobal.org/spec/ob/v3p0/context-3.0.3.json"
SHIPPED = {
    CREDENTIALS_V2: "credentials-v2.jsonld",
    OPEN_BADGES_V3: "ob-v3p0-context-3.0.3.jsonld",
}


class ContextRefused(jsonld.JsonLdError):
    """A document asked for a context SOE does not ship."""

    def __init__(self, url: str):
        super().__init__(f"The context {url} is not one SOE ships; it is never fetched from the network.",
                         "jsonld.LoadDocumentError", {"url": url}, code="loading document failed")
        self.url = url


@cache
def _shipped(url: str) -> dict[str, Any]:
    return json.loads((CONTEXTS_DIR / SHIPPED[url]).read_text(encoding="utf-8"))


def offline_loader(url: str, options: dict | None = None) -> dict[str, Any]:
    """A pyld document loader serving the shipped contexts by URL; ContextRefused for any other."""
    if url not in SHIPPED:
        raise ContextRefused(url)
    # pyld may keep what it is given: each caller gets a copy of the parsed file.
    return {"contentType": "application/ld+json", "contextUrl": None, "documentUrl": url,
            "document": copy.deepcopy(_shipped(url))}


def jsonld_options(**extra: Any) -> dict[str, Any]:
    # No base IRI: pyld's default (http://example.org/base/) would make a relative id or type
    # look absolute; without one, terms_dropped finds them.
    return {"documentLoader": offline_loader, "base": None, **extra}


def expand(document: dict[str, Any]) -> list:
    """The JSON-LD expansion of ``document`` with the shipped contexts."""
    return jsonld.expand(document, jsonld_options())


def _relative_iris(node: Any, found: set[str]) -> None:
    if isinstance(node, list):
        for item in node:
            _relative_iris(item, found)
    elif isinstance(node, dict) and "@value" not in node:
        for key, value in node.items():
            if key == "@type":
                found.update(f"type {name}" for name in value if ":" not in str(name))
            elif key == "@id":
                if ":" not in str(value):
                    found.add(f"id {value}")
            else:
                _relative_iris(value, found)


def terms_dropped(document: dict[str, Any]) -> list[str]:
    """The properties of ``document`` that expansion drops because no context defines them, its
    types no context defines (``type Foo``) and its relative ids (``id foo``): RDF leaves those
    out too, a relative id with everything said about it. Sorted, each once; empty when every
    property, type and id means something."""
    dropped: set[str] = set()
    expanded = jsonld.expand(document, jsonld_options(),
                             on_property_dropped=lambda term: dropped.add(str(term)))
    _relative_iris(expanded, dropped)
    return sorted(dropped)


def canonical_nquads(document: dict[str, Any]) -> str:
    """``document`` canonicalised with RDFC-1.0 (pyld's URDNA2015, which RDFC-1.0 standardised),
    as N-Quads."""
    return jsonld.normalize(document, jsonld_options(algorithm="URDNA2015", format="application/n-quads"))
