"""Camera modes: free, auto-tracking, fixed viewpoints, swap (the remote drives it) and map.

A :class:`CameraRig` holds one controller per mode and the current :class:`Camera`; each frame
it gets the user's view input (:class:`ViewInput`: mouse, fly keys, the remote's camera axes
and, in swap mode, its machine sticks) and what the camera should keep an eye on
(:class:`Focus`: nozzle, hit point, carrier, the tunnel's bounds), and moves the camera.

* **free** — fly anywhere: mouse to look, WASD (+ Q/E down/up) to move while flying.
* **tracking** — stays behind and above the nozzle, far enough back that the nozzle and the
  jet's hit point are both in frame, smoothed so it never jerks; the camera axes orbit it.
* **fixed** — a set of viewpoints around the robot (operator's stand, side, face, overview),
  the next-view key steps through them.

Tracking and the fixed viewpoints each have a wanted spot; the eye goes to the spot nearest it
that keeps :data:`CAMERA_CLEARANCE_M` from the rock, sees the nozzle and the hit point past the
rock and the robot, and frames both (:func:`best_eye`). The free, swap and map cameras of a new
rig start from the overview viewpoint.
* **swap** — the remote's sticks drive the camera instead of the boom (orbit around the work
  between nozzle and hit point, dolly in and out); the robot holds still meanwhile.
* **map** — drag with the mouse to look around, click the floor to walk there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from simulator.render.camera import Camera

MODES = ("free", "tracking", "fixed", "swap", "map")
EYE_HEIGHT_M = 1.7  # standing operator's eye height
FLY_SPEED_M_S = 4.0
WALK_SPEED_M_S = 2.0  # brisk walking pace
LOOK_RAD_PER_PX = 0.004
STICK_RATE_RAD_S = 1.2  # full stick turns the camera at this rate
SMOOTHING_S = 0.35  # time constant of the tracking camera's easing
MAX_PITCH = math.radians(85.0)


@dataclass(frozen=True)
class Focus:
    """What the cameras look at. All (3,) metres; ``hit`` None when the jet reaches nothing;
    ``lo`` / ``hi`` the tunnel's bounds; ``heading`` the carrier's heading, radians;
    ``clearance`` (k, 3) points -> (k,) signed distance to the rock, metres, positive inside
    the tunnel (None: only the bounds keep the camera in); ``sight`` (a (3,), b (3,)) -> True
    when no rock lies between a and b (None: not checked); ``robot`` (k, 4, 4) the inverses of
    the robot parts' model matrices, each mapping world points into its unit shape (a part holds
    the points within 0.5 of its origin on every axis), so the cameras keep the boom out of the
    way (None: not checked)."""

    nozzle: np.ndarray
    jet_dir: np.ndarray
    hit: np.ndarray | None
    carrier: np.ndarray
    heading: float
    lo: np.ndarray
    hi: np.ndarray
    floor_z: float = 0.0
    clearance: Callable[[np.ndarray], np.ndarray] | None = None
    sight: Callable[[np.ndarray, np.ndarray], bool] | None = None
    robot: np.ndarray | None = None

    @property
    def aim(self) -> np.ndarray:
        """The hit point, or 1.5 m along the jet where it reaches nothing."""
        if self.hit is not None:
            return np.asarray(self.hit, dtype=np.float64)
        return np.asarray(self.nozzle, dtype=np.float64) + np.asarray(self.jet_dir) * 1.5

    @property
    def work(self) -> np.ndarray:
        """Half way between the nozzle and the hit point: what the cameras look at."""
        return (np.asarray(self.nozzle, dtype=np.float64) + self.aim) / 2


@dataclass
class ViewInput:
    """The user's view controls for one frame.

    look       : mouse motion (dx, dy) in pixels (free always; map only while ``dragging``)
    move       : fly keys (forward, right, up), each -1..1 (free mode)
    camera_axes: the control state's camera axes (pan, tilt, zoom), each -1..1
    sticks     : machine axes of the control state (swap mode uses boom_slew, boom_lift,
                 boom_telescope and drive)
    click      : a floor click in normalised device coordinates (x, y in -1..1), or None
    next_view  : step to the next fixed viewpoint
    """

    look: tuple[float, float] = (0.0, 0.0)
    move: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_axes: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sticks: dict[str, float] = field(default_factory=dict)
    dragging: bool = False
    click: tuple[float, float] | None = None
    next_view: bool = False


def _ease(current: np.ndarray, goal: np.ndarray, dt: float, tau: float = SMOOTHING_S) -> np.ndarray:
    return current + (goal - current) * (1.0 - math.exp(-dt / tau))


def _turned(camera: Camera, d_yaw: float, d_pitch: float) -> Camera:
    return replace(camera, yaw=camera.yaw + d_yaw,
                   pitch=float(np.clip(camera.pitch + d_pitch, -MAX_PITCH, MAX_PITCH)))


def _inside(point: np.ndarray, focus: Focus, margin: float = 0.5) -> np.ndarray:
    """``point`` pulled inside the tunnel's bounds by ``margin`` metres."""
    lo = focus.lo + margin
    hi = focus.hi - margin
    lo[2] = max(lo[2], focus.floor_z + 0.6)
    return np.clip(point, lo, np.maximum(hi, lo))


