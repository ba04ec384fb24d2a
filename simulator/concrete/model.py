"""The adhesion, rebound, sag and slump model of sprayed concrete, and the nozzle's spray settings.

Everything the physics depends on lives in two dataclasses. :class:`AdhesionModel` holds the
material and technique response, every number with its unit and where it comes from;
:class:`SpraySettings` holds what the operator sets on the machine (mix, pump rate, air,
accelerator) and the jet's shape.

Rebound is modelled as a hazard: a ray's concrete sticks with probability ``exp(-h)`` (times a
fade at the very end of the jet's reach), where the rebound hazard ``h`` is a product of
factors, each 1 at good technique:

``h = h_wall_wet * m_mix * m_orientation(n_z) * m_cushion(t) * m_air * m_accelerator * D(d) * A(theta)``
``a = exp(-h) * W(d)``

so rebound ``1 - a`` is ``h`` where it is small (factors multiply rebound, as the published
ratios do: dry mix 2-4 times wet, overhead about twice a wall) and approaches 100 % smoothly,
never saturating to 0 or 1 in between. ``D(d)`` is 1 across the recommended nozzle distances
(a plateau, 1-2 m) and grows quadratically outside it; ``A(theta) = exp(theta / theta_s)``
grows with the jet's angle off perpendicular; ``W(d)`` fades what is left to nothing over the
last stretch of the jet's reach, so rebound reaches 100 % there without a step. The per-ray
formula itself is :func:`ray_adhesion`, compiled with numba and shared by the engine's kernels.

Sources, cited where each number is used:

* [ACI506R] ACI 506R-16, *Guide to Shotcrete*, American Concrete Institute: nozzle held
  perpendicular, about 0.6-1.8 m from the surface; typical dry-mix rebound 5-15 % on floors
  and slabs, 15-30 % on walls, 25-50 % overhead; rebound is highest until a cushion of fresh
  material forms.
* [EFNARC] EFNARC, *European Specification for Sprayed Concrete* (1996) and *Guidelines for
  Spraying of Concrete*: nozzle distance 1-2 m, perpendicular; accelerator dosages; test panels
  600 x 600 mm; maximum aggregate 8-16 mm.
* [MELBYE] T. Melbye, R. Dimmock, K. F. Garshol, *Sprayed Concrete for Rock Support*
  (MBT/UGC International, several editions): rebound against nozzle distance and angle; wet mix
  rebound 2-4 times lower than dry mix; layer thicknesses per pass with and without
  accelerator.
* [NORMET] Normet / MEYCO wet-mix spraying manipulator data (e.g. Meyco Potenza): nozzle air
  about 7 bar, pump 4-30 m³/h.
* [EN12350] EN 12350-2, *Testing fresh concrete: slump test*: the 300 mm Abrams cone (200 mm
  base, 100 mm top) and the slump classes (S1 10-40 mm to S4 160-210 mm; sprayed wet mixes are
  S3-S4).

Where no published figure pins a number, the docstring says "calibration choice": the value was
chosen so the probe's sweep (``python -m simulator probe --sweep``) lands inside the bands of
:mod:`simulator.concrete.bands` (the table in docs/concrete.md).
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

    Every factor below multiplies the rebound hazard ``h`` (dimensionless; 1 = no effect, above
    1 = more rebound); ``a = exp(-h) * W(d)``.

    Reference:

    wall_wet_rebound    : rebound share of a wet mix onto a cushion of fresh concrete on a wall,
                          perpendicular, within the plateau, at the optimum air and dosage, 0..1;
                          ``h_wall_wet = -ln(1 - wall_wet_rebound)`` (calibration choice: with
                          the bare-rock start of a 50 mm test layer the probe's wet wall rebounds
                          9.5 %, within ACI506R's dry walls 15-30 % divided by MELBYE's 2-4)

    Distance ``D(d)``: 1 within ``optimum_distance_m ± plateau_half_width_m``; below it
    ``1 + near_rise * (d_lo - d)²``, beyond it ``1 + far_rise * (d - d_hi)²`` (no kink at
    either edge). ``W(d)``: 1 up to ``reach_m - fade_m``, then a smoothstep down to 0 at
    ``reach_m``.

    optimum_distance_m   : middle of the recommended nozzle distances, m [EFNARC, MELBYE: 1-2 m]
    plateau_half_width_m : half the recommended range, m [EFNARC, MELBYE: 1-2 m; ACI506R:
                           0.6-1.8 m]
    near_rise_per_m2     : growth of the hazard closer than the plateau, 1/m² (calibration
                           choice: at 0.5 m a wall rebounds about 1.5 times as much, MELBYE's
                           "too close: rebound and blow-back rise")
    far_rise_per_m2      : growth beyond the plateau, 1/m² (calibration choice: about double
                           at 3 m and five times at 4 m, MELBYE's curves of rebound against
                           distance; the jet loses speed and compaction)
    reach_m              : distance beyond which nothing sticks, m (the cast's range;
                           calibration choice)
    fade_m               : the last stretch of the reach over which adhesion fades to 0, m
                           (calibration choice: beyond the 4.5 m the probe sweeps)

    Angle ``A(theta) = exp(theta / angle_scale_deg)``, theta off the rock's perpendicular:

    angle_scale_deg      : degrees (calibration choice: 30° off perpendicular gives 2.3 times
                           the hazard, a dry wall's 20 % becoming about 40 %, inside the 30-50 %
                           reported for > 20° [MELBYE, ACI506R: perpendicular is best])

    Modifiers:

    dry_mix_factor       : dry mix against wet [MELBYE, ACI506R: wet mix cuts rebound 2-4
                           times; 3, the middle]
    overhead_factor      : a surface facing straight down, interpolated by -n_z [ACI506R:
                           overhead 25-50 % against walls 15-30 %; the middles' hazards are in
                           the ratio 1.8]
    floor_factor         : a surface facing straight up, interpolated by n_z [ACI506R: floors
                           and slabs 5-15 %; the middles' hazards are in the ratio 0.41]
    bare_rock_factor     : onto bare rock rather than a cushion of fresh concrete [ACI506R,
                           MELBYE: rebound highest on the first layer, until a cushion forms];
                           value a calibration choice
    cushion_thickness_m  : e-folding thickness of the cushion, m: the cushion is the layer the
                           particles embed in, and a particle penetrates a few aggregate sizes
                           at most, so a layer beyond about 30 mm (three times EFNARC's 8-16 mm
                           maximum aggregate) cushions as well as any thicker one, and 30 and 50 mm
                           rebound alike (calibration choice after EFNARC's aggregate sizes)
    optimum_air_bar, air_tolerance_bar, air_penalty : nozzle air: the hazard grows by up to
                           ``air_penalty`` times as the pressure moves ``air_tolerance_bar`` away
                           from the optimum (too little: poor compaction; too much: blow-off)
                           [NORMET: about 7 bar]; penalty a calibration choice
    optimum_accelerator_pct, accelerator_penalty : dosage: under-dosing (slow stiffening) and
                           over-dosing (flash set) each add up to ``accelerator_penalty`` times
                           the hazard [EFNARC: 3-8 %]; penalty a calibration choice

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

    Slump, on surfaces facing up (floors, slabs, the invert):

    slump_angle_deg      : steepest slope the fresh layer's surface keeps, degrees; fresh
                           concrete on a surface within this angle of level flows to
                           neighbouring such surface until no slope between neighbours is
                           steeper (calibration choice after EN12350: an S3-S4 mix's 300 mm
                           slump cone settles to a heap sloped about 30-45°)

    Deposition:

    deposit_radius_m     : radius each ray's concrete spreads over around its hit, m (the splash
                           of a packet; a numerical choice; the engine uses at least the mean
                           edge length of the mesh)
    """

    wall_wet_rebound: float = 0.068
    optimum_distance_m: float = 1.5
    plateau_half_width_m: float = 0.5
    near_rise_per_m2: float = 2.0
    far_rise_per_m2: float = 1.0
    reach_m: float = 6.0
    fade_m: float = 1.5
    angle_scale_deg: float = 36.0
    dry_mix_factor: float = 3.0
    overhead_factor: float = 1.85
    floor_factor: float = 0.41
    bare_rock_factor: float = 2.0
    cushion_thickness_m: float = 0.010
    optimum_air_bar: float = 7.0
    air_tolerance_bar: float = 4.0
    air_penalty: float = 1.0
    optimum_accelerator_pct: float = 5.0
    accelerator_penalty: float = 0.3
    sag_limit_wall_m: float = 0.10
    sag_limit_overhead_m: float = 0.04
    accelerator_sag_gain: float = 1.5
    set_time_s: float = 3600.0
    accelerator_set_gain: float = 11.0
    fallout_residual: float = 0.5
    slump_angle_deg: float = 40.0
    deposit_radius_m: float = 0.03

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) \
                    or value < 0:
                raise ValueError(f"{item.name} must be a finite, non-negative number, got {value!r}")
        if not 0.0 < self.wall_wet_rebound < 1.0:
            raise ValueError(f"wall_wet_rebound must be between 0 and 1, got {self.wall_wet_rebound}")
        if self.optimum_distance_m <= self.plateau_half_width_m:
            raise ValueError("the plateau (optimum_distance_m ± plateau_half_width_m) must start beyond the nozzle")
        if not 0.0 < self.fade_m < self.reach_m - self.optimum_distance_m - self.plateau_half_width_m:
            raise ValueError("fade_m must be positive and end the reach beyond the plateau")
        positive = ("angle_scale_deg", "optimum_accelerator_pct", "air_tolerance_bar", "dry_mix_factor",
                    "overhead_factor", "floor_factor", "bare_rock_factor")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.fallout_residual < 1.0:
            raise ValueError(f"fallout_residual must be in [0, 1), got {self.fallout_residual}")
        if not 0.0 < self.slump_angle_deg < 90.0:
            raise ValueError(f"slump_angle_deg must be between 0 and 90, got {self.slump_angle_deg}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def settings_factor(self, settings: SpraySettings) -> float:
        """The mix, air and accelerator multiplier on the rebound hazard for these settings (>= 1)."""
        mix = self.dry_mix_factor if settings.mix == "dry" else 1.0
        air_off = (settings.air_pressure_bar - self.optimum_air_bar) / self.air_tolerance_bar
        air = 1.0 + self.air_penalty * min(1.0, air_off * air_off)
        acc_off = (settings.accelerator_pct - self.optimum_accelerator_pct) / self.optimum_accelerator_pct
        acc = 1.0 + self.accelerator_penalty * min(1.0, acc_off * acc_off)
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
        """The numbers :func:`ray_adhesion` needs, then the slump's, (RAY_PARAMS + 2,) float64:
        the plateau's ends (m), the near and far rise (1/m²), where the fade starts (m) and its
        reciprocal length (1/m), the reciprocal angle scale (1/degree), the overhead, floor and bare
        rock factors, the reciprocal cushion thickness (1/m; 0 for no cushion), the hazard at
        good technique for these settings; then the tangent of the slump angle and the least
        normal z of a surface that slumps (its cosine)."""
        cushion = self.cushion_thickness_m
        hazard = -math.log(1.0 - self.wall_wet_rebound) * self.settings_factor(settings)
        slump = math.radians(self.slump_angle_deg)
        return np.array([
            self.optimum_distance_m - self.plateau_half_width_m, self.optimum_distance_m + self.plateau_half_width_m,
            self.near_rise_per_m2, self.far_rise_per_m2, self.reach_m - self.fade_m, 1.0 / self.fade_m,
            1.0 / self.angle_scale_deg, self.overhead_factor, self.floor_factor,
            self.bare_rock_factor, 1.0 / cushion if cushion > 0.0 else 0.0, hazard,
            math.tan(slump), math.cos(slump),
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
        angle = math.degrees(math.acos(min(max(cos_incidence, -1.0), 1.0)))
        return ray_adhesion(self.ray_params(settings), distance_m, cos_incidence, normal_z, thickness_m, angle)


# The leading entries of AdhesionModel.ray_params that ray_adhesion reads.
RAY_PARAMS = 12


@njit(cache=True, inline="always")
def ray_adhesion(params: np.ndarray, distance: float, cos_incidence: float, normal_z: float,
                 thickness: float, angle_deg: float) -> float:
    """Share of a ray's concrete that sticks, 0..1: ``exp(-h) * W(d)`` (see the module docstring).

    params        : the first RAY_PARAMS of :meth:`AdhesionModel.ray_params` (array or tuple)
    distance      : nozzle to hit, m;  cos_incidence : cosine between the jet and the surface
    normal_z      : z of the surface's unit normal (-1 facing down, 0 a wall, 1 facing up)
    thickness     : concrete already at the hit, m
    angle_deg     : the angle whose cosine is cos_incidence, degrees (the kernels have it for
                    the step's mean angle already, so the formula takes it rather than an acos)
    """
    if cos_incidence <= 0.0:
        return 0.0
    fade = 1.0
    if distance > params[4]:
        s = (distance - params[4]) * params[5]
        if s >= 1.0:
            return 0.0
        fade = 1.0 - s * s * (3.0 - 2.0 * s)
    if distance < params[0]:
        x = params[0] - distance
        reach = 1.0 + params[2] * x * x
    elif distance > params[1]:
        x = distance - params[1]
        reach = 1.0 + params[3] * x * x
    else:
        reach = 1.0
    angle = math.exp(angle_deg * params[6])
    if normal_z < 0.0:
        orient = 1.0 + (params[7] - 1.0) * min(-normal_z, 1.0)
    else:
        orient = 1.0 + (params[8] - 1.0) * min(normal_z, 1.0)
    cushion = 1.0 + (params[9] - 1.0) * math.exp(-max(thickness, 0.0) * params[10]) if params[10] > 0.0 else 1.0
    return fade * math.exp(-params[11] * reach * angle * orient * cushion)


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
