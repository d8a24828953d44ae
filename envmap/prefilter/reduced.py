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
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from ..registry import Registry

#: texels above this multiple of the map's mean radiance keep their excess exact
HOT_RATIO = 30.0
#: at most this many hot texels (the brightest), so the exact term stays cheap
HOT_MAX = 2048
#: :func:`hot_term` leaves out the (target, hot texel) pairs whose kernel
#: ``max(R·d, 0)^n`` is below this (relative to its peak 1)
HOT_DROP = 1e-16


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


@dataclass(frozen=True)
class MomentSource:
    """The second-order flux moments of a box-reduced cube source, in
    :func:`~envmap.prefilter.cubesym.cube_filter`'s rotated layout.

    ``rows (6m², 6·24·C + 1)`` float32: for each coarse texel ``J`` six blocks of
    ``24·C`` columns (rotation ``g``, channel), ``Σ_i Ω_i L_i · (1, u, v, u², uv, v²)``
    over the fine texels ``i`` of the image ``g(J)``, with ``(u, v)`` the gnomonic
    coordinates of ``d_i`` about ``c_{g(J)}`` along ``R_g e₁(J), R_g e₂(J)``; then
    ``Ω_J``.  ``e1``, ``e2 (6m², 3)`` float32: the tangent frame of each coarse texel."""

    rows: NDArray[np.float32]
    e1: NDArray[np.float32]
    e2: NDArray[np.float32]


