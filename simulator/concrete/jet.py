"""The spray jet: a cone of rays from the nozzle, stratified and seeded, with a Gaussian mass profile.

Rays are laid out in the jet's gnomonic plane (the plane one metre in front of the nozzle,
perpendicular to the jet axis), where the cone is a disc of radius ``tan(half_angle)``. Ray i
sits in the i-th of N equal-area rings of that disc (jittered inside its ring) at i times the
golden angle plus a random rotation of the whole pattern, so every step covers the disc evenly
while no two steps use the same rays. Each ray carries a share of the step's concrete
proportional to a Gaussian of its distance from the axis (truncated at the cone's edge), and the
shares add up to one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def orthonormal_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A right-handed basis (e1, e2, axis) around the unit vector ``axis`` (3,).

    Branchless construction of Duff et al., "Building an Orthonormal Basis, Revisited" (JCGT
    2017): continuous everywhere except the sign flip at z = 0, deterministic in ``axis``.
    """
    x, y, z = (float(c) for c in axis)
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    e1 = np.array([1.0 + sign * x * x * a, sign * b, -sign * x])
    e2 = np.array([b, sign + y * y * a, -y])
    return e1, e2, np.array([x, y, z])


def golden_table(count: int) -> np.ndarray:
    """(count, 2) cos and sin of i times the golden angle: the fixed part of the pattern."""
    angle = np.arange(count) * GOLDEN_ANGLE
    return np.column_stack([np.cos(angle), np.sin(angle)])


def sample_jet(count: int, rng: np.random.Generator, sigma_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """One step's ray pattern in the unit disc and each ray's share of the concrete.

    count       : number of rays
    rng         : the engine's generator (advanced by this call: count + 1 draws)
    sigma_ratio : standard deviation of the Gaussian mass profile, as a share of the cone radius
    Returns (uv (count, 2) float64 inside the unit disc, weights (count,) float64 summing to 1).
    """
    uv = np.empty((count, 2))
    weights = np.empty(count)
    jet_pattern(rng.random(count + 1), sigma_ratio, 1.0, golden_table(count), uv, weights)
    return uv, weights


@njit(cache=True)
def jet_pattern(draws, sigma_ratio, scale, golden, out_uv, out_weights):
    """Fill the first len(draws) - 1 rows of out_uv and out_weights with a jet pattern.

    draws (N + 1,) uniform [0, 1): one jitter per ray, then the pattern's rotation;
    scale multiplies the disc (pass tan(half-angle) for gnomonic coordinates);
    golden (N, 2) from :func:`golden_table`. Weights are normalised to add up to one.
    """
    count = draws.shape[0] - 1
    rotation = draws[count] * 2.0 * math.pi
    cos_r, sin_r = math.cos(rotation), math.sin(rotation)
    spread = -0.5 / (sigma_ratio * sigma_ratio * count)
    total = 0.0
    for i in range(count):
        area = i + draws[i]  # the ray's place among N equal-area rings, times N
        radius = scale * math.sqrt(area / count)
        out_uv[i, 0] = radius * (golden[i, 0] * cos_r - golden[i, 1] * sin_r)
        out_uv[i, 1] = radius * (golden[i, 1] * cos_r + golden[i, 0] * sin_r)
        out_weights[i] = math.exp(spread * area)
        total += out_weights[i]
    for i in range(count):
        out_weights[i] /= total
