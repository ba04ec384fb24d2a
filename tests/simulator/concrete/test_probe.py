"""The probe sprays a test panel the way rebound is measured and lands in the published bands."""

from __future__ import annotations

import functools
import json

import pytest

from simulator.cli import main
from simulator.cli import probe as probe_cli
from simulator.concrete import bands
from simulator.concrete.model import AdhesionModel, SpraySettings
from simulator.concrete.probe import run_probe, run_sweep

WET = SpraySettings(mix="wet")
DRY = SpraySettings(mix="dry")


@functools.cache
def probe(distance=1.5, angle=0.0, orientation="wall", mix="wet", layer_mm=0.0, target_mm=50.0,
          panel_m=0.6) -> dict:
    result = run_probe(distance_m=distance, angle_deg=angle, orientation=orientation,
                       settings=WET if mix == "wet" else DRY, layer_m=layer_mm / 1e3, target_m=target_mm / 1e3,
                       area_m=panel_m, rays=256)
    total = result["adhered_ratio"] + result["rebound_ratio"] + result["fallout_ratio"]
    assert total == pytest.approx(1.0, rel=1e-9)
    return result


def rebound(*args, **kwargs) -> float:
    return probe(*args, **kwargs)["rebound_ratio"]


@pytest.fixture(scope="module")
def reduced_sweep():
    # every orientation, mix and layer, on the plateau and off it, perpendicular and oblique
    return run_sweep(distances=(1.5, 3.0), angles=(0.0, 30.0), layers_mm=(0.0, 30.0), rays=128)


def test_a_reduced_sweep_has_every_row_in_its_band(reduced_sweep):
    outside = [row for row in reduced_sweep["rows"] if not row["ok"]]
    assert reduced_sweep["rows_total"] == 3 * 2 * 2 * 2 * 2
    assert not outside, outside
    for row in reduced_sweep["rows"]:
        assert 0.0 <= row["overspray_ratio"] <= 1.0 - row["rebound_ratio"] - row["fallout_ratio"] + 1e-9


def test_the_sweep_flags_a_model_outside_its_bands():
    # a model that rebounds three times too much on walls: the wall rows fall outside
    result = run_sweep(orientations=("wall",), distances=(1.5,), angles=(0.0,), layers_mm=(0.0,), rays=128,
                       model=AdhesionModel(wall_wet_rebound=0.3))
    assert result["outside"] == 2
    assert all("rebound" in row["failures"][0] for row in result["rows"])


def test_rebound_is_a_plateau_across_the_recommended_distances():
    plateau = [rebound(d) for d in (1.0, 1.5, 2.0)]
    assert max(plateau) - min(plateau) < 0.01
    assert rebound(0.5) > max(plateau) + 0.02 and rebound(2.5) > max(plateau) + 0.01


def test_rebound_rises_smoothly_to_the_reach_without_a_cliff():
    far = [rebound(d) for d in (3.0, 3.5, 4.0, 4.5)]
    steps = [b - a for a, b in zip(far, far[1:], strict=False)]
    assert all(0.0 < step < bands.MAX_STEP for step in steps)
    assert far[-1] < 0.9  # main sprayed nothing at all from 4 m


@pytest.mark.parametrize("orientation", ["wall", "overhead", "floor"])
def test_dry_rebounds_two_to_four_times_wet_in_every_orientation(orientation):
    wet, dry = rebound(orientation=orientation), rebound(orientation=orientation, mix="dry")
    assert bands.rebound_band(orientation, "dry")[0] <= dry <= bands.rebound_band(orientation, "dry")[1]
    assert 2.0 <= dry / wet <= 4.0
    wet_off, dry_off = rebound(2.5, 15.0, orientation), rebound(2.5, 15.0, orientation, "dry")
    assert 2.0 <= dry_off / wet_off <= 4.0  # off the optimum too