def moment_source(fine: EnvMap, factor: int) -> tuple[EnvMap, MomentSource]:
    """``fine`` (a cube of face size ``N``, ``factor`` a power of two dividing ``N``) →
    its ``factor × factor`` box average (face ``N/factor``, flux-exact, as
    :func:`reduce_cube` applied ``log2 factor`` times) and the flux moments of every
    coarse texel (:class:`MomentSource`; float64 sums, float32 result).

    A level filtered from the pair (``cube_filter(..., moments=)``) is, per coarse
    texel, ``Σ_i Ω_i L_i K(R·d_i)`` with ``K`` expanded to second order about the coarse
    centre: exact for a kernel quadratic across the texel, whatever the radiance does
    inside it — the box average alone is exact only for a kernel constant across it."""
    from . import cubesym

    n, ch = fine.size, fine.channels
    r = int(factor)
    if fine.projection.name != "cubemap" or r < 2 or n % (2 * r) or r & (r - 1):
        raise UsageError(
            "moment_source needs a cube map and a power-of-two factor of half its size"
        )
    m = n // r
    om = fine.solid_angle.astype(np.float64)
    px = np.nan_to_num(fine.pixels.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    flux = px * om[..., None]  # (6, N, N, C)

    cuts = np.arange(0, n, r)

    def block_sum(a):  # (6, N, N, ...) → (6, m, m, ...): the sum over each coarse texel
        return np.add.reduceat(np.add.reduceat(a, cuts, axis=2), cuts, axis=1)

    fsum = block_sum(flux)
    coarse_px = (fsum / block_sum(om)[..., None]).astype(np.float32)
    md: dict[str, Any] = dict(fine.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (
        f"cube {r}x{r} box average (flux-exact) with second-order flux moments {n}² → {m}²",
    )
    coarse = _wrap_owned(coarse_px, fine.projection, md)
    kk = 6 * m * m
    cube = fine.projection
    dq = cube.texel_dirs((6, m, m), np.float64)[0][cubesym._FACE, : m // 2, : m // 2]
    # tangent frames carried by the rotations: any frame on the fundamental quadrant
    # (face +Z, j, i < m/2), e(g·J) = R_g e(J) elsewhere (for an even face size the 24
    # rotations move every texel, so each texel is the image of one quadrant texel)
    jj, ii = np.mgrid[0 : m // 2, 0 : m // 2]
    quad = ((cubesym._FACE * m + jj.reshape(-1)) * m + ii.reshape(-1)).astype(np.int64)
    q1 = np.cross([0.0, 1.0, 0.0], dq.reshape(-1, 3))
    q1 /= np.linalg.norm(q1, axis=-1, keepdims=True)
    q2 = np.cross(dq.reshape(-1, 3), q1)
    img = cubesym.rotated_index(quad, m)  # (24, m²/4): texel of R_g d_Q
    e1, e2 = np.empty((kk, 3)), np.empty((kk, 3))
    for g, rot in enumerate(cubesym.rotations()):
        e1[img[g]], e2[img[g]] = q1 @ rot.T, q2 @ rot.T
    # each fine texel's gnomonic offsets (u, v) = (p·e₁, p·e₂), p = d/(d·c) − c, about
    # its coarse texel's centre c in that texel's frame: computed on the fine quadrant
    # (the fine texels of the coarse quadrant), the same at its 24 images (R_g d about
    # R_g c in the frame R_g e)
    h = n // 2
    df = cube.texel_dirs((6, n, n), np.float64)[0][cubesym._FACE, :h, :h]  # (h, h, 3)
    dcq = np.repeat(np.repeat(dq, r, axis=0), r, axis=1)  # each fine texel's centre c
    p = df / np.sum(df * dcq, axis=-1, keepdims=True) - dcq
    e1q = np.repeat(np.repeat(q1.reshape(m // 2, m // 2, 3), r, axis=0), r, axis=1)
    e2q = np.repeat(np.repeat(q2.reshape(m // 2, m // 2, 3), r, axis=0), r, axis=1)
    fj, fi = np.mgrid[0:h, 0:h]
    fimg = cubesym.rotated_index(((cubesym._FACE * n + fj) * n + fi).reshape(-1), n)
    u, v = np.empty(6 * n * n), np.empty(6 * n * n)
    uq, vq = np.sum(p * e1q, axis=-1).reshape(-1), np.sum(p * e2q, axis=-1).reshape(-1)
    for g in range(24):
        u[fimg[g]], v[fimg[g]] = uq, vq
    u, v = u.reshape(6, n, n, 1), v.reshape(6, n, n, 1)
    fu, fv = flux * u, flux * v
    mom = np.stack([fsum, block_sum(fu), block_sum(fv), block_sum(fu * u), block_sum(fu * v),
                    block_sum(fv * v)]).reshape(6, kk, ch).astype(np.float32)  # fmt: skip
    # row J, rotation g: the moments of texel R_g J in its frame R_g e(J) (the 24 images
    # of every texel, as cubesym.rotated_pixels)
    img_all = cubesym.rotated_index(np.arange(kk), m)  # (24, 6m²)
    mom = np.ascontiguousarray(mom.transpose(1, 0, 2))  # (6m², 6, C): a texel's moments
    table = np.empty((kk, 6 * 24 * ch + 1), np.float32)
    table[:, -1] = coarse.solid_angle.reshape(-1)
    rows = table[:, :-1].reshape(kk, 6, 24, ch)
    band = max(1, (1 << 20) // (table.shape[1] * 4))  # rows filled while in cache
    for lo in range(0, kk, band):
        for g in range(24):
            rows[lo : lo + band, :, g] = mom[img_all[g, lo : lo + band]]
    return coarse, MomentSource(table, e1.astype(np.float32), e2.astype(np.float32))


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


def hot_term(
    size: int, lobe_exponent: float, dirs: NDArray, flux: NDArray, eps: float | None = None
) -> NDArray:
    """``((n+1)/2π) Σ_h flux_h max(R·d_h, 0)^n`` at the texel centres ``R`` of a
    ``6 × size²`` cube → ``(6, size, size, C)`` float64: all hot texels, or with
    ``eps`` only the targets within the lobe cut-off ``θ_ε`` (``K ≥ ε K(0)``, as the
    levels themselves) of a hot texel — zero elsewhere.

    The hot texels are taken in groups (those in one cell of a cube grid about half
    ``θ_drop`` wide, ``K(θ_drop) = HOT_DROP``), each group against the targets within
    ``θ_drop`` plus its radius (one product of the targets with the groups' centres)
    as one dense float64 block: the pairs left out weigh < ``HOT_DROP`` each, together
    ≤ ``HOT_MAX · HOT_DROP`` of the brightest hot texel's peak term (2e-13)."""
    from .. import projections
    from .cubesym import _texel_index

    n = float(lobe_exponent)
    dt = projections.get("cubemap").texel_dirs((6, size, size), np.float64)[0].reshape(-1, 3)
    t_count, ch = dt.shape[0], flux.shape[1]
    out = np.zeros((t_count, ch))
    if not len(dirs):
        return out.reshape(6, size, size, ch)
    dirs = np.asarray(dirs, np.float64)
    flux = np.asarray(flux, np.float64)
    theta_drop = math.acos(min(1.0, HOT_DROP ** (1.0 / n))) if n > 0 else math.pi / 2
    cut = eps is not None and n > 0
    theta_eps = math.acos(min(1.0, float(eps) ** (1.0 / n))) if cut else math.pi
    cos_eps = math.cos(min(math.pi, theta_eps + 1e-9))
    near = np.zeros(t_count, bool) if cut else np.ones(t_count, bool)
    cell = _texel_index(dirs, max(1, math.ceil(2.8 / max(theta_drop, 1e-9))))
    order = np.argsort(cell, kind="stable")
    groups = np.split(order, np.flatnonzero(np.diff(cell[order])) + 1)
    cens = np.stack([dirs[g].sum(axis=0) for g in groups])
    cens /= np.linalg.norm(cens, axis=1, keepdims=True)
    dt32 = dt.astype(np.float32)
    batch = max(1, (1 << 21) // t_count)  # groups whose target cosines are made at once
    for b0 in range(0, len(groups), batch):
        # each group's targets within θ_drop plus its radius: a float32 product of the
        # targets with the groups' centres (a margin of 1e-5 in the cosine covers its
        # rounding; rows beyond are harmless, their pairs weigh < HOT_DROP)
        cosc = cens[b0 : b0 + batch].astype(np.float32) @ dt32.T
        for q, g in enumerate(groups[b0 : b0 + batch]):
            _hot_group(dt, dirs[g], flux[g], cens[b0 + q], cosc[q], theta_drop, n, cut,
                       cos_eps, near, out)  # fmt: skip
    out[~near] = 0.0
    out *= (n + 1.0) / (2.0 * math.pi)
    return out.reshape(6, size, size, ch)


def _hot_group(dt, dg, fg, cen, cosc, theta_drop, n, cut, cos_eps, near, out) -> None:
    """:func:`hot_term`'s block of one group of hot texels ``dg`` (fluxes ``fg``,
    centre ``cen``) against the targets ``dt`` whose cosine to ``cen`` (``cosc``) puts
    them within its reach; adds into ``out``, marks ``near``."""
    rad = math.acos(min(1.0, float(np.min(dg @ cen))))
    reach = min(math.pi, theta_drop + rad + 1e-9)
    rows = np.flatnonzero(cosc >= math.cos(reach) - 1e-5)
    if rows.size:
        c = dt[rows] @ dg.T
        if cut:
            near[rows[c.max(axis=1) >= cos_eps]] = True
        np.maximum(c, 0.0, out=c)
        with np.errstate(divide="ignore"):
            np.log(c, out=c)
        c *= n
        np.exp(c, out=c)  # 0^n = 0 for n > 0
        out[rows] += c @ fg


class ReducedSources:
    """The sources of a chain's levels (:data:`SOURCE_KINDS`): the input itself, the box
    pyramid of its hot-capped rest plus the hot texels' exact term (module notes), or a
    moment source of the input (:func:`moment_source`).  Reduced sources are made on
    first use and kept (each caches its own rotated copies)."""

    def __init__(self, em: EnvMap) -> None:
        import threading

        self.full = em
        self._lock = threading.RLock()  # levels may be made on several threads
        self._rest: EnvMap | None = None
        self._pyramid: dict[int, EnvMap] = {}
        self._hot: tuple[NDArray, NDArray] | None = None
        self._moments: dict[int, tuple[EnvMap, MomentSource]] = {}

    def level(self, filt, n: float, size: int, source_size: int, plan, kind=None) -> EnvMap:
        """Level of Phong exponent ``n``, face ``size``, from the source of face
        ``source_size`` of ``kind`` (default: ``full`` at the input's size, else
        ``box``); ``filt(source, n, size, plan)`` filters the ``full`` and ``box`` ones."""
        if kind is None:
            kind = "full" if source_size >= self.full.size else "box"
        return SOURCE_KINDS.get(kind)(self, filt, n, size, source_size, plan)

    def _full(self, filt, n, size, source_size, plan) -> EnvMap:
        return filt(self.full, n, size, plan)

    def _split(self) -> tuple[EnvMap, tuple[NDArray, NDArray]]:
        with self._lock:
            if self._rest is None:
                rest, d, f = split_hot(self.full)
                self._rest, self._hot = rest, (d, f)
                self._pyramid[rest.size] = rest
        return self._rest, self._hot

    def _with_hot(self, lv: EnvMap, n: float, size: int, eps: float | None) -> EnvMap:
        d, f = self._split()[1]
        px = lv.pixels.astype(np.float64) + hot_term(size, n, d, f, eps)
        return lv.with_pixels(px.astype(np.float32)).add_provenance(
            f"+ {len(d)} hot texels (> {HOT_RATIO:g} × mean) summed exactly at full resolution"
        )

    def _box(self, filt, n, size, source_size, plan) -> EnvMap:
        if source_size >= self.full.size:
            return filt(self.full, n, size, plan)
        self._split()
        with self._lock:
            while (cur := min(self._pyramid)) > source_size:
                self._pyramid[cur // 2] = reduce_cube(self._pyramid[cur])
            src = self._pyramid[source_size]
        return self._with_hot(filt(src, n, size, plan), n, size, None)

    def _moment(self, filt, n, size, source_size, plan) -> EnvMap:
        from .cubesym import prefilter_cube

        factor = self.full.size // int(source_size)
        rest = self._split()[0]
        with self._lock:  # one thread makes a source, the others wait for it
            if factor not in self._moments:
                self._moments[factor] = moment_source(rest, factor)
            coarse, mom = self._moments[factor]
        lv = prefilter_cube(coarse, n, size, eps=plan.eps, normalization="analytic",
                            block_dtype=np.float32, moments=mom)  # fmt: skip
        # the hot texels within the cut-off, as the level itself (its ε)
        return self._with_hot(lv, n, size, plan.eps)


#: how a level's source is made (:attr:`ChainDesign.source_kinds`): name →
#: ``(sources, filt, n, size, source size, design) → level``
SOURCE_KINDS: Registry = Registry("auto-chain level source kind")
SOURCE_KINDS.add("full", ReducedSources._full)
SOURCE_KINDS.add("box", ReducedSources._box)
SOURCE_KINDS.add("moments", ReducedSources._moment)
