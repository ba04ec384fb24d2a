"""Region selectors evaluated on plain per-vertex arrays, without an Environment."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.environment.selectors import SelectorError, region_mask

NAMES = ("invert", "left_wall", "crown")
REGION_ID = np.array([0, 1, 1, 2, 2, 0])
CHAINAGE = np.array([0.0, 1.0, 2.5, 3.0, 4.0, 5.0])


def test_terms_unite_and_factors_intersect():
    left = REGION_ID == 1
    band = (CHAINAGE >= 1.0) & (CHAINAGE <= 3.0)
    assert np.array_equal(region_mask("left_wall", NAMES, REGION_ID, CHAINAGE), left)
    assert np.array_equal(region_mask("chainage: 1 - 3", NAMES, REGION_ID, CHAINAGE), band)
    assert np.array_equal(region_mask("crown+invert&chainage:1-3", NAMES, REGION_ID, CHAINAGE),
                          (REGION_ID == 2) | ((REGION_ID == 0) & band))
    for everything in (None, "", "  ", "all"):
        assert region_mask(everything, NAMES, REGION_ID, CHAINAGE).all()


def test_an_unknown_region_or_a_reversed_range_names_the_problem():
    with pytest.raises(SelectorError, match=r"'face' is not a region \(known: invert, left_wall, crown"):
        region_mask("crown+face", NAMES, REGION_ID, CHAINAGE)
    with pytest.raises(SelectorError, match="chainage range 4-2 is reversed"):
        region_mask("chainage:4-2", NAMES, REGION_ID, CHAINAGE)
