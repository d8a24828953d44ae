"""Procedural solid textures: diffuse colour as a function of the 3D hit point.

Named in scene files by ``"kind"`` through the registry :data:`SOLID_TEXTURES` (a material's
``"texture"`` entry); each texture is a frozen dataclass, callable on points ``(..., 3)``
and returning linear RGB ``(..., 3)``.  :mod:`envmap.shading.textures` evaluates them at
shading hit points; the probes_synth scenes use them directly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..registry import Registry

Vec3 = tuple[float, float, float]
F64 = NDArray[np.float64]


def _v3(x: ArrayLike) -> F64:
    return np.asarray(x, dtype=np.float64)


SOLID_TEXTURES: Registry[type] = Registry("solid texture kind")
_EPS_TEX = 1e-7  # keeps points exactly on a cell boundary (y = 0 ground) on one side


@SOLID_TEXTURES.register("checker")
@dataclass(frozen=True)
class Checker:
    """3D checkerboard of cell size ``scale``: ``colors[(⌊x/s⌋+⌊y/s⌋+⌊z/s⌋) mod 2]``."""

    scale: float = 1.0
    colors: tuple[Vec3, Vec3] = ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))

    def __call__(self, p: F64) -> F64:
        """Colour ``(..., 3)`` at points ``p (..., 3)``."""
        k = np.floor(p / self.scale + _EPS_TEX).astype(np.int64).sum(axis=-1) & 1
        return np.where(k[..., None] == 1, _v3(self.colors[1]), _v3(self.colors[0]))


@SOLID_TEXTURES.register("stripes")
@dataclass(frozen=True)
class Stripes:
    """Stripes of width ``scale`` across world axis ``axis`` (0 = x, 1 = y, 2 = z)."""

    scale: float = 1.0
    colors: tuple[Vec3, Vec3] = ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))
    axis: int = 0

    def __call__(self, p: F64) -> F64:
        """Colour ``(..., 3)`` at points ``p (..., 3)``."""
        k = np.floor(p[..., self.axis] / self.scale + _EPS_TEX).astype(np.int64) & 1
        return np.where(k[..., None] == 1, _v3(self.colors[1]), _v3(self.colors[0]))


def perlin3(p: F64, seed: int = 0) -> F64:
    """Deterministic 3D Perlin gradient noise in about [−1, 1] at points ``p (..., 3)``.

    Integer lattice, 12 edge gradients, a permutation table from ``seed``, quintic fade.
    """
    perm = np.random.default_rng(seed).permutation(256)
    perm = np.concatenate([perm, perm])
    e = [(1, 1), (-1, 1), (1, -1), (-1, -1)]
    grads = _v3([(a, b, 0) for a, b in e] + [(a, 0, b) for a, b in e] + [(0, a, b) for a, b in e])
    cell = np.floor(p)
    f = p - cell
    ci = cell.astype(np.int64) & 255
    w = f * f * f * (f * (f * 6 - 15) + 10)
    out = np.zeros(p.shape[:-1])
    for corner in np.ndindex(2, 2, 2):
        c = np.asarray(corner)
        h = perm[perm[perm[ci[..., 0] + c[0]] + ci[..., 1] + c[1]] + ci[..., 2] + c[2]] % 12
        dot = np.sum(grads[h] * (f - c), axis=-1)
        wt = np.prod(np.where(c == 1, w, 1 - w), axis=-1)
        out += wt * dot
    return out


@SOLID_TEXTURES.register("noise")
@dataclass(frozen=True)
class Noise:
    """``lerp(colors[0], colors[1], clip(0.5 + 0.5·perlin3(p/scale), 0, 1))``."""

    scale: float = 1.0
    colors: tuple[Vec3, Vec3] = ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))
    seed: int = 0

    def __call__(self, p: F64) -> F64:
        """Colour ``(..., 3)`` at points ``p (..., 3)``."""
        t = np.clip(0.5 + 0.5 * perlin3(p / self.scale, self.seed), 0, 1)[..., None]
        return _v3(self.colors[0]) * (1 - t) + _v3(self.colors[1]) * t