CAMERA_CLEARANCE_M = 0.4  # the documented least distance of a camera from the rock
# The cameras aim for this much: their clearance comes from a sparse vertex cloud, which can
# read a little more than the true distance to the surface between the vertices.
_CLEARANCE_AIM_M = CAMERA_CLEARANCE_M + 0.15
ROBOT_MARGIN = 0.08  # a part's unit shape grown by this share per axis for the boom checks
NOZZLE_END_M = 0.35  # the last stretch of a sight line to the nozzle lies inside the nozzle head
ROBOT_CLEARANCE_M = 0.8  # nearer, a boom section fills the view
MIN_WORK_DISTANCE_M = 1.2  # closer than this the camera is in the operator's way of the jet
FRAME_SHARE = 0.8  # nozzle and hit point kept within this share of the half field of view


def anchor(focus: Focus) -> np.ndarray:
    """A point surely in the clear: above the carrier, half way up the tunnel (capped at 3 m)."""
    carrier = np.asarray(focus.carrier, dtype=np.float64)
    height = min(3.0, (float(focus.hi[2]) - focus.floor_z) / 2)
    return np.array([carrier[0], carrier[1], focus.floor_z + height])


def pulled_in(eye: np.ndarray, focus: Focus, start: np.ndarray | None = None) -> np.ndarray:
    """``eye`` (3,), or the furthest point towards it from ``start`` (by default the
    :func:`anchor`, a point in the clear) that stays in the tunnel at least the cameras'
    clearance from the rock. Searching from a point in the clear, never from the rock itself,
    keeps the camera off the rock even when the wanted spot lies behind it."""
    eye = _inside(np.asarray(eye, dtype=np.float64), focus)
    if focus.clearance is None:
        return eye
    start = anchor(focus) if start is None else np.asarray(start, dtype=np.float64)
    steps = np.linspace(0.0, 1.0, 25)
    points = start + steps[:, None] * (eye - start)
    ok = focus.clearance(points) >= _CLEARANCE_AIM_M
    if ok.all():
        return eye
    if not ok[0]:  # the start itself is too close: the best of the line
        return points[int(np.argmax(focus.clearance(points)))]
    return points[int(np.argmin(ok)) - 1]



