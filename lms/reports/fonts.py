"""The fonts of SOE's PDFs: one TrueType family, embedded in every document.

DejaVu Sans is used where the system has it (Latin Extended, Greek, Cyrillic, the maths signs);
otherwise Bitstream Vera, which reportlab ships in its package and from which DejaVu derives, so
a machine with nothing but what pip installs still prints å ä ö é ü. Never the base-14
Helvetica: a PDF reader substitutes its own font for it and may not draw Swedish letters.

A character the chosen font has no glyph for would print as an empty box; ``drawable`` writes a
close substitute instead (``ő`` as ``o``, ``≥`` as ``>=``) or ``?``, so no text is lost silently
and none stops a build.
"""

from __future__ import annotations

import functools
import unicodedata
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import reportlab
from reportlab.lib.fonts import addMapping
from reportlab.pdfbase import pdfmetrics
from reportlab.pdfbase.ttfonts import TTFont

# Where Linux distributions install DejaVu (Debian/Ubuntu, Fedora, Arch).
SYSTEM_FONT_DIRS: tuple[Path, ...] = (
    Path("/usr/share/fonts/truetype/dejavu"),
    Path("/usr/share/fonts/dejavu"),
    Path("/usr/share/fonts/TTF"),
)
REPORTLAB_FONT_DIR = Path(reportlab.__file__).parent / "fonts"

_DEJAVU = ("DejaVuSans.ttf", "DejaVuSans-Bold.ttf", "DejaVuSans-Oblique.ttf",
           "DejaVuSans-BoldOblique.ttf")
_DEJAVU_MONO = ("DejaVuSansMono.ttf", "DejaVuSansMono-Bold.ttf")
_VERA = ("Vera.ttf", "VeraBd.ttf", "VeraIt.ttf", "VeraBI.ttf")

# Substitutes for characters that have no decomposition to fall back on.
_SUBSTITUTES = {
    "≥": ">=", "≤": "<=", "≠": "!=", "−": "-", "‐": "-", "‑": "-", "→": "->", "←": "<-",
    "ł": "l", "Ł": "L", "đ": "d", "Đ": "D", "ħ": "h", "ı": "i", "ŀ": "l", "✓": "yes",
    "✗": "no", "\u2009": " ", "\u202f": " ",
}


@dataclass(frozen=True)
class FontSet:
    """The registered names of the family in use.

    source : "DejaVu" or "Vera", the files the family was read from
    mono   : the monospaced face for codes; the sans face when no monospaced one is installed
    """

    source: str
    sans: str
    bold: str
    italic: str
    bold_italic: str
    mono: str
    mono_bold: str


def _find(names: Sequence[str], dirs: Sequence[Path]) -> list[Path] | None:
    for folder in dirs:
        paths = [folder / name for name in names]
        if all(path.is_file() for path in paths):
            return paths
    return None


def _register(name: str, path: Path) -> str:
    if name not in pdfmetrics.getRegisteredFontNames():
        pdfmetrics.registerFont(TTFont(name, str(path)))
    return name


def font_set(search_dirs: Sequence[Path] = SYSTEM_FONT_DIRS) -> FontSet:
    """Register the family found in ``search_dirs`` (DejaVu), else reportlab's Vera, and say
    which names to use. The names carry the source, so both families can live in one process."""
    dejavu = _find(_DEJAVU, search_dirs)
    source, files = ("DejaVu", dejavu) if dejavu else ("Vera", _find(_VERA, [REPORTLAB_FONT_DIR]))
    if files is None:
        raise RuntimeError(f"reportlab's bundled Vera fonts are missing from {REPORTLAB_FONT_DIR}")
    family = f"SOESans{source}"
    names = [_register(f"{family}{suffix}", path)
             for suffix, path in zip(("", "-Bold", "-Italic", "-BoldItalic"), files, strict=True)]
    for (bold, italic), name in zip(((0, 0), (1, 0), (0, 1), (1, 1)), names, strict=True):
        addMapping(family, bold, italic, name)
    mono_files = _find(_DEJAVU_MONO, search_dirs) if dejavu else None
    if mono_files:
        mono = _register("SOEMonoDejaVu", mono_files[0])
        mono_bold = _register("SOEMonoDejaVu-Bold", mono_files[1])
    else:
        mono, mono_bold = names[0], names[1]
    return FontSet(source, *names, mono=mono, mono_bold=mono_bold)


@functools.cache
def fonts() -> FontSet:
    """The family SOE's PDFs use on this machine, registered once per process."""
    return font_set(SYSTEM_FONT_DIRS)


@functools.cache
def _coverage(font_name: str) -> frozenset[int]:
    return frozenset(pdfmetrics.getFont(font_name).face.charToGlyph)


def drawable(text: str, font_name: str) -> str:
    """``text`` with every character ``font_name`` cannot draw replaced by a close substitute
    (a base letter without its accent, ``>=`` for ``≥``) or ``?``."""
    covered = _coverage(font_name)
    text = unicodedata.normalize("NFC", text)
    if all(ord(char) in covered or char in "\n\t" for char in text):
        return text
    return "".join(_substitute(char, covered) for char in text)


def _substitute(char: str, covered: frozenset[int]) -> str:
    if ord(char) in covered or char in "\n\t":
        return char
    candidates = [_SUBSTITUTES.get(char, ""),
                  "".join(part for part in unicodedata.normalize("NFKD", char)
                          if not unicodedata.combining(part))]
    for candidate in candidates:
        if candidate and all(ord(part) in covered for part in candidate):
            return candidate
    return "?"
