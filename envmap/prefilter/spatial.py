"""Spatial Phong prefiltering with the lobe's support cut-off (docs/conventions.md §3.4, §4.1).

``P_n(R) ≈ Σ_i Ω_i L_i K(R·d_i)`` like :func:`~envmap.prefilter.prefilter_brute`, but the
sum runs only over the source texels inside the cut-off cone ``θ_ε = acos(ε^{1/n})``
about each target direction R (DESIGN §7: "spatial filtering with a lobe cut-off where
lobes are narrow").  The normalised lobe's mass outside θ_ε is exactly ``ε^{(n+1)/n}``,
so the truncation changes each texel by at most that fraction of the lobe-weighted
radiance outside the cone; in the solid-angle weighted L2 norm (zonal convolution,
Young's inequality) ``‖P_brute − P_spatial‖ ≤ ε^{(n+1)/n} ‖L‖`` (analytic normalisation).

How it works
------------
* The valid source texel directions (3-D unit vectors, seam-free on every projection)
  go into a :class:`scipy.spatial.cKDTree`; the target directions are matched against it
  with the chord radius ``2 sin(θ_ε/2)`` widened by half a source texel diagonal, so
  texels straddling the cone are kept.
* The pairs form a CSR matrix of weights ``Ω_i K(R·d_i)`` (powers as
  ``exp(n·(log c − log c_max,row))``, so no exponent overflows or underflows a row to
  zero), each row normalised analytically (``(n+1)/2π``) or by its own kernel sum
  (discrete), with :func:`prefilter_brute`'s ``auto`` rule: analytic unless the
  analytic kernel sum deviates from 1 by more than ``kernel_tol`` at some target texel.
* Source resolution: unless ``source_size`` is given, the source is first reduced
  (``convert(em, "cubemap", s, filter="area")``) to the coarsest cube face size ``s`` at
  which the lobe's HWHM ``acos(2^{-1/n})`` still spans ≥ 2 of the largest (face-centre)
  texels, ``2·atan(1/s)``; never finer than the input (then the input is used as is).
  A blurry level is therefore never computed from a full-resolution source — which
  moves a compact sun by up to half a coarse texel (a 2° sun at 1000 × the sky, even
  at 4 texels per HWHM: 2.3e-3 at n = 8, 4.7e-2 at n = 1, docs/prefilter.md); mip chains
  (:func:`~envmap.prefilter.build_mipchain`) pass ``source_size`` = the input's, so
  their levels are filtered from the full-resolution source.
* The matrix depends only on the two grids, n and ε, so it is cached per
  ``(source grid, target grid, n, ε, kernel_tol)`` in a small bounded dict and reused
  across images.

Cost
----
Building: O(T · k) with T target texels and k ≈ S·(1 − cos θ_cone)/2 source texels per
cone (S valid source texels); applying: O(T · k · C).  With the automatic source size,
k is roughly constant in n (the cone shrinks as ``sqrt(−2 ln ε / n)`` while the source
grid is refined as ``1/HWHM ∝ sqrt(n)``) — about 2–3·10² texels for ε = 1e−4 — until the
source's own resolution caps it; then k falls as 1/n.  Brute force is O(T · S).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import projections
from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from ..projections.base import Projection
from .brute import DEFAULT_KERNEL_TOL
from .lobes import phong_cutoff, phong_hwhm

if TYPE_CHECKING:  # scipy.sparse / scipy.spatial load on first use
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

#: default relative cut-off of the lobe (``K(θ_ε) = ε · K(0)``)
DEFAULT_EPS = 1e-4
#: how many sparse matrices :func:`prefilter_spatial` keeps (least recently used dropped)
CACHE_SIZE = 8
#: bound on the (target, source) pairs gathered at once while building a matrix
_PAIRS_PER_BLOCK = 4_000_000

_CACHE: OrderedDict[tuple, SpatialKernel] = OrderedDict()


@dataclass(frozen=True)
class SpatialKernel:
    """The normalised sparse prefilter operator between two grids.

    ``matrix`` is CSR ``(T_valid, S_valid)`` float64: rows are the valid target texels
    (flat indices ``dst_index`` into the target image), columns the valid source texels
    (flat indices ``src_index`` into the source image); ``P = matrix @ L[src_index]``.
    """

    matrix: sp.csr_matrix
    src_index: NDArray[np.int64]
    dst_index: NDArray[np.int64]
    src_projection: Projection
    src_shape: tuple[int, ...]
    dst_projection: Projection
    dst_shape: tuple[int, ...]
    n: float
    eps: float
    theta: float  #: cut-off angle θ_ε (rad)
    margin: float  #: half source texel diagonal added to the cone (rad)
    mode: str  #: 'analytic' or 'discrete'
    deviation: float  #: max |(n+1)/(2π) Σ_in Ω K − 1| over the rows

    @property
    def nnz_per_row(self) -> float:
        return self.matrix.nnz / max(self.matrix.shape[0], 1)


def cutoff_angle(lobe_exponent: float, eps: float = DEFAULT_EPS) -> float:
    """``θ_ε = acos(ε^{1/n})`` (§3.4), ``n = lobe_exponent``; ``π/2`` for ``n = 0``
    (:func:`lobes.phong_cutoff`)."""
    return float(phong_cutoff(lobe_exponent, eps))


def hwhm(lobe_exponent: float) -> float:
    """Half width at half maximum of the Phong lobe (:func:`lobes.phong_hwhm`)."""
    return float(phong_hwhm(lobe_exponent))


def auto_source_size(lobe_exponent: float, texels_per_hwhm: float = 2.0) -> int:
    """Coarsest cube face size whose face-centre texel (``2·atan(1/s)``, the largest) is
    at most ``HWHM / texels_per_hwhm`` wide."""
    h = hwhm(lobe_exponent)
    return max(1, math.ceil(1.0 / math.tan(h / (2.0 * texels_per_hwhm)) - 1e-9))


def _equivalent_face_size(em: EnvMap) -> int:
    """Face size of a cube map with as many valid texels as ``em``."""
    if em.projection.name == "cubemap":
        return int(em.shape[1])
    return max(1, int(math.ceil(math.sqrt(int(em.valid.sum()) / 6.0))))


def spatial_source(em: EnvMap, lobe_exponent: float, source_size: int | None = None) -> EnvMap:
    """The source :func:`prefilter_spatial` filters: ``em`` itself, or its ``area``
    reduction to a cube map of face size ``source_size`` (default
    :func:`auto_source_size`), never finer than ``em``; a ``source_size`` equal to
    ``em``'s equivalent face size (as many texels) is ``em`` itself, whatever its
    projection (what a mip chain passes: every level from the full-resolution input)."""
    from ..sampling.resample import convert

    s = auto_source_size(lobe_exponent) if source_size is None else int(source_size)
    if s < 1:
        raise UsageError(f"source_size must be ≥ 1, got {s}")
    if source_size is None and s >= _equivalent_face_size(em):
        return em
    if em.projection.name == "cubemap" and s == em.shape[1]:
        return em
    if source_size is not None and s == _equivalent_face_size(em):
        return em
    if source_size is not None and s > _equivalent_face_size(em):
        raise UsageError(
            f"source_size {s} is finer than the input ({_equivalent_face_size(em)} per face)"
        )
    return convert(em, "cubemap", s, filter="area")


def _grid_key(proj: Projection, shape: tuple[int, ...]) -> tuple:
    return (proj.name, repr(proj), tuple(shape))


def _half_diagonal(ds: NDArray, tree: cKDTree) -> float:
    """Half the largest texel diagonal (rad), from the distance to the 4th nearest
    neighbour (≈ one texel side on a locally square grid; max over texels)."""
    if ds.shape[0] < 2:
        return math.pi
    k = min(5, ds.shape[0])
    dist, _ = tree.query(ds, k=k)
    side_chord = float(np.max(dist[:, -1]))
    side = 2.0 * math.asin(min(1.0, side_chord / 2.0))
    return side * math.sqrt(0.5)


def _row_scale(
    n: float, logmax: NDArray, wsum: NDArray, normalization: str, kernel_tol: float
) -> tuple[NDArray, str, float]:
    """Per-row scale of the relative weights (analytic ``(n+1)/2π · exp(log max)`` or
    discrete ``1/Σ``, by :func:`prefilter_brute`'s ``auto`` rule) → ``(scale, mode,
    max |ΣΩK − 1|)``."""
    norm = (n + 1.0) / (2.0 * math.pi)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        scale_an = norm * np.exp(logmax)
        ksum = scale_an * wsum
        dev = float(np.max(np.abs(ksum - 1.0))) if wsum.size else 0.0
        mode = normalization
        if mode == "auto":
            mode = "analytic" if dev <= kernel_tol else "discrete"
        if mode == "analytic":
            row_scale = scale_an
        else:
            row_scale = 1.0 / np.where(wsum > 0, wsum, 1.0)
    return row_scale, mode, dev


#: bytes per stored matrix entry while a matrix is assembled (float64 value + int32
#: column, in the row blocks and again in the stacked matrix)
_BYTES_PER_ENTRY = 24
#: bytes per gathered (target, source) pair of one row block (KD-tree output: two
#: int64 indices and a float64 distance; cosines, logs, the COO → CSR copy)
_BYTES_PER_PAIR = 64
#: largest matrix :func:`prefilter_spatial` builds and caches (bytes); larger kernels
#: are applied block by block without being kept
MATRIX_BYTES = 1 << 30


class _Grids:
    """The source and target grids of one spatial kernel and its row blocks."""

    def __init__(self, src: EnvMap, n: float, dst: Projection, dst_shape: tuple, eps: float):
        from scipy.spatial import cKDTree

        omega_all = src.solid_angle.reshape(-1)
        self.src_index = np.flatnonzero(src.valid.reshape(-1) & (omega_all > 0))
        self.ds = np.ascontiguousarray(src.directions(np.float64).reshape(-1, 3)[self.src_index])
        self.omega = omega_all[self.src_index]
        dt_all = dst.texel_dirs(dst_shape, np.float64)[0].reshape(-1, 3)
        self.dst_index = np.flatnonzero(dst.valid_mask(dst_shape).reshape(-1))
        self.dt = np.ascontiguousarray(dt_all[self.dst_index])
        self.n_t, self.n_s = self.dt.shape[0], self.ds.shape[0]
        self.n, self.eps = n, eps
        self.src_projection, self.src_shape = src.projection, tuple(src.shape)
        self.dst_projection, self.dst_shape = dst, tuple(dst_shape)
        self.tree = cKDTree(self.ds)
        self.theta = cutoff_angle(n, eps)
        self.margin = _half_diagonal(self.ds, self.tree)
        cone = min(math.pi, self.theta + self.margin)
        self.radius = 2.0 * math.sin(cone / 2.0) * (1.0 + 1e-12) + 1e-15
        # rows in blocks so that the gathered pairs stay bounded
        frac = min(1.0, (1.0 - math.cos(cone)) / 2.0 * 1.2 + 1e-3)
        self.per_row = min(float(self.n_s), max(1.0, frac * self.n_s))
        self.rows_per_block = max(1, int(_PAIRS_PER_BLOCK / self.per_row))
        self.label = f"{src.projection.name}{list(src.shape)} → {dst.name}{list(dst_shape)}"

    def matrix_bytes(self) -> float:
        """Predicted peak of building the whole matrix (an over-estimate: the entries of
        the cut-off cone widened by 20 % and half a texel, plus one block's pairs)."""
        block = min(self.n_t, self.rows_per_block) * self.per_row * _BYTES_PER_PAIR
        return self.n_t * self.per_row * _BYTES_PER_ENTRY + block

    def block_bytes(self) -> float:
        """Predicted peak of one row block applied and dropped."""
        return min(self.n_t, self.rows_per_block) * self.per_row * (_BYTES_PER_PAIR + 12)

    def require_matrix(self, what: str) -> None:
        from ..memory import require

        entries = f"{what} {self.label} ({self.n_t * self.per_row:.3g} entries)"
        require(self.matrix_bytes(), entries, "prefilter_spatial applies such kernels in blocks")

    def row_blocks(self):
        """Yield ``(lo, hi, block CSR (hi−lo, S) of relative weights Ω·K/K_max,
        log K_max per row)`` over the target rows."""
        import scipy.sparse as sp
        from scipy.spatial import cKDTree

        n, ds, dt = self.n, self.ds, self.dt
        for lo in range(0, self.n_t, self.rows_per_block):
            hi = min(lo + self.rows_per_block, self.n_t)
            pairs = cKDTree(dt[lo:hi]).sparse_distance_matrix(
                self.tree, self.radius, output_type="ndarray"
            )
            chord = pairs["v"]
            if n == 0.0:
                # hard 90° edge: the sign of c must match the dot product's (brute force)
                c = np.einsum("ij,ij->i", dt[lo + pairs["i"]], ds[pairs["j"]])
            else:
                c = 1.0 - 0.5 * chord * chord  # cos of the angle (accurate near c = 1)
            keep = c > 0.0
            # COO → CSR groups the rows (counting sort, no duplicates: one pair per (i, j))
            blk = sp.csr_matrix(
                (c[keep], (pairs["i"][keep], pairs["j"][keep])), shape=(hi - lo, self.n_s)
            )
            del pairs, chord, c, keep
            counts = np.diff(blk.indptr)
            if np.any(counts == 0):  # cannot happen with the texel margin; be safe
                raise RuntimeError("a target texel found no source texel in its cone")
            starts = blk.indptr[:-1]
            if n == 0.0:
                k = np.ones_like(blk.data)
                lm = np.zeros(hi - lo)
            else:
                logc = np.log(blk.data)
                lmc = np.maximum.reduceat(logc, starts)
                logc -= np.repeat(lmc, counts)
                logc *= n
                k = np.exp(logc, out=logc)  # relative weights in (0, 1], max 1 per row
                lm = n * lmc
            k *= self.omega[blk.indices]
            blk.data = k
            yield lo, hi, blk, lm


def spatial_kernel(
    src: EnvMap,
    lobe_exponent: float,
    to: str | Projection | None = None,
    size: int | None = None,
    *,
    eps: float = DEFAULT_EPS,
    kernel_tol: float = DEFAULT_KERNEL_TOL,
    normalization: str = "auto",
    cache: bool = True,
) -> SpatialKernel:
    """Build (or fetch from the cache) the sparse operator from ``src``'s grid to the
    target grid for the normalised Phong lobe of exponent ``n`` (see the module notes).
    Only ``src``'s grid matters, not its pixels."""
    n = float(lobe_exponent)
    if not math.isfinite(n) or n < 0:
        raise UsageError(f"the Phong exponent must be finite and ≥ 0, got {n}")
    eps = float(eps)
    if not 0.0 < eps < 1.0:
        raise UsageError(f"eps must be in (0, 1), got {eps}")
    if normalization not in ("auto", "analytic", "discrete"):
        raise UsageError(f"unknown normalization {normalization!r}")
    dst = src.projection if to is None else projections.get(to)
    size = src.size if size is None else int(size)
    dst_shape = tuple(dst.check_shape(dst.shape(size)))
    key = _spatial_key(src, dst, dst_shape, n, eps, kernel_tol, normalization)
    if cache and key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]

    return _build_kernel(
        _Grids(src, n, dst, dst_shape, eps), key if cache else None, normalization, kernel_tol
    )


