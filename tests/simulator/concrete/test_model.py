"""The adhesion model: curve shapes, modifiers, sag limits and refused settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.concrete.model import AdhesionModel, SpraySettings

MODEL = AdhesionModel()
GOOD = SpraySettings()


def adhesion(distance=1.5, cos=1.0, nz=0.0, layer=0.05, settings=GOOD, model=MODEL):
    return model.adhesion(distance, cos, nz, layer, settings)


def rebound(distance=1.5, degrees=0.0, nz=0.0, layer=0.05, settings=GOOD):
    return 1.0 - adhesion(distance, math.cos(math.radians(degrees)), nz, layer, settings)


def test_distance_curve_is_a_plateau_across_the_recommended_range():
    lo = MODEL.optimum_distance_m - MODEL.plateau_half_width_m
    hi = MODEL.optimum_distance_m + MODEL.plateau_half_width_m
    assert (lo, hi) == (1.0, 2.0)  # EFNARC / Melbye: 1-2 m
    best = rebound()
    for d in np.linspace(lo, hi, 21):
        assert rebound(d) == pytest.approx(best, rel=1e-12)
    # outside it rebound only grows, either way
    near = np.array([rebound(d) for d in np.linspace(lo, 0.05, 30)])
    far = np.array([rebound(d) for d in np.linspace(hi, MODEL.reach_m, 60)])
    assert np.all(np.diff(near) >= 0) and near[-1] > best
    assert np.all(np.diff(far) >= 0) and far[-1] == 1.0


@pytest.mark.parametrize("nz", [-1.0, 0.0, 1.0])
@pytest.mark.parametrize("mix", ["wet", "dry"])
def test_distance_and_angle_curves_have_no_cliff(nz, mix):
    settings = SpraySettings(mix=mix)
    # 1 cm apart out to (and past) the reach, 0.5° apart to grazing: no step anywhere
    distances = np.arange(0.05, MODEL.reach_m + 0.5, 0.01)
    values = np.array([rebound(d, nz=nz, settings=settings) for d in distances])
    assert np.abs(np.diff(values)).max() < 0.02
    assert values[-1] == 1.0 and values[distances < MODEL.reach_m - MODEL.fade_m].max() < 1.0
    angles = np.arange(0.0, 89.5, 0.5)
    values = np.array([rebound(degrees=a, nz=nz, settings=settings) for a in angles])
    assert np.all(np.diff(values) > 0) and np.abs(np.diff(values)).max() < 0.02


@pytest.mark.parametrize("nz", [-1.0, -0.5, 0.0, 0.5, 1.0])
def test_dry_mix_rebounds_two_to_four_times_wet_wherever_it_is_not_saturated(nz):
    dry = SpraySettings(mix="dry")
    for distance in (0.5, 1.0, 1.5, 2.5, 3.5, 4.5):
        for degrees in (0.0, 15.0, 30.0, 45.0, 60.0, 75.0):
            for layer in (0.0, 0.01, 0.05):
                wet_r = rebound(distance, degrees, nz, layer)
                dry_r = rebound(distance, degrees, nz, layer, dry)
                assert dry_r > wet_r > 0.0
                if dry_r <= 0.5:  # within the published ranges (ACI 506R's top is 50 %)
                    assert 2.0 <= dry_r / wet_r <= 4.0, (distance, degrees, layer)


def test_rebound_never_saturates_at_good_technique():
    # the old product form clamped a floor's adhesion at 1: a wet mix onto a layer never rebounded
    for nz in (-1.0, 0.0, 1.0):
        for layer in (0.0, 0.03, 0.5):
            assert 0.01 < rebound(nz=nz, layer=layer) < 0.5


def test_cushion_saturates_beyond_a_few_aggregate_sizes():
    bare, thin, thick, thicker = (rebound(layer=t) for t in (0.0, 0.005, 0.03, 0.05))
    assert bare > thin > thick >= thicker
    assert bare > 1.5 * thick  # the first layer rebounds clearly more
    assert thick == pytest.approx(thicker, rel=0.05)  # 30 and 50 mm cushion alike


def test_rebound_grows_with_obliquity_faster_than_the_projected_area():
    straight = rebound()
    for degrees in (10, 20, 30, 45, 60):
        assert rebound(degrees=degrees) / straight > 1.0 / math.cos(math.radians(degrees))
    assert rebound(degrees=30) > 2.0 * straight  # clearly higher beyond 20° (DESIGN §4.2)
    assert adhesion(cos=0.0) == 0.0 and adhesion(cos=-0.5) == 0.0


def test_modifiers_order_orientation_cushion_mix_air_and_accelerator():
    assert adhesion(nz=-1.0) < adhesion(nz=-0.5) < adhesion(nz=0.0)  # overhead is worst
    assert adhesion(nz=0.8) >= adhesion(nz=0.0)  # a floor holds at least as well as a wall
    assert adhesion(layer=0.0) < adhesion(layer=0.005) < adhesion(layer=0.05)  # bare rock worst
    assert adhesion(settings=SpraySettings(mix="dry")) < adhesion()
    for air in (3.0, 11.0):
        assert adhesion(settings=SpraySettings(air_pressure_bar=air)) < adhesion()
    for dose in (0.0, 10.0):
        assert adhesion(settings=SpraySettings(accelerator_pct=dose)) < adhesion()
    assert 0.0 <= adhesion() <= 1.0


def test_sag_limit_is_lower_overhead_and_higher_with_accelerator():
    plain, dosed = SpraySettings(accelerator_pct=0.0), SpraySettings(accelerator_pct=5.0)
    for settings in (plain, dosed):
        wall, crown = MODEL.sag_limit(0.0, settings), MODEL.sag_limit(-1.0, settings)
        assert crown < MODEL.sag_limit(-0.5, settings) < wall < MODEL.sag_limit(0.5, settings)
    assert MODEL.sag_limit(-1.0, dosed) > MODEL.sag_limit(-1.0, plain)
    assert MODEL.sag_limit(0.0, plain) == pytest.approx(MODEL.sag_limit_wall_m)
    assert MODEL.set_time(dosed) < MODEL.set_time(plain)


@pytest.mark.parametrize("changes", [{"mix": "damp"}, {"pump_m3h": -1.0}, {"accelerator_pct": 40.0},
                                     {"half_angle_deg": 0.0}, {"air_pressure_bar": float("nan")},
                                     {"pump_m3h": "20"}])
def test_spray_settings_refuse_impossible_values(changes):
    with pytest.raises(ValueError):
        SpraySettings(**changes)


@pytest.mark.parametrize("changes", [{"plateau_half_width_m": 2.0}, {"fade_m": 0.0}, {"reach_m": 2.5},
                                     {"wall_wet_rebound": 1.0}, {"angle_scale_deg": 0.0},
                                     {"fallout_residual": 1.0}, {"bare_rock_factor": -0.1},
                                     {"slump_angle_deg": 90.0}, {"dry_mix_factor": float("nan")},
                                     {"floor_factor": "1"}])
def test_adhesion_model_refuses_broken_parameters(changes):
    with pytest.raises(ValueError):
        AdhesionModel(**changes)

