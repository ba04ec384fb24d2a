"""Profiles: design shapes and surveyed polylines given out of order, noisy, with stray shots."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.environment import procedural, profiles, regions


def distance_to(profile: profiles.Profile, points: np.ndarray) -> np.ndarray:
    """Distance from each point to the closed loop of a profile, metres."""
    dense = profile.position(np.linspace(0.0, profile.perimeter, 20000, endpoint=False))
    return np.min(np.linalg.norm(points[:, None, :] - dense[None, :, :], axis=2), axis=1)


def survey(profile: profiles.Profile, count: int, noise: float, strays: int, seed: int) -> np.ndarray:
    """Shuffled noisy survey shots of a profile, with a few stray shots and duplicates."""
    rng = np.random.default_rng(seed)
    pts = profile.position(rng.uniform(0.0, profile.perimeter, count))
    pts += rng.normal(0.0, noise, pts.shape)
    stray = profile.position(rng.uniform(0.0, profile.perimeter, strays)) * 0.7 + [0.0, 0.6]
    pts = np.vstack([pts, stray, pts[:10]])
    return pts[rng.permutation(len(pts))]


def test_loops_start_at_the_left_wall_foot_and_run_clockwise():
    for profile in (profiles.horseshoe(), profiles.d_shaped(), profiles.circular(6.0, 5.0)):
        first = profile.points[0]
        assert first[0] < 0.0 and first[1] == pytest.approx(0.0, abs=1e-9)
        # Clockwise (x right, z up): the next point goes up the left wall.
        assert profile.points[1][1] > first[1]


def test_full_circle_girth_origin_is_where_the_floor_turns_into_the_wall():
    profile = profiles.circular(6.0)
    normal = profile.inward_normal(np.array([0.0]))[0]
    assert normal == pytest.approx([np.sqrt(0.5), np.sqrt(0.5)], abs=1e-3)


def test_shuffled_noisy_survey_gives_the_true_profile(tmp_path):
    truth = profiles.horseshoe(6.0, 5.0)
    shots = survey(truth, 600, noise=0.01, strays=6, seed=1)
    path = tmp_path / "profile.csv"
    path.write_text("x,height\n" + "\n".join(f"{x:.4f},{z:.4f}" for x, z in shots))
    cleaned = profiles.load_polyline(path)
    error = distance_to(truth, cleaned.points)
    assert np.percentile(error, 95) < 0.02
    assert error.max() < 0.05
    assert cleaned.perimeter == pytest.approx(truth.perimeter, rel=0.02)
    assert cleaned.points[0][0] < -2.0 and cleaned.points[0][1] < 0.1


def test_a_surveyed_profile_builds_the_same_tunnel_as_the_design():
    truth = profiles.horseshoe(6.0, 5.0)
    surveyed = profiles.from_points(survey(truth, 800, noise=0.01, strays=5, seed=2))
    settings = dict(length=4.0, spacing=0.1, overbreak=0.0, lookout=0.0)
    design = procedural.tunnel(truth, **settings)
    built = procedural.tunnel(surveyed, **settings)
    a = regions.region_areas(design.vertices, design.faces, design.region_id, design.region_names)
    b = regions.region_areas(built.vertices, built.faces, built.region_id, built.region_names)
    for name in ("invert", "left_wall", "crown", "right_wall", "face"):
        assert b[name] == pytest.approx(a[name], rel=0.05), name
    assert np.ptp(built.vertices, axis=0) == pytest.approx(np.ptp(design.vertices, axis=0), abs=0.03)


@pytest.mark.parametrize(
    "rows, message",
    [
        ("", "no x, height"),
        ("hello world\nthis is not a profile\n", "no x, height"),
        ("1,2\n3,4\n", "at least 8"),
        ("nan,nan\n" * 20, "at least 8"),
    ],
)
def test_bad_polyline_files_say_what_is_wrong(tmp_path, rows, message):
    path = tmp_path / "bad.txt"
    path.write_text(rows)
    with pytest.raises(profiles.ProfileError, match=message):
        profiles.load_polyline(path)


def test_a_profile_in_millimetres_is_refused_with_a_units_hint():
    shots = profiles.horseshoe().points * 1000.0
    with pytest.raises(profiles.ProfileError, match="millimetres"):
        profiles.from_points(shots)


def test_points_on_a_line_are_not_a_profile():
    line = np.column_stack([np.linspace(-3, 3, 50), np.linspace(0, 5, 50)])
    with pytest.raises(profiles.ProfileError, match="do not outline"):
        profiles.from_points(line)


def test_impossible_design_dimensions_are_refused():
    with pytest.raises(profiles.ProfileError, match="height between"):
        profiles.horseshoe(6.0, 2.0)
    with pytest.raises(profiles.ProfileError, match="rises"):
        profiles.d_shaped(6.0, 0.6, arch_radius=3.0)


def test_far_stray_shots_are_dropped_and_counted_not_taken_for_the_span():
    truth = profiles.horseshoe(6.0, 5.0)
    shots = np.vstack([survey(truth, 400, noise=0.01, strays=0, seed=4), [[70.0, 40.0], [-55.0, 2.0]]])
    cleaned, cleaning = profiles.clean_points(shots)
    assert cleaning.far_strays == 2
    assert cleaned.width == pytest.approx(6.0, abs=0.05) and cleaned.height == pytest.approx(5.0, abs=0.05)


def test_many_far_points_are_not_strays_but_a_wrong_file():
    truth = profiles.horseshoe(6.0, 5.0)
    shots = survey(truth, 100, noise=0.01, strays=0, seed=4)
    shots = np.vstack([shots, shots[:30] * 30.0])
    with pytest.raises(profiles.ProfileError, match="spans"):
        profiles.clean_points(shots)


def test_an_arch_without_invert_shots_is_reported_and_kept_apart_from_smoothing():
    truth = profiles.horseshoe(6.0, 5.0)
    shots = survey(truth, 600, noise=0.005, strays=0, seed=6)
    arch = shots[shots[:, 1] > 0.3]
    cleaned, cleaning = profiles.clean_points(arch)
    length, left, right, along_invert = cleaning.gap
    assert along_invert and length == pytest.approx(right[0] - left[0], abs=0.05)
    assert left[0] < -2.5 and right[0] > 2.5
    # The feet stay where they were surveyed, not pulled in across the gap by the smoothing.
    assert cleaned.width == pytest.approx(np.ptp(arch[:, 0]), abs=0.03)
    closed, cleaning = profiles.clean_points(shots)
    assert cleaning.gap is None
