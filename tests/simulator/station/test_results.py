"""The results screen's thickness map is the real map of the worked surface, with its legend."""

from __future__ import annotations

import numpy as np
from PIL import Image

from simulator.concrete.thickness_map import BARE_ROCK, STOPS
from simulator.controls.state import ControlState
from simulator.session import Session
from simulator.station.results import write_results
from tests.simulator.session_helpers import scenario_on, small_tunnel


def test_the_results_map_shows_the_sprayed_area_not_one_colour(tmp_path):
    env = small_tunnel()
    session = Session(scenario_on(env, target_thickness_mm=30), environment=env)
    with session:
        spray = ControlState(axes={"boom_lift": 0.4}, buttons={"spray"})
        for _ in range(120):
            session.step(spray)
        results = write_results(session, tmp_path)
    image = np.asarray(Image.open(results["thickness_map"]).convert("RGB")).astype(int)
    white = (image == 255).all(axis=2).all(axis=1)
    surface = image[:int(np.argmax(white))].reshape(-1, 3)
    colours, counts = np.unique(surface, axis=0, return_counts=True)
    assert counts.max() < 0.9 * len(surface), "the map is one colour"
    stone = np.abs(surface - BARE_ROCK).max(axis=1) <= 3
    sprayed = ~stone & (np.abs(surface - (90, 90, 90)).max(axis=1) > 3)
    assert sprayed.mean() > 0.05, f"the sprayed area covers {sprayed.mean():.1%} of the map"
    # no assessed region: bare rock is not painted as thin
    assert (np.abs(surface - STOPS[0][1]).max(axis=1) <= 3).mean() < 0.01
