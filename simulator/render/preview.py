"""Preview image of an environment: a perspective view down the tunnel and the region map.

The view is rendered headless with moderngl (EGL; Mesa's llvmpipe where there is no GPU) from
inside the tunnel near its start, looking along the axis towards the face, each region in its
own colour under a headlight. Below it, the unwrapped map: chainage across, girth down (from the
left wall foot over the crown to the right wall foot and back along the invert), and the face on
its own panel (across by up), with a legend giving each region's area.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

# Region colours (sRGB); other region names get colours from PALETTE in order.
REGION_COLOURS: dict[str, tuple[int, int, int]] = {
    "invert": (150, 122, 92),
    "left_wall": (72, 132, 205),
    "crown": (226, 178, 62),
    "right_wall": (88, 182, 112),
    "face": (204, 84, 78),
}
PALETTE = [(160, 100, 190), (90, 190, 200), (230, 130, 170), (140, 150, 60)]
BACKGROUND = (24, 26, 30)
TEXT = (235, 235, 235)

_VERTEX_SHADER = """
#version 330 core
uniform mat4 mvp;
in vec3 in_position;
in vec3 in_normal;
in vec3 in_colour;
out vec3 v_position;
out vec3 v_normal;
out vec3 v_colour;
void main() {
    v_position = in_position;
    v_normal = in_normal;
    v_colour = in_colour;
    gl_Position = mvp * vec4(in_position, 1.0);
}
"""

_FRAGMENT_SHADER = """
#version 330 core
uniform vec3 eye;
uniform float fog;
in vec3 v_position;
in vec3 v_normal;
in vec3 v_colour;
out vec4 colour;
void main() {
    vec3 to_eye = eye - v_position;
    float distance = length(to_eye);
    float lambert = abs(dot(normalize(v_normal), to_eye / distance));
    float light = (0.2 + 0.8 * lambert) / (1.0 + distance / fog);
    colour = vec4(pow(v_colour * light, vec3(1.0 / 2.2)), 1.0);
}
"""


def region_colours(region_names: tuple[str, ...]) -> np.ndarray:
    """(k, 3) uint8 colour of each region, in region order."""
    extra = iter(PALETTE * (1 + len(region_names) // len(PALETTE)))
    return np.array([REGION_COLOURS.get(name) or next(extra) for name in region_names], dtype=np.uint8)


def _look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    forward = target - eye
    forward /= np.linalg.norm(forward)
    side = np.cross(forward, up)
    side /= np.linalg.norm(side)
    true_up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def _perspective(fov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    proj = np.zeros((4, 4))
    proj[0, 0], proj[1, 1] = f / aspect, f
    proj[2, 2] = (far + near) / (near - far)
    proj[2, 3] = 2.0 * far * near / (near - far)
    proj[3, 2] = -1.0
    return proj


def _camera(vertices: np.ndarray, chainage: np.ndarray, shell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eye near the start of the tunnel on its centre line, and a target down the tunnel."""
    c = chainage[shell]
    start, end = float(c.min()), float(c.max())
    near = shell & (chainage <= start + 1.0)
    ahead = min(12.0, 0.7 * (end - start))
    far = shell & (np.abs(chainage - (start + 1.0 + ahead)) <= 0.5)
    if not far.any():
        far = shell
    floor = float(vertices[near, 2].min())
    height = float(vertices[near, 2].max()) - floor
    eye = vertices[near].mean(axis=0)
    eye[2] = floor + 0.5 * height
    target = vertices[far].mean(axis=0)
    target[2] = floor + 0.42 * height
    return eye, target