def _robot_inside(focus: Focus, points: np.ndarray, grow: float = ROBOT_MARGIN, grow_m: float = 0.0
                  ) -> np.ndarray:
    """(n,) bool: which of ``points`` (n, 3) lie within a robot part grown by ``grow`` of its
    size and by ``grow_m`` metres on every side."""
    if focus.robot is None or len(focus.robot) == 0 or len(points) == 0:
        return np.zeros(len(points), dtype=bool)
    inverse = focus.robot[:, :3, :3]
    local = np.matmul(points[None, :, :], inverse.transpose(0, 2, 1)) + focus.robot[:, None, :3, 3]
    # a row of the inverse has the length 1 / (the part's size along that axis)
    bound = 0.5 + grow + grow_m * np.linalg.norm(inverse, axis=2)
    return (np.abs(local) <= bound[:, None, :]).all(axis=2).any(axis=0)


def robot_between(focus: Focus, eye: np.ndarray, point: np.ndarray, skip_end_m: float = 0.0) -> bool:
    """True when a robot part lies on the line from ``eye`` to ``point`` (the last
    ``skip_end_m`` metres before ``point`` left out)."""
    eye, point = np.asarray(eye, dtype=np.float64), np.asarray(point, dtype=np.float64)
    length = float(np.linalg.norm(point - eye))
    reach = length - skip_end_m
    if reach <= 0:
        return False
    t = np.linspace(0.0, reach / max(length, 1e-9), max(2, int(reach / 0.04)))
    return bool(_robot_inside(focus, eye + t[:, None] * (point - eye)).any())


def sees(focus: Focus, eye: np.ndarray, point: np.ndarray, skip_end_m: float = 0.0) -> bool:
    """True when neither the rock nor the robot hides ``point`` from ``eye``."""
    if focus.sight is not None and not focus.sight(np.asarray(eye, dtype=np.float64),
                                                  np.asarray(point, dtype=np.float64)):
        return False
    return not robot_between(focus, eye, point, skip_end_m)


def frames(eye: np.ndarray, target: np.ndarray, points: list[np.ndarray], fov_deg: float) -> bool:
    """True when a camera at ``eye`` looking at ``target`` has every one of ``points`` within
    FRAME_SHARE of its half (vertical) field of view."""
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= max(np.linalg.norm(forward), 1e-9)
    limit = math.cos(math.radians(fov_deg) / 2 * FRAME_SHARE)
    for point in points:
        ray = np.asarray(point, dtype=np.float64) - eye
        if float(ray @ forward) < limit * float(np.linalg.norm(ray)):
            return False
    return True


def view_score(eye: np.ndarray, focus: Focus, fov_deg: float) -> tuple[bool, ...]:
    """How well ``eye`` frames the work, best first: (sees the hit point, sees the nozzle, clear
    of the robot by ROBOT_CLEARANCE_M, in frame, far enough from the work)."""
    nozzle, aim, work = np.asarray(focus.nozzle, dtype=np.float64), focus.aim, focus.work
    return (sees(focus, eye, aim), sees(focus, eye, nozzle, NOZZLE_END_M),
            not bool(_robot_inside(focus, eye[None], 0.0, ROBOT_CLEARANCE_M)[0]),
            frames(eye, work, [nozzle, aim], fov_deg),
            min(np.linalg.norm(eye - nozzle), np.linalg.norm(eye - aim)) >= MIN_WORK_DISTANCE_M)


def _turn(vector: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1], vector[2]])


TURNS = (0.0, 0.4, -0.4, 0.8, -0.8, 1.2, -1.2, 1.7, -1.7, 2.3, -2.3, math.pi)
SCALES = (1.0, 0.75, 1.3, 0.55)
LIFTS_M = (0.0, 1.0, -0.8)


def candidates(eye: np.ndarray, centre: np.ndarray):
    """Eyes near the wanted ``eye``, nearest first: turned about the vertical through
    ``centre``, moved nearer and further and up and down."""
    offset = np.asarray(eye, dtype=np.float64) - centre
    for turn in TURNS:
        for scale in SCALES:
            for lift in LIFTS_M:
                yield centre + _turn(offset, turn) * scale + np.array([0.0, 0.0, lift])


