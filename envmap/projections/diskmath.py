"""Geometry shared by the disk projections (mirror ball, angular map, paraboloid
halves): disk coordinates, exact texel ∩ disk areas, quadrature over clipped texels and
the nearest valid texel (docs/conventions.md §2, §2.3–2.5)."""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

from .base import gauss_legendre


# -------------------------------------------------------------------------------------
# Shared helpers for disk projections (mirror ball, angular, dual paraboloid)
# -------------------------------------------------------------------------------------
def disk_ab(uv: NDArray[np.floating]) -> tuple[NDArray, NDArray]:
    """Disk coordinates ``a = 2u − 1`` (right), ``b = 1 − 2v`` (up), docs/conventions.md §2."""
    return 2.0 * uv[..., 0] - 1.0, 1.0 - 2.0 * uv[..., 1]


def disk_uv(a: NDArray, b: NDArray) -> NDArray:
    return np.stack([(1.0 + a) / 2.0, (1.0 - b) / 2.0], axis=-1)


def _quarter_disk_area(x: NDArray, y: NDArray, rmax: float) -> NDArray:
    """Area of ``{0 ≤ s ≤ x, 0 ≤ t ≤ y, s² + t² ≤ rmax²}`` extended oddly in x and y."""
    sx, sy = np.sign(x), np.sign(y)
    x = np.minimum(np.abs(x) / rmax, 1.0)
    y = np.minimum(np.abs(y) / rmax, 1.0)

    def g(t: NDArray) -> NDArray:  # ∫_0^t sqrt(1 − s²) ds
        return (t * np.sqrt(np.maximum(1.0 - t * t, 0.0)) + np.arcsin(t)) / 2.0

    xs = np.sqrt(np.maximum(1.0 - y * y, 0.0))  # where the circle meets height y
    inside = x <= xs
    area = np.where(inside, x * y, xs * y + g(x) - g(np.minimum(xs, x)))
    return sx * sy * area * rmax * rmax


def rect_disk_area(
    a0: NDArray, a1: NDArray, b0: NDArray, b1: NDArray, rmax: float = 1.0
) -> NDArray[np.float64]:
    """Exact area of ``[a0, a1] × [b0, b1] ∩ {a² + b² ≤ rmax²}`` (inclusion–exclusion)."""
    f = _quarter_disk_area
    area = f(a1, b1, rmax) - f(a0, b1, rmax) - f(a1, b0, rmax) + f(a0, b0, rmax)
    # the four O(1) terms cancel only to ±1e-15: a rectangle that misses the disk has
    # area 0 exactly, and no area is negative
    na = np.where(a0 * a1 <= 0, 0.0, np.minimum(np.abs(a0), np.abs(a1)))
    nb = np.where(b0 * b1 <= 0, 0.0, np.minimum(np.abs(b0), np.abs(b1)))
    return np.where(na * na + nb * nb >= rmax * rmax, 0.0, np.maximum(area, 0.0))


def grid_disk_areas(ea: NDArray, eb: NDArray, rmax: float = 1.0) -> NDArray[np.float64]:
    """:func:`rect_disk_area` of every cell of the grid with column edges ``ea``
    (left → right) and row edges ``eb`` (top → bottom): the corner function evaluated
    once per grid corner, ``(n + 1)²`` instead of ``4 n²`` times — the same expression
    per cell on the same corner values, so the same numbers."""
    f = _quarter_disk_area(ea[None, :], eb[:, None], rmax)  # f[j, i] = F(ea[i], eb[j])
    # cell (j, i): a0, a1 = ea[i], ea[i + 1]; b1, b0 = eb[j], eb[j + 1] (top, bottom)
    area = f[:-1, 1:] - f[:-1, :-1] - f[1:, 1:] + f[1:, :-1]
    a0, a1 = ea[:-1][None, :], ea[1:][None, :]
    b1, b0 = eb[:-1][:, None], eb[1:][:, None]
    na = np.where(a0 * a1 <= 0, 0.0, np.minimum(np.abs(a0), np.abs(a1)))
    nb = np.where(b0 * b1 <= 0, 0.0, np.minimum(np.abs(b0), np.abs(b1)))
    return np.where(na * na + nb * nb >= rmax * rmax, 0.0, np.maximum(area, 0.0))


