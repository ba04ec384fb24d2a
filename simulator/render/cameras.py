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
    the tunnel (None: only the bounds keep the camera in)."""

    nozzle: np.ndarray
    jet_dir: np.ndarray
    hit: np.ndarray | None
    carrier: np.ndarray
    heading: float
    lo: np.ndarray
    hi: np.ndarray
    floor_z: float = 0.0
    clearance: Callable[[np.ndarray], np.ndarray] | None = None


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


CAMERA_CLEARANCE_M = 0.4


def within_reach(target: np.ndarray, eye: np.ndarray, focus: Focus) -> np.ndarray:
    """``eye`` (3,), or the furthest point towards it from ``target`` that stays in the tunnel,
    at least CAMERA_CLEARANCE_M from the rock (the camera never ends up inside the rock)."""
    eye = _inside(np.asarray(eye, dtype=np.float64), focus)
    if focus.clearance is None:
        return eye
    target = np.asarray(target, dtype=np.float64)
    steps = np.linspace(0.0, 1.0, 17)[1:]
    points = target + steps[:, None] * (eye - target)
    ok = focus.clearance(points) >= CAMERA_CLEARANCE_M
    if ok.all():
        return eye
    first_bad = int(np.argmin(ok))
    return points[first_bad - 1] if first_bad > 0 else target + 0.02 * (eye - target)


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

    def goal(self, camera: Camera, focus: Focus) -> tuple[np.ndarray, np.ndarray]:
        nozzle = np.asarray(focus.nozzle, dtype=np.float64)
        hit = nozzle + np.asarray(focus.jet_dir) * 1.5 if focus.hit is None else np.asarray(focus.hit)
        target = (nozzle + hit) / 2
        span = float(np.linalg.norm(hit - nozzle))
        half_fov = math.radians(camera.fov_deg) / 2 * 0.6  # keep a margin around the pair
        distance = (span / 2 / math.tan(half_fov) + 2.0) * self.zoom
        work = hit - np.asarray(focus.carrier)
        back = -work[:2] / max(np.linalg.norm(work[:2]), 1e-6)
        yaw = math.atan2(back[1], back[0]) + self.orbit
        offset = np.array([math.cos(yaw) * math.cos(self.height), math.sin(yaw) * math.cos(self.height),
                           math.sin(self.height)]) * distance
        return within_reach(target, target + offset, focus), target

    def update(self, camera: Camera, dt: float, view: ViewInput, focus: Focus) -> Camera:
        pan, tilt, zoom = view.camera_axes
        self.orbit += pan * STICK_RATE_RAD_S * dt
        self.height = float(np.clip(self.height + tilt * STICK_RATE_RAD_S * dt, -0.3, 1.3))
        self.zoom = float(np.clip(self.zoom * math.exp(-zoom * dt), 0.4, 3.0))
        position, target = self.goal(camera, focus)
        if self._position is None:
            self._position, self._target = position, target
        self._position = _ease(self._position, position, dt)
        self._target = _ease(self._target, target, dt, SMOOTHING_S / 2)
        return camera.moved_to(self._position).looking_at(self._target)

    def reset(self) -> None:
        self._position = self._target = None


class FixedCamera:
    """Viewpoints placed around the carrier; ``next_view`` steps through them."""

    NAMES = ("operator", "side", "face", "overview")

    def __init__(self) -> None:
        self.index = 0

    def viewpoint(self, focus: Focus) -> tuple[np.ndarray, np.ndarray]:
        """(eye (3,), target (3,)) of the current viewpoint, metres."""
        carrier = np.asarray(focus.carrier, dtype=np.float64)
        ahead = np.array([-math.sin(focus.heading), math.cos(focus.heading), 0.0])
        side = np.array([ahead[1], -ahead[0], 0.0])
        work = np.asarray(focus.hit if focus.hit is not None else focus.nozzle, dtype=np.float64)
        up = np.array([0.0, 0.0, 1.0])
        name = self.NAMES[self.index]
        if name == "operator":  # standing beside the carrier's rear wheel, as on site
            eye = carrier - ahead * 5.5 + side * 1.5 + up * EYE_HEIGHT_M
        elif name == "side":
            eye = work - side * 2.5 - ahead * 2.0
            eye[2] = max(eye[2], EYE_HEIGHT_M)
        elif name == "face":
            eye = carrier + ahead * 12.0 + up * 3.0
        else:
            eye = carrier - ahead * 8.0
            eye[2] = focus.hi[2] - 0.8
        return within_reach(work, eye, focus), work

    def update(self, camera: Camera, dt: float, view: ViewInput, focus: Focus) -> Camera:
        if view.next_view:
            self.index = (self.index + 1) % len(self.NAMES)
        eye, target = self.viewpoint(focus)
        return camera.moved_to(eye).looking_at(target)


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
        nozzle = np.asarray(focus.nozzle, dtype=np.float64)
        centre = nozzle if focus.hit is None else (nozzle + np.asarray(focus.hit)) / 2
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
        eye = within_reach(centre, centre + offset * self.distance, focus)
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

    def update(self, dt: float, view: ViewInput, focus: Focus) -> Camera:
        controller = self.controllers[self.mode]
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
