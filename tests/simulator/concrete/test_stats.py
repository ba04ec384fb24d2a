"""Area-weighted thickness statistics and the unwrapped thickness map."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from simulator import metrics
from simulator.concrete.stats import (
    FIELD_NAMES,
    ArrivalCorrelation,
    RegionGauge,
    thickness_stats,
    weighted_quantile,
)
from simulator.concrete.thickness_map import BARE_ROCK, STOPS, thickness_map_png, worked_area

from .meshes import panel, tunnel


def test_uniform_layer_gives_exact_figures():
    env = panel()
    env.set_thickness(0.04)
    stats = thickness_stats(env, None, target_m=0.05)
    assert set(stats) <= set(metrics.names())
    assert stats[metrics.THICKNESS_MEAN_MM.name] == pytest.approx(40.0)
    assert stats[metrics.THICKNESS_MIN_MM.name] == pytest.approx(40.0)
    assert stats[metrics.THICKNESS_P10_MM.name] == pytest.approx(40.0)
    assert stats[metrics.THICKNESS_CV.name] == pytest.approx(0.0, abs=1e-12)
    assert stats[metrics.COVERAGE_RATIO.name] == 0.0
    assert thickness_stats(env, None, target_m=0.04)[metrics.COVERAGE_RATIO.name] == 1.0


def test_statistics_weigh_vertices_by_area_over_the_region():
    env = panel()
    y = env.rest_vertices[:, 1]
    thickness = np.where(y < 0.0, 0.02, 0.10)  # left half thin, right half thick
    env.set_thickness(thickness)
    stats = thickness_stats(env, None, target_m=0.05)
    thin_area = env.vertex_area[y < 0.0].sum() / env.total_area
    assert stats[metrics.COVERAGE_RATIO.name] == pytest.approx(1.0 - thin_area)
    assert stats[metrics.OVERTHICK_RATIO.name] == pytest.approx(1.0 - thin_area)  # 100 > 50 + 25 mm
    assert stats[metrics.THICKNESS_MEAN_MM.name] == pytest.approx(20 * thin_area + 100 * (1 - thin_area))
    assert stats[metrics.THICKNESS_P10_MM.name] == pytest.approx(20.0)
    right = thickness_stats(env, y > 0.1, target_m=0.05)
    assert right[metrics.THICKNESS_MIN_MM.name] == pytest.approx(100.0)
    with pytest.raises(ValueError):
        thickness_stats(env, np.zeros(env.n_vertices, dtype=bool), target_m=0.05)


def test_weighted_quantile_counts_area_not_vertices():
    values = np.array([1.0, 2.0, 3.0])
    assert weighted_quantile(values, np.array([0.05, 0.05, 0.9]), 0.05) == 1.0
    assert weighted_quantile(values, np.array([0.05, 0.05, 0.9]), 0.10) == 2.0
    assert weighted_quantile(values, np.array([0.05, 0.05, 0.9]), 0.11) == 3.0
    assert weighted_quantile(values, np.array([1.0, 1.0, 1.0]), 0.5) == 2.0


def _sorted_quantile(values, weights, q):
    """The definition, by sorting: the first value in ascending order whose running weight
    reaches q times the total."""
    order = np.argsort(values, kind="stable")
    running = np.cumsum(weights[order])
    return float(values[order][min(int(np.searchsorted(running, q * running[-1])), len(values) - 1)])


def _values(kind, rng, k):
    if kind == "spread":
        return rng.random(k)
    if kind == "half_bare":  # half the region unsprayed
        return np.where(rng.random(k) < 0.5, 0.0, rng.gamma(2.0, 0.02, k))
    if kind == "few_levels":  # ties
        return rng.integers(0, 5, k).astype(float)
    if kind == "ascending":  # vertex order following the thickness
        return np.sort(rng.random(k))
    if kind == "clustered":  # all but one in the same bin, where the selection goes on alone
        values = 0.05 + 1e-9 * rng.random(k)
        values[rng.integers(0, k)] = 0.2
        return values
    return np.where(rng.random(k) < 0.9, 0.0, rng.random(k) * 1e-300)  # tiny


@pytest.mark.parametrize("kind", ["spread", "half_bare", "few_levels", "ascending", "clustered", "tiny"])
def test_weighted_quantile_selects_what_sorting_would(kind):
    rng = np.random.default_rng(5)
    for trial in range(300):
        k = int(rng.integers(1, 2000))
        values = _values(kind, rng, k)
        weights = rng.random(k) if trial % 3 else np.ones(k)
        for q in (0.0, 0.1, 0.5, 0.9):
            assert weighted_quantile(values, weights, q) == _sorted_quantile(values, weights, q)
    assert weighted_quantile(np.array([0.2, 0.1, 0.3]), np.ones(3), 0.0) == 0.1  # the smallest
    assert weighted_quantile(np.full(9, 0.07), np.ones(9), 0.1) == 0.07
    with pytest.raises(ValueError, match="two"):
        weighted_quantile(np.zeros(0), np.zeros(0), 0.1)


@pytest.mark.parametrize("ties", [False, True])
def test_the_arrival_correlation_is_spearmans_at_every_batch(ties):
    """bottom_up_score keeps its rank correlation as vertices reach target: after every batch
    it is scipy's Spearman correlation of the arrived items' values and arrival times, tied
    values and a batch's items sharing their mean rank, a batch at the time of the last one
    joining it."""
    from scipy.stats import spearmanr

    rng = np.random.default_rng(3)
    for n in (2, 3, 7, 500, 3000):
        for _ in range(4):
            values = rng.integers(0, max(2, n // 4), n) if ties else rng.random(n)
            distinct, group = np.unique(values, return_inverse=True)
            # groups with gaps between them (heights no assessed vertex has) rank alike
            correlation = ArrivalCorrelation(3 * group + 1, 3 * len(distinct) + 1)
            waiting, time = rng.permutation(n), 0
            while len(waiting):
                # mostly later batches, some at the same time as the last (a second summary
                # on the same step), some of one item, many of several
                time += int(rng.integers(0, 3))
                size = min(len(waiting), int(rng.integers(1, max(2, n // 5))))
                batch, waiting = waiting[:size], waiting[size:]
                correlation.arrive(batch, time)
                arrived = np.flatnonzero(correlation.arrived_at >= 0)
                assert correlation.arrived == len(arrived)
                heights, times = values[arrived], correlation.arrived_at[arrived]
                # fewer than two, or either series all tied: no correlation is defined
                if len(arrived) < 2 or np.ptp(heights) == 0 or np.ptp(times) == 0:
                    assert correlation.value() == 0.0
                    continue
                expected = spearmanr(heights, times).statistic
                assert correlation.value() == pytest.approx(expected, abs=1e-12)


def test_the_arrival_correlation_refuses_what_it_cannot_rank():
    correlation = ArrivalCorrelation(np.array([0, 1, 2]), 3)
    correlation.arrive(np.array([2]), 5)
    for items, time, message in ((np.array([1]), 4, "before the last"), (np.array([2]), 6, "only once"),
                                 (np.array([0, 0]), 6, "only once")):
        with pytest.raises(ValueError, match=message):
            correlation.arrive(items, time)
    assert correlation.arrived == 1 and correlation.arrived_at.tolist() == [-1, -1, 5]  # unchanged
    correlation.arrive(np.array([1]), 6)
    correlation.arrive(np.array([0]), 7)
    assert correlation.value() == -1.0  # the highest first
    with pytest.raises(ValueError, match="places"):
        ArrivalCorrelation(np.array([0, 3]), 3)


def test_a_region_gauge_gives_what_masks_over_the_whole_surface_give():
    """The session's field summary reads a region's own vertices; its numbers are those of the
    masks over every vertex it replaces, to the bit, and it computes only what is asked."""
    env = tunnel()
    rng = np.random.default_rng(2)
    env.set_thickness(np.where(rng.random(env.n_vertices) < 0.3, 0.0, rng.gamma(2.0, 0.02, env.n_vertices)))
    washed = rng.random(env.n_vertices) < 0.4
    mask = env.region_mask("left_wall+face")
    target = 0.05
    thickness, area = env.thickness[mask], env.vertex_area[mask]
    total = float(area.sum())
    mean = float((thickness * area).sum() / total)
    corners = mask & env.corners
    corner_area = env.vertex_area[corners]
    expected = {
        metrics.THICKNESS_MEAN_MM.name: 1e3 * mean,
        metrics.THICKNESS_MIN_MM.name: 1e3 * float(thickness.min()),
        metrics.THICKNESS_P10_MM.name: 1e3 * _sorted_quantile(thickness, area, 0.10),
        metrics.THICKNESS_MAX_MM.name: 1e3 * float(thickness.max()),
        metrics.THICKNESS_CV.name: float(np.sqrt(float((area * (thickness - mean) ** 2).sum() / total)) / mean),
        metrics.COVERAGE_RATIO.name: float(area[thickness >= target].sum() / total),
        metrics.OVERTHICK_RATIO.name: float(area[thickness > 1.5 * target].sum() / total),
        metrics.ADHERED_M3.name: float((env.thickness * env.vertex_area)[mask].sum()),
        metrics.WASHED_RATIO.name: float(area[washed[mask]].sum()) / total,
        metrics.CORNER_COVERAGE_RATIO.name: float(corner_area[env.thickness[corners] >= target].sum())
        / float(corner_area.sum()),
    }
    assert corners.any() and 0.0 < expected[metrics.COVERAGE_RATIO.name] < 1.0
    gauge = RegionGauge(env, mask)
    assert gauge.figures(target, washed=washed) == expected
    assert list(expected) == list(FIELD_NAMES)
    assert gauge.figures(target, [metrics.COVERAGE_RATIO.name]) == {
        metrics.COVERAGE_RATIO.name: expected[metrics.COVERAGE_RATIO.name]}
    with pytest.raises(ValueError, match="not a field metric"):
        gauge.figures(target, [metrics.SPRAYED_M3.name])
    with pytest.raises(ValueError, match="washed"):
        gauge.figures(target, [metrics.WASHED_RATIO.name])


def test_thickness_map_shows_thin_blue_on_target_green_and_thick_red(tmp_path):
    env = tunnel()
    chainage = env.chainage
    env.set_thickness(np.select([chainage < 2.0, chainage < 4.0], [0.0, 0.05], 0.15))
    path = thickness_map_png(env, tmp_path / "map.png", target_m=0.05, width=600)
    image = np.asarray(Image.open(path).convert("RGB")).astype(int)
    assert image.shape[1] == 600
    middle = image[image.shape[0] // 3]
    blue, green, red = STOPS[0][1], STOPS[2][1], STOPS[-1][1]
    for column, rgb in ((50, blue), (300, green), (550, red)):
        assert np.abs(middle[column] - rgb).max() <= 2, (column, middle[column], rgb)
    with pytest.raises(ValueError):
        thickness_map_png(env, tmp_path / "x.png", target_m=0.0)


def _band(image: np.ndarray) -> int:
    """The first row of the legend band under the map (the first all-white row)."""
    white = (image == 255).all(axis=2).all(axis=1)
    return int(np.argmax(white))


def _tallest_text(block: np.ndarray) -> int:
    """Rows (px) of the tallest run of dark (text) rows in ``block`` (h, w, 3); 0 when none."""
    rows = np.flatnonzero((block < 90).all(axis=2).any(axis=1))
    if not len(rows):
        return 0
    return max(len(run) for run in np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1))


def test_thickness_map_has_a_legend_with_its_colour_scale_and_readable_mm_labels(tmp_path):
    env = tunnel()
    env.set_thickness(np.where(env.chainage < 3.0, 0.05, 0.0))
    path = thickness_map_png(env, tmp_path / "map.png", target_m=0.05)  # the results' width
    image = np.asarray(Image.open(path).convert("RGB")).astype(int)
    top = _band(image)
    assert 0 < top < image.shape[0] - 40, "no legend band under the map"
    band = image[top:]
    # the colour scale: rows running through the map's colours, thin to too thick
    saturated = (band.max(axis=2) - band.min(axis=2) > 80).mean(axis=1) > 0.5
    graded = [i for i in np.flatnonzero(saturated) if len({tuple(p) for p in band[i]}) > 100]
    assert graded, "no graded strip of colours in the legend"
    strip = band[graded[len(graded) // 2]]
    coloured = strip[np.abs(strip - 255).max(axis=1) > 30]
    assert np.abs(coloured[2] - STOPS[0][1]).max() <= 12 and np.abs(coloured[-3] - STOPS[-1][1]).max() <= 12
    # a caption above the scale and the mm labels under it (past the ticks' ends), in dark
    # type tall enough to read when the results screen shows the map at under half its size
    readable = 0.012 * image.shape[1]
    assert _tallest_text(band[:graded[0] - 3]) >= readable, "no readable caption above the scale"
    assert _tallest_text(band[graded[-1] + 6:]) >= readable, "the scale's labels are too small"


def test_thickness_map_shows_bare_rock_outside_the_assessed_region_uncoloured(tmp_path):
    env = tunnel()
    assessed = env.chainage < 3.0
    env.set_thickness(np.zeros(env.n_vertices))
    path = thickness_map_png(env, tmp_path / "map.png", target_m=0.05, width=600, assessed=assessed)
    image = np.asarray(Image.open(path).convert("RGB")).astype(int)
    middle = image[_band(image) // 2]
    assert np.abs(middle[100] - STOPS[0][1]).max() <= 2  # assessed and bare: thin blue
    assert np.abs(middle[500] - BARE_ROCK).max() <= 2  # bare outside: the stone colour
    with pytest.raises(ValueError, match="assessed"):
        thickness_map_png(env, tmp_path / "x.png", target_m=0.05, assessed=assessed[:10])


def test_the_worked_area_is_the_concrete_and_the_assessed_region_with_a_margin():
    env = tunnel()
    assert worked_area(env, None).sum() == (env.region_id != env.region_names.index("face")).sum()
    sprayed = (env.chainage > 2.0) & (env.chainage < 2.5) & (env.girth > 1.0) & (env.girth < 1.5)
    env.set_thickness(np.where(sprayed, 0.03, 0.0))
    area = worked_area(env, None, margin_m=0.5)
    assert area[sprayed].all()
    assert env.chainage[area].min() >= 1.4 and env.chainage[area].max() <= 3.1
    assert env.girth[area].max() <= 2.1
