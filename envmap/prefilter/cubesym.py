"""Cube → cube Phong prefiltering that exploits the cube's 24 rotations (docs/conventions.md
§2.2, §3.4, §4.1).

The texel grid of a cube map (texel centres at ``(i + ½)/N``) and its exact texel solid
angles are invariant under the 24 proper rotations of the cube (signed permutation
matrices with determinant +1), and the Phong kernel ``K(R·ω)`` depends only on the
angle.  So the weight matrix ``Ω_i K(R_t·d_i)`` of a target texel ``t`` is, up to a
permutation of source texels, the same for all 24 images ``g(t)``.  The rotations act
simply transitively on the 24 face quadrants (a face with one of its corners), so the
weights are computed only for the targets in one quadrant of the +Z face — 1/24 of the
targets — and applied to the 24 rotated source patches with one matrix product each:

``P_n(R_{g(t)}) = (n+1)/(2π) Σ_i Ω_i K(R_t·d_i) L(g(d_i))``

This is :func:`~envmap.prefilter.prefilter_brute`'s discrete integral (same point
samples, same ``auto`` normalisation rule), restricted to the source texels inside the
support cut-off ``θ_ε = acos(ε^{1/n})`` (§3.4; the normalised lobe's mass outside is
``ε^{(n+1)/n}``, which bounds the difference from brute).  Targets are processed in
tiles of ``tile × tile`` texels; a tile's sources are the texels within
``θ_ε + (tile radius)`` of its centre (a :class:`scipy.spatial.cKDTree` ball query),
so nothing within θ_ε of any of its targets is missed.

Cost: weights ``(T/24)·K`` (``K`` source texels per tile cone; one ``log`` and one
``exp`` each) plus the application ``T·K·C`` multiply-adds in BLAS — against brute's
``T·S`` weights and ``T·S·C`` multiply-adds.  Needs an even target face size (the
quadrant split); an odd one (``N = 1``) falls back to brute.  Any kernel of ``R·ω``
alone works the same way (:class:`RadialKernel`: Phong here, GGX in
:mod:`envmap.prefilter.ggx`, the averaged Blinn lobe in :mod:`envmap.prefilter.blinn`).

Memory: the 24 rotated copies of the source, ``(6N², 24·C)`` float32 (113 MB for
6×256² RGB, 453 MB for 6×512²), are built once per source map and cached on it
(:meth:`EnvMap.derived`), so the levels of a chain share them.
"""

from __future__ import annotations

import functools
import itertools
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import projections
from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from .brute import DEFAULT_KERNEL_TOL, NORMALIZATIONS, prefilter_brute
from .lobes import phong_cutoff

#: default relative cut-off of the lobe (cmft's ε, §3.4)
DEFAULT_EPS = 1e-5
#: bound on the weight-matrix elements handled at once (tile targets × sources)
_BLOCK_ELEMS = 1 << 21
#: guards the rotated copies cached on a source map (:func:`cube_filter`)
_DERIVED_LOCK = threading.Lock()
#: bound on a moment source's weight block (tile targets × sources): the kernel's
#: Taylor blocks then stay in cache (64 × 512: 8 ns of elementwise work per pair, against
#: 31 ns at 64 × 1500, measured)
_MOMENT_BLOCK_ELEMS = 1 << 15
#: rows of :func:`rotated_flux` written at once (a band that stays in cache)
_BAND_BYTES = 1 << 20
#: the fundamental face (+Z) of the quadrant split
_FACE = 4
#: float32 Phong blocks whose cosines all lie within this of 1 take ``ln c`` from its
#: series to this many terms (:func:`phong_kernel`: remainder ≤ 1.2e-8 there)
SERIES_X = 0.095
SERIES_TERMS = 6


