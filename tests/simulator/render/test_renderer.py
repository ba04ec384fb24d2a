"""The passes of the deferred renderer produce the image a user expects (headless, EGL)."""

from __future__ import annotations

import numpy as np

from simulator.render.camera import Camera
from simulator.render.lights import SpotLight
from simulator.render.renderer import Frame, Part, Renderer, RenderSettings

from .conftest import SIZE, luminance, project

CAMERA = Camera(position=(3.0, 0.0, 0.0)).looking_at(np.zeros(3))


def _box(centre, size) -> np.ndarray:
    model = np.diag([*size, 1.0])
    model[:3, 3] = centre
    return model


def _flood(position=(2.5, 0.0, 0.0)) -> SpotLight:
    """A wide light facing the panel, lighting all of it evenly."""
    return SpotLight(position=position, direction=(-1.0, 0.0, 0.0), intensity=5.0, inner_deg=60.0,
                     outer_deg=80.0, range_m=20.0, shadows=False)


def test_the_area_under_a_spot_light_is_brighter_than_outside_it(ctx, panel):
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    spot = SpotLight(position=(2.0, -1.0, 0.0), direction=(-1.0, 0.0, 0.0), inner_deg=6.0,
                     outer_deg=10.0, intensity=30.0, shadows=False)
    renderer.render(Frame(camera=CAMERA, lights=[spot]))
    image = luminance(renderer.image())
    row, col = project(CAMERA, (0.0, -1.0, 0.0))
    lit = image[row - 3:row + 4, col - 3:col + 4].mean()
    row, col = project(CAMERA, (0.0, 1.0, 0.0))  # 2 m away on the panel, outside the cone
    dark = image[row - 3:row + 4, col - 3:col + 4].mean()
    assert lit > 60 and lit > 4 * dark


def test_the_side_in_shadow_is_darker_than_the_lit_side(ctx, panel):
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    light = SpotLight(position=(2.0, 0.0, 0.0), direction=(-1.0, 0.0, 0.0), inner_deg=40.0,
                      outer_deg=55.0, intensity=8.0, shadows=True)
    blocker = Part("box", _box((1.5, -0.25, 0.0), (0.05, 0.2, 0.3)), (0.5, 0.5, 0.5))
    renderer.render(Frame(camera=CAMERA, lights=[light], parts=[blocker]))
    image = luminance(renderer.image())
    # a box 0.5 m from the light casts a shadow four times its size on the panel
    # 2 m away: behind it around y = -1.0 m (seen past the box); the mirror spot is lit
    row, col = project(CAMERA, (0.0, -1.0, 0.0))
    shadowed = image[row - 2:row + 3, col - 2:col + 3].mean()
    row, col = project(CAMERA, (0.0, 1.0, 0.0))
    lit = image[row - 2:row + 3, col - 2:col + 3].mean()
    assert shadowed < 0.5 * lit
    assert renderer.stats.shadow_tiles_rendered == 1


def test_sprayed_areas_show_the_overlay_colour_of_their_thickness(ctx, panel):
    target = 0.05
    y = panel.rest_vertices[:, 1]
    thickness = np.where(y < -0.7, 0.0, np.where(y < 0.7, target * 1.1, target * 2.5))
    panel.set_thickness(thickness)
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    renderer.render(Frame(camera=CAMERA, lights=[_flood()], overlay=True, target_thickness_m=target,
                          tolerance=0.5))
    image = renderer.image().astype(int)
    samples = {}
    for name, where in (("bare", -1.4), ("on target", 0.0), ("too thick", 1.4)):
        row, col = project(CAMERA, (0.3, where, 1.0))  # off the specular highlight
        samples[name] = image[row - 2:row + 3, col - 2:col + 3].reshape(-1, 3).mean(axis=0)
    r, g, b = samples["bare"]
    assert b > r + 30 and b > g
    r, g, b = samples["on target"]
    assert g > r + 40 and g > b + 40
    r, g, b = samples["too thick"]
    assert r > g + 40 and r > b + 40


