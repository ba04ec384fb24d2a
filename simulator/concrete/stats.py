"""Thickness statistics of the concrete layer over a region, area-weighted.

Every vertex counts with its Voronoi area, so a finely meshed patch does not outweigh a coarse
one. The keys of the returned dict are the metric names of :mod:`simulator.metrics`; thickness
values are in millimetres there (the registry's unit), ratios in 0..1.
:class:`ArrivalCorrelation` keeps the rank correlation behind bottom_up_score as the vertices
reach the target.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from simulator import metrics
from simulator.environment.mesh import Environment

OVERTHICK_TOLERANCE_SHARE = 0.5
"""Default tolerance above the target before concrete counts as over-thick, as a share of the
target (an SOE design choice: 50 mm on a 100 mm target)."""


def weighted_quantile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The smallest value at or below which a share ``q`` (0..1) of the total weight lies.

    values, weights : (k,) float64, k >= 1, weights >= 0 with a positive sum
    A weighted selection (:func:`_weighted_select`), linear in k where a sort is k log k: the
    10th percentile of a region's thickness is read twice a second while a rule names it.
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    if values.ndim != 1 or values.shape != weights.shape or len(values) == 0:
        raise ValueError(f"values and weights must be two (k,) arrays, k >= 1, got {values.shape} and {weights.shape}")
    return float(_weighted_select(values, weights, float(q)))


# The selection first sorts the values into this many bins of equal width between the smallest
# and the largest, and goes on only with the bin where the running weight reaches the target.
SELECT_BINS = 1024
# Below this many values the selection sorts what is left.
SELECT_SORT_BELOW = 32


@njit(cache=True)
def _weighted_select(values, weights, q):
    """:func:`weighted_quantile`: the smallest value where its own weight reaches ``q`` times
    the total; else the bin of equal-width value bins where the running weight reaches it (one
    pass), then a three-way quickselect over that bin's
    values carrying their weights. The bins keep the values' order (a bin's values all lie
    below the next bin's), and every sum runs in a fixed order, so the answer is the same on
    every run: the sorted definition's, but where the target falls within rounding of a
    running sum, possibly the value on the other side of it."""
    k = values.shape[0]
    total = 0.0
    smallest = largest = values[0]
    at_smallest = 0.0  # the weight of the values equal to the smallest so far
    for i in range(k):
        x, w = values[i], weights[i]
        total += w
        if x < smallest:
            smallest, at_smallest = x, w
        elif x == smallest:
            at_smallest += w
        largest = max(largest, x)
    target = q * total
    if smallest == largest or at_smallest >= target:
        # the smallest value holds the share on its own: on a region still half bare, the
        # 10th percentile is 0 without a bin
        return smallest
    scale = SELECT_BINS / (largest - smallest)
    bin_weight = np.zeros(SELECT_BINS)
    bin_count = np.zeros(SELECT_BINS, dtype=np.int64)
    bins = np.empty(k, dtype=np.int32)
    for i in range(k):
        b = min(int((values[i] - smallest) * scale), SELECT_BINS - 1)
        bins[i] = b
        bin_weight[b] += weights[i]
        bin_count[b] += 1
    below = 0.0
    chosen = -1
    for b in range(SELECT_BINS):
        if bin_count[b] == 0:
            continue
        chosen = b
        if below + bin_weight[b] >= target:
            break
        below += bin_weight[b]
    else:  # the running weight fell short of the target by rounding: the largest values
        below -= bin_weight[chosen]
    v = np.empty(bin_count[chosen])
    w = np.empty(bin_count[chosen])
    n = 0
    for i in range(k):
        if bins[i] == chosen:
            v[n] = values[i]
            w[n] = weights[i]
            n += 1
    return _select_in(v, w, below, target)


@njit(cache=True)
def _select_in(v, w, below, target):
    """The smallest of ``v`` at which ``below`` plus the running weight of ``w`` in ascending
    order of ``v`` reaches ``target`` (the largest if it never does); reorders both arrays."""
    lo, hi = 0, v.shape[0]
    while hi - lo > SELECT_SORT_BELOW:
        a, b, c = v[lo], v[(lo + hi) // 2], v[hi - 1]
        pivot = max(min(a, b), min(max(a, b), c))
        less_end, i, more_start = lo, lo, hi
        while i < more_start:
            x = v[i]
            if x < pivot:
                v[i], v[less_end] = v[less_end], x
                w[i], w[less_end] = w[less_end], w[i]
                less_end += 1
                i += 1
            elif x > pivot:
                more_start -= 1
                v[i], v[more_start] = v[more_start], x
                w[i], w[more_start] = w[more_start], w[i]
            else:
                i += 1
        less = 0.0
        for j in range(lo, less_end):
            less += w[j]
        equal = 0.0
        for j in range(less_end, more_start):
            equal += w[j]
        if less_end > lo and below + less >= target:
            hi = less_end
        elif below + less + equal >= target or more_start == hi:
            return pivot
        else:
            below += less + equal
            lo = more_start
    # the few left, in ascending order (an insertion sort)
    for i in range(lo + 1, hi):
        x, y = v[i], w[i]
        j = i - 1
        while j >= lo and v[j] > x:
            v[j + 1], w[j + 1] = v[j], w[j]
            j -= 1
        v[j + 1], w[j + 1] = x, y
    run = below
    for j in range(lo, hi):
        run += w[j]
        if run >= target:
            return v[j]
    return v[hi - 1]


class ArrivalCorrelation:
    """Spearman's rank correlation, -1..1, between a fixed value of each item and the time it
    arrives, kept up to date as items arrive: bottom_up_score, the height of each assessed
    vertex against the step it first reached the target.

    item_group : (k,) int, each item's value as its place among ``groups`` distinct values in
                 ascending order (0 the smallest; places no item takes are allowed)
    Items arrive in batches (:meth:`arrive`); a batch arrives at one time, later than the
    last, and its items tie. Tied values share the mean of their ranks, as
    ``scipy.stats.spearmanr`` ranks them.

    Every sum is kept exact, on twice the ranks (whole numbers): each arriving item raises
    the rank of those above it, and a Fenwick tree over the groups gives the sum of their
    arrival ranks, so an arrival costs a few steps in log(groups) and :meth:`value` costs
    nothing, where ranking every arrived item again on each summary read the whole region.
    The only rounding is the final division, so the value does not depend on the order of
    the items within a batch.
    """

    def __init__(self, item_group: np.ndarray, groups: int) -> None:
        group = np.ascontiguousarray(item_group, dtype=np.int64)
        if group.ndim != 1 or (len(group) and (group.min() < 0 or group.max() >= groups)):
            raise ValueError(f"item_group must be a (k,) array of places 0 .. {groups - 1}")
        self._group = group
        self._groups = int(groups)
        self.arrived_at = np.full(len(group), -1, dtype=np.int64)  # each item's arrival time (-1: not yet)
        self._last: int | None = None
        self._reset()

    def _reset(self) -> None:
        groups = self._groups
        self._count = np.zeros(groups, dtype=np.int64)  # arrived items per group
        self._rank_sum = np.zeros(groups, dtype=np.int64)  # the sum of their doubled arrival ranks
        self._count_tree = np.zeros(groups + 1, dtype=np.int64)  # Fenwick trees of the two
        self._rank_tree = np.zeros(groups + 1, dtype=np.int64)
        # arrived, the doubled arrival ranks' sum, then (high, low) words of the sums of
        # H*T, of c**3 - c over the groups, and of T*T (H, T: doubled ranks; c: a group's count)
        self._state = np.zeros(8, dtype=np.int64)

    @property
    def arrived(self) -> int:
        """How many items have arrived."""
        return int(self._state[0])

    def arrive(self, items: np.ndarray, time: int) -> None:
        """Items (their indices, each not arrived yet) arrive together at ``time``, not earlier
        than the last batch; a batch at the same time as the last joins it."""
        items = np.ascontiguousarray(items, dtype=np.int64)
        if not len(items):
            return
        if self._last is not None and time < self._last:
            raise ValueError(f"a batch cannot arrive at {time}, before the last one ({self._last})")
        if (self.arrived_at[items] >= 0).any() or len(np.unique(items)) != len(items):
            raise ValueError("an item can arrive only once")
        self.arrived_at[items] = time
        if time == self._last:
            # the last batch grows, and the ranks of its items with it: count everything again
            self._reset()
            arrived = np.flatnonzero(self.arrived_at >= 0)
            order = arrived[np.argsort(self.arrived_at[arrived], kind="stable")]
            bounds = np.flatnonzero(np.diff(self.arrived_at[order])) + 1
            for batch in np.split(order, bounds):
                self._arrive(batch)
        else:
            self._arrive(items)
        self._last = time

    def restore(self, arrived_at: np.ndarray) -> None:
        """Start over from each item's arrival time (-1: not yet), as :attr:`arrived_at` held
        them: the batches arrive again in order of time, which gives every sum exactly as
        they were (whole numbers). ValueError for a wrong shape or a time below -1."""
        arrived_at = np.ascontiguousarray(arrived_at, dtype=np.int64)
        if arrived_at.shape != self.arrived_at.shape or (len(arrived_at) and arrived_at.min() < -1):
            raise ValueError(f"expected ({len(self.arrived_at)},) arrival times of -1 or more")
        self.arrived_at[:] = -1
        self._last = None
        self._reset()
        arrived = np.flatnonzero(arrived_at >= 0)
        order = arrived[np.argsort(arrived_at[arrived], kind="stable")]
        for batch in np.split(order, np.flatnonzero(np.diff(arrived_at[order])) + 1):
            if len(batch):
                self.arrive(batch, int(arrived_at[batch[0]]))

    def _arrive(self, items: np.ndarray) -> None:
        _arrive(items, self._group, self._count, self._rank_sum, self._count_tree, self._rank_tree, self._state)

    def value(self) -> float:
        """The correlation now: 0 while fewer than two items arrived or where either the values
        or the arrival times of those arrived all tie."""
        state = self._state.tolist()
        n = state[0]
        if n < 2:
            return 0.0
        carry = 1 << _CARRY_BITS
        cross, ties, arrival = (state[2] * carry + state[3], state[4] * carry + state[5],
                                state[6] * carry + state[7])
        total = n * (n + 1)  # the doubled ranks' sum, either series
        squares = (2 * n * (n + 1) * (2 * n + 1) - ties) // 3  # sum of H*H: the tie-corrected sum
        spread_value = n * squares - total * total
        spread_arrival = n * arrival - total * total
        if spread_value == 0 or spread_arrival == 0:
            return 0.0
        return min(max((n * cross - total * total) / math.sqrt(spread_value * spread_arrival), -1.0), 1.0)


# The exact sums of ArrivalCorrelation carry into a second word past this many bits.
_CARRY_BITS = 62


@njit(cache=True, inline="always")
def _add_exact(state, high, value):
    """state[high] * 2**62 + state[high + 1] += value (value >= 0, below 2**62)."""
    low = state[high + 1] + value
    if low >= np.int64(1) << _CARRY_BITS:
        low -= np.int64(1) << _CARRY_BITS
        state[high] += 1
    state[high + 1] = low


@njit(cache=True, inline="always")
def _tree_add(tree, g, value):
    i = g + 1
    while i < tree.shape[0]:
        tree[i] += value
        i += i & -i


@njit(cache=True, inline="always")
def _tree_prefix(tree, g):
    """The sum over groups 0 .. g - 1."""
    total = 0
    i = g
    while i > 0:
        total += tree[i]
        i -= i & -i
    return total


@njit(cache=True)
def _arrive(items, group, count, rank_sum, count_tree, rank_tree, state):
    """One batch into :class:`ArrivalCorrelation`'s sums (see there), in place."""
    k = items.shape[0]
    arrival = 2 * state[0] + k + 1  # the batch's doubled arrival rank, T
    for j in range(k):
        g = group[items[j]]
        c = count[g]
        above = state[1] - _tree_prefix(rank_tree, g + 1)  # T summed over the arrived above g
        below = _tree_prefix(count_tree, g)
        own = 2 * below + c + 2  # the item's doubled value rank, H, with it counted in
        # those above rise by two in H, those in g by one, and the item brings its own H * T
        _add_exact(state, 2, 2 * above + rank_sum[g] + own * arrival)
        _add_exact(state, 4, 3 * c * c + 3 * c)
        _add_exact(state, 6, arrival * arrival)
        count[g] = c + 1
        rank_sum[g] += arrival
        _tree_add(count_tree, g, 1)
        _tree_add(rank_tree, g, arrival)
        state[1] += arrival
    state[0] += k