def render_view(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, colours: np.ndarray,
                eye: np.ndarray, target: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Rasterise the mesh from ``eye`` towards ``target``: (height, width, 3) uint8 image.

    vertices, normals : (n, 3) float64;  faces : (m, 3) int;  colours : (n, 3) uint8
    """
    from simulator.render.gl import headless_context

    width, height = size
    ctx = headless_context()
    try:
        program = ctx.program(vertex_shader=_VERTEX_SHADER, fragment_shader=_FRAGMENT_SHADER)
        extent = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
        # Coordinates relative to the eye keep float32 precise far from the origin.
        view = _look_at(np.zeros(3), target - eye, np.array([0.0, 0.0, 1.0]))
        mvp = _perspective(75.0, width / height, 0.05, 2.0 * extent + 1.0) @ view
        program["mvp"].write(mvp.T.astype("f4").tobytes())
        program["eye"].value = (0.0, 0.0, 0.0)
        program["fog"].value = 25.0
        data = np.hstack([vertices - eye, normals, colours / 255.0]).astype("f4")
        vbo = ctx.buffer(data.tobytes())
        ibo = ctx.buffer(np.ascontiguousarray(faces, dtype="i4").tobytes())
        vao = ctx.vertex_array(program, [(vbo, "3f 3f 3f", "in_position", "in_normal", "in_colour")],
                               index_buffer=ibo)
        fbo = ctx.simple_framebuffer((width, height), components=3)
        fbo.use()
        fbo.clear(*(c / 255.0 for c in BACKGROUND), depth=1.0)
        ctx.enable(ctx.DEPTH_TEST)
        vao.render()
        pixels = np.frombuffer(fbo.read(components=3, alignment=1), dtype=np.uint8)
    finally:
        ctx.release()
    return pixels.reshape(height, width, 3)[::-1]


def _nearest_image(points: np.ndarray, colours: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   size: tuple[int, int], reach: float) -> np.ndarray:
    """Colour each pixel of a 2D box by the nearest point: (height, width, 3) uint8."""
    from scipy.spatial import cKDTree

    width, height = size
    xs = lo[0] + (np.arange(width) + 0.5) / width * (hi[0] - lo[0])
    ys = lo[1] + (np.arange(height) + 0.5) / height * (hi[1] - lo[1])
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    distance, index = cKDTree(points).query(grid, distance_upper_bound=reach, workers=-1)
    image = np.empty((len(grid), 3), dtype=np.uint8)
    image[:] = BACKGROUND
    hit = np.isfinite(distance)
    image[hit] = colours[index[hit]]
    return image.reshape(height, width, 3)


def preview_image(env: Any, size: tuple[int, int] = (1200, 1000), title: str | None = None):
    """The preview of an Environment or Surface as a Pillow image.

    env  : has vertices (or rest_vertices), faces, region_id, region_names, chainage, girth
    size : (width, height) pixels of the whole image
    """
    from PIL import Image, ImageDraw, ImageFont

    from simulator.environment import regions
    from simulator.environment.geometry import vertex_normals

    vertices = np.asarray(env.rest_vertices if hasattr(env, "rest_vertices") else env.vertices)
    faces = np.asarray(env.faces)
    names = tuple(env.region_names)
    region_id = np.asarray(env.region_id)
    chainage, girth = np.asarray(env.chainage), np.asarray(env.girth)
    palette = region_colours(names)
    colours = palette[region_id]
    normals = getattr(env, "rest_normals", None)
    if normals is None:
        normals = vertex_normals(vertices, faces.astype(np.int32))
    face_index = names.index("face") if "face" in names else -1
    shell = region_id != face_index

    width, height = size
    view_height = int(height * 0.6)
    eye, target = _camera(vertices, chainage, shell)
    view = render_view(vertices, faces, np.asarray(normals), colours, eye, target, (2 * width, 2 * view_height))
    canvas = Image.new("RGB", (width, height), BACKGROUND)
    canvas.paste(Image.fromarray(view).resize((width, view_height), Image.Resampling.LANCZOS), (0, 0))

    font = ImageFont.load_default(size=14)
    draw = ImageDraw.Draw(canvas)
    margin, legend_width = 48, 190
    map_top = view_height + 28
    map_height = height - map_top - 40
    has_face = (~shell).any()
    face_width = int(map_height * 0.9) if has_face else 0
    map_width = width - 2 * margin - legend_width - face_width - (24 if has_face else 0)
    spacing = float(np.median(np.linalg.norm(vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1)))
    c_lo, c_hi = float(chainage[shell].min()), float(chainage[shell].max())
    g_lo, g_hi = float(girth[shell].min()), float(girth[shell].max())
    scale = np.array([(c_hi - c_lo) / map_width, (g_hi - g_lo) / map_height])
    reach = 3.0 * spacing / float(scale.min())
    flat = np.column_stack([chainage[shell], girth[shell]]) / scale
    image = _nearest_image(flat, colours[shell], np.array([c_lo, g_lo]) / scale,
                           np.array([c_hi, g_hi]) / scale, (map_width, map_height), reach)
    canvas.paste(Image.fromarray(image), (margin, map_top))
    draw.text((margin, map_top + map_height + 6), f"chainage {c_lo:.0f} - {c_hi:.0f} m", fill=TEXT, font=font)
    draw.text((margin, map_top - 20), "unwrapped: girth down from the left wall foot", fill=TEXT, font=font)
    if has_face:
        fx = vertices[~shell]
        # Across and up on the face plane, from the face's own coordinates.
        across = girth[~shell]
        up = fx[:, 2]
        lo = np.array([across.min(), up.min()])
        hi = np.array([across.max(), up.max()])
        box = float(max(hi - lo))
        lo, hi = (lo + hi) / 2 - box / 2, (lo + hi) / 2 + box / 2
        face_scale = box / face_width
        face = _nearest_image(np.column_stack([across, up]) / face_scale, colours[~shell],
                              lo / face_scale, hi / face_scale, (face_width, face_width),
                              3.0 * spacing / face_scale)
        left = margin + map_width + 24
        canvas.paste(Image.fromarray(face[::-1]), (left, map_top))
        draw.text((left, map_top - 20), "face", fill=TEXT, font=font)

    areas = regions.region_areas(vertices, faces, region_id, names)
    x0 = width - margin - legend_width + 16
    y = map_top
    for i, name in enumerate(names):
        draw.rectangle([x0, y + 2, x0 + 14, y + 16], fill=tuple(int(v) for v in palette[i]))
        draw.text((x0 + 22, y), f"{name}  {areas[name]:.1f} m2", fill=TEXT, font=font)
        y += 24
    if title:
        draw.text((12, 10), title, fill=TEXT, font=ImageFont.load_default(size=18))
    return canvas


def write_preview(env: Any, path: str | Path, size: tuple[int, int] = (1200, 1000),
                  title: str | None = None) -> Path:
    """Render :func:`preview_image` and save it as a PNG. Returns the path."""
    path = Path(path)
    preview_image(env, size, title).save(path, format="PNG")
    return path
