"""Replay in stretches: how a log is cut at its checkpoints (the replays themselves are tested
in test_session_replay.py and test_checkpoint.py)."""

from __future__ import annotations

import numpy as np

from simulator.replay import _cuts


def test_a_log_is_cut_into_stretches_of_equal_work_not_equal_steps():
    """A session that sprays only in its second half is cut within that half: a spraying step
    costs a replay about nine times one that does not."""
    spraying = np.repeat([False, True], 1000)
    assert _cuts([500, 1000, 1500], spraying, 2) == [1500]
    assert _cuts([500, 1000, 1500], np.zeros(2000, dtype=bool), 2) == [1000]
    # more workers than checkpoints: no cut splits the cheap half, which would not shorten the longest stretch
    assert _cuts([500, 1000, 1500], spraying, 8) == [1000, 1500]
    assert _cuts([500, 1000, 1500], np.zeros(2000, dtype=bool), 8) == [500, 1000, 1500]
    assert _cuts([], spraying, 4) == []