def test_the_path_thread_passes_the_recorded_points(ctx, panel):
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    path = np.column_stack([np.full(40, 0.3), np.linspace(-1.5, 1.5, 40), 0.6 * np.sin(np.linspace(0, 6, 40))])
    frame = Frame(camera=CAMERA, lights=[_flood()])
    renderer.render(frame)
    without = renderer.image().astype(int)
    frame.path = path
    renderer.render(frame)
    with_thread = renderer.image().astype(int)
    for point in path[2:-2:4]:
        row, col = project(CAMERA, point)
        window = (slice(row - 1, row + 2), slice(col - 1, col + 2))
        gained = (with_thread[window] - without[window]).reshape(-1, 3).max(axis=0)
        assert gained[0] > 60 and gained[0] > gained[2]  # amber: red rises most, blue least
    row, col = project(CAMERA, (0.3, 0.0, 1.5))  # far off the path: unchanged
    assert np.abs(with_thread[row, col] - without[row, col]).max() <= 2


def test_culling_and_levels_of_detail_cut_the_triangles_drawn(ctx, panel):
    whole = Camera(position=(6.0, 0.0, 0.0)).looking_at(np.zeros(3))  # the panel fills 60 %
    renderer = Renderer(ctx, SIZE, RenderSettings(lod_distances=(1e9, 1e9)))
    renderer.set_environment(panel)
    full = renderer.render(Frame(camera=whole)).triangles
    assert full == len(panel.faces)
    close = renderer.render(Frame(camera=CAMERA)).triangles  # its top and bottom out of view
    assert 0 < close < full
    away = renderer.render(Frame(camera=Camera(position=(3.0, 0.0, 0.0)).looking_at((6.0, 0.0, 0.0))))
    assert away.triangles == 0
    coarse = Renderer(ctx, SIZE, RenderSettings(lod_distances=(0.5, 1.0)))
    coarse.set_environment(panel)
    assert coarse.render(Frame(camera=whole)).triangles < full / 4


def test_only_the_segments_the_concrete_changed_are_uploaded(ctx, panel):
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    renderer.render(Frame(camera=CAMERA))
    assert renderer.render(Frame(camera=CAMERA)).vertices_uploaded == 0
    segment = 1
    lo, hi = panel.seg_vertex_ptr[segment], panel.seg_vertex_ptr[segment + 1]
    panel.thickness[lo:hi] = 0.03
    panel.vertices[lo:hi] = panel.rest_vertices[lo:hi] + 0.03 * panel.rest_normals[lo:hi]
    panel.seg_version[segment] += 1
    assert renderer.render(Frame(camera=CAMERA)).vertices_uploaded == hi - lo


def test_no_gl_errors_with_every_feature_on(ctx, panel):
    from simulator.render.gl import check_errors
    from simulator.render.hud import HudState, RequirementLine
    from simulator.render.particles import Particles, SprayView
    from simulator.render.renderer import Target

    particles = Particles(seed=1)
    spray = SprayView(nozzle=np.array([1.5, 0.0, 0.0]), jet_dir=np.array([-1.0, 0.0, 0.0]),
                      half_angle_deg=6.0, spraying=True, hit_point=np.zeros(3),
                      hit_normal=np.array([1.0, 0.0, 0.0]), rebound_fraction=0.3)
    for _ in range(30):
        particles.step(1 / 60, spray)
    hud = HudState(time_s=12.0, sprayed_m3=0.1, adhered_m3=0.08, overspray_m3=0.01, rebound_m3=0.02,
                   potential_adhesion=0.7, distance_m=1.5, angle_deg=5.0, warnings=("near the rock",),
                   requirements=(RequirementLine("coverage >= 90 %", "pending", "40 %"),))
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    frame = Frame(camera=CAMERA, lights=[_flood(), SpotLight((2.0, 0.5, 0.5), (-1.0, 0.0, 0.0))],
                  parts=[Part("cylinder", _box((1.2, 0.0, -0.5), (0.2, 0.2, 0.8))),
                         Part("sphere", _box((1.0, 0.5, 0.5), (0.2, 0.2, 0.2)))],
                  targets=[Target((1.0, -0.8, 0.6))], aim=(np.zeros(3), np.array([1.0, 0.0, 0.0]), 0.7),
                  particles=particles, hud=hud, overlay=True, path=np.array([[0.5, -1, 0], [0.5, 1, 0]]))
    renderer.render(frame)
    check_errors(ctx, "test frame")
    image = renderer.image()
    assert image.std() > 10  # a picture, not a flat fill