def _spatial_key(src: EnvMap, dst: Projection, dst_shape: tuple, n, eps, tol, normalization):
    return (_grid_key(src.projection, src.shape), _grid_key(dst, dst_shape), n, eps,
            float(tol), normalization)  # fmt: skip


def _build_kernel(
    grids: _Grids, key: tuple | None, normalization: str, kernel_tol: float
) -> SpatialKernel:
    """Assemble the whole normalised matrix of ``grids`` (refused up front when it
    cannot fit, :func:`envmap.memory.require`); cache it under ``key`` unless None."""
    n, eps = grids.n, grids.eps
    grids.require_matrix(f"spatial kernel n={n:g}")
    blocks: list[sp.csr_matrix] = []
    logmax = np.zeros(grids.n_t)
    wsum = np.zeros(grids.n_t)
    for lo, hi, blk, lm in grids.row_blocks():
        blocks.append(blk)
        logmax[lo:hi] = lm
        wsum[lo:hi] = np.add.reduceat(blk.data, blk.indptr[:-1])
    import scipy.sparse as sp

    if not blocks:
        mat = sp.csr_matrix((grids.n_t, grids.n_s))
    elif len(blocks) == 1:
        mat = blocks[0]
    else:
        mat = sp.vstack(blocks, format="csr")
    row_scale, mode, dev = _row_scale(n, logmax, wsum, normalization, kernel_tol)
    mat.data *= np.repeat(row_scale, np.diff(mat.indptr))
    ker = SpatialKernel(
        matrix=mat,
        src_index=grids.src_index,
        dst_index=grids.dst_index,
        src_projection=grids.src_projection,
        src_shape=grids.src_shape,
        dst_projection=grids.dst_projection,
        dst_shape=grids.dst_shape,
        n=n,
        eps=eps,
        theta=grids.theta,
        margin=grids.margin,
        mode=mode,
        deviation=dev,
    )
    if key is not None:
        _CACHE[key] = ker
        while len(_CACHE) > CACHE_SIZE or (
            len(_CACHE) > 1 and sum(_kernel_bytes(k) for k in _CACHE.values()) > MATRIX_BYTES
        ):
            _CACHE.popitem(last=False)
    return ker