def best_eye(eye: np.ndarray, focus: Focus, fov_deg: float, keep: np.ndarray | None = None
             ) -> np.ndarray:
    """The eye nearest the wanted ``eye`` (3,) that is in the clear, sees the nozzle and the hit
    point past the rock and the boom and frames both; ``keep`` (an eye chosen before) is kept
    while it still does (no hopping between equally good spots). Where no spot does, the best
    of those tried."""
    if keep is not None and all(view_score(keep, focus, fov_deg)) and \
            (focus.clearance is None or focus.clearance(keep[None])[0] >= _CLEARANCE_AIM_M):
        return keep
    centre = focus.work
    best, best_score = None, None
    for wanted in candidates(eye, centre):
        placed = pulled_in(wanted, focus)
        score = view_score(placed, focus, fov_deg)
        if all(score):
            return placed
        if best_score is None or score > best_score:
            best, best_score = placed, score
    return best
def floor_point(camera: Camera, ndc: tuple[float, float], aspect: float, floor_z: float
                ) -> np.ndarray | None:
    """Where the pixel at normalised device coordinates ``ndc`` meets the plane z = floor_z."""
    top = math.tan(math.radians(camera.fov_deg) / 2)
    direction = (camera.forward + camera.right * (ndc[0] * top * aspect)
                 + np.cross(camera.right, camera.forward) * (ndc[1] * top))
    origin = np.asarray(camera.position, dtype=np.float64)
    if direction[2] >= -1e-6:
        return None
    t = (floor_z - origin[2]) / direction[2]
    return origin + t * direction


class TrackingCamera:
    """Behind and above the nozzle, both the nozzle and the hit point in frame."""

    def __init__(self) -> None:
        self.orbit = 0.6  # yaw offset from straight behind, radians: off the boom's line
        self.height = 0.35  # elevation of the view, radians
        self.zoom = 1.0
        self._position: np.ndarray | None = None
        self._target: np.ndarray | None = None
        self._chosen: np.ndarray | None = None

    def goal(self, camera: Camera, focus: Focus) -> tuple[np.ndarray, np.ndarray]:
        nozzle = np.asarray(focus.nozzle, dtype=np.float64)
        hit = focus.aim
        target = focus.work
        span = float(np.linalg.norm(hit - nozzle))
        half_fov = math.radians(camera.fov_deg) / 2 * 0.6  # keep a margin around the pair
        distance = (span / 2 / math.tan(half_fov) + 2.0) * self.zoom
        work = hit - np.asarray(focus.carrier)
        back = -work[:2] / max(np.linalg.norm(work[:2]), 1e-6)
        yaw = math.atan2(back[1], back[0]) + self.orbit
        offset = np.array([math.cos(yaw) * math.cos(self.height), math.sin(yaw) * math.cos(self.height),
                           math.sin(self.height)]) * distance
        # the wanted spot may lie in the rock or behind the boom: the nearest spot that sees both
        self._chosen = best_eye(target + offset, focus, camera.fov_deg, self._chosen)
        return self._chosen, target

    def update(self, camera: Camera, dt: float, view: ViewInput, focus: Focus) -> Camera:
        pan, tilt, zoom = view.camera_axes
        self.orbit += pan * STICK_RATE_RAD_S * dt
        self.height = float(np.clip(self.height + tilt * STICK_RATE_RAD_S * dt, -0.3, 1.3))
        self.zoom = float(np.clip(self.zoom * math.exp(-zoom * dt), 0.4, 3.0))
        if pan or tilt or zoom:  # the user moves the camera: go where asked, not where it was
            self._chosen = None
        position, target = self.goal(camera, focus)
        if self._position is None:
            self._position, self._target = position, target
        self._position = _ease(self._position, position, dt)
        self._target = _ease(self._target, target, dt, SMOOTHING_S / 2)
        return camera.moved_to(self._position).looking_at(self._target)

    def reset(self) -> None:
        self._position = self._target = self._chosen = None


