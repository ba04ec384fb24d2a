"""The spray jet on screen: the cone of concrete as a faint volume, and the particles as sprites.

:class:`JetPass` draws what a :class:`~simulator.render.particles.Particles` pool holds, in the
renderer's forward pass (depth tested against the scene, not writing depth, premultiplied
alpha, tone-mapped like the scene):

1. **volume** — while the jet runs, the cone the physics casts (apex at the nozzle, its
   half-angle, out to the hit point) as a translucent shell: a truncated cone of a few dozen
   triangles, widened by the nozzle's bore, whose front faces cover each pixel of the jet once.
   Each fragment integrates the concrete along its view ray through the jet analytically: the
   volume share of concrete in the jet is the pump rate over the exit speed spread by the
   Gaussian mass profile (the engine's ``jet_sigma_ratio``) across the cone, so a ray passing
   the axis at distance b, at angle θ to it, where the profile's standard deviation is σ,
   crosses ``Q / (v σ √(2π)) · exp(-b² / 2σ²) / sin θ`` metres of concrete; lumps of the
   largest aggregate, d across, dim the light behind them by ``exp(-3 / d ·`` that ``)``
   (extinction efficiency 2, the large-particle limit). The stream is dense at the nozzle and
   thins towards the rock, and a higher pump rate makes all of it denser. It fades where it
   meets the surface behind it.
2. **particles** — sorted far to near and drawn as round point sprites sized in metres: lumps
   (jet and rebound) shaded as small spheres lit from above, haze (dust, mist) as soft
   Gaussian puffs; all fade into the surface behind them (soft particles, against the
   quarter-size linear depth).
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from simulator.render import gl
from simulator.render.particles import (
    JET,
    JET_SPEED_M_S,
    LOOKS,
    NOZZLE_BORE_M,
    Particles,
)

EXTINCTION_EFFICIENCY = 2.0  # of particles much larger than the wavelength (van de Hulst 1957)
# the shell reaches past the cone's edge by this share, so the edge's soft fall-off is drawn
SHELL_MARGIN = 1.15
SHELL_SIDES = 24  # sides of the shell's polygon around the axis
SOFTNESS_M = 0.15  # particles and the volume fade over this distance in front of the surface


def jet_shell(nozzle: np.ndarray, axis: np.ndarray, half_angle_deg: float, length_m: float,
              sides: int = SHELL_SIDES) -> np.ndarray:
    """Triangles (sides * 4 * 3, 3) f4 of the shell around a jet: a truncated cone from the
    nozzle's bore to the cone's radius (times :data:`SHELL_MARGIN`) at ``length_m``, with
    both end caps, wound counter-clockwise seen from outside. Metres."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    angle = np.arange(sides + 1) * (2.0 * math.pi / sides)
    ring = np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v  # (sides + 1, 3)
    r0 = NOZZLE_BORE_M * 0.5 * SHELL_MARGIN
    r1 = r0 + SHELL_MARGIN * length_m * math.tan(math.radians(half_angle_deg))
    start = np.asarray(nozzle, dtype=np.float64)
    end = start + axis * length_m
    near, far = start + r0 * ring, end + r1 * ring
    a, b, c, d = near[:-1], near[1:], far[:-1], far[1:]
    starts = np.broadcast_to(start, a.shape)
    ends = np.broadcast_to(end, a.shape)
    # u, v, axis is right-handed, so the rings run counter-clockwise seen from the far end:
    # a, b, c turns that way seen from outside the side, starts, b, a seen from before the nozzle
    triangles = np.stack([a, b, c, b, d, c, starts, b, a, ends, c, d], axis=1)
    return triangles.reshape(-1, 3).astype(np.float32)


