"""The metric registry: the one list of every statistic a session reports.

Each metric has a stable name (stored in the database by the LMS, so never renamed), a unit, a
plain-words description, which direction is better, whether it can be computed per assessed
region, and the range of values it can physically take (so an instructor cannot set an
impossible threshold). The session computes them, ``simulator.rules`` evaluates them, the
admin offers them, the HUD and the reports print them. Code refers to a metric through the
module-level constants below (``metrics.ADHESION_RATIO.name``), never by retyping the string.

Statistics travel as a flat ``dict[str, float]``. A per-region value is stored under the
qualified key ``"<metric>@<region>"`` (see :func:`qualified`); the bare name is the value over
the scenario's assessed region (thickness metrics) or over the whole session (the rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from simulator.i18n import N_

Better = Literal["higher", "lower", "none"]

REGION_SEPARATOR = "@"


@dataclass(frozen=True)
class Metric:
    """One statistic of a session.

    name        : stable identifier, ``snake_case`` with the unit as suffix where it has one
    unit        : "s", "m3", "mm", "m", "deg", "ratio" (0..1), "count", "score" (-1..1)
    description : what it measures, in words a student understands
    better      : "higher", "lower" or "none" (no preferred direction)
    per_region  : whether it can be computed for a named region (``metric@region``)
    minimum, maximum : the physically possible range (inclusive); None means unbounded
    integer     : True for counts
    monotone    : True when the value can never decrease during a session (a running total
                  such as time, volume pumped or a count); the rules use it to know that a
                  "stay below" requirement, once broken, is broken for good
    """

    name: str
    unit: str
    description: str
    better: Better
    per_region: bool = False
    minimum: float | None = 0.0
    maximum: float | None = None
    integer: bool = False
    monotone: bool = False

    def check_value(self, value: float) -> None:
        """Raise ValueError when ``value`` cannot be taken by this metric (for thresholds)."""
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ValueError(f"{self.name}: a threshold must be a number, not {value!r}")
        if math.isnan(value) or math.isinf(value):
            raise ValueError(f"{self.name}: a threshold must be a finite number")
        if self.minimum is not None and value < self.minimum:
            raise ValueError(
                f"{self.name}: {value:g} {self.unit} is impossible; it is never below "
                f"{self.minimum:g} {self.unit}"
            )
        if self.maximum is not None and value > self.maximum:
            raise ValueError(
                f"{self.name}: {value:g} {self.unit} is impossible; it is never above "
                f"{self.maximum:g} {self.unit}"
            )
        if self.integer and float(value) != int(value):
            raise ValueError(f"{self.name}: a count takes whole numbers, not {value:g}")


_REGISTRY: dict[str, Metric] = {}


def _metric(*args, **kwargs) -> Metric:
    metric = Metric(*args, **kwargs)
    if metric.name in _REGISTRY:
        raise RuntimeError(f"metric {metric.name!r} registered twice")
    _REGISTRY[metric.name] = metric
    return metric


# --- time and material -------------------------------------------------------------------
TIME_S = _metric("time_s", "s", N_("Time since the session started."), "none", monotone=True)
SPRAY_TIME_S = _metric(
    "spray_time_s", "s", N_("Time with the spray on and concrete leaving the nozzle."), "none", monotone=True,
)
SPRAYED_M3 = _metric("sprayed_m3", "m3", N_("Concrete pumped out of the nozzle."), "none", monotone=True)
ADHERED_M3 = _metric("adhered_m3", "m3", N_("Concrete that stuck to the surface and stayed there."), "higher", per_region=True)
REBOUND_M3 = _metric(
    "rebound_m3", "m3", N_("Concrete that bounced off the surface and fell to the floor."), "lower", monotone=True,
)
OVERSPRAY_M3 = _metric(
    "overspray_m3", "m3",
    N_("Concrete that stuck outside the assessed region or above the target thickness."), "lower",
)
FALLOUT_M3 = _metric(
    "fallout_m3", "m3", N_("Concrete that stuck at first but sagged and fell off (too thick a layer)."), "lower",
    monotone=True,
)
ADHESION_RATIO = _metric(
    "adhesion_ratio", "ratio", N_("Share of the sprayed concrete that stayed on the surface."), "higher",
    maximum=1.0,
)
WASTE_RATIO = _metric(
    "waste_ratio", "ratio",
    N_("Share of the sprayed concrete wasted: rebound, fall-out and overspray."), "lower", maximum=1.0,
)
PUMP_MEAN_M3H = _metric(
    "pump_mean_m3h", "m3/h", N_("Mean concrete pump output while spraying."), "none", maximum=200.0,
)
ACCELERATOR_MEAN_PCT = _metric(
    # xgettext:no-python-format
    "accelerator_mean_pct", "pct", N_("Mean accelerator dosage while spraying, % of the cement mass."), "none",
    maximum=100.0,
)

# --- thickness over the assessed region ----------------------------------------------------
THICKNESS_MEAN_MM = _metric("thickness_mean_mm", "mm", N_("Area-weighted mean concrete thickness."), "none", per_region=True)
THICKNESS_MIN_MM = _metric("thickness_min_mm", "mm", N_("Thinnest concrete anywhere in the region."), "higher", per_region=True)
THICKNESS_P10_MM = _metric(
    # xgettext:no-python-format
    "thickness_p10_mm", "mm", N_("Thickness that 90 % of the region's area reaches or exceeds."), "higher",
    per_region=True,
)
THICKNESS_MAX_MM = _metric("thickness_max_mm", "mm", N_("Thickest concrete anywhere in the region."), "none", per_region=True)
THICKNESS_CV = _metric(
    "thickness_cv", "ratio", N_("Coefficient of variation of the thickness (standard deviation / mean): evenness."),
    "lower", per_region=True, maximum=None,
)
COVERAGE_RATIO = _metric(
    "coverage_ratio", "ratio", N_("Share of the region's area at or above the target thickness."), "higher",
    per_region=True, maximum=1.0,
)
OVERTHICK_RATIO = _metric(
    "overthick_ratio", "ratio", N_("Share of the region's area thicker than the target plus its tolerance."),
    "lower", per_region=True, maximum=1.0,
)
WASHED_RATIO = _metric(
    "washed_ratio", "ratio", N_("Share of the region's area washed with the water jet before spraying."),
    "higher", per_region=True, maximum=1.0,
)
CORNER_COVERAGE_RATIO = _metric(
    "corner_coverage_ratio", "ratio",
    N_("Share of the region's corners (where walls meet the face and the invert) at or above the target thickness."),
    "higher", per_region=True, maximum=1.0,
)

# --- technique ---------------------------------------------------------------------------
MEAN_DISTANCE_M = _metric("mean_distance_m", "m", N_("Mean nozzle-to-surface distance while spraying."), "none")
MEAN_ANGLE_DEG = _metric(
    "mean_angle_deg", "deg", N_("Mean angle between the jet and the surface normal while spraying (0 = perpendicular)."),
    "lower", maximum=180.0,
)
GOOD_POSE_RATIO = _metric(
    "good_pose_ratio", "ratio",
    N_("Share of spray time with the nozzle inside the distance band and the angle limit."), "higher",
    maximum=1.0,
)
BOTTOM_UP_SCORE = _metric(
    "bottom_up_score", "score",
    N_("How well the spraying rose from the wall foot to the crown (rank correlation of height with the "
    "time each patch reached target; 1 = strictly bottom-up, -1 = top-down)."),
    "higher", minimum=-1.0, maximum=1.0,
)
PATH_LENGTH_M = _metric("path_length_m", "m", N_("Distance the nozzle travelled."), "none", monotone=True)
COLLISIONS = _metric(
    "collisions", "count", N_("Times the boom ran into the rock."), "lower", integer=True, monotone=True,
)
FALLOUT_EVENTS = _metric(
    "fallout_events", "count", N_("Times a patch of concrete sagged and fell off."), "lower", integer=True,
    monotone=True,
)
BALLOONS_HIT = _metric(
    "balloons_hit", "count", N_("Targets popped with the nozzle tip (manoeuvring drills)."), "higher",
    integer=True, monotone=True,
)
SEQUENCE_ERRORS = _metric(
    "sequence_errors", "count",
    N_("Switches out of order: air, accelerator and concrete start in that order and stop in reverse."),
    "lower", integer=True, monotone=True,
)
PROCEDURE_CYCLES = _metric(
    "procedure_cycles", "count",
    N_("Complete start-up and shutdown cycles of air, accelerator and concrete made in the right order."),
    "higher", integer=True, monotone=True,
)

METRICS: tuple[Metric, ...] = tuple(_REGISTRY.values())


def get(name: str) -> Metric:
    """The metric called ``name`` (a bare name, not a qualified key); KeyError names the choices."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown metric {name!r}; known metrics: {', '.join(sorted(_REGISTRY))}") from None


def names() -> tuple[str, ...]:
    """Every registered metric name, in registry order."""
    return tuple(_REGISTRY)


def qualified(name: str, region: str | None = None) -> str:
    """The statistics key of ``name`` over ``region`` (``"coverage_ratio@left_wall"``)."""
    metric = get(name)
    if region is None:
        return name
    if not metric.per_region:
        raise ValueError(f"metric {name!r} is not computed per region")
    if not region or REGION_SEPARATOR in region:
        raise ValueError(f"bad region name {region!r}")
    return f"{name}{REGION_SEPARATOR}{region}"


def split_qualified(key: str) -> tuple[Metric, str | None]:
    """Inverse of :func:`qualified`: the metric and the region (None for the bare key)."""
    name, sep, region = key.partition(REGION_SEPARATOR)
    return get(name), (region if sep else None)