class FixedCamera:
    """Viewpoints placed from the carrier's pose and the work; ``next_view`` steps through them.

    Each viewpoint has a wanted spot (the operator's stand behind the carrier, beside the work,
    in front of it looking back, high over the carrier); the eye is the spot nearest it that
    keeps the cameras' clearance from the rock and sees the nozzle and the hit point past the
    rock and the boom (:func:`best_eye`).
    """

    NAMES = ("operator", "side", "face", "overview")

    def __init__(self) -> None:
        self.index = 0
        self._chosen: dict[str, np.ndarray] = {}

    def wanted(self, focus: Focus, name: str) -> np.ndarray:
        """The wanted eye (3,) of viewpoint ``name``, before the checks."""
        carrier = np.asarray(focus.carrier, dtype=np.float64)
        ahead = np.array([-math.sin(focus.heading), math.cos(focus.heading), 0.0])
        side = np.array([ahead[1], -ahead[0], 0.0])
        work = focus.work
        up = np.array([0.0, 0.0, 1.0])
        floor = focus.floor_z
        if name == "operator":  # standing beside the carrier's rear wheel, as on site
            eye = carrier - ahead * 5.5 + side * 1.5
            eye[2] = floor + EYE_HEIGHT_M
        elif name == "side":
            eye = work - side * 3.0 - ahead * 1.5
            eye[2] = max(work[2], floor + EYE_HEIGHT_M)
        elif name == "face":  # ahead of the work and off to one side, looking back at it
            eye = work + ahead * 3.0 + side * 2.0 + up * 0.8
        else:
            eye = carrier - ahead * 7.0
            eye[2] = float(focus.hi[2]) - 1.0
        return eye

    def viewpoint(self, focus: Focus, fov_deg: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
        """(eye (3,), target (3,)) of the current viewpoint, metres."""
        name = self.NAMES[self.index]
        eye = best_eye(self.wanted(focus, name), focus, fov_deg, self._chosen.get(name))
        self._chosen[name] = eye
        return eye, focus.work

    def update(self, camera: Camera, dt: float, view: ViewInput, focus: Focus) -> Camera:
        if view.next_view:
            self.index = (self.index + 1) % len(self.NAMES)
        eye, target = self.viewpoint(focus, camera.fov_deg)
        return camera.moved_to(eye).looking_at(target)

    def reset(self) -> None:
        self._chosen = {}


class FreeCamera:
    """Fly anywhere (mouse look, fly keys)."""

    def update(self, camera: Camera, dt: float, view: ViewInput, focus: Focus) -> Camera:
        pan, tilt, zoom = view.camera_axes
        camera = _turned(camera, -view.look[0] * LOOK_RAD_PER_PX + pan * STICK_RATE_RAD_S * dt,
                         -view.look[1] * LOOK_RAD_PER_PX + tilt * STICK_RATE_RAD_S * dt)
        forward, right, up = view.move
        step = (camera.forward * (forward + zoom) + camera.right * right
                + np.array([0.0, 0.0, 1.0]) * up) * FLY_SPEED_M_S * dt
        return camera.moved_to(np.asarray(camera.position) + step)


class SwapCamera:
    """The remote's sticks orbit the camera around the work (between the nozzle and the hit
    point) and dolly it in and out."""

    def __init__(self) -> None:
        self.yaw = None
        self.pitch = 0.35
        self.distance = 5.0

    def update(self, camera: Camera, dt: float, view: ViewInput, focus: Focus) -> Camera:
        sticks = view.sticks
        centre = focus.work
        if self.yaw is None:  # take over from wherever the camera was
            offset = np.asarray(camera.position) - centre
            self.distance = float(np.clip(np.linalg.norm(offset), 2.5, 25.0))
            self.yaw = math.atan2(offset[1], offset[0])
            self.pitch = math.asin(float(np.clip(offset[2] / self.distance, -0.99, 0.99)))
        self.yaw += (sticks.get("boom_slew", 0.0) + view.camera_axes[0]) * STICK_RATE_RAD_S * dt
        self.pitch = float(np.clip(self.pitch + (sticks.get("boom_lift", 0.0) + view.camera_axes[1])
                                   * STICK_RATE_RAD_S * dt, -1.2, 1.4))
        dolly = sticks.get("boom_telescope", 0.0) + sticks.get("drive", 0.0) + view.camera_axes[2]
        self.distance = float(np.clip(self.distance * math.exp(-dolly * dt), 1.0, 25.0))
        offset = np.array([math.cos(self.yaw) * math.cos(self.pitch),
                           math.sin(self.yaw) * math.cos(self.pitch), math.sin(self.pitch)])
        eye = pulled_in(centre + offset * self.distance, focus)
        return camera.moved_to(eye).looking_at(centre)

    def reset(self) -> None:
        self.yaw = None


class MapCamera:
    """Drag to look; click the floor to walk there at walking pace, eyes at standing height."""

    def __init__(self) -> None:
        self.destination: np.ndarray | None = None

    def update(self, camera: Camera, dt: float, view: ViewInput, focus: Focus, aspect: float = 16 / 9
               ) -> Camera:
        if view.dragging:
            camera = _turned(camera, -view.look[0] * LOOK_RAD_PER_PX, -view.look[1] * LOOK_RAD_PER_PX)
        if view.click is not None:
            point = floor_point(camera, view.click, aspect, focus.floor_z)
            if point is not None:
                self.destination = _inside(point + np.array([0.0, 0.0, EYE_HEIGHT_M]), focus, 0.6)
        if self.destination is not None:
            position = np.asarray(camera.position, dtype=np.float64)
            delta = self.destination - position
            distance = float(np.linalg.norm(delta))
            step = WALK_SPEED_M_S * dt
            if distance <= step:
                camera, self.destination = camera.moved_to(self.destination), None
            else:
                camera = camera.moved_to(position + delta / distance * step)
        return camera


class CameraRig:
    """The camera modes and the current camera (module docstring)."""

    def __init__(self, camera: Camera | None = None, mode: str = "tracking") -> None:
        self.camera = camera or Camera()
        self.placed = camera is not None  # False: the free, swap and map cameras start from the overview
        self.aspect = 16 / 9
        self.controllers = {"free": FreeCamera(), "tracking": TrackingCamera(), "fixed": FixedCamera(),
                            "swap": SwapCamera(), "map": MapCamera()}
        self.mode = ""
        self.set_mode(mode)

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown camera mode {mode!r}; choose one of {', '.join(MODES)}")
        if mode != self.mode:
            controller = self.controllers[mode]
            if hasattr(controller, "reset"):
                controller.reset()
            self.mode = mode

    def next_mode(self) -> str:
        self.set_mode(MODES[(MODES.index(self.mode) + 1) % len(MODES)])
        return self.mode

    @property
    def drives_camera(self) -> bool:
        """True in swap mode: the machine sticks belong to the camera, the robot holds still."""
        return self.mode == "swap"

    def overview(self, focus: Focus) -> Camera:
        """The camera at the fixed "overview" viewpoint: high behind the carrier, in the clear,
        looking at the work."""
        fixed = FixedCamera()
        fixed.index = FixedCamera.NAMES.index("overview")
        eye, target = fixed.viewpoint(focus, self.camera.fov_deg)
        return self.camera.moved_to(eye).looking_at(target)

    def update(self, dt: float, view: ViewInput, focus: Focus) -> Camera:
        controller = self.controllers[self.mode]
        if not self.placed and self.mode in ("free", "swap", "map"):
            self.camera = self.overview(focus)
        self.placed = True
        if self.mode == "map":
            self.camera = controller.update(self.camera, dt, view, focus, self.aspect)
        else:
            self.camera = controller.update(self.camera, dt, view, focus)
        return self.camera

    def settle(self, focus: Focus, seconds: float = 3.0, dt: float = 1 / 30) -> Camera:
        """Run the current mode with no input for ``seconds`` (snapshots: let easing finish)."""
        for _ in range(int(seconds / dt)):
            self.update(dt, ViewInput(), focus)
        return self.camera
