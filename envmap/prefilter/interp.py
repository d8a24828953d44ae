"""How a chain level is read between its texel centres (:meth:`MipChain.lookup`'s
``filter``): :data:`LOOKUP_FILTERS`.

``bilinear`` / ``bicubic`` / ``nearest`` are :func:`envmap.sample` (OpenCV's remap; its
bicubic is Keys' kernel with ``a = −0.75``, only second-order accurate).
``catmull_rom`` is Keys' cubic convolution with ``a = −1/2`` (Keys 1981, "Cubic
convolution interpolation for digital image processing", IEEE TASSP 29(6)), the one
member of the family that reproduces quadratics, so its error is third order in the
texel size where bilinear's is second order: on a level filtered from a real probe
with ``k`` texels per lobe HWHM, the largest relative error over random directions is
≈ 7e-3 at k = 2 and ≈ 1.5e-3…3e-3 at k = 3, against ≈ 6e-2 and ≈ 2.4e-2 bilinear
(docs/prefilter.md, "Level sizes").  It reads the same seam-aware padded atlas as
:func:`envmap.sample` (2 texels of padding, across cube edges), 16 taps per lookup,
accumulated in float64.  Like every interpolating cubic it can undershoot next to a
step; a filtered level has none (its lobe is ≥ 2 texels wide by construction), and
the result is clamped at 0 for non-negative levels.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..envmap import EnvMap
from ..registry import Registry

#: atlas padding of the 4×4 kernel (taps at −1 … +2 around the texel below)
CUBIC_PAD = 2


def keys_weights(t: NDArray, a: float = -0.5) -> NDArray:
    """Keys' cubic convolution kernel ``W(t)`` (support |t| < 2) at offsets ``t``."""
    t = np.abs(t)
    t2, t3 = t * t, t * t * t
    inner = (a + 2.0) * t3 - (a + 3.0) * t2 + 1.0
    outer = a * t3 - 5.0 * a * t2 + 8.0 * a * t - 4.0 * a
    return np.where(t <= 1.0, inner, np.where(t < 2.0, outer, 0.0))


def sample_catmull_rom(em: EnvMap, dirs: ArrayLike) -> NDArray[np.float32]:
    """``em`` at directions ``dirs (..., 3)`` of its own frame by Catmull–Rom (Keys
    ``a = −1/2``) interpolation on the seam-aware atlas → ``(..., C)`` float32.

    Zero or non-finite directions read 0, as :func:`envmap.sample`."""
    from ..sampling.footprint import source_atlas

    d = np.asarray(dirs, dtype=np.float64)
    lead = d.shape[:-1]
    flat = d.reshape(-1, 3)
    atlas = source_atlas(em, CUBIC_PAD)
    h, w = atlas.shape[:2]
    xy = em.projection.dir_to_atlas_xy(flat, em.shape, CUBIC_PAD)
    ok = np.all(np.isfinite(xy), axis=-1)
    xy = np.where(ok[:, None], xy, 0.0)
    x0 = np.floor(xy[:, 0]).astype(np.int64)
    y0 = np.floor(xy[:, 1]).astype(np.int64)
    fx, fy = xy[:, 0] - x0, xy[:, 1] - y0
    out = np.zeros((flat.shape[0], atlas.shape[-1]))
    offs = np.arange(-1, 3)
    wx = keys_weights(fx[:, None] - offs[None, :])  # (K, 4)
    wy = keys_weights(fy[:, None] - offs[None, :])
    xs = np.clip(x0[:, None] + offs[None, :], 0, w - 1)
    ys = np.clip(y0[:, None] + offs[None, :], 0, h - 1)
    for j in range(4):
        for i in range(4):
            out += (wx[:, i] * wy[:, j])[:, None] * atlas[ys[:, j], xs[:, i]]
    out[~ok] = 0.0
    return out.astype(np.float32).reshape(lead + (atlas.shape[-1],))


def _envmap_sample(name: str):
    def run(em: EnvMap, dirs: NDArray) -> NDArray:
        from ..sampling import sample

        return sample(em, dirs, name)

    return run


@dataclass(frozen=True)
class LookupFilter:
    """A way to read a level between its texel centres."""

    read: Callable[[EnvMap, NDArray], NDArray]  #: ``(level, dirs (..., 3)) → (..., C)``
    clamp: bool = False  #: lookups through it are clamped at 0 (it can undershoot)


#: lookup filter name → :class:`LookupFilter`
LOOKUP_FILTERS: Registry[LookupFilter] = Registry("lookup filter")
LOOKUP_FILTERS.add("bilinear", LookupFilter(_envmap_sample("bilinear")))
LOOKUP_FILTERS.add("bicubic", LookupFilter(_envmap_sample("bicubic")))
LOOKUP_FILTERS.add("nearest", LookupFilter(_envmap_sample("nearest")))
LOOKUP_FILTERS.add("catmull_rom", LookupFilter(sample_catmull_rom, clamp=True))