def _kernel_bytes(ker: SpatialKernel) -> int:
    m = ker.matrix
    return int(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes)


def clear_cache() -> None:
    """Drop every cached sparse operator."""
    _CACHE.clear()


def prefilter_spatial(
    em: EnvMap,
    lobe_exponent: float,
    to: str | Projection | None = None,
    size: int | None = None,
    *,
    eps: float = DEFAULT_EPS,
    source_size: int | None = None,
    normalization: str = "auto",
    kernel_tol: float = DEFAULT_KERNEL_TOL,
) -> EnvMap:
    """Prefilter ``em`` with the normalised Phong lobe of exponent ``n`` (§4.1), summing
    only over source texels inside the cut-off cone ``θ_ε = acos(ε^{1/n})`` (§3.4).

    Parameters
    ----------
    em : EnvMap
        Source radiance (any projection; invalid texels and non-finite values ignored).
    lobe_exponent : float
        Phong exponent, ``n ≥ 0``.
    to : str or Projection, optional
        Target projection (default: the source's).
    size : int, optional
        Target size as in :func:`envmap.convert` (default: ``em``'s).
    eps : float
        Relative cut-off of the lobe: source texels with ``K < ε K(0)`` (beyond the
        cone widened by half a texel diagonal) are skipped; the normalised lobe's mass
        outside is ``ε^{(n+1)/n}``, the bound on the relative (L2) truncation error.
    source_size : int, optional
        Cube face size the source is reduced to first (``area`` filter).  Default: the
        coarsest at which the lobe HWHM spans ≥ 2 texels, never finer than ``em``
        (see :func:`spatial_source`).
    normalization : {'auto', 'analytic', 'discrete'}
        As :func:`prefilter_brute`; ``auto`` picks ``analytic`` unless the analytic
        kernel sum of some row deviates from 1 by more than ``kernel_tol``.
    kernel_tol : float
        Threshold of ``auto``.

    Returns
    -------
    EnvMap
        ``P_n`` at the target texel centres, float32 (accumulated in float64); invalid
        target texels are 0.

    Notes
    -----
    Cost ~ (target texels) × (source texels in the cone) × channels, plus the one-off
    build of the sparse matrix (cached per grids, n, ε; see the module notes).
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"prefilter_spatial needs an EnvMap, got {type(em).__name__}")
    n = float(lobe_exponent)
    if not math.isfinite(n) or n < 0:
        raise UsageError(f"the Phong exponent must be finite and ≥ 0, got {n}")
    size = em.size if size is None else int(size)
    dst = em.projection if to is None else projections.get(to)
    src = spatial_source(em, n, source_size)
    if not 0.0 < float(eps) < 1.0:
        raise UsageError(f"eps must be in (0, 1), got {eps}")
    if normalization not in ("auto", "analytic", "discrete"):
        raise UsageError(f"unknown normalization {normalization!r}")
    dst_shape = tuple(dst.check_shape(dst.shape(size)))
    key = _spatial_key(src, dst, dst_shape, n, float(eps), kernel_tol, normalization)
    ch = src.channels
    ker = _CACHE.get(key)
    grids = None
    if ker is None:
        grids = _Grids(src, n, dst, dst_shape, float(eps))
        if grids.matrix_bytes() <= MATRIX_BYTES:
            ker = _build_kernel(grids, key, normalization, kernel_tol)
    else:
        _CACHE.move_to_end(key)
    if ker is not None:
        px = src.pixels.reshape(-1, ch)[ker.src_index].astype(np.float64)
        px = np.nan_to_num(px, nan=0.0, posinf=0.0, neginf=0.0)
        out = np.zeros((int(np.prod(ker.dst_shape)), ch), dtype=np.float32)
        out[ker.dst_index] = ker.matrix @ px
        mode, dev, per_row, how = ker.mode, ker.deviation, ker.nnz_per_row, ""
    else:  # too large to keep: apply block by block (bounded by one block's pairs)
        from ..memory import require

        assert grids is not None
        require(grids.block_bytes(), f"spatial prefilter n={n:g} {grids.label} (one block)")
        px = src.pixels.reshape(-1, ch)[grids.src_index].astype(np.float64)
        px = np.nan_to_num(px, nan=0.0, posinf=0.0, neginf=0.0)
        raw = np.zeros((grids.n_t, ch))
        logmax = np.zeros(grids.n_t)
        wsum = np.zeros(grids.n_t)
        nnz = 0
        for lo, hi, blk, lm in grids.row_blocks():
            raw[lo:hi] = blk @ px
            logmax[lo:hi] = lm
            wsum[lo:hi] = np.add.reduceat(blk.data, blk.indptr[:-1])
            nnz += blk.nnz
        row_scale, mode, dev = _row_scale(n, logmax, wsum, normalization, kernel_tol)
        out = np.zeros((int(np.prod(dst_shape)), ch), dtype=np.float32)
        out[grids.dst_index] = raw * row_scale[:, None]
        per_row, how = nnz / max(grids.n_t, 1), ", in row blocks"
    step = (
        f"prefilter spatial phong n={n:g} eps={eps:g} {em.projection.name}{list(em.shape)}"
        f" (source {src.projection.name}{list(src.shape)}) → {dst.name}{list(dst_shape)}"
        f" normalization={mode} (max |ΣΩK−1| = {dev:.3g},"
        f" {per_row:.0f} texels/cone{how})"
    )
    md: dict[str, Any] = dict(em.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (step,)
    return _wrap_owned(out.reshape(dst_shape + (ch,)), dst, md)