# The metrics of one region's field, in the order RegionGauge.figures gives them: the thickness
# figures of thickness_stats, then the concrete on the region, the washed share and the corners'
# coverage.
THICKNESS_NAMES = (metrics.THICKNESS_MEAN_MM.name, metrics.THICKNESS_MIN_MM.name, metrics.THICKNESS_P10_MM.name,
                   metrics.THICKNESS_MAX_MM.name, metrics.THICKNESS_CV.name, metrics.COVERAGE_RATIO.name,
                   metrics.OVERTHICK_RATIO.name)
FIELD_NAMES = (*THICKNESS_NAMES, metrics.ADHERED_M3.name, metrics.WASHED_RATIO.name,
               metrics.CORNER_COVERAGE_RATIO.name)


def area_share(area: np.ndarray, total: float, selected: np.ndarray) -> float:
    """Share of ``total`` (m²) that the entries of ``area`` where ``selected`` hold, 0..1; 0
    when ``total`` is not positive."""
    return float(area[selected].sum()) / total if total > 0 else 0.0


class RegionGauge:
    """The vertices of one region, gathered once, and the field metrics over them.

    A summary from a boolean mask reads the whole surface each time (three quarters of a
    million vertices on the drift tunnel, several times over), where a region's own vertices
    are a tenth of that. The gauge keeps the region's vertex indices, areas and corners, and
    gives exactly the numbers a mask would (the same values, gathered in the same order, summed
    the same way), computing only the metrics asked for: a rule on ``coverage_ratio`` does not
    sort the region for its 10th percentile.

    env : the Environment;  mask : (n,) bool, the region
    """

    def __init__(self, env: Environment, mask: np.ndarray) -> None:
        if mask.shape != (env.n_vertices,) or mask.dtype != np.bool_:
            raise ValueError(f"mask must have one bool per vertex ({env.n_vertices}), got {mask.dtype} {mask.shape}")
        self.env = env
        self.index = np.flatnonzero(mask)
        self.area = env.vertex_area[self.index]
        self.total = float(self.area.sum())
        self._corners: tuple[np.ndarray, np.ndarray, float] | None = None

    def figures(self, target_m: float, names=FIELD_NAMES, *, washed: np.ndarray | None = None,
                tolerance_m: float | None = None) -> dict[str, float]:
        """The metrics ``names`` (of :data:`FIELD_NAMES`) over the region, keyed by name.

        target_m : target thickness, m;  washed : (n,) bool, the washed vertices (needed for
        ``washed_ratio``);  tolerance_m : as for :func:`thickness_stats`.
        Raises ValueError for an empty region when a thickness figure is asked for.
        """
        if not np.isfinite(target_m) or target_m < 0:
            raise ValueError(f"target_m must be finite and not negative, got {target_m!r}")
        wanted = set(names)
        unknown = wanted.difference(FIELD_NAMES)
        if unknown:
            raise ValueError(f"not a field metric: {', '.join(sorted(unknown))}")
        env, area, total = self.env, self.area, self.total
        out: dict[str, float] = {}
        if wanted.intersection(THICKNESS_NAMES) or metrics.ADHERED_M3.name in wanted:
            thickness = env.thickness[self.index]
        if {metrics.THICKNESS_MEAN_MM.name, metrics.THICKNESS_CV.name, metrics.ADHERED_M3.name} & wanted:
            volume = float((thickness * area).sum())  # m³
        if wanted.intersection(THICKNESS_NAMES):
            if len(thickness) == 0 or total <= 0.0:
                raise ValueError("the region selects no surface")
            tolerance = OVERTHICK_TOLERANCE_SHARE * target_m if tolerance_m is None else tolerance_m
            if metrics.THICKNESS_MEAN_MM.name in wanted or metrics.THICKNESS_CV.name in wanted:
                mean = volume / total
            if metrics.THICKNESS_MEAN_MM.name in wanted:
                out[metrics.THICKNESS_MEAN_MM.name] = 1e3 * mean
            if metrics.THICKNESS_MIN_MM.name in wanted:
                out[metrics.THICKNESS_MIN_MM.name] = 1e3 * float(thickness.min())
            if metrics.THICKNESS_P10_MM.name in wanted:
                out[metrics.THICKNESS_P10_MM.name] = 1e3 * weighted_quantile(thickness, area, 0.10)
            if metrics.THICKNESS_MAX_MM.name in wanted:
                out[metrics.THICKNESS_MAX_MM.name] = 1e3 * float(thickness.max())
            if metrics.THICKNESS_CV.name in wanted:
                variance = float((area * (thickness - mean) ** 2).sum() / total)
                out[metrics.THICKNESS_CV.name] = float(np.sqrt(variance) / mean) if mean > 0 else 0.0
            if metrics.COVERAGE_RATIO.name in wanted:
                out[metrics.COVERAGE_RATIO.name] = float(area[thickness >= target_m].sum() / total)
            if metrics.OVERTHICK_RATIO.name in wanted:
                out[metrics.OVERTHICK_RATIO.name] = float(area[thickness > target_m + tolerance].sum() / total)
        if metrics.ADHERED_M3.name in wanted:
            out[metrics.ADHERED_M3.name] = volume
        if metrics.WASHED_RATIO.name in wanted:
            if washed is None:
                raise ValueError("washed_ratio needs the washed vertices")
            out[metrics.WASHED_RATIO.name] = area_share(area, total, washed[self.index])
        if metrics.CORNER_COVERAGE_RATIO.name in wanted:
            if self._corners is None:
                corners = self.index[env.corners[self.index]]
                corner_area = env.vertex_area[corners]
                self._corners = corners, corner_area, float(corner_area.sum())
            corners, corner_area, corner_total = self._corners
            out[metrics.CORNER_COVERAGE_RATIO.name] = area_share(corner_area, corner_total,
                                                                 env.thickness[corners] >= target_m)
        return out


def thickness_stats(env: Environment, mask: np.ndarray | None, target_m: float,
                    tolerance_m: float | None = None) -> dict[str, float]:
    """Area-weighted thickness figures over the vertices in ``mask``.

    env : the Environment;  mask : (n,) bool or None (everything);  target_m : target, m
    tolerance_m : over-thick beyond target + tolerance, m (default OVERTHICK_TOLERANCE_SHARE of
    the target)
    Returns {thickness_mean_mm, thickness_min_mm, thickness_p10_mm, thickness_max_mm,
    thickness_cv, coverage_ratio, overthick_ratio}. Raises ValueError for an empty region.
    """
    if mask is None:
        mask = np.ones(env.n_vertices, dtype=bool)
    if mask.shape != (env.n_vertices,):
        raise ValueError(f"mask must have one value per vertex ({env.n_vertices}), got {mask.shape}")
    return RegionGauge(env, mask.astype(bool, copy=False)).figures(target_m, THICKNESS_NAMES, tolerance_m=tolerance_m)
