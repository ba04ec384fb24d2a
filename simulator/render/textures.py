"""Procedural rock and shotcrete textures, generated at start (no image assets).

Both textures are tileable squares of albedo (display-encoded) and a height used for bump
shading. The renderer samples them through one packed RGBA8 texture (:func:`material_texture`:
rock tone and height, concrete tone and height), so each triplanar plane costs one fetch for
both materials. They are made from spectrally shaped noise: white
noise filtered in the frequency domain by ``1 / f**beta`` is periodic by construction, so the
texture repeats without seams, which triplanar mapping needs. Blasted rock gets coarse, ridged
relief with darker joints; sprayed concrete gets a fine, even, lighter-grey speckle (the
aggregate showing through the paste).
"""

from __future__ import annotations

import numpy as np

TEXTURE_SIZE = 256  # texels per side
TILE_M = 1.2  # metres of surface one repeat of the packed texture covers


def spectral_noise(size: int, beta: float, rng: np.random.Generator, low_cut: float = 1.0
                   ) -> np.ndarray:
    """Tileable noise (size, size) float64 in [0, 1] with power spectrum ~ 1 / f**(2 beta)."""
    freq = np.fft.fftfreq(size) * size
    radius = np.hypot(freq[:, None], freq[None, :])
    radius[0, 0] = 1.0
    amplitude = np.where(radius >= low_cut, radius ** -beta, 0.0)
    phases = np.fft.fft2(rng.standard_normal((size, size)))
    field = np.fft.ifft2(phases * amplitude).real
    field -= field.min()
    return field / max(field.max(), 1e-12)


def _pack(albedo: np.ndarray, height: np.ndarray) -> np.ndarray:
    rgba = np.empty(height.shape + (4,), dtype=np.uint8)
    rgba[..., :3] = np.clip(albedo * 255.0 + 0.5, 0, 255)
    rgba[..., 3] = np.clip(height * 255.0 + 0.5, 0, 255)
    return rgba


def rock_texture(size: int = TEXTURE_SIZE, seed: int = 1) -> np.ndarray:
    """Blasted-rock albedo + height, (size, size, 4) uint8 (sRGB albedo, linear height)."""
    rng = np.random.default_rng(seed)
    relief = spectral_noise(size, 1.6, rng)
    ridges = 1.0 - np.abs(2.0 * spectral_noise(size, 1.3, rng, low_cut=2.0) - 1.0)
    joints = np.clip((ridges - 0.86) / 0.14, 0.0, 1.0)  # thin dark cracks along ridge lines
    grain = spectral_noise(size, 0.6, rng, low_cut=8.0)
    height = np.clip(0.75 * relief + 0.25 * grain - 0.35 * joints, 0.0, 1.0)
    tone = 0.30 + 0.22 * relief + 0.10 * grain - 0.16 * joints
    tint = spectral_noise(size, 2.0, rng)  # slow change between grey and rusty brown
    albedo = np.stack([tone * (1.0 + 0.10 * tint), tone * (1.0 + 0.03 * tint),
                       tone * (1.0 - 0.06 * tint)], axis=-1)
    return _pack(np.clip(albedo, 0.0, 1.0), height)


def concrete_texture(size: int = TEXTURE_SIZE, seed: int = 2) -> np.ndarray:
    """Sprayed-concrete albedo + height, (size, size, 4) uint8 (sRGB albedo, linear height)."""
    rng = np.random.default_rng(seed)
    lumps = spectral_noise(size, 1.4, rng, low_cut=3.0)
    speckle = spectral_noise(size, 0.2, rng, low_cut=16.0)
    aggregate = (speckle > 0.72).astype(np.float64)
    height = np.clip(0.6 * lumps + 0.3 * speckle + 0.1 * aggregate, 0.0, 1.0)
    tone = 0.55 + 0.08 * lumps + 0.06 * speckle - 0.10 * aggregate
    albedo = np.stack([tone, tone * 0.98, tone * 0.94], axis=-1)
    return _pack(np.clip(albedo, 0.0, 1.0), height)


ROCK_TINT = (1.08, 1.0, 0.9)  # blasted rock: grey with a brown cast
CONCRETE_TINT = (1.0, 0.98, 0.94)  # fresh shotcrete: a warm light grey


def material_texture(size: int = TEXTURE_SIZE) -> np.ndarray:
    """(size, size, 4) uint8: rock tone, rock height, concrete tone, concrete height.

    The tones are the textures' albedo luminance; the shader multiplies them by ROCK_TINT
    and CONCRETE_TINT. Both repeat every TILE_M metres.
    """
    rock = rock_texture(size).astype(np.float64)
    concrete = concrete_texture(size).astype(np.float64)
    weights = np.array([0.2126, 0.7152, 0.0722])
    packed = np.stack([rock[..., :3] @ weights, rock[..., 3], concrete[..., :3] @ weights,
                       concrete[..., 3]], axis=-1)
    return np.clip(packed + 0.5, 0, 255).astype(np.uint8)
