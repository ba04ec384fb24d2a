"""From a running session to what the renderer draws: robot parts, lights, thread, HUD, particles.

:class:`SessionView` observes a :class:`~simulator.session.Session` from outside, as the HUD
and the recorder do: after each step it takes the step's result (nozzle, jet, split, robot
report, events), keeps the nozzle path for the thread and feeds the particles; for each frame
it builds a :class:`~simulator.render.renderer.Frame` with the robot's visual shapes at their
link poses, the robot's lamps and the tunnel's work lights, the drill targets not yet popped,
the aim ring with the potential adhesion, and the HUD state (statistics from the engine's
running totals, the requirement panel from the latest evaluation, warnings, the overlay's
legend).

The path thread is the trace of the jet on the rock: the points where the jet's axis met the
surface while spraying, laid on the rock under them and drawn :data:`THREAD_LIFT_M` off the
concrete as it is now, so it lies on the surface whatever was sprayed since; it breaks where
the spray was off. "near the rock" warns when the nozzle is closer to the surface it
points at than :data:`NOZZLE_TOO_CLOSE_M`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from simulator import metrics
from simulator.i18n import N_
from simulator.render.cameras import Focus
from simulator.render.hud import HudState, Legend, RequirementLine
from simulator.render.lights import BOOM_LIGHT_INTENSITY, WARM_WHITE, SpotLight, tunnel_lights
from simulator.render.particles import Particles, SprayView
from simulator.render.renderer import Frame, Part, Target
from simulator.robot.visual import mesh_triangles

REFERENCE_LUMEN = 10_000.0  # a lamp of this output gets BOOM_LIGHT_INTENSITY (sprayer boom LED)
SHADOWED_LAMPS = 2  # the brightest lamps of the robot cast shadows (cost: one map each)
SIGHT_END_M = 0.05  # a sight line to a point on the rock stops this short of it
_ONE_RAY = np.zeros((1, 2))  # a cast of the cone's axis alone
PATH_POINTS = 3600  # thread length: the last minute at 60 Hz
THREAD_LIFT_M = 0.02  # the thread floats this far off the surface, so the rock does not hide it
# Closer than this along the jet the nozzle is too close to the rock, m: docs/concrete.md,
# "closer than the plateau (0.5 m) the jet's spot is narrower than the passes are apart and lays
# stripes beyond the sag limit" (the recommended distance is 1-2 m: ACI 506R-16, EFNARC).
NOZZLE_TOO_CLOSE_M = 0.5
# In English, as the session records them; the HUD shows them in the station's language.
WARNING_TEXT = {"collision": N_("COLLISION: boom against the rock"), "near_rock": N_("near the rock"),
                "device_lost": N_("remote lost: spray stopped")}


def load_environment(source: str):
    """An Environment from a ``.npz`` file path, a content hash the station's store holds or a
    built-in name (``drift``, ``curved``, ...): :func:`simulator.environment.resolve.resolve`.

    Raises ValueError with a clear message for an unknown name or hash or an unreadable file.
    """
    from simulator.environment.mesh import MeshError
    from simulator.environment.resolve import EnvironmentNotFound, resolve

    try:
        return resolve(source)
    except EnvironmentNotFound as error:
        raise ValueError(str(error)) from None
    except (OSError, MeshError) as error:
        raise ValueError(f"cannot load environment {source}: {error}") from None


def overlay_region(session) -> np.ndarray:
    """The vertices (n,) bool the thickness overlay judges against the target (where bare rock
    shows as thin): the scenario's assessed region; none when the scenario names none (the
    whole surface then counts for the metrics, but nobody is asked to cover it all)."""
    if session.scenario.assessed_region is None:
        return np.zeros(session.env.n_vertices, dtype=bool)
    return session.assessed


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) of a unit quaternion (4,) in x-y-z-w order."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


_UNIT_MESHES: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # see unit_mesh


def unit_mesh(name: str, size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Visual mesh ``name`` at ``size`` fitted into the unit cube: (rows (t, 6) float32,
    position and normal per corner in the cube, centre (3,) m, extents (3,) m of its box in
    the visual frame). ``T(centre) @ diag(extents)`` takes the cube back to the visual frame;
    a normal in the cube is the true one scaled by the extents (the inverse transpose of the
    fitting), so the renderer's normal matrix of the part's model gives the true normal."""
    key = (name, tuple(map(float, size)))
    if key not in _UNIT_MESHES:
        positions, normals = mesh_triangles(name, key[1])
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        centre, extents = (lo + hi) / 2, np.maximum(hi - lo, 1e-6)
        unit_normals = normals * extents
        unit_normals /= np.linalg.norm(unit_normals, axis=1, keepdims=True)
        rows = np.hstack([(positions - centre) / extents, unit_normals]).astype(np.float32)
        _UNIT_MESHES[key] = (rows, centre, extents)
    return _UNIT_MESHES[key]


