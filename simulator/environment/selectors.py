"""Region selectors: the small grammar scenarios use to name part of a tunnel surface.

A selector is terms joined by ``+`` (union), each term factors joined by ``&`` (intersection,
binding tighter); a factor is a region name, ``all``, or ``chainage:A-B`` (metres,
inclusive). Examples: ``"left_wall"``, ``"left_wall+crown"``, ``"left_wall&chainage:2-6"``.
:func:`region_mask` evaluates one on per-vertex region ids and chainages
(:meth:`simulator.environment.mesh.Environment.region_mask` on an environment's own) and
raises :class:`SelectorError`, naming the known regions, for one that does not parse. The
regions themselves are computed in :mod:`simulator.environment.regions`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

_CHAINAGE = re.compile(r"^chainage:\s*(-?\d+(?:\.\d*)?)\s*-\s*(-?\d+(?:\.\d*)?)$")


class SelectorError(ValueError):
    """A region selector that does not parse or names an unknown region."""


def region_mask(selector: str | None, region_names: Sequence[str], region_id: np.ndarray,
                chainage: np.ndarray) -> np.ndarray:
    """The vertices ``selector`` selects, (n,) bool; None or ``""`` selects everything.

    region_names : the names region ids index;  region_id : (n,) int;  chainage : (n,) float64, m
    Raises SelectorError for a selector that does not parse, names a region not in
    ``region_names`` or gives a reversed chainage range.
    """
    n = len(region_id)
    if selector is None or not selector.strip():
        return np.ones(n, dtype=bool)
    names = tuple(region_names)
    result = np.zeros(n, dtype=bool)
    for term in selector.split("+"):
        part = np.ones(n, dtype=bool)
        for factor in term.split("&"):
            part &= _factor_mask(factor.strip(), selector, names, region_id, chainage)
        result |= part
    return result


def _factor_mask(factor: str, selector: str, region_names: tuple[str, ...], region_id: np.ndarray,
                 chainage: np.ndarray) -> np.ndarray:
    if factor == "all":
        return np.ones(len(region_id), dtype=bool)
    if factor in region_names:
        return region_id == region_names.index(factor)
    match = _CHAINAGE.match(factor)
    if match:
        a, b = float(match.group(1)), float(match.group(2))
        if a > b:
            raise SelectorError(f"bad region selector {selector!r}: chainage range {a:g}-{b:g} is reversed")
        return (chainage >= a) & (chainage <= b)
    raise SelectorError(
        f"bad region selector {selector!r}: {factor!r} is not a region "
        f"(known: {', '.join(region_names)}, all, chainage:A-B)"
    )