def test_a_floor_rebounds_least_and_a_layer_on_it_still_rebounds():
    assert rebound(orientation="floor") < rebound() < rebound(orientation="overhead")
    on_layer = rebound(orientation="floor", layer_mm=30.0)
    assert 0.5 * rebound(orientation="floor") < on_layer < rebound(orientation="floor")
    assert on_layer > 0.01  # main: 0.0 %


def test_results_do_not_hinge_on_the_volume_sprayed():
    small, large = probe(), probe(panel_m=1.2)  # four times the area, four times the volume
    assert large["sprayed_m3"] > 3.0 * small["sprayed_m3"]
    assert large["rebound_ratio"] == pytest.approx(small["rebound_ratio"], abs=0.01)
    assert small["fallout_ratio"] == large["fallout_ratio"] == 0.0
    # only through the cushion: a thicker target lays more of itself onto fresh concrete
    thin, thick = rebound(target_mm=20.0), rebound(target_mm=100.0)
    assert thin > small["rebound_ratio"] > thick > rebound(layer_mm=30.0, target_mm=100.0) - 0.005
    assert thin - thick < 0.05


def test_30_and_50_mm_layers_cushion_alike_and_both_better_than_bare_rock():
    thirty, fifty = rebound(layer_mm=30.0), rebound(layer_mm=50.0)
    assert thirty == pytest.approx(fifty, abs=0.005)
    assert thirty < rebound() - 0.01


def test_overspray_is_reported_and_shrinks_on_a_larger_panel():
    small, large = probe(), probe(panel_m=1.2)
    assert 0.05 < large["overspray_ratio"] < small["overspray_ratio"] < 0.5
    assert small["target_reached"] and small["mean_thickness_mm"] >= 50.0


def test_a_still_nozzle_still_builds_a_heap_that_slumps_on_a_floor():
    result = run_probe(orientation="floor", distance_m=0.5, volume_m3=0.005, rays=256)
    assert result["setup"]["mode"] == "still"
    assert result["sprayed_m3"] == pytest.approx(0.005)
    assert 100.0 < result["peak_thickness_mm"] < 200.0  # main: a 430-530 mm needle


def test_probe_command_prints_one_json_object(capsys):
    status = main(["probe", "--distance-m", "2", "--angle-deg", "15", "--mix", "dry", "--orientation", "floor",
                   "--layer-mm", "20", "--rays", "128", "--target-mm", "20"])
    assert status == 0
    result = json.loads(capsys.readouterr().out)
    assert result["setup"]["orientation"] == "floor" and result["setup"]["layer_mm"] == 20.0
    assert 0 < result["rebound_ratio"] < 1 and 0 < result["overspray_ratio"] < 1
    assert result["target_reached"] and result["mean_thickness_mm"] >= 20.0


def test_probe_sweep_command_prints_every_row_and_exits_by_the_bands(monkeypatch, capsys):
    small = functools.partial(run_sweep, orientations=("wall",), mixes=("wet",), distances=(1.5,), angles=(0.0,),
                              layers_mm=(0.0,), rays=128)
    monkeypatch.setattr(probe_cli, "run_sweep", small)
    assert main(["probe", "--sweep"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "in band" in lines[1] and json.loads(lines[-1])["outside"] == 0
    monkeypatch.setattr(probe_cli, "run_sweep", functools.partial(small, model=AdhesionModel(wall_wet_rebound=0.3)))
    assert main(["probe", "--sweep", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["outside"] == 1


@pytest.mark.parametrize("args", [["--distance-m", "9"], ["--angle-deg", "80"], ["--mix", "damp"],
                                  ["--pump-m3h", "0"], ["--volume-l", "-1"], ["--accelerator-pct", "50"],
                                  ["--orientation", "slope"], ["--target-mm", "0"], ["--panel-m", "10"],
                                  ["--layer-mm", "nan"], ["--json"]])
def test_probe_command_refuses_bad_setups_with_a_message(args, capsys):
    try:
        status = main(["probe", *args])
    except SystemExit as exit_:  # argparse refuses unknown choices itself
        status = exit_.code
    assert status == 2
    assert "error" in capsys.readouterr().err
