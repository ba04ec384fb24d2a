"""Visual particles: the concrete jet, rebound falling off the wall, dust and accelerator mist.

These are for the eye only; the mass balance is the concrete engine's. The system is a fixed
pool of particles simulated on the CPU with numpy (a few thousand live at most) and drawn as
soft point sprites after the shading pass. Emission follows what the session reports each
step: while spraying, drops leave the nozzle in the jet cone at the exit speed and stop at the
hit distance; a share of them, the step's rebound fraction, bounce back off the surface and fall
under gravity to the invert; dust and mist puff up around the impact and drift slowly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s², standard gravity
JET_SPEED_M_S = 25.0  # nozzle exit speed of wet-mix shotcrete, 20-30 m/s (EFNARC 1996 guidance)
JET_DROPS_PER_S = 2400.0  # drawn drops per second at full pump rate (a look, not a count)
DUST_PER_S = 60.0

JET, REBOUND, DUST, MIST = range(4)
# per kind: linear rgb (HDR), alpha, diameter (m), life (s)
_LOOK = {
    JET: ((0.55, 0.53, 0.5), 0.9, 0.025, 0.25),
    REBOUND: ((0.5, 0.48, 0.45), 0.95, 0.03, 2.0),
    DUST: ((0.45, 0.44, 0.42), 0.10, 0.5, 5.0),
    MIST: ((0.7, 0.72, 0.75), 0.07, 0.35, 2.5),
}


@dataclass(frozen=True)
class SprayView:
    """What the particles need from one simulation step.

    nozzle : (3,) m; jet_dir : (3,) unit; half_angle_deg : jet cone half-angle; spraying : trigger
    held and concrete flowing; hit_point : (3,) m or None when the jet hits nothing;
    hit_normal : (3,) unit or None; rebound_fraction : rebound / sprayed of the step, 0..1;
    flow : pump output as a share of the robot's maximum, 0..1.
    """

    nozzle: np.ndarray
    jet_dir: np.ndarray
    half_angle_deg: float
    spraying: bool
    hit_point: np.ndarray | None
    hit_normal: np.ndarray | None
    rebound_fraction: float
    flow: float = 1.0


class Particles:
    """A pool of ``capacity`` particles (module docstring); ``seed`` fixes the emission."""

    def __init__(self, capacity: int = 6000, seed: int = 0) -> None:
        self.capacity = capacity
        self.rng = np.random.default_rng(seed)
        self.position = np.zeros((capacity, 3))
        self.velocity = np.zeros((capacity, 3))
        self.age = np.zeros(capacity)
        self.life = np.zeros(capacity)  # 0 = free slot
        self.kind = np.zeros(capacity, dtype=np.int64)
        self.floor_z = 0.0
        self._carry = np.zeros(4)  # fractional particles owed per kind between steps

    @property
    def alive(self) -> np.ndarray:
        return self.life > 0.0

    def _emit(self, kind: int, count: int, position: np.ndarray, velocity: np.ndarray,
              life: np.ndarray) -> None:
        free = np.flatnonzero(self.life <= 0.0)[:count]
        if free.size == 0:
            return
        k = free.size
        self.position[free] = np.broadcast_to(position, (count, 3))[:k]
        self.velocity[free] = np.broadcast_to(velocity, (count, 3))[:k]
        self.life[free] = np.broadcast_to(life, (count,))[:k]
        self.age[free] = 0.0
        self.kind[free] = kind

    def _count(self, kind: int, rate: float, dt: float) -> int:
        self._carry[kind] += rate * dt
        whole = int(self._carry[kind])
        self._carry[kind] -= whole
        return whole

    def _cone(self, axis: np.ndarray, half_angle: float, count: int) -> np.ndarray:
        """Unit directions (count, 3) spread inside a cone around ``axis``."""
        axis = axis / np.linalg.norm(axis)
        helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        u = np.cross(axis, helper)
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        radius = np.tan(half_angle) * np.sqrt(self.rng.random(count))
        phi = self.rng.random(count) * 2 * math.pi
        d = axis + (radius * np.cos(phi))[:, None] * u + (radius * np.sin(phi))[:, None] * v
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def step(self, dt: float, spray: SprayView | None = None) -> None:
        """Advance ``dt`` seconds and emit for the current spray state (None: nothing sprays)."""
        live = self.alive
        self.age[live] += dt
        falling = live & (self.kind == REBOUND)
        self.velocity[falling] += GRAVITY * dt
        drifting = live & ((self.kind == DUST) | (self.kind == MIST))
        self.velocity[drifting] *= math.exp(-1.5 * dt)  # air drag on fine dust
        self.velocity[drifting, 2] += 0.05 * dt
        self.position[live] += self.velocity[live] * dt
        landed = falling & (self.position[:, 2] <= self.floor_z)
        self.life[landed] = 0.0
        self.life[self.age >= self.life] = 0.0
        if spray is None or not spray.spraying:
            return
        nozzle = np.asarray(spray.nozzle, dtype=np.float64)
        jet_dir = np.asarray(spray.jet_dir, dtype=np.float64)
        half_angle = math.radians(spray.half_angle_deg)
        n = self._count(JET, JET_DROPS_PER_S * spray.flow, dt)
        if n:
            dirs = self._cone(jet_dir, half_angle, n)
            reach = (np.linalg.norm(np.asarray(spray.hit_point) - nozzle)
                     if spray.hit_point is not None else 6.0)
            start = self.rng.random(n) * JET_SPEED_M_S * dt  # spread along the step's path
            self._emit(JET, n, nozzle + dirs * start[:, None], dirs * JET_SPEED_M_S,
                       np.maximum(reach - start, 0.01) / JET_SPEED_M_S)
        if spray.hit_point is None:
            return
        hit = np.asarray(spray.hit_point, dtype=np.float64)
        normal = (np.asarray(spray.hit_normal, dtype=np.float64) if spray.hit_normal is not None
                  else -jet_dir)
        n = self._count(REBOUND, JET_DROPS_PER_S * 0.25 * spray.flow * spray.rebound_fraction, dt)
        if n:
            dirs = self._cone(normal, math.radians(60.0), n)
            speed = 1.5 + 3.5 * self.rng.random(n)
            self._emit(REBOUND, n, hit + normal * 0.02, dirs * speed[:, None], np.full(n, 3.0))
        for kind, scale in ((DUST, 1.0), (MIST, 0.6)):
            n = self._count(kind, DUST_PER_S * scale * spray.flow, dt)
            if n:
                offset = self.rng.normal(scale=0.25, size=(n, 3)) + normal * 0.3
                velocity = self.rng.normal(scale=0.4, size=(n, 3)) + normal * 0.4
                life = _LOOK[kind][3] * (0.6 + 0.8 * self.rng.random(n))
                self._emit(kind, n, hit + offset, velocity, life)

    def draw_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Live particles for drawing: positions (k, 3) f4 m, diameters (k,) f4 m, rgba (k, 4) f4."""
        live = np.flatnonzero(self.alive)
        kinds = self.kind[live]
        colour = np.empty((live.size, 4), dtype=np.float32)
        size = np.empty(live.size, dtype=np.float32)
        fade = 1.0 - np.clip(self.age[live] / np.maximum(self.life[live], 1e-6), 0.0, 1.0)
        for kind, (rgb, alpha, diameter, _) in _LOOK.items():
            mask = kinds == kind
            colour[mask, :3] = rgb
            grow = 1.0 + 2.0 * (1.0 - fade[mask]) if kind in (DUST, MIST) else 1.0
            size[mask] = diameter * grow
            colour[mask, 3] = alpha * (fade[mask] if kind in (DUST, MIST) else 1.0)
        return self.position[live].astype(np.float32), size, colour
