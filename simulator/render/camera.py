"""The viewing camera: pose, projection, stereo eyes and frustum culling.

Matrices are (4, 4) float64 numpy arrays acting on column vectors (``clip = P @ V @ p``), in the
simulator frame (x across, y along the tunnel, z up, metres). A camera looks along its forward
vector, set by ``yaw`` (radians, 0 = looking along +y towards the face, positive turns left)
and ``pitch`` (radians, positive looks up). Stereo eyes are parallel cameras offset by half the
eye separation, with off-axis (asymmetric) frusta that meet at the focal plane, so objects at the
focal distance appear at screen depth and nearer ones come out of the screen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

UP = np.array([0.0, 0.0, 1.0])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = UP) -> np.ndarray:
    """View matrix (4, 4) of a camera at ``eye`` (3,) looking at ``target`` (3,), metres."""
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    forward /= max(np.linalg.norm(forward), 1e-12)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight up or down: any horizontal right will do
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def frustum(left: float, right: float, bottom: float, top: float, near: float, far: float
            ) -> np.ndarray:
    """OpenGL projection matrix (4, 4) of the frustum with the given near-plane extents (m)."""
    proj = np.zeros((4, 4))
    proj[0, 0] = 2 * near / (right - left)
    proj[1, 1] = 2 * near / (top - bottom)
    proj[0, 2] = (right + left) / (right - left)
    proj[1, 2] = (top + bottom) / (top - bottom)
    proj[2, 2] = -(far + near) / (far - near)
    proj[2, 3] = -2 * far * near / (far - near)
    proj[3, 2] = -1.0
    return proj


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """Symmetric perspective projection (4, 4); ``fov_y_deg`` is the full vertical angle."""
    top = near * math.tan(math.radians(fov_y_deg) / 2)
    return frustum(-top * aspect, top * aspect, -top, top, near, far)


def direction(yaw: float, pitch: float) -> np.ndarray:
    """Unit forward vector (3,) for yaw and pitch in radians (yaw 0 looks along +y)."""
    return np.array([-math.sin(yaw) * math.cos(pitch), math.cos(yaw) * math.cos(pitch),
                     math.sin(pitch)])


@dataclass(frozen=True)
class Camera:
    """A perspective camera pose.

    position : (3,) metres; yaw, pitch : radians; fov_deg : vertical field of view, degrees;
    near, far : clip distances, metres.
    """

    position: tuple[float, float, float] = (0.0, 0.0, 1.7)
    yaw: float = 0.0
    pitch: float = 0.0
    fov_deg: float = 60.0
    near: float = 0.05
    far: float = 200.0

    @property
    def forward(self) -> np.ndarray:
        return direction(self.yaw, self.pitch)

    @property
    def right(self) -> np.ndarray:
        right = np.cross(self.forward, UP)
        norm = np.linalg.norm(right)
        return right / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])

    def view(self) -> np.ndarray:
        eye = np.asarray(self.position, dtype=np.float64)
        return look_at(eye, eye + self.forward)

    def projection(self, aspect: float) -> np.ndarray:
        return perspective(self.fov_deg, aspect, self.near, self.far)

    def looking_at(self, target: np.ndarray) -> Camera:
        """The same camera turned to look at ``target`` (3,)."""
        delta = np.asarray(target, dtype=np.float64) - np.asarray(self.position, dtype=np.float64)
        horizontal = math.hypot(delta[0], delta[1])
        yaw = math.atan2(-delta[0], delta[1]) if horizontal > 1e-9 else self.yaw
        return replace(self, yaw=yaw, pitch=math.atan2(delta[2], horizontal))

    def moved_to(self, position: np.ndarray) -> Camera:
        return replace(self, position=tuple(float(v) for v in position))

    def eye(self, side: int, separation: float, focal: float, aspect: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """View (4, 4), projection (4, 4) and position (3,) of one stereo eye.

        side : -1 left, +1 right, 0 the centre (mono); separation : eye distance, metres;
        focal : distance of the zero-parallax plane, metres.
        """
        offset = self.right * (side * separation / 2)
        eye = np.asarray(self.position, dtype=np.float64) + offset
        view = look_at(eye, eye + self.forward)
        top = self.near * math.tan(math.radians(self.fov_deg) / 2)
        shift = -side * (separation / 2) * self.near / max(focal, self.near)
        proj = frustum(-top * aspect + shift, top * aspect + shift, -top, top, self.near, self.far)
        return view, proj, eye


def frustum_planes(view_proj: np.ndarray) -> np.ndarray:
    """The six clip planes (6, 4) of ``view_proj`` (a, b, c, d with a·x+b·y+c·z+d >= 0 inside)."""
    m = view_proj
    planes = np.array([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
    return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)


def boxes_visible(planes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Which axis-aligned boxes (k, 3) lo..hi, metres, are at least partly inside the planes (6, 4).

    Returns (k,) bool. Conservative: a box is culled only when it lies wholly outside one plane.
    """
    normals = planes[:, :3]
    # the box corner furthest along each plane normal ("positive vertex")
    corner = np.where(normals[None, :, :] >= 0, hi[:, None, :], lo[:, None, :])
    distance = np.einsum("kpj,pj->kp", corner, normals) + planes[None, :, 3]
    return np.all(distance >= 0, axis=1)
