"""The documentation's screenshots come from one command that keeps working: every picture,
at the size asked, none of them flat or the same as another (a tiny, short run)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from simulator.station.screenshots import SHOTS, take_screenshots
from tests.simulator.session_helpers import scenario_on, small_tunnel


def test_the_screenshots_show_every_camera_mode_practice_and_results(tmp_path):
    env = small_tunnel()
    paths = take_screenshots(tmp_path, size=(160, 90), seconds=1.0, environment=env,
                             scenario=scenario_on(env, target_thickness_mm=30, time_limit_s=600))
    assert [p.name for p in paths] == [f"{name}.png" for name in SHOTS]
    images = {}
    for path in paths:
        with Image.open(path) as image:
            assert image.size == (160, 90)
            images[path.stem] = np.asarray(image.convert("RGB")).astype(int)
        assert images[path.stem].std() > 8, f"{path.name} is flat"
    names = list(images)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if {a, b} != {"camera-tracking", "camera-swap"}:
                assert np.abs(images[a] - images[b]).mean() > 1, f"{a} and {b} are the same picture"
    with pytest.raises(ValueError, match="size"):
        take_screenshots(tmp_path, size=(0, 90), environment=env, scenario=scenario_on(env))