class JetPass:
    """GL programs and buffers that draw a Particles pool's jet (see the module docstring)."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.volume_program = gl.program(ctx, "jet_volume_vs.glsl", "jet_volume_fs.glsl")
        self.particle_program = gl.program(ctx, "particle_vs.glsl", "particle_fs.glsl")
        self._shell = ctx.buffer(reserve=SHELL_SIDES * 12 * 12, dynamic=True)
        self._shell_array = ctx.vertex_array(self.volume_program, [(self._shell, "3f", "in_position")])
        self._sprites = ctx.buffer(reserve=1 << 18, dynamic=True)
        self._sprite_array = ctx.vertex_array(
            self.particle_program,
            [(self._sprites, "3f 1f 4f 1f", "in_position", "in_size", "in_colour", "in_solid")])
        self.sprites_drawn = 0
        self.volume_drawn = False

    @staticmethod
    def _set(program: moderngl.Program, name: str, value) -> None:
        if name not in program:  # optimised out by the compiler
            return
        if isinstance(value, np.ndarray):
            program[name].write(np.ascontiguousarray(value.T, dtype=np.float32).tobytes())
        else:
            program[name].value = value

    def draw(self, particles: Particles, depth_tex: moderngl.Texture, view: np.ndarray,
             proj: np.ndarray, size: tuple[int, int], exposure: float, eye: np.ndarray) -> None:
        """Draw into the bound framebuffer (the forward pass's state: depth test on,
        premultiplied blending), its depth writes off meanwhile. ``depth_tex``: linear depth in g (0 = sky);
        view, proj (4, 4); size: the viewport, pixels; eye (3,) m."""
        depth_tex.use(0)
        # neither the volume nor the sprites write depth, or the volume's front would hide the
        # lumps inside it (moderngl keeps the depth mask on the framebuffer, not the context)
        target = self.ctx.fbo
        writes = target.depth_mask
        target.depth_mask = False
        try:
            self.volume_drawn = self._draw_volume(particles, view, proj, size, exposure, eye)
            self.sprites_drawn = self._draw_sprites(particles, view, proj, size, exposure)
        finally:
            target.depth_mask = writes

    def _draw_volume(self, particles: Particles, view: np.ndarray, proj: np.ndarray,
                     size: tuple[int, int], exposure: float, eye: np.ndarray) -> bool:
        spray = particles.spray
        if spray is None:
            return False
        axis = np.asarray(spray.jet_dir, dtype=np.float64)
        axis = axis / np.linalg.norm(axis)
        length = spray.reach_m
        if length <= 0.0:
            return False
        self._shell.write(jet_shell(spray.nozzle, axis, spray.half_angle_deg, length).tobytes())
        p = self.volume_program
        concrete_per_sigma = spray.pump_m3h / 3600.0 / (JET_SPEED_M_S * math.sqrt(2.0 * math.pi))
        values = {
            "view": view, "proj": proj, "exposure": exposure, "depth_tex": 0,
            "viewport_size": (float(size[0]), float(size[1])), "softness": SOFTNESS_M,
            "eye": tuple(map(float, eye)), "apex": tuple(map(float, spray.nozzle)),
            "axis": tuple(map(float, axis)), "jet_length": float(length),
            "tan_half": math.tan(math.radians(spray.half_angle_deg)),
            "sigma_ratio": float(spray.sigma_ratio), "bore_sigma": NOZZLE_BORE_M * 0.5 * spray.sigma_ratio,
            "extinction": 1.5 * EXTINCTION_EFFICIENCY / spray.aggregate_m * concrete_per_sigma,
            "colour": LOOKS[JET].rgb, "time_s": float(particles.time_s), "speed": JET_SPEED_M_S,
        }
        for name, value in values.items():
            self._set(p, name, value)
        self.ctx.enable(moderngl.CULL_FACE)
        self._shell_array.render(moderngl.TRIANGLES, vertices=SHELL_SIDES * 12)
        self.ctx.disable(moderngl.CULL_FACE)
        return True

    def _draw_sprites(self, particles: Particles, view: np.ndarray, proj: np.ndarray,
                      size: tuple[int, int], exposure: float) -> int:
        position, diameter, colour, solid = particles.draw_arrays()
        if len(position) == 0:
            return 0
        depth = position @ view[2, :3].astype(np.float32) + np.float32(view[2, 3])  # -depth
        order = np.argsort(depth, kind="stable")  # far (most negative) first
        data = np.hstack([position, diameter[:, None], colour, solid[:, None]])[order]
        raw = np.ascontiguousarray(data, dtype=np.float32).tobytes()
        if len(raw) > self._sprites.size:
            self._sprites.orphan(len(raw) * 2)
        self._sprites.write(raw)
        p = self.particle_program
        values = {"view": view, "proj": proj, "exposure": exposure, "depth_tex": 0,
                  "pixels_per_unit": float(proj[1, 1]) * size[1] / 2.0,
                  "viewport_size": (float(size[0]), float(size[1])), "softness": SOFTNESS_M}
        for name, value in values.items():
            self._set(p, name, value)
        self.ctx.enable(moderngl.PROGRAM_POINT_SIZE)
        self._sprite_array.render(moderngl.POINTS, vertices=len(position))
        self.ctx.disable(moderngl.PROGRAM_POINT_SIZE)
        return len(position)

