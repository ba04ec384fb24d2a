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


def test_distance_curve_peaks_at_the_optimum_and_is_symmetric_and_clamped():
    d_opt, width = MODEL.optimum_distance_m, MODEL.distance_width_m
    peak = adhesion(d_opt)
    for off in (0.2, 0.5, 1.0):
        assert adhesion(d_opt - off) == pytest.approx(adhesion(d_opt + off))
        assert adhesion(d_opt + off) < peak
    # closer than the optimum never gives more than the optimum (the original's (d - o)^C did)
    for d in np.linspace(0.0, d_opt, 20):
        assert 0.0 <= adhesion(d) <= peak
    assert adhesion(d_opt + width) == 0.0 and adhesion(d_opt + 2 * width) == 0.0


def test_angle_curve_penalises_obliquity_more_steeply_than_cosine():
    straight = adhesion(cos=1.0)
    for degrees in (10, 20, 30, 45, 60):
        c = math.cos(math.radians(degrees))
        assert adhesion(cos=c) / straight < c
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


@pytest.mark.parametrize("changes", [{"distance_exponent": 3}, {"distance_width_m": 0.0},
                                     {"fallout_residual": 1.0}, {"bare_rock_factor": -0.1}])
def test_adhesion_model_refuses_broken_parameters(changes):
    with pytest.raises(ValueError):
        AdhesionModel(**changes)