def _two_lamps_and_a_blocker(z: float) -> Frame:
    """Two shadow-casting lamps side by side, 2 m from the panel, and a small box between, at
    height ``z`` m: lamp A's shadow falls around y = +0.9 m, lamp B's around y = -0.9 m, each
    four times as high on the panel as the box is above the lamps."""
    lamps = [SpotLight(position=(2.0, y, 0.0), direction=(-1.0, 0.0, 0.0), inner_deg=40.0,
                       outer_deg=55.0, intensity=2.0, shadows=True) for y in (-0.3, 0.3)]
    blocker = Part("box", _box((1.5, 0.0, z), (0.05, 0.1, 0.06)), (0.5, 0.5, 0.5))
    return Frame(camera=CAMERA, lights=lamps, parts=[blocker])


def _strip(image: np.ndarray, y: float) -> np.ndarray:
    """The panel's pixels around y (m), over heights -1.6 .. 1.6 m."""
    top, col = project(CAMERA, (0.0, y, 1.6))
    bottom, _ = project(CAMERA, (0.0, y, -1.6))
    return image[top:bottom, col - 4:col + 5]


def test_a_moving_lamps_shadow_is_never_more_than_one_frame_late(ctx, panel):
    amortised = Renderer(ctx, SIZE)
    fresh = Renderer(ctx, SIZE, RenderSettings(shadow_lag_frames=0))  # every map every frame
    for renderer in (amortised, fresh):
        renderer.set_environment(panel)
    heights = [-0.35 + 0.1 * f for f in range(8)]  # the shadows move 0.4 m a frame
    seen, expected, maps = [], [], []
    for z in heights:
        frame = _two_lamps_and_a_blocker(z)
        maps.append(amortised.render(frame).shadow_tiles_rendered)
        seen.append(luminance(amortised.image()))
        fresh.render(frame)
        expected.append(luminance(fresh.image()))
    lagged = 0
    for f in range(2, len(heights)):
        for y in (0.9, -0.9):  # each lamp's shadow on its own
            now = np.abs(_strip(seen[f], y) - _strip(expected[f], y)).mean()
            before = np.abs(_strip(seen[f], y) - _strip(expected[f - 1], y)).mean()
            two_before = np.abs(_strip(seen[f], y) - _strip(expected[f - 2], y)).mean()
            assert min(now, before) < 0.5 < two_before
            lagged += before < now
    assert lagged > 0  # some shadows were a frame behind ...
    assert maps[0] == 2 and all(n == 1 for n in maps[1:])  # ... for half the maps' cost


def test_the_shadow_settles_where_the_lamp_left_it(ctx, panel):
    amortised = Renderer(ctx, SIZE)
    amortised.set_environment(panel)
    for f in range(6):
        amortised.render(_two_lamps_and_a_blocker(-0.3 + 0.1 * f))
    still = _two_lamps_and_a_blocker(0.25)
    for _ in range(2):
        amortised.render(still)
    fresh = Renderer(ctx, SIZE)
    fresh.set_environment(panel)
    fresh.render(still)
    assert np.abs(luminance(amortised.image()) - luminance(fresh.image())).max() < 1.0
    # lamp A's shadow where the box now stands (four times as high up the panel as the box)
    image = luminance(amortised.image())
    row, col = project(CAMERA, (0.0, 0.9, 1.0))
    shadowed = image[row - 1:row + 2, col - 1:col + 2].mean()
    row, col = project(CAMERA, (0.0, 0.9, -1.0))
    lit = image[row - 1:row + 2, col - 1:col + 2].mean()
    assert shadowed < 0.9 * lit  # (lamp B still lights it)


def test_each_part_shows_its_own_paint(ctx, panel):
    renderer = Renderer(ctx, SIZE)
    renderer.set_environment(panel)
    red = Part("box", _box((1.0, -0.6, 0.0), (0.3, 0.4, 0.4)), (0.6, 0.05, 0.05), 0.1)
    blue = Part("box", _box((1.0, 0.6, 0.0), (0.3, 0.4, 0.4)), (0.05, 0.05, 0.6), 0.1)
    renderer.render(Frame(camera=CAMERA, lights=[_flood()], parts=[red, blue]))
    image = renderer.image().astype(np.float64)
    for part, channel in ((red, 0), (blue, 2)):
        row, col = project(CAMERA, part.model[:3, 3] + (0.15, 0.0, 0.0))
        pixel = image[row - 1:row + 2, col - 1:col + 2].reshape(-1, 3).mean(axis=0)
        assert pixel[channel] > 2 * np.delete(pixel, channel).max()
