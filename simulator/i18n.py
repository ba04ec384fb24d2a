"""The simulator's languages: the station's HUD, results screen and messages, and the words of
the metric registry, in English (the source) or Swedish.

The catalogue is GNU gettext's, as the LMS's is: ``simulator/locale/<lang>/LC_MESSAGES/soe.po``
holds the translations, ``soe.mo`` its compiled form (both kept in the repository;
``scripts/catalogues.sh`` extracts, merges and compiles them). Strings are marked where they are
written: ``gettext("…")`` (alias ``_``) translates at once in the active language, :func:`N_`
only marks a string that is translated later (the metric descriptions, translated where they are
shown). The active language is the process's: the station chooses it once from ``--language`` or
the environment (``SOE_LANGUAGE``, then ``LANGUAGE``/``LC_ALL``/``LC_MESSAGES``/``LANG``); the LMS
asks :func:`translation` for the language of each request instead.
"""

from __future__ import annotations

import gettext as _gettext
import os
from functools import cache
from pathlib import Path

DOMAIN = "soe"
LOCALE_DIR = Path(__file__).resolve().parent / "locale"
SOURCE_LANGUAGE = "en"
LANGUAGES: tuple[str, ...] = ("en", "sv")

_active = SOURCE_LANGUAGE


def N_(message: str) -> str:
    """Mark ``message`` for the catalogue without translating it (translated where shown)."""
    return message


def normalise(language: str | None) -> str:
    """The supported language of a code such as ``sv_SE.UTF-8`` or ``sv-se``; unknown or blank
    codes give the source language, English."""
    code = (language or "").strip().split(".")[0].split("@")[0].replace("_", "-").lower()
    base = code.split("-")[0]
    return base if base in LANGUAGES else SOURCE_LANGUAGE


def language_from_environment(environ: dict[str, str] | None = None) -> str:
    """The language the environment asks for: ``SOE_LANGUAGE``, then the gettext variables."""
    environ = os.environ if environ is None else environ
    for name in ("SOE_LANGUAGE", "LANGUAGE", "LC_ALL", "LC_MESSAGES", "LANG"):
        value = environ.get(name, "")
        if value:
            # LANGUAGE may list several, "sv:en"
            return normalise(value.split(":")[0])
    return SOURCE_LANGUAGE


@cache
def translation(language: str) -> _gettext.NullTranslations:
    """The catalogue of ``language`` (English, or a missing catalogue: the strings as written)."""
    language = normalise(language)
    if language == SOURCE_LANGUAGE:
        return _gettext.NullTranslations()
    return _gettext.translation(DOMAIN, localedir=LOCALE_DIR, languages=[language], fallback=True)


def activate(language: str | None) -> str:
    """Make ``language`` the process's language; returns the supported code chosen."""
    global _active
    _active = normalise(language)
    return _active


def active() -> str:
    """The process's language code."""
    return _active


def gettext(message: str) -> str:
    """``message`` in the active language."""
    return translation(_active).gettext(message)


def ngettext(singular: str, plural: str, n: int) -> str:
    """The singular or plural of a message for ``n``, in the active language."""
    return translation(_active).ngettext(singular, plural, n)


_ = gettext