def robot_parts(robot) -> list[Part]:
    """The robot's visual shapes (``robot.spec.visuals``) posed at its links, for drawing:
    each part's model takes its unit shape (a primitive's, or its mesh fitted into the unit
    cube) to the world, so a part holds the points within 0.5 of its origin on every axis."""
    poses = robot.link_poses()
    parts = []
    for shape in robot.spec.visuals:
        position, quaternion = poses[shape.link]
        link = np.eye(4)
        link[:3, :3] = quaternion_matrix(quaternion)
        link[:3, 3] = position
        local = np.eye(4)
        local[:3, :3] = shape.rotation()
        local[:3, 3] = shape.xyz
        rgb = tuple(float(c) ** 2 for c in shape.rgba[:3])  # URDF colours are display values
        if shape.kind == "mesh":
            rows, centre, extents = unit_mesh(shape.mesh, shape.size)
            fit = np.diag([*extents, 1.0])
            fit[:3, 3] = centre
            parts.append(Part(f"mesh:{shape.mesh}:{':'.join(map(repr, shape.size))}", link @ local @ fit,
                              rgb, shape.specular, mesh=rows))
            continue
        if shape.kind == "box":
            scale, kind = shape.size, "box"
        elif shape.kind == "cylinder":
            radius, length = shape.size[0], shape.size[1]
            scale, kind = (2 * radius, 2 * radius, length), "cylinder"
        else:
            scale, kind = (2 * shape.size[0],) * 3, "sphere"
        model = link @ local @ np.diag([*scale, 1.0])
        parts.append(Part(kind, model, rgb, shape.specular))
    return parts


def robot_lights(robot) -> list[SpotLight]:
    """The robot's lamps that are switched on; the brightest cast shadows."""
    lamps = [lamp for lamp in robot.light_poses() if lamp.on]
    brightest = sorted(range(len(lamps)), key=lambda i: -lamps[i].lumen)[:SHADOWED_LAMPS]
    return [SpotLight(position=tuple(map(float, lamp.position)), direction=tuple(map(float, lamp.direction)),
                      colour=WARM_WHITE, intensity=BOOM_LIGHT_INTENSITY * lamp.lumen / REFERENCE_LUMEN,
                      inner_deg=lamp.cone_deg * 0.6, outer_deg=lamp.cone_deg, range_m=30.0,
                      shadows=i in brightest)
            for i, lamp in enumerate(lamps)]


def _format(metric_name: str, value: float | None) -> str:
    if value is None or value != value:
        return ""
    unit = metrics.get(metric_name).unit
    if unit == "ratio":
        return f"{value * 100:.0f} %"
    if unit == "count":
        return f"{value:.0f}"
    return f"{value:.3g} {unit.replace('m3', 'm³')}"


def requirement_lines(evaluation) -> tuple[RequirementLine, ...]:
    """The requirement panel's lines from an :class:`simulator.rules.Evaluation`."""
    states = {"met": "met", "not_yet": "pending", "failed": "failed"}
    lines = []
    for result in evaluation.requirements:
        metric_name = metrics.split_qualified(result.requirement.key)[0].name
        lines.append(RequirementLine(result.requirement.describe(), states.get(str(result.state), "pending"),
                                     _format(metric_name, result.value)))
    return tuple(lines)


@dataclass
class _Latest:
    nozzle: np.ndarray
    jet_dir: np.ndarray
    hit: np.ndarray | None = None
    spraying: bool = False
    warnings: tuple[str, ...] = ()