@functools.lru_cache(maxsize=1)
def rotations() -> NDArray[np.float64]:
    """The 24 proper rotations of the cube, ``(24, 3, 3)`` signed permutation matrices."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return np.array(out)


def _texel_index(d: NDArray, n: int) -> NDArray[np.int64]:
    """Flat cube texel index ``(f·N + j)·N + i`` of directions (texel centres only)."""
    from ..projections.cubemap import dir_to_face_st

    f, s, t = dir_to_face_st(d)
    i = np.clip(np.floor(s * n), 0, n - 1).astype(np.int64)
    j = np.clip(np.floor(t * n), 0, n - 1).astype(np.int64)
    return (f * n + j) * n + i


@functools.lru_cache(maxsize=1)
def _face_maps() -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """For each rotation g and face f: the image face ``(24, 6)`` and the in-face map
    ``(24, 6, 3)`` = (swap, flip_i, flip_j) with ``(u, v) = (j, i) if swap else (i, j)``,
    ``i' = N−1−u if flip_i else u``, ``j' = N−1−v if flip_j else v``.  Derived once
    from a 4×4 grid by mapping texel-centre directions."""
    n = 4
    cube = projections.get("cubemap")
    d = cube.texel_dirs((6, n, n), np.float64)[0].reshape(-1, 3)
    ff, jj, ii = np.unravel_index(np.arange(6 * n * n), (6, n, n))
    fmap = np.zeros((24, 6), np.int64)
    code = np.zeros((24, 6, 3), np.int64)
    for g, rot in enumerate(rotations()):
        img = _texel_index(d @ rot.T, n)
        f2, j2, i2 = np.unravel_index(img, (6, n, n))
        for f in range(6):
            sel = ff == f
            (fs,) = np.unique(f2[sel])  # a rotation maps whole faces to faces
            fmap[g, f] = fs
            for sw, fi, fj in itertools.product((0, 1), repeat=3):
                u, v = (jj[sel], ii[sel]) if sw else (ii[sel], jj[sel])
                iu = n - 1 - u if fi else u
                jv = n - 1 - v if fj else v
                if np.array_equal(iu, i2[sel]) and np.array_equal(jv, j2[sel]):
                    code[g, f] = (sw, fi, fj)
                    break
            else:  # pragma: no cover - a rotation always maps the grid onto itself
                raise AssertionError("cube rotation does not map texels to texels")
    return fmap, code


def rotated_pixels(em: EnvMap) -> NDArray[np.float32]:
    """``(6N², 24·C)`` float32: row k = the radiance at the 24 rotated images of texel k
    (non-finite values as 0); exact copies of the pixels, assembled face by face (a
    rotation maps a face onto a face with a flip and/or transpose, :func:`_face_maps`)."""
    n, ch = em.size, em.channels
    px = em.pixels
    if not np.all(np.isfinite(px)):
        px = np.nan_to_num(px, nan=0.0, posinf=0.0, neginf=0.0)
    fmap, code = _face_maps()
    out = np.empty((6, n, n, 24, ch), np.float32)
    for g in range(24):
        for f in range(6):
            sw, fi, fj = (int(x) for x in code[g, f])
            face = px[fmap[g, f]]
            if sw:  # A[j, i] = F[j'(i), i'(j)]
                a = face.transpose(1, 0, 2)[:: -1 if fi else 1, :: -1 if fj else 1]
            else:  # A[j, i] = F[j'(j), i'(i)]
                a = face[:: -1 if fj else 1, :: -1 if fi else 1]
            out[f, :, :, g, :] = a
    return out.reshape(6 * n * n, 24 * ch)


def rotated_flux(em: EnvMap) -> NDArray[np.float32]:
    """``(6N², 24·C + 1)`` float32: :func:`rotated_pixels` times each row's texel solid
    angle ``Ω_k`` (the 24 images of a texel have its solid angle), then ``Ω_k`` itself —
    the float32 blocks of :func:`cube_filter` get ``Σ K Ω L`` and ``Σ K Ω`` from one
    product."""
    n, ch = em.size, em.channels
    px = em.pixels
    if not np.all(np.isfinite(px)):
        px = np.nan_to_num(px, nan=0.0, posinf=0.0, neginf=0.0)
    om = em.solid_angle.astype(np.float32)
    fmap, code = _face_maps()
    # written in place, face by face (as rotated_pixels) and in bands of rows that stay
    # in cache while the 24 images fill them, the solid angle folded in
    out = np.empty((6, n, n, 24 * ch + 1), np.float32)
    band = max(1, _BAND_BYTES // (n * out.shape[-1] * 4))
    for f in range(6):
        out[f, :, :, -1] = om[f]
        views = []
        for g in range(24):
            sw, fi, fj = (int(x) for x in code[g, f])
            face = px[fmap[g, f]]
            if sw:
                views.append(face.transpose(1, 0, 2)[:: -1 if fi else 1, :: -1 if fj else 1])
            else:
                views.append(face[:: -1 if fj else 1, :: -1 if fi else 1])
        for j0 in range(0, n, band):
            omb = om[f, j0 : j0 + band, :, None]
            for g, a in enumerate(views):
                np.multiply(a[j0 : j0 + band], omb,
                            out=out[f, j0 : j0 + band, :, g * ch : (g + 1) * ch])  # fmt: skip
    return out.reshape(6 * n * n, 24 * ch + 1)


def rotated_index(flat: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """Flat indices ``(K,)`` of cube texels (face size ``n``) → their images under the
    24 rotations, ``(24, K)``."""
    fmap, code = _face_maps()
    f, rem = np.divmod(np.asarray(flat, np.int64), n * n)
    j, i = np.divmod(rem, n)
    c = code[:, f]  # (24, K, 3)
    u = np.where(c[..., 0] == 1, j, i)
    v = np.where(c[..., 0] == 1, i, j)
    i2 = np.where(c[..., 1] == 1, n - 1 - u, u)
    j2 = np.where(c[..., 2] == 1, n - 1 - v, v)
    return (fmap[:, f] * n + j2) * n + i2


def auto_tile(n: float, size: int, eps: float = DEFAULT_EPS) -> int:
    """Tile side for the Phong lobe ``n`` (:func:`auto_tile_theta` of its cut-off)."""
    return auto_tile_theta(float(phong_cutoff(n, eps)) if n > 0 else math.pi / 2, size)


def auto_tile_theta(
    theta: float, size: int, src_texels: int | None = None, weight_cost: float = 20.0
) -> int:
    """Tile side (target texels, a power of two ≤ min(32, N/2)) minimising the modelled
    cost ``tiles · (K · (288 + 20 B) + 2·10⁴)``: ``K`` source texels in a tile's cone
    (cut-off ``theta`` plus the tile radius ≈ 0.75 · side · 2·atan(1/N)), ``B`` targets
    per tile; 288 units per source row gathered (24 rotations × C = 3, float32 → float64,
    small matrix products), 20 per weight (log, exp, multiply-add), 2·10⁴ per tile
    (Python).  Calibrated on measured CPU times (6×256² → 256²: tile 4 / 8 / 16 took
    1.37 / 0.85 / 0.91 s; 6×512² → 128²: 4.6 / 3.4 / 4.2 s).  ``weight_cost`` replaces
    the 20 per weight: 8 for :func:`cube_filter`'s float32 blocks, whose tile 8 beats
    tile 4 by 1.2–1.6× at n = 50 … 2048 (plain and moment sources, 6×256² and its 4×
    and 8× moment reductions; tile 16 within 10 %)."""
    texel = 2.0 * math.atan(1.0 / size)
    s = float(src_texels if src_texels is not None else 6 * size * size)
    half = max(1, size // 2)
    best, best_cost = 1, math.inf
    b = 1
    while b <= min(32, half):
        rho = min(math.pi, theta + 0.75 * b * texel)
        k = max(1.0, s * (1.0 - math.cos(rho)) / 2.0)
        cost = math.ceil(half / b) ** 2 * (k * (288.0 + weight_cost * b * b) + 2e4)
        if cost < best_cost:
            best, best_cost = b, cost
        b *= 2
    return best


@dataclass(frozen=True)
class RadialKernel:
    """A filter kernel that depends only on ``c = R·ω``, for :func:`cube_filter`.

    ``weight(c, cmax)`` turns cosines ``c (B, K)`` (may be overwritten) into relative
    weights (``cmax (B,)``: each target's largest cosine to any source texel); the true
    kernel is ``exp(log_scale(cmax))[:, None] · weight``.  ``integral`` is
    ``∫_{S²} K dω`` (the analytic normaliser), ``theta`` the cut-off angle (rad).
    ``direct(c, cmin)``, where given, is the kernel itself ``K(c)`` (``≤ 1``, no row
    scale) of float32 cosines, in place, ``cmin`` a lower bound on them (default −1):
    the float32 blocks of :func:`cube_filter`.
    ``moments(c, a, b)``, where given, is the six weight blocks of a moment source
    (:func:`cube_filter`'s ``moments``): ``K``, ``K'a``, ``K'b``, ``½K''a² − ½cK'``,
    ``K''ab``, ``½K''b² − ½cK'`` of float32 cosines ``c = R·c_J`` and the target's
    components ``a = R·e₁``, ``b = R·e₂`` along the source texel's tangent frame.
    """

    name: str
    weight: Callable[[NDArray, NDArray], NDArray]
    log_scale: Callable[[NDArray], NDArray]
    integral: float
    theta: float
    direct: Callable[..., NDArray] | None = None
    moments: Callable[[NDArray, NDArray, NDArray], tuple[NDArray, ...]] | None = None


def phong_kernel(n: float, eps: float = DEFAULT_EPS) -> RadialKernel:
    """``max(c, 0)^n`` as weights ``exp(n (log c − log c_max))`` (no over/underflow),
    cut off at ``θ_ε`` (§3.4)."""
    n = float(n)

    def weight(c: NDArray, cmax: NDArray) -> NDArray:
        pos = c > 0.0
        if n == 0.0:
            return pos.astype(np.float64)
        np.maximum(c, 1e-300, out=c)
        w = np.log(c, out=c)
        w -= np.log(cmax)[:, None]
        w *= n
        np.exp(w, out=w)
        w *= pos
        return w

    t = np.float32
    # n ln(1 + x) = n (x − x²/2 + … − x⁶/6), x = c − 1, Horner from the x⁶ term
    series = tuple(t(n * (-1.0) ** (j + 1) / j) for j in range(SERIES_TERMS, 0, -1))

    def direct(c: NDArray, cmin: float = -1.0) -> NDArray:
        if cmin >= 1.0 - SERIES_X and c.dtype == np.float32:
            # every c within SERIES_X of 1: ln c by its series (no log): the remainder
            # is ≤ |x|⁷/(7(1 − |x|)) ≤ 1.2e-8 in ln c, a tenth of the float32 cosine's
            # own 1.2e-7 (cube_filter's note)
            c -= t(1.0)
            x = c.copy()
            c *= series[0]
            for a in series[1:]:
                c += a
                c *= x
            return np.exp(c, out=c)
        if cmin <= 0.0:
            # c ≤ 0 reads the smallest normal float: its n-th power is 0 (n ≥ 1.1) or
            # ≤ 1e-38 of the peak (float32 underflow, never a NaN)
            np.maximum(c, np.finfo(c.dtype).tiny, out=c)
        np.log(c, out=c)
        c *= c.dtype.type(n)
        return np.exp(c, out=c)

    def moments(c: NDArray, a: NDArray, b: NDArray) -> tuple[NDArray, ...]:
        # K = c^n, K' = n c^(n-1), K'' = n(n-1) c^(n-2); c ≤ 0 gives K = 0 (as direct)
        t = c.dtype.type
        np.maximum(c, np.finfo(c.dtype).tiny, out=c)
        k = direct(c.copy())
        k1 = k * t(n)
        k1 /= c  # K'
        k2 = k1 * t(n - 1.0)
        k2 /= c  # K''
        hk = k * t(0.5 * n)  # ½ c K'
        wuu = k2 * a
        wuu *= a
        wuu *= t(0.5)
        wuu -= hk
        wvv = k2 * b
        wvv *= b
        wvv *= t(0.5)
        wvv -= hk
        k2 *= a
        k2 *= b
        return k, k1 * a, k1 * b, wuu, k2, wvv

    theta = float(phong_cutoff(n, eps)) if n > 0 else math.pi / 2
    return RadialKernel(
        f"phong n={n:g}", weight, lambda cmax: n * np.log(cmax), 2 * math.pi / (n + 1), theta,
        direct if n > 0 else None, moments if n > 0 else None,
    )  # fmt: skip


def cube_filter(
    em: EnvMap,
    nt: int,
    spec: RadialKernel,
    normalization: str = "auto",
    kernel_tol: float = DEFAULT_KERNEL_TOL,
    tile: int | None = None,
    block_dtype: type = np.float64,
    moments: Any = None,
) -> tuple[NDArray[np.float32], str, float, float]:
    """The symmetric cut-off discrete integral of ``spec`` from cube ``em`` to a cube of
    even face size ``nt`` (module notes) → ``(pixels (6, nt, nt, C) float32, mode,
    max |ΣΩK/∫K − 1|, mean source texels per target)``.

    ``block_dtype=np.float32`` (kernels with :attr:`RadialKernel.direct`): each block's
    cosines, kernel values and BLAS product in float32, the solid angles folded into the
    gathered radiance rows (:func:`rotated_flux`), blocks summed in float64 — ≈ 3× faster
    than float64 blocks.  Its cosines are off by ≲ 1e-7, so a Phong weight by
    ≲ n·1.2e-7 relative (2.5e-4 at n = 2048, of either sign, not a bias), and a block's
    sum of ``K`` products by ≲ 6e-8·√K relative.  A tile whose cosines all lie within
    ``SERIES_X`` of 1 (the sharp lobes) takes ``ln c`` from its six-term series instead
    of ``log`` (:func:`phong_kernel`; ≈ 1.4× faster kernel blocks, weights within
    1.8e-7·(1 + |ln K|) of the float64 power of the same cosines).

    ``moments`` (float32 blocks; :func:`~envmap.prefilter.reduced.moment_source`): ``em``
    is a box-reduced source and each of its texels ``J`` also carries the flux moments
    of the fine texels it covers, to second order in their gnomonic offsets ``(u, v)``
    about ``c_J`` (``moments.rows``: ``Σ Ω L · (1, u, v, u², uv, v²)`` of the 24 images,
    then ``Ω``; ``moments.e1``/``e2`` the tangent frames).  Each is weighted by the
    kernel's Taylor term (:attr:`RadialKernel.moments`), so the level is the fine
    source's sum up to third-order terms in the coarse texel size."""
    cube = em.projection
    ch = em.channels
    ds = em.directions(np.float64).reshape(-1, 3)
    omega = em.solid_angle.reshape(-1)
    # the radiance as seen through each rotation: row k holds L(g(d_k)) for g = 0..23,
    # so a tile gathers contiguous rows (K, 24·C); cached on the (immutable) map, so a
    # chain's levels share it
    low = np.dtype(block_dtype) == np.float32 and spec.direct is not None
    if moments is not None:
        if not low or spec.moments is None:
            raise UsageError("a moment source needs float32 blocks and a kernel with moments")
        prot = moments.rows  # (6N², 6·24·C + 1): the six moment blocks, then Ω
    elif low:  # (6N², 24·C + 1): Ω·L of the 24 images, then Ω
        with _DERIVED_LOCK:  # made once when levels are filtered on several threads
            prot = em.derived(("cubesym-rotated-flux",), lambda: rotated_flux(em))
    else:
        prot = em.derived(("cubesym-rotated",), lambda: rotated_pixels(em))

    # fundamental targets: the quadrant j, i < N/2 of face +Z
    half = nt // 2
    dt_all = cube.texel_dirs((6, nt, nt), np.float64)[0]
    flat_dirs = dt_all.reshape(-1, 3)
    quad = dt_all[_FACE, :half, :half].reshape(-1, 3)
    qc = quad.mean(axis=0)
    qc /= np.linalg.norm(qc)
    q_rad = float(np.arccos(np.clip(quad @ qc, -1.0, 1.0)).max())
    reach = min(math.pi, spec.theta + q_rad + 1e-9)
    cand = np.flatnonzero(ds @ qc >= math.cos(reach) - 1e-12)
    dcand = np.ascontiguousarray(ds[cand])
    ocand = omega[cand]
    d32 = dcand.astype(np.float32) if low else None
    if moments is not None:
        e1c, e2c = moments.e1[cand], moments.e2[cand]
    blk = 24 * ch
    if low:  # a tile's sources by one product with the candidates (no KD-tree)
        tree, chord = None, np.zeros(len(quad))  # kernel unscaled (log scale 0)
    else:
        from scipy.spatial import cKDTree  # heavy: loaded on first use

        tree = cKDTree(dcand)
        # the row maximum of a decreasing kernel is at the nearest source texel (as in
        # brute)
        chord, _ = tree.query(quad, k=1)
    cmax = np.clip(1.0 - 0.5 * chord * chord, 1e-300, 1.0).reshape(half, half)

    b = (
        auto_tile_theta(spec.theta, nt, ds.shape[0], 8.0 if low else 20.0)
        if tile is None
        else max(1, min(int(tile), half))
    )
    t_total = 6 * nt * nt
    # the 24 images of every fundamental target, (24, N/2, N/2); a tile reads its block
    qj, qi = np.mgrid[0:half, 0:half]
    qimg = rotated_index(((_FACE * nt + qj) * nt + qi).reshape(-1), nt).reshape(24, half, half)
    num = np.zeros((t_total, ch))
    wsum = np.zeros(t_total)
    logmax = np.zeros(t_total)
    pairs = 0
    for j0 in range(0, half, b):
        for i0 in range(0, half, b):
            jj, ii = np.mgrid[j0 : min(j0 + b, half), i0 : min(i0 + b, half)]
            tflat = (_FACE * nt + jj.reshape(-1)) * nt + ii.reshape(-1)
            td = flat_dirs[tflat]
            tc = td.mean(axis=0)
            tc /= np.linalg.norm(tc)
            t_rad = float(np.arccos(np.clip(td @ tc, -1.0, 1.0)).max())
            rho = min(math.pi, spec.theta + t_rad + 1e-9)
            r = 2.0 * math.sin(rho / 2.0) * (1.0 + 1e-12) + 1e-15
            if tree is None:  # |d − t_c| ≤ r ⇔ d·t_c ≥ 1 − r²/2 (unit vectors)
                sel_all = np.flatnonzero(dcand @ tc >= 1.0 - 0.5 * r * r)
            else:
                sel_all = np.asarray(tree.query_ball_point(tc, r, return_sorted=True), np.int64)
            cm = cmax[jj, ii].reshape(-1)
            acc = np.zeros((td.shape[0], blk + 1 if low else blk))
            ws = np.zeros(td.shape[0])
            # bounded both ways: the weights (tile × step) and the gathered rotated
            # rows (step × 24·C; a one-target tile of a wide lobe gathered every source)
            step = max(1, min(_BLOCK_ELEMS // td.shape[0], _BLOCK_ELEMS // (24 * ch)))
            if moments is not None:  # six weight blocks and six moment blocks per row,
                # small enough that their ~20 elementwise passes stay in cache
                step = max(1, min(step // 6, _MOMENT_BLOCK_ELEMS // td.shape[0]))
            t32 = td.astype(np.float32) if low else None
            # a target is within t_rad of t_c, a source within ρ: their float32 cosines
            # are ≥ cos(ρ + t_rad) less their rounding (≲ 1e-7)
            cmin = math.cos(min(math.pi, rho + t_rad)) - 1e-6
            for lo in range(0, sel_all.size, step):
                sel = sel_all[lo : lo + step]
                if moments is not None:
                    rows = prot[cand[sel]]
                    ws6 = spec.moments(t32 @ d32[sel].T, t32 @ e1c[sel].T, t32 @ e2c[sel].T)
                    part = ws6[0] @ rows[:, :blk]
                    for q in range(1, 6):
                        part += ws6[q] @ rows[:, q * blk : (q + 1) * blk]
                    acc[:, :blk] += part
                    acc[:, blk] += ws6[0] @ rows[:, -1]
                elif low:
                    acc += spec.direct(t32 @ d32[sel].T, cmin) @ prot[cand[sel]]
                else:
                    w = spec.weight(td @ dcand[sel].T, cm)
                    w *= ocand[sel]
                    ws += w.sum(axis=1)
                    acc += w @ prot[cand[sel]]
                pairs += td.shape[0] * sel.size
            if low:
                ws = acc[:, -1]
            timg = qimg[:, j0 : j0 + b, i0 : i0 + b].reshape(24, -1)  # (24, B), as tflat
            num[timg] = acc[:, : 24 * ch].reshape(-1, 24, ch).transpose(1, 0, 2)
            wsum[timg] = ws
            logmax[timg] = 0.0 if low else spec.log_scale(cm)

    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        scale_an = np.exp(logmax) / spec.integral
        dev = float(np.max(np.abs(scale_an * wsum - 1.0)))
        mode = normalization
        if mode == "auto":
            mode = "analytic" if dev <= kernel_tol else "discrete"
        scale = scale_an if mode == "analytic" else 1.0 / np.where(wsum > 0, wsum, 1.0)
    out = (num * scale[:, None]).astype(np.float32).reshape(6, nt, nt, ch)
    return out, mode, dev, pairs / max(half * half, 1)


def check_args(em: EnvMap, size: int | None, eps: float, normalization: str) -> int:
    """Validate the common arguments of the cube filters; the target face size."""
    if not isinstance(em, EnvMap) or em.projection.name != "cubemap":
        raise UsageError("the cube filter needs a cubemap EnvMap")
    if not 0.0 < eps < 1.0:
        raise UsageError(f"eps must be in (0, 1), got {eps}")
    if normalization not in NORMALIZATIONS:
        raise UsageError(f"normalization must be one of {NORMALIZATIONS}, got {normalization!r}")
    nt = em.size if size is None else int(size)
    if nt < 1:
        raise UsageError(f"size must be ≥ 1, got {nt}")
    return nt


def prefilter_cube(
    em: EnvMap,
    lobe_exponent: float,
    size: int | None = None,
    *,
    eps: float = DEFAULT_EPS,
    normalization: str = "auto",
    kernel_tol: float = DEFAULT_KERNEL_TOL,
    tile: int | None = None,
    block_dtype: type = np.float64,
    moments: Any = None,
) -> EnvMap:
    """``P_n`` of a cube map on a cube map of face size ``size`` (§4.1), by the
    rotation-symmetric, cut-off discrete integral of the module notes.

    Parameters
    ----------
    em : EnvMap
        Source radiance, a ``cubemap`` (non-finite values read as 0).
    lobe_exponent : float
        Phong exponent ``n ≥ 0`` of the normalised lobe.
    size : int, optional
        Target face size (default the source's).
    eps : float
        Relative cut-off: source texels with ``K < ε K(0)`` for every target of a tile
        are skipped (difference from brute ≤ ``ε^{(n+1)/n}``, relative, in L2).
    normalization : {'auto', 'analytic', 'discrete'}
        As :func:`~envmap.prefilter.prefilter_brute` (the same rule and threshold).
    kernel_tol : float
        Threshold of ``auto``.
    tile : int, optional
        Target tile side in texels (a speed knob; results do not depend on it beyond
        the cut-off); default :func:`auto_tile`.
    block_dtype : type
        ``float64`` (default) or ``float32``: the type of the kernel blocks
        (:func:`cube_filter`: ≈ 3× faster, a weight off by ≲ n·1.2e-7).
    moments : MomentSource, optional
        ``em`` is a box-reduced source with the second-order flux moments of the fine
        map it came from (:func:`~envmap.prefilter.reduced.moment_source`; float32
        blocks): the level is then the fine map's sum up to third-order terms.

    Returns
    -------
    EnvMap
        ``(6, N, N, C)`` float32, accumulated in float64.
    """
    nt = check_args(em, size, eps, normalization)
    n = float(lobe_exponent)
    if not math.isfinite(n) or n < 0:
        raise UsageError(f"the Phong exponent must be finite and ≥ 0, got {n}")
    if nt % 2:
        return prefilter_brute(
            em, n, em.projection, nt, normalization=normalization, kernel_tol=kernel_tol
        )
    out, mode, dev, per_cone = cube_filter(
        em, nt, phong_kernel(n, eps), normalization, kernel_tol, tile, block_dtype, moments
    )
    step = (
        f"prefilter cube phong n={n:g} eps={eps:g} cubemap{list(em.shape)} → "
        f"cubemap{[6, nt, nt]} normalization={mode} (max |ΣΩK−1| = {dev:.3g}, "
        f"{per_cone:.0f} texels/cone, 24-fold symmetry)"
    )
    md: dict[str, Any] = dict(em.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (step,)
    return _wrap_owned(out, em.projection, md)
