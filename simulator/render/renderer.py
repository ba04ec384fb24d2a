"""The deferred renderer: G-buffer, variance shadows, SSAO, lighting, HDR, AA, forward effects, HUD.

One frame, per eye:

1. **shadows** — each shadow-casting spot light renders distance moments of the surface and the
   robot into its tile of a shadow atlas, blurred (variance shadow maps give soft edges). A tile
   is re-rendered when its light or the robot moved (while they move, the tiles take turns and
   each is at most ``shadow_lag_frames`` behind), and for concrete growing inside its cone at
   most every ``shadow_refresh_frames`` frames.
2. **geometry** — the visible segments (frustum-culled, coarser levels of detail far away) and
   the robot's parts into a one-target G-buffer (RGBA8: octahedral normal and a 16-bit coat
   code — thickness and assessed region, or "part") and the depth buffer, which later passes
   read as linear depth; a part's code also says which of the frame's paints it has.
   Texturing is left to the shading pass, which shades each pixel once (millions of tiny
   triangles would shade pixels many times over), so this pass costs about what a bare
   forward pass does.
3. **occlusion** at a quarter of the width and height: SSAO, its linear depth, the shadow
   visibility of the first two shadow casters, and (a second target) the geometric edges.
4. **light** at half size: all spot lights diffuse + specular on the G-buffer's normal with the
   shadow visibility, and ambient times the SSAO (occlusion and shadows blurred depth-aware),
   summed without the material into one target (the diffuse sum and the specular sum's
   luminance); one program per count of lights and shadow casters.
5. **shade** — one full-screen pass: material (triplanar rock and concrete on two planes, bump
   relief, the thickness overlay when shown; parts' paint) times the light (one bilinear tap),
   dust haze by depth, in HDR, tone-mapped (ACES) to display colours, with the luma in alpha.
6. **forward** — emissive overlays (path thread, targets, aim ring) and soft particles, depth
   tested against the scene, tone-mapped like it and blended on top.
7. **post** — the image copied into the output viewport, then FXAA-style edge-detect
   anti-aliasing on the pixels near geometric edges (marked in the output's depth buffer).
8. **HUD** panels on top.

Stereo modes render two eyes (see :mod:`simulator.render.stereo`). The output is an offscreen
RGBA8 framebuffer (headless) or, with ``Renderer.render(frame, screen=...)``, a window's.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import moderngl
import numpy as np

from simulator.render import gl, overlays
from simulator.render.camera import Camera, frustum_planes
from simulator.render.hud import Hud, HudState
from simulator.render.jet import JetPass
from simulator.render.lights import SpotLight
from simulator.render.particles import Particles
from simulator.render.stereo import (
    DEFAULT_EYE_SEPARATION_M,
    DEFAULT_FOCAL_M,
    StereoMode,
    eye_viewports,
)
from simulator.render.surface_gpu import SurfaceBuffers
from simulator.render.textures import CONCRETE_TINT, ROCK_TINT, TILE_M, material_texture

MAX_LIGHTS = 8
PART_PAINTS = 64  # distinct part paints a frame can show (common.glsl's PART_PAINTS)
MAX_SHADOWED = 4
SHADOW_MIN_LEVEL = 2  # finest level of detail drawn into the shadow maps
FULL_COVER_M = 0.01  # concrete thicker than 10 mm hides the rock texture completely
# geometric edges for the anti-aliasing: where the inverse depth's second difference between
# quarter-size texels (4 pixels apart) exceeds this fraction of it; zero across any plane, so
# only silhouettes and creases pass (5 % flags about 2 % of the texels of the drift's view)
EDGE_CURVATURE = 0.05
# pixels around a marked texel that the anti-aliasing works on, in quarter-size texels a
# side: 3 reaches one texel past it each way, as far as a bilinear tap of the marks would
EDGE_MARK_POINT = 3.0
# shadow slots whose visibility the occlusion pass computes at a quarter of the size (the
# variance shadows are soft; its target has room for two), the others the lighting pass
QUARTER_SHADOWS = 2


@dataclass(frozen=True)
class Part:
    """A solid piece of the robot (or any prop) for the G-buffer and the shadows.

    shape : "box" (unit cube centred on the origin), "cylinder" (unit diameter and length,
    along z, centred), "sphere" (unit diameter) or the name of ``mesh``; model : (4, 4) world
    transform including the scale, metres; colour : linear rgb albedo; specular : 0..1;
    mesh : (t, 6) float32 position and normal of each triangle corner (counter-clockwise seen
    from outside) in the unit shape's frame, for a shape of its own: the renderer keeps it
    under ``shape`` from its first frame on, so one name is one mesh.
    """

    shape: str
    model: np.ndarray
    colour: tuple[float, float, float] = (0.8, 0.6, 0.1)
    specular: float = 0.3
    mesh: np.ndarray | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Target:
    """A drill target (balloon): centre (3,) metres, radius metres, linear rgb."""

    centre: tuple[float, float, float]
    radius: float = 0.3
    colour: tuple[float, float, float] = (0.9, 0.1, 0.1)


@dataclass
class Frame:
    """What to draw in one frame.

    path : (k, 3) nozzle positions, metres, oldest first (the thread), or None;
    aim : (hit point (3,), surface normal (3,), potential adhesion 0..1) or None;
    target_thickness_m / tolerance : the overlay's green band is target .. target*(1+tolerance).
    """

    camera: Camera
    lights: Sequence[SpotLight] = ()
    parts: Sequence[Part] = ()
    path: np.ndarray | None = None
    targets: Sequence[Target] = ()
    aim: tuple[np.ndarray, np.ndarray, float] | None = None
    particles: Particles | None = None
    hud: HudState | None = None
    overlay: bool = False
    overlay_assessed_only: bool = True
    target_thickness_m: float = 0.05
    tolerance: float = 0.2
    stereo: StereoMode = StereoMode.MONO
    eye_separation_m: float = DEFAULT_EYE_SEPARATION_M
    focal_m: float = DEFAULT_FOCAL_M


@dataclass(frozen=True)
class RenderSettings:
    """Quality switches. ``exposure`` scales HDR before tone mapping; haze is the dust in the air."""

    shadows: bool = True
    shadow_size: int = 384
    # a shadow map whose light has not moved is redrawn for growing concrete at most this
    # often (frames); concrete grows millimetres a second, the shadow does not visibly change
    shadow_refresh_frames: int = 15
    # while the boom moves, a shadow map may be this many frames behind its lamp (the maps
    # then take turns: with two lamps one is redrawn per frame); 0 redraws every moved map
    shadow_lag_frames: int = 1
    ssao: bool = True
    ssao_samples: int = 8
    # SSAO and the light are computed at these fractions of the eye's width and height: the
    # ambient term SSAO darkens is small next to the lamps, and soft shadows and spot cones
    # change slowly across the screen (the shading pass upsamples them depth-aware)
    ssao_scale: float = 0.25
    light_scale: float = 0.5
    ssao_radius_m: float = 0.6
    fxaa: bool = True
    exposure: float = 1.6
    ambient: tuple[float, float, float] = (0.035, 0.037, 0.04)
    # light reaching the robot's parts off the lamp-lit rock around them (light_fs.glsl),
    # linear rgb in the lamps' units: an estimate, not measured: the rock's reflectance (about
    # 0.3) times the lamps' irradiance on it (about 1.5) times the half of a part's view that
    # is lit rock, a little warm like the lamps
    part_bounce: tuple[float, float, float] = (0.24, 0.22, 0.2)
    haze_colour: tuple[float, float, float] = (0.012, 0.012, 0.013)
    haze_density: float = 0.02
    overlay_strength: float = 0.75
    lod_distances: tuple[float, float] = (8.0, 16.0)  # metres: LOD 1 beyond, LOD 2 beyond


@dataclass
class FrameStats:
    """What the last frame drew (summed over the eyes)."""

    triangles: int = 0
    draw_calls: int = 0
    segments_drawn: int = 0
    vertices_uploaded: int = 0
    shadow_tiles_rendered: int = 0
    pass_ms: dict[str, float] = field(default_factory=dict)  # ms per pass, when profiling


@dataclass(frozen=True)
class _ShadowMap:
    """What one atlas tile holds: the pose it was drawn for (the lamp and the parts' poses),
    the geometry (segments seen and their versions), the frame number and the lamp."""

    pose: tuple
    geometry: tuple
    frame: int
    light: SpotLight


@dataclass
class _Targets:
    """Per-eye-size render targets.

    gbuffer (RGBA8): normal facing the eye, coat code (see common.glsl; a part's names its
    paint); depth: the depth buffer, also read as linear depth; at reduced sizes,
    occlusion (RGBA16F): ambient occlusion, linear depth and the visibility of two shadow slots,
    edges (R8): geometric edge marks, light (RGBA16F): the diffuse light
    and the specular light's luminance; colour (RGBA8): the shaded, tone-mapped image and its
    luma.
    """

    size: tuple[int, int]
    gbuffer: moderngl.Texture
    depth: moderngl.Texture
    surface_fbo: moderngl.Framebuffer
    occlusion: moderngl.Texture
    edges: moderngl.Texture
    occlusion_fbo: moderngl.Framebuffer
    light: moderngl.Texture
    light_fbo: moderngl.Framebuffer
    colour: moderngl.Texture
    colour_fbo: moderngl.Framebuffer
    colour_only_fbo: moderngl.Framebuffer
    eye_images: list[moderngl.Texture] = field(default_factory=list)
    eye_fbos: list[moderngl.Framebuffer] = field(default_factory=list)


def _mat(m: np.ndarray) -> bytes:
    return np.asarray(m, dtype=np.float32).T.tobytes()  # GL wants column-major


def _box() -> np.ndarray:
    """Unit cube (36, 6): position and normal per vertex."""
    rows = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            u, v = np.roll(np.eye(3), -axis - 1, axis=0)[:2]
            c = n * 0.5
            quad = [c - u / 2 - v / 2, c + u / 2 - v / 2, c + u / 2 + v / 2, c - u / 2 + v / 2]
            order = [0, 1, 2, 0, 2, 3] if sign > 0 else [0, 2, 1, 0, 3, 2]
            rows += [np.concatenate([quad[i], n]) for i in order]
    return np.array(rows, dtype=np.float32)


def _cylinder(sides: int = 16) -> np.ndarray:
    """Unit cylinder (diameter 1, length 1 along z, centred) (t, 6): position and normal."""
    angle = np.linspace(0.0, 2 * math.pi, sides + 1)
    ring = np.stack([np.cos(angle) * 0.5, np.sin(angle) * 0.5], axis=1)
    rows = []
    for i in range(sides):
        (x0, y0), (x1, y1) = ring[i], ring[i + 1]
        n0, n1 = np.array([x0, y0, 0.0]) * 2, np.array([x1, y1, 0.0]) * 2
        a, b = np.array([x0, y0, -0.5]), np.array([x1, y1, -0.5])
        c, d = np.array([x1, y1, 0.5]), np.array([x0, y0, 0.5])
        rows += [np.r_[a, n0], np.r_[b, n1], np.r_[c, n1], np.r_[a, n0], np.r_[c, n1], np.r_[d, n0]]
        top, bottom = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])
        rows += [np.r_[0, 0, 0.5, top], np.r_[d, top], np.r_[c, top]]
        rows += [np.r_[0, 0, -0.5, bottom], np.r_[b, bottom], np.r_[a, bottom]]
    return np.array(rows, dtype=np.float32)


def _cone_in_view(light: SpotLight, planes: np.ndarray) -> bool:
    """Whether the bounding sphere of ``light``'s cone touches the frustum ``planes`` (6, 4)."""
    direction = np.asarray(light.direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    angle = math.radians(min(light.outer_deg, 89.0))
    if angle > math.pi / 4:
        centre = np.asarray(light.position) + direction * light.range_m * math.cos(angle)
        radius = light.range_m * math.sin(angle)
    else:
        half = light.range_m / (2 * math.cos(angle))
        centre, radius = np.asarray(light.position) + direction * half, half
    return bool(np.all(planes[:, :3] @ centre + planes[:, 3] >= -radius))


def _tone_map(hdr: np.ndarray, exposure: float) -> np.ndarray:
    """common.glsl's tone_map on the CPU (display colour of an HDR linear rgb)."""
    x = hdr * exposure
    return np.sqrt(np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0))


def _ball() -> np.ndarray:
    """Unit-diameter sphere (t, 6): position and normal per vertex."""
    verts, faces = overlays.UNIT_SPHERE
    corners = verts[faces.ravel()]
    return np.hstack([corners * 0.5, corners]).astype(np.float32)


class Renderer:
    """Draws :class:`Frame` objects of one environment (module docstring).

    ctx : a moderngl context (headless from :func:`simulator.render.gl.headless_context` or a
    window's); size : output (width, height) in pixels.
    """

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int],
                 settings: RenderSettings = RenderSettings()) -> None:
        self.ctx = ctx
        self.settings = settings
        self.size = (int(size[0]), int(size[1]))
        self.surface: SurfaceBuffers | None = None
        self.stats = FrameStats()
        self.profile = False  # set True to time each pass (see _timed) into stats.pass_ms
        self.hud = Hud()
        self._targets: dict[tuple[int, int], _Targets] = {}
        self._panel_textures: dict[str, tuple[tuple, moderngl.Texture]] = {}
        self._shadow_maps: list[_ShadowMap | None] = [None] * MAX_SHADOWED
        self._shadow_tiles: dict[int, tuple[int, SpotLight]] = {}
        self._frame = 0
        self._build_programs()
        self._build_textures()
        self._build_shadow_atlas()
        self._build_parts()
        self._part_palette = np.zeros((1, 4), np.float32)
        self.output_colour = ctx.texture(self.size, 4)
        self.output_depth = ctx.depth_renderbuffer(self.size)
        self.output = ctx.framebuffer([self.output_colour], self.output_depth)
        self.output_right_colour = ctx.texture(self.size, 4)
        self.output_right = ctx.framebuffer([self.output_right_colour],
                                            ctx.depth_renderbuffer(self.size))
        self._dynamic = ctx.buffer(reserve=1 << 20, dynamic=True)
        self._emissive_array = ctx.vertex_array(
            self.programs["emissive"], [(self._dynamic, "3f 4f", "in_position", "in_colour")])
        self.jet = JetPass(ctx)
        gl.check_errors(ctx, "renderer set-up")

    # --- set-up -----------------------------------------------------------------------------
    def _build_programs(self) -> None:
        ctx, s = self.ctx, self.settings
        fs = "fullscreen_vs.glsl"
        self.programs = {
            "surface": gl.program(ctx, "surface_vs.glsl", "surface_fs.glsl"),
            "part": gl.program(ctx, "part_vs.glsl", "part_fs.glsl"),
            "shadow": gl.program(ctx, "shadow_vs.glsl", "shadow_fs.glsl"),
            "shadow_part": gl.program(ctx, "shadow_part_vs.glsl", "shadow_fs.glsl"),
            "blur": gl.program(ctx, fs, "blur_fs.glsl"),
            "post": gl.program(ctx, fs, "post_fs.glsl", {"FXAA": 1}),
            "copy": gl.program(ctx, fs, "post_fs.glsl", {"FXAA": 0}),
            "anaglyph": gl.program(ctx, fs, "anaglyph_fs.glsl"),
            "emissive": gl.program(ctx, "emissive_vs.glsl", "emissive_fs.glsl"),
            "overlay": gl.program(ctx, "overlay_vs.glsl", "overlay_fs.glsl"),
            "bare": gl.program(ctx, "bare_vs.glsl", "bare_fs.glsl"),
            "edge_mark": gl.program(ctx, "edge_mark_vs.glsl", "edge_mark_fs.glsl"),
        }
        self._fullscreen = {name: ctx.vertex_array(self.programs[name], [])
                            for name in ("blur", "post", "copy",
                                         "anaglyph", "overlay", "edge_mark")}
        if not s.ssao:
            return
        rng = np.random.default_rng(7)
        kernel = rng.normal(size=(s.ssao_samples, 3))
        kernel[:, 2] = np.abs(kernel[:, 2]) + 0.15  # keep samples off the tangent plane
        kernel /= np.linalg.norm(kernel, axis=1, keepdims=True)
        scale = np.linspace(0.15, 1.0, s.ssao_samples) ** 2  # denser near the centre
        self._ssao_kernel = (kernel * scale[:, None]).astype(np.float32)

    def _build_textures(self) -> None:
        pixels = material_texture()
        texture = self.ctx.texture(pixels.shape[1::-1], 4, pixels.tobytes())
        texture.build_mipmaps()
        texture.filter = (moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)
        texture.repeat_x = texture.repeat_y = True
        self.material_texture = texture

    def _build_shadow_atlas(self) -> None:
        size = self.settings.shadow_size
        atlas = (2 * size, 2 * size)
        self.shadow_atlas = self.ctx.texture(atlas, 2, dtype="f4")
        self.shadow_atlas.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.shadow_atlas.repeat_x = self.shadow_atlas.repeat_y = False
        self._shadow_depth = self.ctx.depth_renderbuffer(atlas)
        self._shadow_fbo = self.ctx.framebuffer([self.shadow_atlas], self._shadow_depth)
        self._shadow_scratch = self.ctx.texture(atlas, 2, dtype="f4")
        self._shadow_scratch.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._shadow_scratch_fbo = self.ctx.framebuffer([self._shadow_scratch])
        self._shadow_fbo.clear(1.0, 1.0, 0.0, 0.0)

    def _build_parts(self) -> None:
        # one instance buffer per shape: GL 3.3 draws cannot start at an instance offset
        self._part_meshes = {}
        self._instances = {}
        for shape, rows in (("box", _box()), ("cylinder", _cylinder()), ("sphere", _ball())):
            self._part_meshes[shape] = (self.ctx.buffer(rows.tobytes()), len(rows))
            self._instances[shape] = self.ctx.buffer(reserve=16 * 1024, dynamic=True)
        self._part_arrays: dict[tuple[str, str], moderngl.VertexArray] = {}
        self._part_counts = {}

    def _add_part_mesh(self, shape: str, rows: np.ndarray) -> None:
        """Keep the mesh ``rows`` (t, 6) as part shape ``shape`` (see Part.mesh)."""
        rows = np.ascontiguousarray(rows, dtype=np.float32)
        if rows.ndim != 2 or rows.shape[1] != 6 or len(rows) == 0 or len(rows) % 3:
            raise ValueError(f"part mesh {shape!r}: need (3k, 6) corner rows, got {rows.shape}")
        self._part_meshes[shape] = (self.ctx.buffer(rows.tobytes()), len(rows))
        self._instances[shape] = self.ctx.buffer(reserve=1024, dynamic=True)

    def _part_array(self, program: str, shape: str) -> moderngl.VertexArray:
        key = (program, shape)
        if key not in self._part_arrays:
            prog = self.programs[program]
            mesh, _ = self._part_meshes[shape]
            mesh_layout = (("3f 3f", "in_position", "in_normal") if "in_normal" in prog
                           else ("3f 12x", "in_position"))
            names = ["in_model0", "in_model1", "in_model2", "in_model3"]
            if "in_paint" in prog:
                instance_layout = "4f 4f 4f 4f 1f 12x/i"
                names.append("in_paint")
            else:
                instance_layout = "4f 4f 4f 4f 16x/i"
            self._part_arrays[key] = self.ctx.vertex_array(
                prog, [(mesh, *mesh_layout), (self._instances[shape], instance_layout, *names)])
        return self._part_arrays[key]

    def set_environment(self, env, assessed: np.ndarray | None = None) -> None:
        """Draw ``env`` (an Environment) from now on; ``assessed`` (n,) bool limits the overlay."""
        if self.surface is not None:
            self.surface.release()
        self.surface = SurfaceBuffers(self.ctx, env, assessed, self.settings.lod_distances)
        self._shadow_maps = [None] * MAX_SHADOWED

    def _set(self, program: str, name: str, value) -> None:
        prog = self.programs[program]
        if name not in prog:  # optimised out by the compiler
            return
        uniform = prog[name]
        if isinstance(value, np.ndarray):
            data = np.ascontiguousarray(value, dtype=np.float32)
            if data.ndim == 2 and data.shape in ((4, 4), (3, 3)) and uniform.array_length == 1:
                data = data.T
            raw = data.tobytes()
            needed = uniform.array_length * uniform.dimension * 4
            uniform.write(raw[:needed] + b"\0" * (needed - len(raw[:needed])))
        else:
            uniform.value = value

    def _targets_for(self, size: tuple[int, int]) -> _Targets:
        if size in self._targets:
            return self._targets[size]
        ctx = self.ctx
        def reduced(scale: float) -> tuple[int, int]:
            return max(1, round(size[0] * scale)), max(1, round(size[1] * scale))

        gbuffer = ctx.texture(size, 4)
        depth = ctx.depth_texture(size)
        depth.compare_func = ""  # read as a plain value, not a shadow comparison
        for texture in (gbuffer, depth):
            texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
            texture.repeat_x = texture.repeat_y = False
        occlusion = ctx.texture(reduced(self.settings.ssao_scale), 4, dtype="f2")
        edges = ctx.texture(occlusion.size, 1)
        edges.filter = (moderngl.NEAREST, moderngl.NEAREST)
        half = reduced(self.settings.light_scale)
        light = ctx.texture(half, 4, dtype="f2")
        colour = ctx.texture(size, 4)
        for texture in (occlusion, light, colour):
            texture.repeat_x = texture.repeat_y = False
        targets = _Targets(
            size=size, gbuffer=gbuffer, depth=depth,
            surface_fbo=ctx.framebuffer([gbuffer], depth),
            occlusion=occlusion, edges=edges, occlusion_fbo=ctx.framebuffer([occlusion, edges]),
            light=light, light_fbo=ctx.framebuffer([light]),
            colour=colour,
            colour_fbo=ctx.framebuffer([colour], depth),
            colour_only_fbo=ctx.framebuffer([colour]))
        for _ in range(2):
            image = ctx.texture(size, 4)
            targets.eye_images.append(image)
            targets.eye_fbos.append(ctx.framebuffer([image], ctx.depth_renderbuffer(size)))
        self._targets[size] = targets
        return targets

    # --- one frame --------------------------------------------------------------------------
    def render(self, frame: Frame, screen: moderngl.Framebuffer | None = None,
               select_eye: Callable[[int], None] | None = None) -> FrameStats:
        """Draw ``frame`` into the offscreen output (or ``screen``); returns what was drawn.

        select_eye : for quad-buffer stereo into a window, a callable taking -1 / +1 that
        selects the left / right back buffer before that eye is drawn.
        """
        self.stats = FrameStats()
        self._frame += 1
        if self.surface is not None:
            self.stats.vertices_uploaded = self.surface.sync()
        self._upload_parts(frame.parts)
        lights = self._select_lights(frame)
        if self.settings.shadows:
            with self._timed("shadows"):
                self._update_shadows(frame, lights)
        dest = screen if screen is not None else self.output
        width, height = self.size
        mode = frame.stereo
        layout = eye_viewports(mode, width, height)
        dest.use()
        dest.clear(0.0, 0.0, 0.0, 1.0)
        for index, (side, viewport) in enumerate(layout):
            eye_size = (viewport[2], viewport[3])
            targets = self._targets_for(eye_size)
            cam = frame.camera
            aspect = eye_size[0] / eye_size[1]
            view, proj, eye_pos = cam.eye(side, frame.eye_separation_m, frame.focal_m, aspect)
            self._render_eye(frame, lights, targets, view, proj, eye_pos)
            if mode is StereoMode.ANAGLYPH:
                self._finish(targets, targets.eye_fbos[index], (0, 0, *eye_size))
                continue
            if mode is StereoMode.QUAD_BUFFER:
                if select_eye is not None:
                    select_eye(side)
                    out, port = dest, viewport
                else:
                    out, port = (self.output if side < 0 else self.output_right), viewport
            else:
                out, port = dest, viewport
            with self._timed("post"):
                self._finish(targets, out, port)
            if frame.hud is not None:
                with self._timed("hud"):
                    self._draw_hud(frame.hud, out, port)
        if mode is StereoMode.ANAGLYPH:
            targets = self._targets_for(self.size)
            dest.use()
            dest.viewport = (0, 0, width, height)
            self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
            targets.eye_images[0].use(0)
            targets.eye_images[1].use(1)
            self._set("anaglyph", "left_eye", 0)
            self._set("anaglyph", "right_eye", 1)
            self._fullscreen["anaglyph"].render(moderngl.TRIANGLES, vertices=3)
            if frame.hud is not None:
                self._draw_hud(frame.hud, dest, (0, 0, width, height))
        gl.check_errors(self.ctx, "frame")
        return self.stats

    @contextmanager
    def _timed(self, name: str):
        """Time the block into ``stats.pass_ms[name]`` when profiling: wall time from a drained
        GL queue to a drained GL queue, CPU work included (GL timer queries do not measure a
        software rasteriser's deferred work reliably)."""
        if not self.profile:
            yield
            return
        self.ctx.finish()
        start = time.perf_counter()
        yield
        self.ctx.finish()
        elapsed = (time.perf_counter() - start) * 1000.0
        self.stats.pass_ms[name] = self.stats.pass_ms.get(name, 0.0) + elapsed

    def _select_lights(self, frame: Frame) -> list[SpotLight]:
        """Up to MAX_LIGHTS lights whose cones reach the view: shadow casters first, in the
        frame's order (each keeps its shadow map from frame to frame), then the nearest to the
        camera."""
        eye = np.asarray(frame.camera.position)
        aspect = self.size[0] / self.size[1]
        planes = frustum_planes(frame.camera.projection(aspect) @ frame.camera.view())
        seen = [light for light in frame.lights if _cone_in_view(light, planes)]
        others = sorted((light for light in seen if not light.shadows),
                        key=lambda light: float(np.linalg.norm(np.asarray(light.position) - eye)))
        return ([light for light in seen if light.shadows] + others)[:MAX_LIGHTS]

    def _upload_parts(self, parts: Sequence[Part]) -> None:
        """The parts' instance rows (model matrix, index of the paint) and the frame's palette
        of paints (albedo and specular), which the shading pass looks up by the part's code."""
        for part in parts:
            if part.mesh is not None and part.shape not in self._part_meshes:
                self._add_part_mesh(part.shape, part.mesh)
        unknown = {p.shape for p in parts} - set(self._part_meshes)
        if unknown:
            raise ValueError(f"unknown part shapes {sorted(unknown)}; use {', '.join(self._part_meshes)}")
        palette: dict[tuple[float, ...], int] = {}
        for part in parts:
            palette.setdefault((*map(float, part.colour), float(part.specular)), len(palette))
        paints = np.array(list(palette) or [(0.0, 0.0, 0.0, 0.0)], dtype=np.float64)
        kept = paints[:PART_PAINTS]
        # more paints than the palette holds: each of the others shows as the nearest kept one
        index = {paint: int(np.argmin(((kept - paints[i]) ** 2).sum(axis=1)))
                 for paint, i in palette.items()}
        self._part_palette = kept.astype(np.float32)
        self._part_counts: dict[str, int] = {}
        for shape, buffer in self._instances.items():
            rows = [np.concatenate([np.asarray(p.model, dtype=np.float64).T.ravel(),
                                    [index[(*map(float, p.colour), float(p.specular))], 0.0, 0.0, 0.0]])
                    for p in parts if p.shape == shape]
            if rows:
                self._write_dynamic(buffer, np.array(rows, dtype=np.float32))
                self._part_counts[shape] = len(rows)

    def _draw_parts(self, program: str) -> None:
        for shape, count in self._part_counts.items():
            _, vertices = self._part_meshes[shape]
            self._part_array(program, shape).render(moderngl.TRIANGLES, vertices=vertices,
                                                    instances=count)

    def _update_shadows(self, frame: Frame, lights: list[SpotLight]) -> None:
        """Bring the shadow maps of the casters among ``lights`` up to date, within one frame.

        Caster k of ``frame.lights`` (counting casters only, the robot spec's order) has atlas
        tile k, whether or not it is in view. A map is out of date when its lamp or the robot
        moved, or, for concrete growing in its cone, after ``shadow_refresh_frames``. A moved
        map drawn at most ``shadow_lag_frames`` frames ago may wait: each frame, the maps past
        that are redrawn, or else the oldest waiting one, so while the boom moves two lamps take
        turns and each map is at most one frame behind its lamp. A kept map is looked up with
        the lamp's pose it was drawn from (see _set_shadows): its shadow is the true one of
        that frame.
        """
        parts = frame.parts
        tile_of = {id(light): tile for tile, light in
                   enumerate([light for light in frame.lights if light.shadows][:MAX_SHADOWED])}
        self._shadow_tiles = {}
        parts_key = tuple(np.asarray(p.model).tobytes() for p in parts)
        due, late = [], []
        for light in lights:
            tile = tile_of.get(id(light))
            if tile is None:
                continue
            planes = frustum_planes(light.view_proj())
            segments = self.surface.visible(planes) if self.surface is not None else np.zeros(0, int)
            versions = (self.surface.env.seg_version[segments].tobytes()
                        if self.surface is not None else b"")
            wanted = _ShadowMap((light, parts_key), (segments.tobytes(), versions), self._frame, light)
            last = self._shadow_maps[tile]
            self._shadow_tiles[id(light)] = (tile, light if last is None else last.light)
            if last is None:
                due.append((tile, wanted))
            elif last.pose != wanted.pose:
                waited = self._frame - last.frame
                (late if waited <= self.settings.shadow_lag_frames else due).append((tile, wanted))
            elif (last.geometry != wanted.geometry
                  and self._frame - last.frame >= self.settings.shadow_refresh_frames):
                due.append((tile, wanted))
        if not due and late:
            due.append(min(late, key=lambda item: self._shadow_maps[item[0]].frame))
        for tile, wanted in due:
            self._shadow_maps[tile] = wanted
            self._shadow_tiles[id(wanted.light)] = (tile, wanted.light)
            self._draw_shadow_map(tile, wanted.light, parts)

    def _draw_shadow_map(self, tile: int, light: SpotLight, parts: Sequence[Part]) -> None:
        """Distance moments of the surface and ``parts`` seen from ``light`` into atlas
        ``tile``, blurred."""
        self.stats.shadow_tiles_rendered += 1
        size = self.settings.shadow_size
        view_proj = light.view_proj()
        planes = frustum_planes(view_proj)
        x, y = (tile % 2) * size, (tile // 2) * size
        viewport = (x, y, size, size)
        fbo = self._shadow_fbo
        fbo.use()
        fbo.viewport = viewport
        fbo.scissor = viewport
        fbo.clear(1.0, 1.0, 0.0, 0.0, depth=1.0)
        fbo.scissor = None
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        for program in ("shadow", "shadow_part"):
            self._set(program, "light_view_proj", view_proj)
            self._set(program, "light_pos", tuple(map(float, light.position)))
            self._set(program, "light_range", float(light.range_m))
        if self.surface is not None:
            # a 384-texel map of a lamp's cone does not resolve fine triangles: draw coarse ones
            self.surface.draw(self.programs["shadow"], planes, np.asarray(light.position),
                              min_level=SHADOW_MIN_LEVEL)
        self._draw_parts("shadow_part")
        self._blur_tile(viewport)

    def _blur_tile(self, viewport: tuple[int, int, int, int]) -> None:
        self.ctx.disable(moderngl.DEPTH_TEST)
        atlas_w, atlas_h = self.shadow_atlas.size
        x, y, w, h = viewport
        tile = ((x + 0.5) / atlas_w, (y + 0.5) / atlas_h, (x + w - 0.5) / atlas_w, (y + h - 0.5) / atlas_h)
        self._set("blur", "tile", tile)
        self._set("blur", "source", 0)
        for source, target, step in ((self.shadow_atlas, self._shadow_scratch_fbo, (1.0 / atlas_w, 0.0)),
                                     (self._shadow_scratch, self._shadow_fbo, (0.0, 1.0 / atlas_h))):
            target.use()
            target.viewport = viewport
            source.use(0)
            self._set("blur", "step_uv", step)
            self._fullscreen["blur"].render(moderngl.TRIANGLES, vertices=3)

    def _render_eye(self, frame: Frame, lights: list[SpotLight], t: _Targets, view: np.ndarray,
                    proj: np.ndarray, eye: np.ndarray) -> None:
        planes = frustum_planes(proj @ view)
        proj_info = (float(proj[0, 0]), float(proj[1, 1]), float(proj[0, 2]), float(proj[1, 2]))
        depth_info = (float(proj[2, 2]), float(proj[2, 3]))

        with self._timed("geometry"):
            self._gbuffer(frame, t, view, proj, eye, planes)
        with self._timed("occlusion"):
            self._occlusion(lights, t, view, proj_info, depth_info)
        with self._timed("light"):
            self._light(lights, t, eye, view, proj_info, depth_info)
        with self._timed("shade"):
            self._shade(frame, lights, t, eye, view, proj_info, depth_info)
        with self._timed("forward"):
            self._forward(frame, t, view, proj, eye)

    def _gbuffer(self, frame: Frame, t: _Targets, view: np.ndarray, proj: np.ndarray,
                 eye: np.ndarray, planes: np.ndarray) -> None:
        ctx = self.ctx
        width, height = t.size
        t.surface_fbo.use()
        t.surface_fbo.viewport = (0, 0, width, height)
        t.surface_fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        if self._part_counts:
            # parts first: they stand in front of the rock and hide some of it from the depth test
            self._set("part", "view", view)
            self._set("part", "proj", proj)
            self._draw_parts("part")
        if self.surface is not None:
            self._set("surface", "view", view)
            self._set("surface", "proj", proj)
            drawn = self.surface.draw(self.programs["surface"], planes, eye)
            self.stats.triangles += drawn.triangles
            self.stats.draw_calls += drawn.calls
            self.stats.segments_drawn += drawn.segments_drawn
        ctx.disable(moderngl.DEPTH_TEST)

    def _occlusion(self, lights: list[SpotLight], t: _Targets, view: np.ndarray,
                   proj_info: tuple[float, float, float, float],
                   depth_info: tuple[float, float]) -> None:
        """At reduced size: ambient occlusion (unless SSAO is off), linear depth, the shadow
        visibility of the first two shadow casters, and the geometric edge marks."""
        s = self.settings
        casters = self._casters(lights)
        program = self._variant("occlusion", "occlusion_fs.glsl",
                                SSAO_SAMPLES=s.ssao_samples if s.ssao else 0,
                                QUARTER_SHADOWS=min(len(casters), QUARTER_SHADOWS))
        t.occlusion_fbo.use()
        t.occlusion_fbo.viewport = (0, 0, *t.occlusion.size)
        for unit, (name, texture) in enumerate((("gbuffer", t.gbuffer), ("depth", t.depth),
                                                ("shadow_atlas", self.shadow_atlas))):
            texture.use(unit)
            self._set(program, name, unit)
        if s.ssao:
            self._set(program, "kernel", self._ssao_kernel)
        self._set(program, "proj_info", proj_info)
        self._set(program, "depth_info", depth_info)
        self._set(program, "view_rotation", view[:3, :3])
        self._set(program, "inv_view", np.linalg.inv(view))
        self._set(program, "radius", s.ssao_radius_m)
        self._set(program, "max_depth", 40.0)
        self._set(program, "edge_curvature", EDGE_CURVATURE)
        self._set(program, "target_texel", (1.0 / t.occlusion.size[0], 1.0 / t.occlusion.size[1]))
        self._set_shadows(program, casters)
        self._fullscreen[program].render(moderngl.TRIANGLES, vertices=3)

    def _casters(self, lights: list[SpotLight]) -> list[SpotLight]:
        """The shadow casters among ``lights`` (they lead it, see _select_lights): light i has
        shadow slot i."""
        tiles = self._shadow_tiles if self.settings.shadows else {}
        return [light for light in lights if id(light) in tiles]

    def _set_shadows(self, name: str, casters: list[SpotLight]) -> None:
        """The shadow-slot uniforms of program ``name`` (the slots in use only: the compiler
        trims the arrays to them)."""
        if not casters:
            return
        # each map is looked up with the pose of the lamp it was drawn from (a frame ago, at
        # most, while the lamp moves), so a kept map's shadow stays where it fell
        tiles = [self._shadow_tiles[id(c)][0] for c in casters]
        drawn = [self._shadow_tiles[id(c)][1] for c in casters]
        self._set(name, "shadow_light_pos", np.array([c.position for c in drawn], np.float32))
        self._set(name, "shadow_range", np.array([c.range_m for c in drawn], np.float32))
        self._set(name, "shadow_view_proj", np.array([c.view_proj().T for c in drawn], np.float32))
        self._set(name, "shadow_rect", np.array(
            [((tile % 2) * 0.5, (tile // 2) * 0.5, 0.5, 0.5) for tile in tiles],
            np.float32).reshape(len(casters), 4))

    def _variant(self, base: str, fragment: str, **defines: int) -> str:
        """The name of the full-screen program ``fragment`` built with ``defines`` (the first
        time it is needed). A software rasteriser runs both sides of every branch, so counts
        (lights, shadow slots) are compiled in rather than tested per pixel."""
        name = base + "".join(f"_{key.lower()}{value}" for key, value in defines.items())
        if name not in self.programs:
            self.programs[name] = gl.program(self.ctx, "fullscreen_vs.glsl", fragment, defines)
            self._fullscreen[name] = self.ctx.vertex_array(self.programs[name], [])
        return name

    def _light(self, lights: list[SpotLight], t: _Targets, eye: np.ndarray, view: np.ndarray,
               proj_info: tuple[float, float, float, float], depth_info: tuple[float, float]
               ) -> None:
        """At reduced size: the diffuse and specular light of ``lights`` with the shadow
        visibility of the casters among them (the first two's from the occlusion pass), and
        the ambient light times the SSAO, both blurred from the occlusion target."""
        casters = self._casters(lights)
        name = self._variant("light", "light_fs.glsl", LIGHTS=len(lights), SHADOWS=len(casters),
                             QUARTER_SHADOWS=min(len(casters), QUARTER_SHADOWS))
        t.light_fbo.use()
        t.light_fbo.viewport = (0, 0, *t.light.size)
        for unit, (uniform, texture) in enumerate((("occlusion_tex", t.occlusion),
                                                   ("depth", t.depth), ("gbuffer", t.gbuffer),
                                                   ("shadow_atlas", self.shadow_atlas))):
            texture.use(unit)
            self._set(name, uniform, unit)
        self._set(name, "depth_info", depth_info)
        self._set_shadows(name, casters)
        self._set_lights(name, lights, eye, view, proj_info)
        self._fullscreen[name].render(moderngl.TRIANGLES, vertices=3)

    def _shade(self, frame: Frame, lights: list[SpotLight], t: _Targets, eye: np.ndarray,
               view: np.ndarray, proj_info: tuple[float, float, float, float],
               depth_info: tuple[float, float]) -> None:
        s = self.settings
        overlay = frame.overlay and s.overlay_strength > 0.0
        name = self._variant("shade", "shade_fs.glsl", OVERLAY=int(overlay),
                             ASSESSED_ONLY=int(frame.overlay_assessed_only))
        width, height = t.size
        t.colour_fbo.use()
        t.colour_fbo.viewport = (0, 0, width, height)
        units = {"gbuffer": t.gbuffer, "depth": t.depth, "light_tex": t.light,
                 "material_tex": self.material_texture}
        for unit, (uniform, texture) in enumerate(units.items()):
            texture.use(unit)
            self._set(name, uniform, unit)
        self._set(name, "depth_info", depth_info)
        self._set(name, "exposure", s.exposure)
        self._set(name, "part_paint", self._part_palette)
        self._set(name, "texture_scale", 1.0 / TILE_M)
        self._set(name, "rock_tint", ROCK_TINT)
        self._set(name, "concrete_tint", CONCRETE_TINT)
        self._set(name, "full_cover_m", FULL_COVER_M)
        self._set(name, "target_m", float(max(frame.target_thickness_m, 1e-6)))
        self._set(name, "tolerance", float(frame.tolerance))
        self._set(name, "overlay_strength", s.overlay_strength)
        self._set(name, "proj_info", proj_info)
        self._set(name, "inv_view", np.linalg.inv(view))
        # the relief is shaded from the brightest light (the boom's, in practice; of two alike,
        # the nearer the eye)
        key = max(lights, default=None, key=lambda light: (
            light.intensity, -float(np.linalg.norm(np.asarray(light.position) - eye))))
        self._set(name, "key_light", tuple(map(float, key.position)) if key is not None
                  else tuple(map(float, eye)))
        sky = _tone_map(np.asarray(s.haze_colour, dtype=np.float64), s.exposure)
        self._set(name, "sky", (*map(float, sky), float(sky @ (0.2126, 0.7152, 0.0722))))
        self._set(name, "haze_colour", tuple(s.haze_colour))
        self._set(name, "haze_density", s.haze_density)
        self._fullscreen[name].render(moderngl.TRIANGLES, vertices=3)

    def _forward(self, frame: Frame, t: _Targets, view: np.ndarray, proj: np.ndarray,
                 eye: np.ndarray) -> None:
        ctx = self.ctx
        ctx.enable(moderngl.DEPTH_TEST | moderngl.BLEND)
        # premultiplied colour; alpha (the display luma the AA pass reads) stays the scene's
        ctx.blend_func = moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA, moderngl.ZERO, moderngl.ONE
        ctx.depth_mask = False
        self._draw_emissive(frame, view, proj, eye)
        self._draw_particles(frame, t, view, proj, eye)
        ctx.depth_mask = True
        ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)

    def _set_lights(self, program: str, lights: list[SpotLight], eye: np.ndarray,
                    view: np.ndarray, proj_info: tuple[float, float, float, float]) -> None:
        s = self.settings
        count = len(lights)
        pos = np.zeros((MAX_LIGHTS, 3), np.float32)
        direction = np.zeros((MAX_LIGHTS, 3), np.float32)
        colour = np.zeros((MAX_LIGHTS, 3), np.float32)
        cone = np.zeros((MAX_LIGHTS, 3), np.float32)
        for i, light in enumerate(lights):
            pos[i] = light.position
            d = np.asarray(light.direction, dtype=np.float64)
            direction[i] = d / np.linalg.norm(d)
            colour[i] = np.asarray(light.colour) * light.intensity
            outer, inner = math.cos(math.radians(light.outer_deg)), math.cos(math.radians(light.inner_deg))
            cone[i] = (outer, 1.0 / max(inner - outer, 1e-4), 1.0 / light.range_m ** 2)
        self._set(program, "proj_info", proj_info)
        self._set(program, "inv_view", np.linalg.inv(view))
        self._set(program, "eye", tuple(map(float, eye)))
        if count:
            self._set(program, "light_pos", pos)
            self._set(program, "light_dir", direction)
            self._set(program, "light_colour", colour)
            self._set(program, "light_cone", cone)
        self._set(program, "ambient", tuple(s.ambient))
        self._set(program, "part_bounce", tuple(s.part_bounce))

    def _draw_emissive(self, frame: Frame, view: np.ndarray, proj: np.ndarray, eye: np.ndarray
                       ) -> None:
        pieces = []
        if frame.path is not None and len(frame.path) >= 2:
            pieces.append(overlays.thread(frame.path, eye))
        for target in frame.targets:
            pieces.append(overlays.target(np.asarray(target.centre), target.radius, target.colour))
        if frame.aim is not None:
            point, normal, adhesion = frame.aim
            pieces.append(overlays.aim_marker(point, normal, adhesion))
        if not pieces:
            return
        data = np.concatenate(pieces).astype(np.float32)
        self._write_dynamic(self._dynamic, data)
        self._set("emissive", "exposure", self.settings.exposure)
        self._set("emissive", "view", view)
        self._set("emissive", "proj", proj)
        self._emissive_array.render(moderngl.TRIANGLES, vertices=len(data))

    @staticmethod
    def _write_dynamic(buffer: moderngl.Buffer, data: np.ndarray) -> None:
        raw = data.tobytes()
        if len(raw) > buffer.size:
            buffer.orphan(len(raw) * 2)
        buffer.write(raw)

    def _draw_particles(self, frame: Frame, t: _Targets, view: np.ndarray, proj: np.ndarray,
                        eye: np.ndarray) -> None:
        if frame.particles is not None:
            self.jet.draw(frame.particles, t.occlusion, view, proj, t.size, self.settings.exposure, eye)

    def _finish(self, t: _Targets, out: moderngl.Framebuffer, viewport: tuple[int, int, int, int]
                ) -> None:
        """Anti-alias the eye's tone-mapped image into ``viewport`` of ``out``: a copy, then the
        edge pass on the pixels near geometric edges only (see post_fs.glsl); into a window's
        framebuffer the edge pass runs on every pixel."""
        ctx = self.ctx
        ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        ours = out is self.output or out is self.output_right or out in t.eye_fbos
        if not ours or not self.settings.fxaa:
            out.use()
            out.viewport = viewport
            t.colour.use(0)
            name = "post" if self.settings.fxaa else "copy"
            self._set(name, "image", 0)
            self._fullscreen[name].render(moderngl.TRIANGLES, vertices=3)
            return
        if tuple(viewport) == (0, 0, *t.size):
            ctx.copy_framebuffer(out, t.colour_only_fbo)  # a blit: far cheaper than a drawn copy
            out.use()
            out.viewport = viewport
        else:  # an eye beside another: a drawn copy into its viewport
            out.use()
            out.viewport = viewport
            t.colour.use(0)
            self._set("copy", "image", 0)
            self._fullscreen["copy"].render(moderngl.TRIANGLES, vertices=3)
        # mark the pixels near edges in the depth buffer (0 there, 1 elsewhere) ...
        out.scissor = viewport
        out.color_mask = (False, False, False, False)
        out.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "1"
        t.edges.use(0)
        self._set("edge_mark", "edges_tex", 0)
        ctx.point_size = EDGE_MARK_POINT * t.size[0] / t.occlusion.size[0]
        width, height = t.occlusion.size
        self._fullscreen["edge_mark"].render(moderngl.POINTS, vertices=width * height)
        out.color_mask = (True, True, True, True)
        out.scissor = None
        # ... and anti-alias those: the full-screen triangle (depth 0.5) passes only there
        ctx.depth_func = ">"
        ctx.depth_mask = False
        t.colour.use(0)
        self._set("post", "image", 0)
        self._fullscreen["post"].render(moderngl.TRIANGLES, vertices=3)
        ctx.depth_mask = True
        ctx.depth_func = "<"
        ctx.disable(moderngl.DEPTH_TEST)

    def _draw_hud(self, state: HudState, out: moderngl.Framebuffer,
                  viewport: tuple[int, int, int, int]) -> None:
        out.use()
        out.viewport = viewport
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self._set("overlay", "viewport_size", (float(viewport[2]), float(viewport[3])))
        for panel in self.hud.panels(state, viewport[2], viewport[3]):
            cached = self._panel_textures.get(panel.name)
            if cached is None or cached[0] != panel.key:
                if cached is not None:
                    cached[1].release()
                image = panel.image
                texture = self.ctx.texture(image.size, 4, image.tobytes())
                texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
                cached = (panel.key, texture)
                self._panel_textures[panel.name] = cached
            cached[1].use(0)
            self._set("overlay", "panel", 0)
            w, h = panel.image.size
            self._set("overlay", "rect", (float(panel.x), float(panel.y), float(w), float(h)))
            self._fullscreen["overlay"].render(moderngl.TRIANGLE_STRIP, vertices=4)
        self.ctx.disable(moderngl.BLEND)

    # --- the benchmark peer and read-back ------------------------------------------------------
    def render_bare(self, camera: Camera) -> FrameStats:
        """One bare forward pass of the same surface (same culling and LOD) into the output."""
        stats = FrameStats()
        if self.surface is not None:
            stats.vertices_uploaded = self.surface.sync()
        width, height = self.size
        view, proj, eye = camera.eye(0, 0.0, 1.0, width / height)
        self.output.use()
        self.output.viewport = (0, 0, width, height)
        self.output.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        if self.surface is not None:
            self._set("bare", "view", view)
            self._set("bare", "proj", proj)
            self._set("bare", "light_dir", tuple(map(float, camera.forward)))
            drawn = self.surface.draw(self.programs["bare"], frustum_planes(proj @ view), eye)
            stats.triangles, stats.draw_calls, stats.segments_drawn = (
                drawn.triangles, drawn.calls, drawn.segments_drawn)
        gl.check_errors(self.ctx, "bare pass")
        return stats

    def image(self, eye: str = "left") -> np.ndarray:
        """The last offscreen frame, (height, width, 3) uint8, top row first.

        eye : "right" reads quad-buffer stereo's right-eye image; anything else the main output.
        """
        texture = self.output_right_colour if eye == "right" else self.output_colour
        pixels = np.frombuffer(texture.read(), dtype=np.uint8).reshape(texture.height, texture.width, 4)
        return np.ascontiguousarray(pixels[::-1, :, :3])

    def read_texture(self, texture: moderngl.Texture, components: int, dtype=np.float32
                     ) -> np.ndarray:
        """Any render target as (height, width, components), top row first (for checks)."""
        raw = np.frombuffer(texture.read(), dtype=dtype)
        return raw.reshape(texture.height, texture.width, components)[::-1]

    def targets(self, size: tuple[int, int] | None = None) -> _Targets:
        """The intermediate targets of one eye size (the output size by default)."""
        return self._targets_for(size or self.size)
