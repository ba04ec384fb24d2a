"""The published bands the concrete model is held to, as data, and the check of a probe sweep.

One place for the figures that ``python -m simulator probe --sweep`` checks and docs/concrete.md
tabulates. A sweep row is one probe (:func:`simulator.concrete.probe.run_probe`): an orientation,
a mix, a nozzle distance, an angle off perpendicular and an existing layer (bare rock or a set
layer). Rows at good technique (the plateau of recommended distances, perpendicular) are held
to the published ranges; the others, which no source tabulates, to rules derived from them:

* rebound never falls below the same setup's at good technique, and grows (never falls) as the
  nozzle moves away from the plateau or off perpendicular;
* beyond 20° off perpendicular it is clearly higher than perpendicular;
* the dry mix rebounds 2-4 times as much as the wet wherever the dry rebound lies within the
  published ranges (up to 50 %), and never less beyond;
* a cushion of concrete rebounds less than bare rock, but never to nothing;
* no step between neighbouring rows (0.5 m, 15°) larger than MAX_STEP;
* fall-out small at good technique, and bounded from the plateau out.

Sources: [ACI506R] ACI 506R-16, *Guide to Shotcrete*; [EFNARC] EFNARC, *European Specification
for Sprayed Concrete* (1996); [MELBYE] Melbye, Dimmock & Garshol, *Sprayed Concrete for Rock
Support*; [EDVIRT] Edvirt's measured waste of shotcrete operators (novice 39 % = 20 overspray +
16 rebound + 3 fall-out; skilled 18 %).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

DRY_REBOUND = {"wall": (0.15, 0.30), "overhead": (0.25, 0.50), "floor": (0.05, 0.15)}
"""Typical dry-mix rebound at good technique, share of the sprayed volume [ACI506R]."""

WET_DIVISOR = (2.0, 4.0)
"""The wet mix rebounds this many times less than the dry [MELBYE, ACI506R]."""

PLATEAU_M = (1.0, 2.0)
"""Recommended nozzle distances, m [EFNARC, MELBYE: 1-2 m; ACI506R: 0.6-1.8 m]."""

GOOD_ANGLE_DEG = 0.0
"""Good technique is perpendicular [ACI506R, EFNARC]."""

OBLIQUE_DEG = 20.0
"""Beyond this angle off perpendicular rebound is clearly higher [DESIGN §4.2: 30-50 % reported]."""

OBLIQUE_FACTOR = 1.5
"""'Clearly higher': at least this multiple of the perpendicular rebound (calibration choice)."""

OBLIQUE_DRY_WALL = (0.30, 0.50)
"""Dry mix on a wall at 30° off perpendicular within the plateau [DESIGN §4.2, MELBYE]."""

RATIO_CEILING = 0.50
"""The dry/wet ratio is held to WET_DIVISOR where the dry rebound is at most this (the top of
the published ranges: beyond it no source gives the ratio, and both approach 100 %)."""

CUSHION_FLOOR = 0.5
"""A cushion of concrete cuts rebound, but to no less than this share of bare rock's
(calibration choice: rebound never vanishes, ACI506R's floors rebound 5 % at least)."""

MAX_STEP = 0.25
"""Largest change of rebound between neighbouring rows (DISTANCE_STEP_M apart, or
ANGLE_STEP_DEG): a quarter of the whole range (calibration choice; no measurement shows a
cliff, and a jump from 70 % to 100 % over 0.5 m at the reach is one)."""

DISTANCE_STEP_M = 0.5
ANGLE_STEP_DEG = 15.0
"""The sweep's steps; the MAX_STEP rule compares rows this far apart (a reduced sweep with
coarser steps skips it)."""

NOISE = 0.01
"""Slack on the order rules (a probe is a sampled jet: shares differ by tenths of a per cent
between seeds)."""

FALLOUT_GOOD = 0.03
"""Largest fall-out at good technique [EDVIRT: 3 % even for a novice]."""

FALLOUT_ANY = 0.10
"""Largest fall-out at the plateau's distances or farther, at any angle (calibration choice: a
50 mm layer is within every sag limit at the default dosage). Closer than the plateau the jet's
spot is narrower than the passes are apart and lays stripes beyond the sag limit, which
overhead fall: reported, not banded (no source gives a figure)."""

DISTANCES_M = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
ANGLES_DEG = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0)
LAYERS_MM = (0.0, 30.0)
ORIENTATIONS = ("wall", "overhead", "floor")
MIXES = ("wet", "dry")


def good_technique(distance_m: float, angle_deg: float) -> bool:
    """Within the plateau and perpendicular."""
    return PLATEAU_M[0] <= distance_m <= PLATEAU_M[1] and angle_deg == GOOD_ANGLE_DEG


def rebound_band(orientation: str, mix: str) -> tuple[float, float]:
    """The rebound band at good technique, shares (dry: ACI506R; wet: dry / 2-4)."""
    lo, hi = DRY_REBOUND[orientation]
    if mix == "dry":
        return lo, hi
    return lo / WET_DIVISOR[1], hi / WET_DIVISOR[0]


