"""Reduced sources for the wide levels of a ``levels="auto"`` chain from a cube map.

A level of lobe HWHM θ½ filtered from the full ``6 × N²`` input costs (its targets) ×
(source texels in its cut-off cone); the wide levels need far fewer source texels than
the input has.  Such a level is filtered from a coarser copy of the input instead,
chosen so that its face-centre texel spans at most ``θ½ / k_s``
(:func:`~envmap.prefilter.design.source_size`), and the copy's error against the
full-resolution integral is bounded in the planner's budget
(:data:`~envmap.prefilter.design.C_SRC`).  The copy is built so that this error is
second order in the texel size:

* **hot texels** — those above ``HOT_RATIO`` × the map's mean radiance (in any channel;
  at most ``HOT_MAX`` of them, the brightest) — keep their excess over that cap at
  their own directions: it is summed exactly, ``((n+1)/2π) Σ_h Ω_h E_h max(R·d_h, 0)^n``
  at every target (:func:`hot_term`).  A box average would move a hot texel's flux by
  up to half a coarse texel, an error of first order in ``Δ/θ½`` where the steep flank
  of the lobe reads it (esplanade's residual, four suns out, still holds texels at
  1.3e3 × the mean);
* **the rest**, ``min(L, cap)``, is box-averaged 2 × 2 at a time
  (:func:`reduce_cube`: a coarse texel covers exactly four fine ones and holds their
  flux), then filtered by the ``cube`` method like any level.

The sum of the two is the level.  Measured (esplanade's residual, 6×256², levels
n = 8 … 512 at the planner's face sizes, max over their texel centres against the
full-resolution filter, relative to max(value, 1e-3 × mean)): 3.0e-2, 4.7e-3, 9.3e-4,
1.4e-4 at k_s ≈ 3.3, 6.6, 13, 26 with the hot split (cap 30 × mean: 381 hot texels,
8.5 % of the flux), against 5.9e-2, 1.2e-2, 2.3e-3, 3.5e-4 without it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError

#: texels above this multiple of the map's mean radiance keep their excess exact
HOT_RATIO = 30.0
#: at most this many hot texels (the brightest), so the exact term stays cheap
HOT_MAX = 2048
#: bound on the (targets × hot texels) block of :func:`hot_term`
_BLOCK = 1 << 21


def reduce_cube(em: EnvMap) -> EnvMap:
    """The 2 × 2 box average of a cube map of even face size ``N`` → face size ``N/2``:
    each coarse texel covers exactly four fine ones (face coordinates are uniform in
    the tangent) and holds their solid-angle-weighted mean radiance ``Σ Ω L / Σ Ω``, so
    every coarse texel's flux is exact (float64 sums, float32 result)."""
    n = em.size
    if em.projection.name != "cubemap" or n % 2:
        raise UsageError("reduce_cube needs a cube map of even face size")
    om = em.solid_angle.astype(np.float64)
    px = np.nan_to_num(em.pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    flux = (px * om[..., None]).reshape(6, n // 2, 2, n // 2, 2, -1).sum(axis=(2, 4))
    area = om.reshape(6, n // 2, 2, n // 2, 2).sum(axis=(2, 4))
    md: dict[str, Any] = dict(em.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (
        f"cube 2x2 box average (flux-exact) {n}² → {n // 2}²",
    )
    return _wrap_owned((flux / area[..., None]).astype(np.float32), em.projection, md)


def split_hot(em: EnvMap) -> tuple[EnvMap, NDArray[np.float64], NDArray[np.float64]]:
    """``em`` → ``(rest, directions (H, 3), flux (H, C))``: the map capped at
    ``HOT_RATIO`` × its mean radiance per channel (the cap raised where more than
    ``HOT_MAX`` texels exceed it), and each hot texel's direction and ``Ω · excess``
    (float64).  ``rest`` plus the hot flux at its directions is ``em`` exactly."""
    om = (em.solid_angle * em.valid).astype(np.float64)
    px = np.nan_to_num(em.pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    mean = np.tensordot(om, px, axes=om.ndim) / (4.0 * math.pi)
    cap = HOT_RATIO * np.maximum(mean, 1e-300)
    ratio = (px / cap).max(axis=-1).reshape(-1)
    if np.count_nonzero(ratio > 1.0) > HOT_MAX:
        cap = cap * float(np.partition(ratio, -HOT_MAX - 1)[-HOT_MAX - 1])
    rest = np.minimum(px, cap)
    flat = np.flatnonzero(np.any(px > cap, axis=-1).reshape(-1))
    d = em.directions(np.float64).reshape(-1, 3)[flat]
    flux = ((px - rest).reshape(-1, em.channels) * om.reshape(-1, 1))[flat]
    return em.with_pixels(rest.astype(np.float32)), d, flux


def hot_term(size: int, lobe_exponent: float, dirs: NDArray, flux: NDArray) -> NDArray:
    """``((n+1)/2π) Σ_h flux_h max(R·d_h, 0)^n`` at the texel centres ``R`` of a
    ``6 × size²`` cube → ``(6, size, size, C)`` float64 (all hot texels, no cut-off)."""
    from .. import projections

    n = float(lobe_exponent)
    dt = projections.get("cubemap").texel_dirs((6, size, size), np.float64)[0].reshape(-1, 3)
    out = np.zeros((dt.shape[0], flux.shape[1]))
    if len(dirs):
        step = max(1, _BLOCK // len(dirs))
        for lo in range(0, dt.shape[0], step):
            c = np.maximum(dt[lo : lo + step] @ dirs.T, 0.0)
            with np.errstate(divide="ignore"):
                w = np.exp(n * np.log(c))  # 0^n = 0 for n > 0
            out[lo : lo + step] = w @ flux
    return (out * ((n + 1.0) / (2.0 * math.pi))).reshape(6, size, size, flux.shape[1])


class ReducedSources:
    """The sources of a chain's levels: the input itself, or the box pyramid of its
    hot-capped rest plus the hot texels' exact term (module notes).  Pyramid levels are
    made on first use and kept (each caches its own rotated copies)."""

    def __init__(self, em: EnvMap) -> None:
        self.full = em
        self._rest: EnvMap | None = None
        self._pyramid: dict[int, EnvMap] = {}
        self._hot: tuple[NDArray, NDArray] | None = None

    def level(self, filt, n: float, size: int, source_size: int, plan) -> EnvMap:
        """Level of Phong exponent ``n``, face ``size``, by ``filt(source, n, size,
        plan)`` from the source of face ``source_size``."""
        if source_size >= self.full.size:
            return filt(self.full, n, size, plan)
        if self._rest is None:
            rest, d, f = split_hot(self.full)
            self._rest, self._hot = rest, (d, f)
            self._pyramid[rest.size] = rest
        while (cur := min(self._pyramid)) > source_size:
            self._pyramid[cur // 2] = reduce_cube(self._pyramid[cur])
        lv = filt(self._pyramid[source_size], n, size, plan)
        d, f = self._hot
        px = lv.pixels.astype(np.float64) + hot_term(size, n, d, f)
        return lv.with_pixels(px.astype(np.float32)).add_provenance(
            f"+ {len(d)} hot texels (> {HOT_RATIO:g} × mean) summed exactly at full resolution"
        )
