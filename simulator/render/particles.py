"""Visual particles: the concrete jet, rebound splashing back off the rock, the dust at the impact.

These are for the eye only; the mass balance is the concrete engine's, and nothing here feeds
back into it (the pool has its own seeded generator). The system is a fixed pool of particles
simulated on the CPU with numpy (a few thousand live) and drawn by :mod:`simulator.render.jet`
as soft round sprites, with the jet's cone as a translucent volume. Emission follows what the
session reports each step (:class:`SprayView`):

* **jet** — lumps of concrete leave the nozzle at the exit speed, spread over the cone the
  physics casts (its half-angle, and radially by the same truncated Gaussian as the concrete's
  mass), and stop at the hit distance. One drawn lump stands for a sphere of the mix's largest
  aggregate (:data:`AGGREGATE_M` unless the SprayView says otherwise), so their number follows
  the pump rate (m³/h) over that sphere's volume; they are drawn that aggregate in its coat of
  paste across (:data:`PASTE_COAT`), growing with the pump rate as its cube root (a thicker
  stream of the same mix).
* **rebound** — from the hit point, at the rate of the concrete the model says bounced off the
  rock this step (its rebound less what missed the rock or hit its back), lumps splash back
  off the surface around the reflected jet and fall under gravity to the invert.
* **dust** — a haze of cement dust and accelerator mist puffs up around the impact at a rate
  following the pump rate, swells, drifts and fades in and out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s², standard gravity
JET_SPEED_M_S = 25.0  # nozzle exit speed of wet-mix shotcrete, 20-30 m/s (EFNARC 1996 guidance)
AGGREGATE_M = 0.008  # largest aggregate of a wet mix, m (EFNARC 1996: wet mix 0-8 mm)
# sprayed mixes take aggregate up to 16 mm (EFNARC 1996: maximum aggregate 8-16 mm); a bound
# of twice that, m, catches an aggregate given in millimetres
MAX_AGGREGATE_M = 0.032
# a drawn rebound lump stands for this many jet lumps of rebound (a look: rebound is mostly
# coarse aggregate, and a few hundred lumps in the air read as a splash without filling the pool)
REBOUND_LUMPS = 15.0
# a lump is drawn as its aggregate in a coat of paste, this many times the aggregate across
# (a look: the cement paste wets and clings to the stone; jet lumps carry a thin coat, rebound
# lumps the thicker clods that splash off)
PASTE_COAT = {"jet": 1.75, "rebound": 2.5}
REFERENCE_PUMP_M3H = 20.0  # the pump rate the looks below are given for (SpraySettings' default)
NOZZLE_BORE_M = 0.05  # exit diameter of a wet-mix nozzle, 50-65 mm (Normet Spraymec nozzle data)
DUST_PER_S = 40.0  # dust puffs a second at the reference pump rate (a look)
NO_HIT_REACH_M = 6.0  # a jet that hits nothing is drawn this far
DUST_DRAG_PER_S = 1.5  # fine dust loses its speed in the air at this rate, 1/s (a look)
DUST_LIFT_M_S2 = 0.05  # and rises slowly in the tunnel's air (a look)

JET, REBOUND, DUST, MIST = range(4)


@dataclass(frozen=True)
class Look:
    """How a kind is drawn: linear rgb (HDR), alpha, diameter (m; a lump's at the reference pump
    rate and aggregate), life (s), solid (1: a lump, shaded round with a firm edge; 0: a soft
    haze)."""

    rgb: tuple[float, float, float]
    alpha: float
    diameter_m: float
    life_s: float
    solid: float


LOOKS = {
    JET: Look((0.075, 0.07, 0.062), 0.9, PASTE_COAT["jet"] * AGGREGATE_M, 0.25, 1.0),
    REBOUND: Look((0.07, 0.065, 0.057), 1.0, PASTE_COAT["rebound"] * AGGREGATE_M, 2.0, 1.0),
    DUST: Look((0.30, 0.29, 0.27), 0.16, 0.45, 4.0, 0.0),
    MIST: Look((0.36, 0.37, 0.38), 0.10, 0.3, 2.0, 0.0),
}


@dataclass(frozen=True)
class SprayView:
    """What the particles need from one simulation step.

    nozzle : (3,) m; jet_dir : (3,) unit; half_angle_deg : the jet cone's half-angle the
    physics casts, degrees; spraying : trigger held and concrete flowing; hit_point : (3,) m or
    None when the jet's axis hits nothing; hit_normal : (3,) unit or None (then -jet_dir);
    rebound_fraction : share of the step's concrete that bounced off the rock, 0..1;
    pump_m3h : pump rate, m³/h; sigma_ratio : the jet's Gaussian mass profile, its standard
    deviation as a share of the cone radius (SpraySettings.jet_sigma_ratio); aggregate_m : the
    mix's largest aggregate, m (0 < aggregate_m <= 0.032).
    """

    nozzle: np.ndarray
    jet_dir: np.ndarray
    half_angle_deg: float
    spraying: bool
    hit_point: np.ndarray | None
    hit_normal: np.ndarray | None
    rebound_fraction: float
    pump_m3h: float = REFERENCE_PUMP_M3H
    sigma_ratio: float = 0.5
    aggregate_m: float = AGGREGATE_M

    def __post_init__(self) -> None:
        if not 0.0 < self.aggregate_m <= MAX_AGGREGATE_M:
            raise ValueError(f"aggregate_m must be in (0, {MAX_AGGREGATE_M:g}] m, got {self.aggregate_m!r}")

    @property
    def lump_m3(self) -> float:
        """Concrete one drawn jet lump stands for: a sphere of the largest aggregate, m³ (with
        8 mm, 20 m³/h draws about 20,000 lumps a second, 1,200 in flight over 1.5 m)."""
        return math.pi / 6.0 * self.aggregate_m ** 3

    @property
    def reach_m(self) -> float:
        """Nozzle to hit point, m (:data:`NO_HIT_REACH_M` when the jet hits nothing)."""
        if self.hit_point is None:
            return NO_HIT_REACH_M
        return float(np.linalg.norm(np.asarray(self.hit_point, dtype=np.float64)
                                    - np.asarray(self.nozzle, dtype=np.float64)))


def lump_scale(pump_m3h: float, aggregate_m: float = AGGREGATE_M) -> float:
    """Drawn size of the jet's and the rebound's lumps relative to their looks' (the reference
    pump rate and aggregate)."""
    return (max(pump_m3h, 0.0) / REFERENCE_PUMP_M3H) ** (1.0 / 3.0) * aggregate_m / AGGREGATE_M


class Particles:
    """A pool of ``capacity`` particles (module docstring); ``seed`` fixes the emission.

    ``spray`` is the latest SprayView while the jet runs (None when it does not), ``time_s``
    the time simulated so far; the renderer draws the jet's volume from them.
    """

    def __init__(self, capacity: int = 8000, seed: int = 0) -> None:
        self.capacity = capacity
        self.rng = np.random.default_rng(seed)
        self.position = np.zeros((capacity, 3))
        self.velocity = np.zeros((capacity, 3))
        self.age = np.zeros(capacity)
        self.life = np.zeros(capacity)  # 0 = free slot
        self.kind = np.zeros(capacity, dtype=np.int64)
        self.scale = np.ones(capacity)  # drawn size relative to the kind's look
        self.floor_z = 0.0
        self.spray: SprayView | None = None
        self.time_s = 0.0
        self._carry = np.zeros(4)  # fractional particles owed per kind between steps

    @property
    def alive(self) -> np.ndarray:
        return self.life > 0.0

    def count(self, kind: int) -> int:
        """Live particles of ``kind`` (JET, REBOUND, DUST or MIST)."""
        return int(np.count_nonzero(self.alive & (self.kind == kind)))

    def _emit(self, kind: int, count: int, position: np.ndarray, velocity: np.ndarray,
              life: np.ndarray, scale: float = 1.0) -> None:
        free = np.flatnonzero(self.life <= 0.0)[:count]
        if free.size == 0:
            return
        k = free.size
        self.position[free] = np.broadcast_to(position, (count, 3))[:k]
        self.velocity[free] = np.broadcast_to(velocity, (count, 3))[:k]
        self.life[free] = np.broadcast_to(life, (count,))[:k]
        self.age[free] = 0.0
        self.kind[free] = kind
        self.scale[free] = scale

    def _count(self, kind: int, rate: float, dt: float) -> int:
        self._carry[kind] += rate * dt
        whole = int(self._carry[kind])
        self._carry[kind] -= whole
        return whole

    def _cone(self, axis: np.ndarray, half_angle: float, count: int,
              sigma_ratio: float | None = None) -> np.ndarray:
        """Unit directions (count, 3) inside a cone around ``axis``: evenly over its disc, or
        with ``sigma_ratio`` by a Gaussian of that share of the cone's radius, truncated at it."""
        axis = axis / np.linalg.norm(axis)
        helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        u = np.cross(axis, helper)
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        draw = self.rng.random(count)
        if sigma_ratio is None:
            share = np.sqrt(draw)
        else:  # inverse of the truncated Rayleigh distribution of the distance from the axis
            s2 = 2.0 * sigma_ratio ** 2
            share = np.sqrt(-s2 * np.log1p(-draw * (1.0 - math.exp(-1.0 / s2))))
        radius = np.tan(half_angle) * share
        phi = self.rng.random(count) * 2 * math.pi
        d = axis + (radius * np.cos(phi))[:, None] * u + (radius * np.sin(phi))[:, None] * v
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def step(self, dt: float, spray: SprayView | None = None) -> None:
        """Advance ``dt`` seconds and emit for the current spray state (None: nothing sprays)."""
        self.time_s += dt
        live = self.alive
        self.age[live] += dt
        falling = live & (self.kind == REBOUND)
        self.velocity[falling] += GRAVITY * dt
        drifting = live & ((self.kind == DUST) | (self.kind == MIST))
        self.velocity[drifting] *= math.exp(-DUST_DRAG_PER_S * dt)
        self.velocity[drifting, 2] += DUST_LIFT_M_S2 * dt
        self.position[live] += self.velocity[live] * dt
        landed = falling & (self.position[:, 2] <= self.floor_z)
        self.life[landed] = 0.0
        self.life[self.age >= self.life] = 0.0
        if spray is None or not spray.spraying or spray.pump_m3h <= 0.0:
            self.spray = None
            return
        self.spray = spray
        flow_m3s = spray.pump_m3h / 3600.0
        scale = lump_scale(spray.pump_m3h, spray.aggregate_m)
        nozzle = np.asarray(spray.nozzle, dtype=np.float64)
        jet_dir = np.asarray(spray.jet_dir, dtype=np.float64)
        jet_dir = jet_dir / np.linalg.norm(jet_dir)
        half_angle = math.radians(spray.half_angle_deg)
        n = self._count(JET, flow_m3s / spray.lump_m3, dt)
        if n:
            dirs = self._cone(jet_dir, half_angle, n, spray.sigma_ratio)
            reach = spray.reach_m
            start = self.rng.random(n) * JET_SPEED_M_S * dt  # spread along the step's path
            self._emit(JET, n, nozzle + dirs * start[:, None], dirs * JET_SPEED_M_S,
                       np.maximum(reach - start, 0.01) / JET_SPEED_M_S, scale)
        if spray.hit_point is None:
            return
        hit = np.asarray(spray.hit_point, dtype=np.float64)
        normal = (np.asarray(spray.hit_normal, dtype=np.float64) if spray.hit_normal is not None
                  else -jet_dir)
        normal = normal / np.linalg.norm(normal)
        rebound = min(max(spray.rebound_fraction, 0.0), 1.0)
        n = self._count(REBOUND, flow_m3s * rebound / (REBOUND_LUMPS * spray.lump_m3), dt)
        if n:
            # around the jet mirrored in the surface, widely: lumps glance off the rock
            mirrored = jet_dir - 2.0 * (jet_dir @ normal) * normal
            axis = mirrored + normal
            dirs = self._cone(axis, math.radians(55.0), n)
            dirs = dirs + np.maximum(0.1 - dirs @ normal, 0.0)[:, None] * normal  # never into the rock
            dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
            speed = 1.5 + 3.5 * self.rng.random(n)
            jitter = self.rng.normal(scale=0.04, size=(n, 3))
            jitter -= (jitter @ normal)[:, None] * normal
            self._emit(REBOUND, n, hit + normal * 0.03 + jitter, dirs * speed[:, None],
                       LOOKS[REBOUND].life_s * (0.6 + 0.4 * self.rng.random(n)), scale)
        for kind, share in ((DUST, 1.0), (MIST, 0.5)):
            n = self._count(kind, DUST_PER_S * share * spray.pump_m3h / REFERENCE_PUMP_M3H, dt)
            if n:
                offset = self.rng.normal(scale=0.15, size=(n, 3)) + normal * 0.2
                velocity = self.rng.normal(scale=0.35, size=(n, 3)) + normal * 0.5
                life = LOOKS[kind].life_s * (0.6 + 0.8 * self.rng.random(n))
                self._emit(kind, n, hit + offset, velocity, life)

    def draw_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Live particles for drawing: positions (k, 3) f4 m, diameters (k,) f4 m, rgba (k, 4)
        f4 (linear rgb, alpha) and solidity (k,) f4 (1 lump, 0 haze)."""
        live = np.flatnonzero(self.alive)
        kinds = self.kind[live]
        colour = np.empty((live.size, 4), dtype=np.float32)
        size = np.empty(live.size, dtype=np.float32)
        solid = np.empty(live.size, dtype=np.float32)
        age = np.clip(self.age[live] / np.maximum(self.life[live], 1e-6), 0.0, 1.0)
        for kind, look in LOOKS.items():
            mask = kinds == kind
            colour[mask, :3] = look.rgb
            solid[mask] = look.solid
            if look.solid:
                size[mask] = look.diameter_m * self.scale[live[mask]]
                colour[mask, 3] = look.alpha
            else:  # a puff swells to three times its size, fading in quickly and out slowly
                size[mask] = look.diameter_m * (1.0 + 2.0 * np.sqrt(age[mask]))
                colour[mask, 3] = look.alpha * np.minimum(age[mask] * 8.0, 1.0) * (1.0 - age[mask]) ** 2
        return self.position[live].astype(np.float32), size, colour, solid