Key = tuple[str, str, float, float, float]
"""A row's orientation, mix, distance m, angle deg and existing layer mm."""


@dataclass
class Verdict:
    """A row's band (rebound share, lo and hi) and the rules it breaks (empty: in band)."""

    band: tuple[float, float]
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures


def _reference(rows: Mapping[Key, Mapping[str, Any]], key: Key) -> float | None:
    """The rebound of the same setup at good technique (1.5 m, perpendicular), if swept."""
    orientation, mix, _, _, layer = key
    row = rows.get((orientation, mix, 1.5, GOOD_ANGLE_DEG, layer))
    return None if row is None else row["rebound_ratio"]


def check(rows: Mapping[Key, Mapping[str, Any]], distances: Iterable[float] = DISTANCES_M,
          angles: Iterable[float] = ANGLES_DEG) -> dict[Key, Verdict]:
    """Hold each row (a probe result with rebound_ratio and fallout_ratio) to its band and to
    the rules above; rows missing for a rule (a reduced sweep) skip that rule."""
    distances, angles = sorted(distances), sorted(angles)
    verdicts: dict[Key, Verdict] = {}
    for key, row in rows.items():
        orientation, mix, distance, angle, layer = key
        rebound, fallout = row["rebound_ratio"], row["fallout_ratio"]
        good = good_technique(distance, angle)
        reference = _reference(rows, key)
        if good:
            band = rebound_band(orientation, mix)
        else:
            band = (max(reference - NOISE, 0.0) if reference is not None else 0.0, 1.0)
            if orientation == "wall" and mix == "dry" and angle == 30.0 and layer == 0.0 \
                    and PLATEAU_M[0] <= distance <= PLATEAU_M[1]:
                band = OBLIQUE_DRY_WALL
        verdict = Verdict(band)
        failures = verdict.failures
        if not band[0] <= rebound <= band[1]:
            failures.append(f"rebound {rebound:.3f} outside {band[0]:.3f}-{band[1]:.3f}")
        if angle > OBLIQUE_DEG and reference is not None and PLATEAU_M[0] <= distance <= PLATEAU_M[1] \
                and rebound < min(OBLIQUE_FACTOR * reference, 1.0) - NOISE:
            failures.append(f"not clearly above perpendicular ({rebound:.3f} < {OBLIQUE_FACTOR} x {reference:.3f})")
        if distance >= PLATEAU_M[0] and fallout > (FALLOUT_GOOD if good else FALLOUT_ANY):
            failures.append(f"fall-out {fallout:.3f} above {FALLOUT_GOOD if good else FALLOUT_ANY:.2f}")
        # dry against wet
        if mix == "dry" and (wet := rows.get((orientation, "wet", distance, angle, layer))) is not None:
            wet_rebound = wet["rebound_ratio"]
            if rebound <= RATIO_CEILING:
                ratio = rebound / wet_rebound if wet_rebound > 0 else float("inf")
                if not WET_DIVISOR[0] <= ratio <= WET_DIVISOR[1]:
                    failures.append(f"dry/wet {ratio:.2f} outside {WET_DIVISOR[0]:g}-{WET_DIVISOR[1]:g}")
            elif rebound < wet_rebound - NOISE:
                failures.append("dry below wet")
        # a cushion against bare rock
        if layer > 0 and (bare := rows.get((orientation, mix, distance, angle, 0.0))) is not None:
            bare_rebound = bare["rebound_ratio"]
            if rebound > bare_rebound + NOISE / 2 or (bare_rebound < 0.9 and rebound < CUSHION_FLOOR * bare_rebound):
                failures.append(f"on a layer {rebound:.3f} against bare {bare_rebound:.3f}")
        # neighbours in distance (away from the plateau: not less) and in angle (not less)
        index = distances.index(distance) if distance in distances else None
        if index is not None:
            for step in (-1, 1):
                j = index + step
                if not 0 <= j < len(distances):
                    continue
                other = rows.get((orientation, mix, distances[j], angle, layer))
                if other is None:
                    continue
                change = rebound - other["rebound_ratio"]
                if abs(change) > MAX_STEP and abs(distances[j] - distance) <= DISTANCE_STEP_M + 1e-9:
                    failures.append(f"step of {abs(change):.3f} from {distances[j]:g} m")
                closer_to_plateau = (step == 1 and distance < PLATEAU_M[0]) or (step == -1 and distance > PLATEAU_M[1])
                if closer_to_plateau and change < -NOISE:
                    failures.append(f"less rebound than at {distances[j]:g} m, nearer the plateau")
        if angle in angles:
            j = angles.index(angle) - 1
            if j >= 0 and (other := rows.get((orientation, mix, distance, angles[j], layer))) is not None:
                change = rebound - other["rebound_ratio"]
                if abs(change) > MAX_STEP and angle - angles[j] <= ANGLE_STEP_DEG + 1e-9:
                    failures.append(f"step of {abs(change):.3f} from {angles[j]:g}°")
                if change < -NOISE:
                    failures.append(f"less rebound than at {angles[j]:g}°")
        verdicts[key] = verdict
    return verdicts