def disk_texel_edges(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Texel edges of an ``n × n`` disk image: ``a`` (left→right) and ``b`` (top→bottom)."""
    e = np.arange(n + 1, dtype=np.float64) * (2.0 / n) - 1.0
    return e, -e


def integrate_over_disk_texels(
    n: int,
    density,
    rmax: float = 1.0,
    order: int | None = None,
    rim_order: int = 24,
    mirrored: bool = False,
    rim_only: bool = False,
    radial: bool = False,
) -> NDArray[np.float64]:
    """∫ density(a, b) da db over each texel ∩ disk of an ``n × n`` disk image.

    ``mirrored=True`` declares ``density(±a, ±b) = density(a, b)`` (every radial
    density): only the top-left quadrant of texels is integrated and mirrored to the
    others (4× less work: the angular map's 1024² table took 3.5 s; the same numbers
    to float64 rounding, the mirrored Gauss nodes being summed in reverse order).

    Interior texels use ``order × order`` Gauss–Legendre (default 8 below 64 texels
    across, 4 from 64 on: texels ≤ 1/32 of the radius, where the 4-point rule gives
    the 8-point rule's integrals of the smooth densities to ≤ 4e-14 relative, measured
    at n = 64 … 1024 — float64 rounding of the sums — at half the cost; the angular
    map's 1024² table 0.36 → 0.19 s); ``rim_only=True`` leaves them 0 (the dual
    paraboloid has their exact areas).  ``radial=True`` (with ``mirrored``) declares
    ``density(a, b)`` a function of ``a² + b²``: texel (row j, column i) and (i, j) are
    mirror images under ``(a, b) → (−b, −a)``, so only the quadrant's texels with
    ``i ≤ j`` are integrated (the same numbers to float64 rounding).  Texels cut by the
    rim use
    Gauss–Legendre in ``a`` over the part of the texel inside the disk and, for every
    node, Gauss–Legendre in ``b`` over the exactly clipped chord (the integrand is
    smooth on each piece; the clipped length has a square-root end that ``rim_order``
    nodes resolve to far below the 1e-5 budget since the rim carries little area).
    """
    ea, eb = disk_texel_edges(n)
    a0, a1 = ea[:-1][None, :], ea[1:][None, :]
    b1, b0 = eb[:-1][:, None], eb[1:][:, None]  # top edge b1 > bottom edge b0
    # (mirrored: only the top-left quadrant a ≤ 0, b ≥ 0 with the middle row / column
    # of an odd n is classified and integrated — a quarter of the grid's tests)
    g = (n + 1) // 2 if mirrored else n
    a0, a1 = np.broadcast_to(a0[:, :g], (g, g)), np.broadcast_to(a1[:, :g], (g, g))
    b0, b1 = np.broadcast_to(b0[:g], (g, g)), np.broadcast_to(b1[:g], (g, g))
    # farthest / nearest corner distance decides interior / rim / outside
    fa = np.maximum(np.abs(a0), np.abs(a1))
    fb = np.maximum(np.abs(b0), np.abs(b1))
    na = np.where(a0 * a1 <= 0, 0.0, np.minimum(np.abs(a0), np.abs(a1)))
    nb = np.where(b0 * b1 <= 0, 0.0, np.minimum(np.abs(b0), np.abs(b1)))
    interior = fa * fa + fb * fb <= rmax * rmax
    rim = ~interior & (na * na + nb * nb < rmax * rmax)
    if mirrored and radial:  # and of the quadrant the texels on and below the diagonal
        tri = np.arange(g)[None, :] <= np.arange(g)[:, None]
        interior, rim = interior & tri, rim & tri
    out = np.zeros((n, n), dtype=np.float64)
    if order is None:
        order = 8 if n < 64 else 4
    if rim_only:
        interior = np.zeros_like(interior)

    x, w = gauss_legendre(order)
    idx = np.nonzero(interior)
    if idx[0].size:
        A0, A1, B0, B1 = a0[idx], a1[idx], b0[idx], b1[idx]
        acc = np.zeros(A0.shape)
        for xa, wa in zip(x, w, strict=True):
            aa = A0 + (A1 - A0) * xa
            for xb, wb in zip(x, w, strict=True):
                bb = B0 + (B1 - B0) * xb
                acc += wa * wb * density(aa, bb)
        out[idx] = acc * (A1 - A0) * (B1 - B0)

    idx = np.nonzero(rim)
    if idx[0].size:
        xr, wr = gauss_legendre(rim_order)
        # smoothstep substitution a = lo + (hi − lo)(3x² − 2x³): its zero slope at both
        # ends regularises the square-root ends of the clipped chord
        ar = 3.0 * xr**2 - 2.0 * xr**3
        jac = 6.0 * xr * (1.0 - xr)
        A0, A1, B0, B1 = a0[idx], a1[idx], b0[idx], b1[idx]
        lo = np.maximum(A0, -rmax)
        hi = np.minimum(A1, rmax)
        # split [lo, hi] where the chord end crosses the texel's top/bottom edge (kinks)
        ks = []
        for bb in (B0, B1):
            k = np.sqrt(np.maximum(rmax * rmax - bb * bb, 0.0))
            ks += [k, -k]
        brk = np.sort(np.stack([lo, hi] + [np.clip(k, lo, hi) for k in ks], axis=-1), axis=-1)
        acc = np.zeros(A0.shape)
        wb_all = wr * jac
        for p in range(brk.shape[-1] - 1):
            s0, s1 = brk[..., p], brk[..., p + 1]
            for xa, wa in zip(ar, wr * jac, strict=True):
                aa = s0 + (s1 - s0) * xa
                h = np.sqrt(np.maximum(rmax * rmax - aa * aa, 0.0))
                blo = np.maximum(B0, -h)
                bhi = np.minimum(B1, h)
                length = np.maximum(bhi - blo, 0.0)
                # the chord's nodes all at once (one density call, not rim_order), then
                # summed node by node in order: the same numbers
                dens = density(aa[:, None], blo[:, None] + length[:, None] * ar[None, :])
                inner = np.zeros(A0.shape)
                for t, wb in enumerate(wb_all):
                    inner += wb * dens[:, t]
                acc += wa * inner * length * (s1 - s0)
        out[idx] = acc
    if mirrored and radial:  # the quadrant's other triangle: out[i, j] = out[j, i]
        m = (n + 1) // 2
        sq = out[:m, :m]
        upper = np.arange(m)[None, :] > np.arange(m)[:, None]
        np.copyto(sq, sq.T.copy(), where=upper)
    if mirrored:
        h = n // 2  # columns / rows c < n − 1 − c, mirrored onto n − 1 − c
        out[:, n - h :] = out[:, :h][:, ::-1]
        out[n - h :, :] = out[:h, :][::-1, :]
    return out


def nearest_disk_texel(
    i: NDArray, j: NDArray, n: int, rmax: float = 1.0
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Nearest texel (column, row) of an ``n × n`` disk image whose centre lies in the
    disk ``r ≤ rmax``, for texel-index positions ``(i, j)`` (texel centres at integers;
    any position, inside the image or not).

    Searches the 5 × 5 texels around the point's radial projection one texel inside
    the rim, which always holds the nearest valid texel; cost O(points).  The first
    of equally near texels in row-major order of the 5 × 5 window wins.
    """
    integral = np.asarray(i).dtype.kind in "iu" and np.asarray(j).dtype.kind in "iu"
    i = np.asarray(i, dtype=np.float64)
    j = np.asarray(j, dtype=np.float64)
    if i.size == 0 or j.size == 0:  # (the dual paraboloid's atlas usually asks for
        # none: 25 passes over empty arrays were ~0.9 ms of its first conversion)
        shape = np.broadcast(i, j).shape
        return np.zeros(shape, dtype=np.int64), np.zeros(shape, dtype=np.int64)
    c = (n - 1) / 2.0
    di, dj = i - c, j - c
    r = np.hypot(di, dj)
    rin = max(rmax * n / 2.0 - 1.0, 0.0)
    scale = np.where(r > rin, rin / np.where(r > 0, r, 1.0), 1.0)
    pi = np.rint(c + di * scale).astype(np.int64)
    pj = np.rint(c + dj * scale).astype(np.int64)
    if integral:
        return _nearest_by_rows(i, j, pi, pj, n, rmax)
    best = np.full(i.shape, np.inf)
    bi = np.zeros(i.shape, dtype=np.int64)
    bj = np.zeros(i.shape, dtype=np.int64)
    for oj in range(-2, 3):
        for oi in range(-2, 3):
            ci, cj = pi + oi, pj + oj
            a = 2.0 * (ci + 0.5) / n - 1.0
            b = 2.0 * (cj + 0.5) / n - 1.0
            ok = (ci >= 0) & (ci < n) & (cj >= 0) & (cj < n) & (a * a + b * b <= rmax * rmax)
            d2 = np.where(ok, (i - ci) ** 2 + (j - cj) ** 2, np.inf)
            better = d2 < best
            best = np.where(better, d2, best)
            bi = np.where(better, ci, bi)
            bj = np.where(better, cj, bj)
    return bi, bj


def _nearest_by_rows(
    i: NDArray, j: NDArray, pi: NDArray, pj: NDArray, n: int, rmax: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """:func:`nearest_disk_texel`'s 5 × 5 search for integer positions, one window row
    at a time: the valid texels of image row ``cj`` are one run of columns (the same
    test, :func:`~envmap.projections.base.monotone_runs`), so the row's nearest is
    ``i`` clamped to the run ∩ window — unique, as the squared distances are exact
    integers — and the rows are compared in window order with the same strict ``<``
    (the same texel as the 25 tests, 5× fewer operations)."""
    lo, hi = _row_runs(n, rmax)
    # rows outside the image: an empty run (first > last below); 5 of them each side,
    # so rows pj − 2 … pj + 2 of a pj clamped to −3 … n + 2 stay in the table (farther
    # rows are outside the image too)
    lo = np.concatenate([[n] * 5, lo, [n] * 5])
    hi = np.concatenate([[-1] * 5, hi - 1, [-1] * 5])
    ii = i.astype(np.int64)
    best = np.full(i.shape, np.inf)
    bi = np.zeros(i.shape, dtype=np.int64)
    bj = np.zeros(i.shape, dtype=np.int64)
    row = np.clip(pj, -3, n + 2) + 5
    for oj in range(-2, 3):
        first = np.maximum(pi - 2, lo[row + oj])
        last = np.minimum(pi + 2, hi[row + oj])
        ci = np.minimum(np.maximum(ii, first), last)  # (first ≤ last where any is valid)
        cj = pj + oj
        d2 = ((i - ci) ** 2 + (j - cj) ** 2).astype(np.float64)
        d2[first > last] = np.inf
        better = d2 < best
        best = np.where(better, d2, best)
        bi = np.where(better, ci, bi)
        bj = np.where(better, cj, bj)
    return bi, bj


@functools.lru_cache(maxsize=16)
def _row_runs(n: int, rmax: float) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Per image row ``cj``, the run ``[lo, hi)`` of columns passing
    :func:`nearest_disk_texel`'s disk test (read-only)."""
    from .base import monotone_runs

    t = 2.0 * (np.arange(n) + 0.5) / n - 1.0  # a of column ci, b of row cj (as the tests)
    lo, hi = monotone_runs(t, t, lambda a, b: a * a + b * b <= rmax * rmax)
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi
