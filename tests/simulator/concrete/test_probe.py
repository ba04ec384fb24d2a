"""The probe lands in the design's validation bands and moves the right way with technique."""

from __future__ import annotations

import functools
import json

import pytest

from simulator.cli import main
from simulator.concrete.model import SpraySettings
from simulator.concrete.probe import run_probe

WET = SpraySettings(mix="wet")
DRY = SpraySettings(mix="dry")


@functools.cache
def rebound(distance=1.5, angle=0.0, orientation="wall", mix="wet", layer_mm=0.0) -> float:
    settings = WET if mix == "wet" else DRY
    result = run_probe(distance_m=distance, angle_deg=angle, orientation=orientation,
                       settings=settings, layer_m=layer_mm / 1e3)
    total = result["adhered_ratio"] + result["rebound_ratio"] + result["fallout_ratio"]
    assert total == pytest.approx(1.0, rel=1e-9)
    return result["rebound_ratio"]


@pytest.mark.slow
def test_rebound_falls_in_the_validation_bands():
    # DESIGN §4.2: ACI 506R / EFNARC / measured figures
    assert 0.05 <= rebound() <= 0.15  # wall, good technique, wet mix
    assert 0.15 <= rebound(mix="dry") <= 0.30  # vertical walls, typical (dry mix)
    assert 0.25 <= rebound(orientation="overhead", mix="dry") <= 0.50  # overhead, typical
    # > 20° off perpendicular: 30-50 % reported (as the typical figures, for a dry mix), wet 2-4x less
    assert 0.30 <= rebound(angle=30.0, mix="dry") <= 0.50
    assert 2.0 <= rebound(angle=30.0, mix="dry") / rebound(angle=30.0) <= 4.0


@pytest.mark.slow
def test_rebound_moves_the_right_way_with_technique_and_mix():
    # farther from the optimum distance, either way: more rebound
    assert rebound(0.7) > rebound(1.5) < rebound(2.5) < rebound(3.5)
    # more oblique: more rebound, clearly so beyond 20°
    assert rebound(angle=0.0) < rebound(angle=10.0) < rebound(angle=20.0) < rebound(angle=30.0)
    assert rebound(angle=30.0) > 2.0 * rebound(angle=0.0)
    # overhead worse than a wall, for both mixes
    assert rebound(orientation="overhead") > rebound()
    assert rebound(orientation="overhead", mix="dry") > rebound(mix="dry")
    # bare rock worse than spraying onto fresh concrete
    assert rebound(layer_mm=30.0) < rebound(layer_mm=0.0)
    assert rebound(layer_mm=30.0, mix="dry") < rebound(mix="dry")
    # dry mix worse than wet; wet cuts rebound 2-4 times
    assert 2.0 <= rebound(mix="dry") / rebound() <= 4.0


def test_probe_command_prints_one_json_object(capsys):
    status = main(["probe", "--volume-l", "1", "--distance-m", "2", "--angle-deg", "15", "--mix", "dry",
                   "--orientation", "overhead", "--layer-mm", "20", "--rays", "256"])
    assert status == 0
    result = json.loads(capsys.readouterr().out)
    assert result["sprayed_m3"] == pytest.approx(0.001)
    assert result["setup"]["orientation"] == "overhead" and result["setup"]["layer_mm"] == 20.0
    assert 0 < result["rebound_ratio"] < 1 and result["peak_thickness_mm"] > result["mean_thickness_mm"] > 0


@pytest.mark.parametrize("args", [["--distance-m", "9"], ["--angle-deg", "80"], ["--mix", "damp"],
                                  ["--pump-m3h", "0"], ["--volume-l", "-1"], ["--accelerator-pct", "50"]])
def test_probe_command_refuses_bad_setups_with_a_message(args, capsys):
    try:
        status = main(["probe", *args])
    except SystemExit as exit_:  # argparse refuses unknown choices itself
        status = exit_.code
    assert status == 2
    assert "error" in capsys.readouterr().err