class SessionView:
    """Builds frames of ``session`` (see the module docstring)."""

    def __init__(self, session, particles_seed: int = 0) -> None:
        self.session = session
        self.particles = Particles(seed=particles_seed)
        nozzle, jet_dir = session.robot.nozzle_pose()
        self.latest = _Latest(np.asarray(nozzle, dtype=np.float64), np.asarray(jet_dir, dtype=np.float64))
        # the thread: (hit point on the bare rock (3,) m, its nearest vertex); None = a break
        self.trace: deque[tuple[tuple[float, float, float], int] | None] = deque(maxlen=PATH_POINTS)
        self._vertices = None  # nearest-vertex lookup of the thread's points, built on first use
        self.tunnel_lights = tunnel_lights(session.env)
        self.lo = np.asarray(session.env.seg_lo, dtype=np.float64).min(axis=0)
        self.hi = np.asarray(session.env.seg_hi, dtype=np.float64).max(axis=0)
        self.particles.floor_z = float(self.lo[2])
        self._rock = None  # nearest-vertex lookup for the cameras' clearance, built on first use
        self.tolerance = self._tolerance()
        self._aim_cache: tuple | None = None

    @staticmethod
    def _tolerance() -> float:
        from simulator.concrete.stats import OVERTHICK_TOLERANCE_SHARE

        return OVERTHICK_TOLERANCE_SHARE

    def observe(self, result, device_lost: bool = False) -> None:
        """Take in one step's :class:`~simulator.session.StepResult`."""
        split = result.split
        spraying = bool(split is not None and split.sprayed_m3 > 0)
        self.latest = _Latest(np.asarray(result.nozzle, dtype=np.float64),
                              np.asarray(result.jet_dir, dtype=np.float64),
                              None if split is None or split.hit_point is None else np.asarray(split.hit_point),
                              spraying)
        if spraying and self.latest.hit is not None:
            self.trace.append(self._trace_point(self.latest.hit))
        elif self.trace and self.trace[-1] is not None:
            self.trace.append(None)
        warnings = []
        robot = result.robot
        if robot is not None and robot.collision:
            warnings.append(WARNING_TEXT["collision"])
        if device_lost:
            warnings.append(WARNING_TEXT["device_lost"])
        self.latest.warnings = tuple(warnings)
        self.particles.step(self.session.dt, self._spray_view(split, spraying))

    def _spray_view(self, split, spraying: bool) -> SprayView:
        """The particles' view of the step: the rebound is what bounced off the rock (the
        split's rebound less what missed it or hit its back), the normal the rock's there."""
        settings = self.session.settings
        rebound, normal = 0.0, None
        if spraying and self.latest.hit is not None:
            off_rock = split.rebound_m3 - split.missed_m3 - split.blocked_m3
            rebound = max(off_rock, 0.0) / split.sprayed_m3
            normal = self.rock_normal(self.latest.hit)
        return SprayView(
            nozzle=self.latest.nozzle, jet_dir=self.latest.jet_dir, half_angle_deg=settings.half_angle_deg,
            spraying=spraying, hit_point=self.latest.hit, hit_normal=normal, rebound_fraction=rebound,
            pump_m3h=settings.pump_m3h, sigma_ratio=settings.jet_sigma_ratio)

    def _trace_point(self, hit: np.ndarray) -> tuple[tuple[float, float, float], int]:
        """``hit`` (3,) m moved along the normal onto the bare rock at its nearest vertex (the
        jet meets the concrete, and its hit point need not lie exactly on the mesh), and that vertex."""
        env = self.session.env
        if self._vertices is None:
            from scipy.spatial import cKDTree

            self._vertices = cKDTree(np.asarray(env.rest_vertices))
        vertex = int(self._vertices.query(hit)[1])
        normal = np.asarray(env.rest_normals[vertex], dtype=np.float64)
        on_rock = hit - normal * float(np.dot(hit - env.rest_vertices[vertex], normal))
        return tuple(map(float, on_rock)), vertex

    def path(self) -> np.ndarray:
        """The thread's points (k, 3) m, oldest first, on the surface as it is now (the
        concrete's thickness plus THREAD_LIFT_M along the rock's normal); a row of nan where
        the spray was off."""
        points = np.full((len(self.trace), 3), np.nan)
        kept = [i for i, point in enumerate(self.trace) if point is not None]
        if not kept:
            return points
        env = self.session.env
        on_rock = np.array([self.trace[i][0] for i in kept])
        vertex = np.array([self.trace[i][1] for i in kept])
        lift = np.asarray(env.thickness)[vertex] + THREAD_LIFT_M
        points[kept] = on_rock + np.asarray(env.rest_normals)[vertex] * lift[:, None]
        return points

    def warnings(self) -> tuple[str, ...]:
        """The HUD's warnings now: the last step's (collision, remote lost) and "near the rock"
        while the nozzle is closer than NOZZLE_TOO_CLOSE_M to the surface it points at."""
        warnings = list(self.latest.warnings)
        collision = WARNING_TEXT["collision"] in warnings
        distance = self.aim()[1]
        if not collision and math.isfinite(distance) and distance < NOZZLE_TOO_CLOSE_M:
            warnings.insert(0, WARNING_TEXT["near_rock"])
        return tuple(warnings)

    def aim(self) -> tuple[float, float, float, np.ndarray | None]:
        """(potential adhesion 0..1, distance m, angle deg, aim point (3,) or None) for the jet now."""
        key = (self.latest.nozzle.tobytes(), self.latest.jet_dir.tobytes(), int(self.session.env.seg_version.sum()))
        if self._aim_cache is None or self._aim_cache[0] != key:
            adhesion, distance, angle = self.session.engine.potential_adhesion(
                self.latest.nozzle, self.latest.jet_dir, self.session.settings)
            point = (self.latest.nozzle + self.latest.jet_dir * distance) if math.isfinite(distance) else None
            self._aim_cache = (key, (adhesion, distance, angle, point))
        return self._aim_cache[1]

    def _rock_cloud(self):
        if self._rock is None:
            from scipy.spatial import cKDTree

            env = self.session.env
            step = max(1, env.n_vertices // 50_000)  # a sparse cloud is enough for a camera
            vertices = np.asarray(env.rest_vertices)[::step]
            self._rock = (cKDTree(vertices), vertices, np.asarray(env.rest_normals)[::step])
        return self._rock

    def rock_normal(self, point: np.ndarray) -> np.ndarray:
        """The rest surface's unit normal (3,) nearest ``point`` (3,) m."""
        tree, _, normals = self._rock_cloud()
        normal = normals[tree.query(point)[1]]
        return normal / np.linalg.norm(normal)

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (k,) m of ``points`` (k, 3) to the rest surface, positive inside."""
        tree, vertices, normals = self._rock_cloud()
        _, nearest = tree.query(points)
        return np.einsum("kj,kj->k", points - vertices[nearest], normals[nearest])

    def focus(self) -> Focus:
        """What the cameras keep in view."""
        lo, hi = self.lo, self.hi
        x, y, heading = self.session.robot.carrier_pose
        adhesion, distance, angle, point = self.aim()
        hit = self.latest.hit if self.latest.hit is not None else point
        models = np.array([part.model for part in robot_parts(self.session.robot)]).reshape(-1, 4, 4)
        robot = np.linalg.inv(models) if len(models) else models
        return Focus(nozzle=self.latest.nozzle, jet_dir=self.latest.jet_dir, hit=hit,
                     carrier=np.array([x, y, float(lo[2])]), heading=heading,
                     lo=lo.copy(), hi=hi.copy(), floor_z=float(lo[2]), clearance=self.clearance,
                     sight=self.sight, robot=robot)

    def sight(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True when the surface (concrete included) does not cut the line from ``a`` to ``b``
        (3,) m; the last SIGHT_END_M before ``b`` is left out, since ``b`` may lie on it."""
        delta = np.asarray(b, dtype=np.float64) - np.asarray(a, dtype=np.float64)
        length = float(np.linalg.norm(delta))
        if length <= SIGHT_END_M:
            return True
        tri = self.session.engine.cast(np.asarray(a, dtype=np.float64), delta / length, 1e-9, _ONE_RAY,
                                       max_range=length - SIGHT_END_M)[0]
        return bool(tri[0] < 0)

    def hud(self, camera_mode: str = "", paused: bool = False,
            results: tuple[str, tuple[str, ...]] | None = None, overlay: bool = False) -> HudState:
        """The HUD's state now; ``overlay``: the thickness overlay is shown (its legend too)."""
        session = self.session
        totals = session.engine.totals
        adhesion, distance, angle, point = self.aim()
        settings = session.settings
        return HudState(
            time_s=session.time_s, time_limit_s=session.scenario.time_limit_s,
            sprayed_m3=totals.sprayed_m3, adhered_m3=totals.adhered_m3, overspray_m3=totals.overspray_m3,
            rebound_m3=totals.rebound_m3, fallout_m3=totals.fallout_m3,
            pump_m3h=settings.pump_m3h, accelerator_pct=settings.accelerator_pct,
            air_pressure_bar=settings.air_pressure_bar, spraying=self.latest.spraying,
            potential_adhesion=adhesion if point is not None else None,
            distance_m=distance, angle_deg=angle,
            requirements=requirement_lines(session.evaluation),
            warnings=self.warnings(), camera=camera_mode, paused=paused, results=results,
            legend=Legend(session.scenario.target_thickness_mm, self.tolerance,
                          session.scenario.assessed_region is not None) if overlay else None)

    def frame(self, camera, *, camera_mode: str = "", overlay: bool = True, hud: bool = True,
              paused: bool = False, results: tuple[str, tuple[str, ...]] | None = None, **options) -> Frame:
        """A :class:`Frame` of the session now; ``options`` go to the Frame (stereo, ...)."""
        session = self.session
        adhesion, distance, angle, point = self.aim()
        aim = None
        if point is not None:
            aim = (point, -self.latest.jet_dir, adhesion)
        popped = session.targets_popped
        targets = [Target(tuple(t.position), t.radius_m) for t, gone in
                   zip(session.scenario.targets, popped, strict=True) if not gone]
        return Frame(
            camera=camera, lights=robot_lights(session.robot) + self.tunnel_lights,
            parts=robot_parts(session.robot), path=self.path(), targets=targets, aim=aim,
            particles=self.particles,
            hud=self.hud(camera_mode, paused, results, overlay) if hud else None, overlay=overlay,
            target_thickness_m=session.scenario.target_thickness_mm / 1000.0,
            tolerance=self.tolerance, **options)
