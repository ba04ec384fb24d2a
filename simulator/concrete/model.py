"""The adhesion, rebound and sag model of sprayed concrete, and the nozzle's spray settings.

Everything the physics depends on lives in two dataclasses. :class:`AdhesionModel` holds the
material and technique response, every number with its unit and where it comes from;
:class:`SpraySettings` holds what the operator sets on the machine (mix, pump rate, air,
accelerator) and the jet's shape. The per-ray adhesion is

``a = clamp(f(d) * g(c) * m_orientation(n_z) * m_cushion(t) * m_settings, 0, 1)``

with the Melbye-style distance curve ``f(d) = clamp(1 - (|d - d_opt| / w) ** C, 0, 1)`` (C even,
so it is symmetric and never goes wrong below the optimum), the angle curve ``g(c) = c ** k``
(k > 1: rebound grows faster with obliquity than the cosine alone), and modifiers for the
surface orientation, the cushion of fresh concrete already there, and the mix, air pressure and
accelerator dosage (:meth:`AdhesionModel.settings_factor`). The per-ray formula itself is
:func:`ray_adhesion`, compiled with numba and shared by the engine's kernels.

Sources, cited where each number is used:

* [ACI506R] ACI 506R-16, *Guide to Shotcrete*, American Concrete Institute: nozzle held
  perpendicular, about 0.6-1.8 m from the surface; typical dry-mix rebound 5-15 % on floors,
  15-30 % on walls, 25-50 % overhead; rebound is highest until a cushion of fresh material forms.
* [EFNARC] EFNARC, *European Specification for Sprayed Concrete* (1996) and *Guidelines for
  Spraying of Concrete*: nozzle distance 1-2 m, perpendicular; accelerator dosages.
* [MELBYE] T. Melbye, R. Dimmock, K. F. Garshol, *Sprayed Concrete for Rock Support*
  (MBT/UGC International, several editions): rebound against nozzle distance and angle; wet mix
  rebound about 5-10 % against 20-30 % and more for dry mix; layer thicknesses per pass with
  and without accelerator.
* [NORMET] Normet / MEYCO wet-mix spraying manipulator data (e.g. Meyco Potenza): nozzle air
  about 7 bar, pump 4-30 m³/h.

Where no published figure pins a number, the docstring says "calibration choice": the value was
chosen so the probe (``python -m simulator probe``) lands inside the validation bands of the
design (wall, wet, good technique 5-15 % rebound; walls typical 15-30 %; overhead 25-50 %;
> 20° off perpendicular 30-50 %; bare rock above fresh concrete; dry above wet).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
from numba import njit

MIXES = ("wet", "dry")


@dataclass(frozen=True)
class SpraySettings:
    """What the operator sets, and the jet's geometry.

    mix              : "wet" or "dry"
    pump_m3h         : concrete pump rate, m³/h (0 = pump stopped) [NORMET: 4-30 m³/h]
    air_pressure_bar : nozzle air pressure, bar (gauge) [NORMET: about 7 bar]
    accelerator_pct  : set accelerator dosage, % of cement mass [EFNARC: alkali-free 3-8 %]
    half_angle_deg   : half-angle of the jet cone, degrees; 6° gives a spot about 0.3 m across
                       at 1.5 m (observation of wet-mix jets; calibration choice)
    jet_sigma_ratio  : Gaussian mass profile across the jet, its standard deviation as a share
                       of the cone radius (calibration choice: most of the mass in the middle)
    """

    mix: str = "wet"
    pump_m3h: float = 20.0
    air_pressure_bar: float = 7.0
    accelerator_pct: float = 5.0
    half_angle_deg: float = 6.0
    jet_sigma_ratio: float = 0.5

    def __post_init__(self) -> None:
        if self.mix not in MIXES:
            raise ValueError(f"mix must be one of {', '.join(MIXES)}, got {self.mix!r}")
        checks = (
            ("pump_m3h", 0.0, 100.0), ("air_pressure_bar", 0.0, 20.0), ("accelerator_pct", 0.0, 15.0),
            ("half_angle_deg", 0.1, 45.0), ("jet_sigma_ratio", 0.05, 10.0),
        )
        for name, lo, hi in checks:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"{name} must be a number, got {value!r}")
            if not lo <= value <= hi:
                raise ValueError(f"{name} must be between {lo:g} and {hi:g}, got {value:g}")

    @property
    def flow_m3s(self) -> float:
        """Pump rate in m³/s."""
        return self.pump_m3h / 3600.0


@dataclass(frozen=True)
class AdhesionModel:
    """The response of sprayed concrete to technique and settings (see the module docstring).

    Distance curve ``f(d) = clamp(1 - (|d - optimum| / width) ** exponent, 0, 1)``:

    optimum_distance_m  : nozzle distance of least rebound, m [EFNARC, MELBYE: 1-2 m, about 1.5]
    distance_width_m    : distance from the optimum at which nothing sticks, m (calibration
                          choice: MELBYE's curves roughly double the rebound at 1 m off optimum)
    distance_exponent   : C, even (calibration choice: a rounded optimum, steep far off)

    Angle curve ``g(c) = c ** angle_exponent`` with c the incidence cosine:

    angle_exponent      : k (calibration choice against MELBYE and ACI506R: 30° off
                          perpendicular roughly triples a wet mix's rebound)

    Modifiers (multipliers on adhesion; 1 = no effect):

    wet_mix_factor      : wet mix [MELBYE: wet-mix rebound about 5-10 %]
    dry_mix_factor      : dry mix [ACI506R: dry-mix walls 15-30 %; MELBYE: 2-4 x wet]
    overhead_factor     : a surface facing straight down, interpolated by -n_z [ACI506R:
                          overhead 25-50 % against walls 15-30 %]
    floor_factor        : a surface facing straight up, interpolated by n_z [ACI506R: floors
                          5-15 %]; the product is clamped to 1
    bare_rock_factor    : onto bare rock rather than a cushion of concrete [ACI506R, MELBYE:
                          rebound highest on the first layer]; value a calibration choice
    cushion_thickness_m : e-folding thickness of the cushion effect, m (calibration choice:
                          about 10 mm of concrete gives most of the cushion)
    optimum_air_bar, air_tolerance_bar, air_penalty : air pressure: adhesion falls by up to
                          ``air_penalty`` as the pressure moves ``air_tolerance_bar`` away from
                          the optimum [NORMET: about 7 bar]; penalty a calibration choice
    optimum_accelerator_pct, accelerator_penalty : dosage: under-dosing (slow stiffening) and
                          over-dosing (flash set, more rebound) each cost up to
                          ``accelerator_penalty`` [EFNARC: 3-8 %]; penalty a calibration choice

    Sag and fall-out, on the fresh (not yet set) layer:

    sag_limit_wall_m     : fresh layer a vertical wall holds without accelerator, m
    sag_limit_overhead_m : the same facing straight down, m [MELBYE, ACI506R: overhead layers
                           far thinner than on walls; both values calibration choices]
    accelerator_sag_gain : limits grow by ``1 + gain * min(dosage, optimum) / optimum``
                           (calibration choice: at the optimum dosage a wall holds about
                           250 mm and the crown about 100 mm in one pass, as MELBYE reports for
                           accelerated wet mix)
    set_time_s           : time constant of the fresh layer setting without accelerator, s
    accelerator_set_gain : the set time is divided by ``1 + gain * dosage / optimum``
                           (calibration choice: about 5 minutes at the optimum dosage)
    fallout_residual     : share of the sag limit left on the rock after a patch falls
                           (calibration choice: slabs tear off part of the fresh layer)

    Deposition:

    deposit_radius_m     : radius each ray's concrete spreads over around its hit, m (the splash
                           of a packet; a numerical choice; the engine uses at least the mean
                           edge length of the mesh)
    """

    optimum_distance_m: float = 1.5
    distance_width_m: float = 2.5
    distance_exponent: int = 2
    angle_exponent: float = 2.5
    wet_mix_factor: float = 0.96
    dry_mix_factor: float = 0.82
    overhead_factor: float = 0.80
    floor_factor: float = 1.08
    bare_rock_factor: float = 0.85
    cushion_thickness_m: float = 0.010
    optimum_air_bar: float = 7.0
    air_tolerance_bar: float = 4.0
    air_penalty: float = 0.15
    optimum_accelerator_pct: float = 5.0
    accelerator_penalty: float = 0.05
    sag_limit_wall_m: float = 0.10
    sag_limit_overhead_m: float = 0.04
    accelerator_sag_gain: float = 1.5
    set_time_s: float = 3600.0
    accelerator_set_gain: float = 11.0
    fallout_residual: float = 0.5
    deposit_radius_m: float = 0.03

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{item.name} must be a finite, non-negative number, got {value!r}")
        if self.distance_exponent < 2 or self.distance_exponent % 2:
            raise ValueError(f"distance_exponent must be even and at least 2, got {self.distance_exponent}")
        if self.distance_width_m <= 0 or self.optimum_accelerator_pct <= 0 or self.air_tolerance_bar <= 0:
            raise ValueError("distance_width_m, optimum_accelerator_pct and air_tolerance_bar must be positive")
        if not 0.0 <= self.fallout_residual < 1.0:
            raise ValueError(f"fallout_residual must be in [0, 1), got {self.fallout_residual}")

    @property
    def reach_m(self) -> float:
        """Distance beyond which nothing sticks (f(d) = 0), m: the jet's working range."""
        return self.optimum_distance_m + self.distance_width_m

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def settings_factor(self, settings: SpraySettings) -> float:
        """The mix, air and accelerator multiplier on adhesion for these settings, 0..1."""
        mix = self.wet_mix_factor if settings.mix == "wet" else self.dry_mix_factor
        air_off = (settings.air_pressure_bar - self.optimum_air_bar) / self.air_tolerance_bar
        air = 1.0 - self.air_penalty * min(1.0, air_off * air_off)
        acc_off = (settings.accelerator_pct - self.optimum_accelerator_pct) / self.optimum_accelerator_pct
        acc = 1.0 - self.accelerator_penalty * min(1.0, acc_off * acc_off)
        return mix * air * acc

    def sag_gain(self, settings: SpraySettings) -> float:
        """Multiplier on the sag limits from the accelerator dosage (>= 1)."""
        dose = min(settings.accelerator_pct, self.optimum_accelerator_pct) / self.optimum_accelerator_pct
        return 1.0 + self.accelerator_sag_gain * dose

    def set_time(self, settings: SpraySettings) -> float:
        """Time constant of the fresh layer setting at this dosage, s."""
        return self.set_time_s / (1.0 + self.accelerator_set_gain * settings.accelerator_pct
                                  / self.optimum_accelerator_pct)

    def ray_params(self, settings: SpraySettings) -> np.ndarray:
        """The numbers :func:`ray_adhesion` needs, (9,) float64: the model's in its argument
        order, with the distance width and the cushion thickness as reciprocals (1/m; 0 for no
        cushion), so a ray multiplies rather than divides."""
        cushion = self.cushion_thickness_m
        return np.array([
            self.optimum_distance_m, 1.0 / self.distance_width_m, float(self.distance_exponent),
            self.angle_exponent, self.overhead_factor, self.floor_factor,
            self.bare_rock_factor, 1.0 / cushion if cushion > 0.0 else 0.0, self.settings_factor(settings),
        ])

    def sag_limit(self, normal_z: float | np.ndarray, settings: SpraySettings) -> float | np.ndarray:
        """Fresh-layer thickness a surface holds before it falls, m (see :func:`sag_limit`)."""
        values = np.asarray(normal_z, dtype=np.float64)
        limits = _sag_limits(values.ravel(), self.sag_limit_wall_m, self.sag_limit_overhead_m,
                             self.sag_gain(settings)).reshape(values.shape)
        return float(limits) if limits.ndim == 0 else limits

    def adhesion(self, distance_m: float, cos_incidence: float, normal_z: float, thickness_m: float,
                 settings: SpraySettings) -> float:
        """Adhesion 0..1 of one ray (see :func:`ray_adhesion`); for the HUD, probes and tests."""
        return ray_adhesion(self.ray_params(settings), distance_m, cos_incidence, normal_z, thickness_m)


# Largest exponent :func:`power` takes by repeated multiplication; beyond, the general pow.
POWER_BY_PRODUCTS = 16


@njit(cache=True, inline="always")
def power(x: float, p: float) -> float:
    """``x ** p`` for x >= 0, by repeated multiplication (times a square root for a half) when p
    is a whole or half number up to POWER_BY_PRODUCTS: the model's exponents are (C = 2,
    k = 2.5), and the products are several times cheaper than the general pow and agree with it
    to a few units in the last place."""
    twice = 2.0 * p
    if 0.0 <= p <= POWER_BY_PRODUCTS and twice == math.floor(twice):
        whole = int(p)
        result = 1.0
        for _ in range(whole):
            result *= x
        if twice - 2.0 * whole == 1.0:
            result *= math.sqrt(x)
        return result
    return x ** p


@njit(cache=True, inline="always")
def ray_adhesion(params: np.ndarray, distance: float, cos_incidence: float, normal_z: float,
                 thickness: float) -> float:
    """Share of a ray's concrete that sticks, 0..1.

    params        : (9,) float64 from :meth:`AdhesionModel.ray_params` (or those nine as a tuple)
    distance      : nozzle to hit, m;  cos_incidence : cosine between the jet and the surface
    normal_z      : z of the surface's unit normal (-1 facing down, 0 a wall, 1 facing up)
    thickness     : concrete already at the hit, m
    """
    if cos_incidence <= 0.0:
        return 0.0
    off = abs(distance - params[0]) * params[1]
    f = 1.0 - power(off, params[2])
    if f <= 0.0:
        return 0.0
    g = power(min(cos_incidence, 1.0), params[3])
    if normal_z < 0.0:
        orient = 1.0 + (params[4] - 1.0) * min(-normal_z, 1.0)
    else:
        orient = 1.0 + (params[5] - 1.0) * min(normal_z, 1.0)
    cushion = 1.0 - (1.0 - params[6]) * math.exp(-max(thickness, 0.0) * params[7]) if params[7] > 0.0 else 1.0
    a = f * g * orient * cushion * params[8]
    return min(max(a, 0.0), 1.0)


@njit(cache=True, inline="always")
def sag_limit(normal_z: float, wall: float, overhead: float, gain: float) -> float:
    """Fresh-layer limit for a surface whose unit normal has this z, m.

    Linear from the wall value (n_z = 0) to the overhead value (n_z = -1); upward-facing
    surfaces hold more, without bound as they become level (concrete on a floor does not fall).
    normal_z : unit normal's z;  wall, overhead : m, without accelerator;  gain : >= 1
    """
    nz = min(max(normal_z, -1.0), 1.0)
    if nz < 0.0:
        return gain * (wall + (overhead - wall) * -nz)
    return gain * wall / max(1.0 - nz, 1e-6)


@njit(cache=True)
def _sag_limits(normal_z: np.ndarray, wall: float, overhead: float, gain: float) -> np.ndarray:
    """:func:`sag_limit` of each of ``normal_z`` (k,) (a compiled function, not a ufunc, so
    importing this module compiles nothing)."""
    out = np.empty(normal_z.shape[0])
    for i in range(normal_z.shape[0]):
        out[i] = sag_limit(normal_z[i], wall, overhead, gain)
    return out
