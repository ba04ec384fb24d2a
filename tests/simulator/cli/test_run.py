"""`python -m simulator run`: a scripted run writes its outputs, and its log verifies."""

import json

import pytest
from PIL import Image

from simulator import metrics
from simulator.cli import main
from tests.simulator.session_helpers import small_tunnel

SCRIPT = {"steps": [
    {"for_s": 0.5, "axes": {"boom_lift": 0.3}},
    {"for_s": 2.0, "axes": {"boom_slew": 0.3, "nozzle_tilt": 0.05}, "buttons": ["spray"]},
    {"for_s": 1.0, "axes": {"boom_slew": -0.3}, "buttons": ["spray"]},
]}


def _files(tmp_path, script=SCRIPT, **scenario):
    env_path = small_tunnel().save(tmp_path / "tunnel.npz")
    scenario_path = tmp_path / "scenario.json"
    scenario_path.write_text(json.dumps({"name": "scripted", "environment": small_tunnel().content_hash,
                                         "target_thickness_mm": 20, **scenario}))
    script_path = tmp_path / "script.json"
    script_path.write_text(json.dumps(script))
    return env_path, scenario_path, script_path


def test_a_scripted_run_writes_stats_log_and_images_and_verifies(tmp_path, capsys):
    env_path, scenario_path, script_path = _files(
        tmp_path, requirements=[{"metric": "collisions", "op": "<=", "value": 0}])
    out = tmp_path / "out"
    status = main(["run", "--scenario", str(scenario_path), "--operator", f"script:{script_path}",
                   "--out", str(out), "--environment", str(env_path), "--quiet"])
    assert status == 0
    document = json.loads((out / "stats.json").read_text())
    stats = document["stats"]
    assert stats[metrics.TIME_S.name] == 3.5  # the script's length: 210 steps of 1/60 s
    assert stats[metrics.SPRAY_TIME_S.name] == pytest.approx(3.0)
    assert document["evaluation"]["truncated"] and "the script ended" in document["evaluation"]["reason"]
    assert document["evaluation"]["passed"]
    for name in ("thickness_map.png", "path.png"):
        with Image.open(out / name) as image:
            assert image.size[0] > 100 and image.size[1] > 100
    assert "PASSED" in capsys.readouterr().out
    status = main(["replay", str(out / "session.soelog"), "--verify", str(out / "stats.json"),
                   "--environment", str(env_path), "--quiet"])
    assert status == 0


def test_bad_operator_and_script_are_clear_errors(tmp_path, capsys):
    env_path, scenario_path, _ = _files(tmp_path)
    bad_script = tmp_path / "bad.json"
    bad_script.write_text(json.dumps({"steps": [{"for_s": 1, "axes": {"boom_swing": 0.5}}]}))
    for operator, message in (("pilot", "unknown operator"), (f"script:{bad_script}", "boom_swing"),
                              (f"script:{tmp_path / 'missing.json'}", "cannot read script")):
        status = main(["run", "--scenario", str(scenario_path), "--operator", operator,
                       "--out", str(tmp_path / "o"), "--environment", str(env_path), "--quiet"])
        assert status == 2
        assert message in capsys.readouterr().err


def test_a_bad_scenario_names_the_field(tmp_path, capsys):
    env_path, scenario_path, script_path = _files(tmp_path, assessed_region="roof")
    status = main(["run", "--scenario", str(scenario_path), "--operator", f"script:{script_path}",
                   "--out", str(tmp_path / "o"), "--environment", str(env_path), "--quiet"])
    assert status == 2
    assert "assessed_region" in capsys.readouterr().err
