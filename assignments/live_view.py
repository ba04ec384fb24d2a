"""The key figures the live pages show for a session, in the order they show them."""

from __future__ import annotations

from simulator import metrics

KEY_FIGURES: tuple[metrics.Metric, ...] = (
    metrics.TIME_S, metrics.ADHESION_RATIO, metrics.WASTE_RATIO, metrics.THICKNESS_MEAN_MM,
    metrics.COVERAGE_RATIO, metrics.SPRAYED_M3,
)
