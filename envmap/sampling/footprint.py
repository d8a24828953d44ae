"""The ``area`` (antialiasing) filter: supersampling of each target texel's footprint
over a solid-angle weighted mip pyramid of the source, trilinear between levels."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

from .. import threads as _threads
from ..envmap import EnvMap
from ..errors import UsageError
from ..projections.base import Projection, Shape
from . import filters as _filters
from .atlas import _CHUNK_W as _REMAP_ROW
from .atlas import BandedAtlas, build_atlas, remap, remap_points
from .maps import _BLOCK as _MAP_BLOCK
from .maps import (
    MAP_CACHE,
    _imap,
    _in_pool,
    _matrix_key,
    _pool,
    _remap_shape,
    _source_dirs,
    outside_where,
)
from .mip import mip_pyramid


# ------------------------------------------------------------------------------------
# footprint (antialiasing) filter
# ------------------------------------------------------------------------------------
def _src_texel_solid_angle(src: Projection, src_shape: Shape, d: NDArray) -> NDArray:
    """Approximate solid angle of the source texel at directions ``d`` (density based)."""
    gh, gw = src.uv_grid_shape(src_shape)
    with np.errstate(invalid="ignore"):
        return src.uv_density(src.dir_to_uv(d)).astype(np.float64) / (gh * gw)


def footprint_plan(
    src: Projection,
    src_shape: Shape,
    dst: Projection,
    dst_shape: Shape,
    m: NDArray | None,
    max_samples: int,
    n_levels: int,
    pad: int,
) -> tuple[int, list[tuple[int, int, list[tuple[int, int, int, NDArray, NDArray]]]], NDArray]:
    """Supersampling plan of the ``area`` filter.

    Returns ``(k, groups, norm)``: ``k`` samples per axis; ``groups`` a list of
    ``(base, n, terms)``, one per supersample and chunk of target rows (flat target
    texels ``base … base + n − 1``), each term ``(level, a, b, xy, weight)``: remap the
    level-``level`` atlas at ``xy (b − a, 2)`` and add ``weight (b − a,) ×`` the
    result to the chunk's texels ``a … b − 1``; a group's terms are summed before they
    are added to the target.  ``norm`` is the per-texel sum of weights (0 → invalid).
    A term covers the rows of its chunk that read its level (each sample reads ≤ 2
    levels, trilinearly; the other points of the rows lie outside the atlas with
    weight 0), so a group is dense: no index arrays, no scatter.  Sample weights are
    the target's solid-angle density at each sub-texel point, so the result is the
    texel's solid-angle average; each sample reads the source mip level whose texel
    matches the sample's footprint.
    """
    key = _plan_key(src, src_shape, dst, dst_shape, m, max_samples, n_levels, pad)
    hit = MAP_CACHE.get(key)
    if hit is not None:
        return int(hit[0]), _unpack_groups(hit[2:]), hit[1]
    k = _samples_per_axis(src, src_shape, dst, dst_shape, m, max_samples)
    norm = np.zeros(dst_shape, dtype=np.float32)
    groups = list(_plan_terms(src, src_shape, dst, dst_shape, m, k, n_levels, pad, norm))
    norm_r = norm.reshape(_remap_shape(dst, dst_shape))
    MAP_CACHE.put(key, (np.array(k), norm_r, *_pack_groups(groups)))
    return k, groups, norm_r


def _plan_key(src, src_shape, dst, dst_shape, m, max_samples, n_levels, pad) -> tuple:
    return ("area", src, src_shape, dst, dst_shape, _matrix_key(m), max_samples, n_levels, pad)


def _samples_per_axis(
    src: Projection, src_shape: Shape, dst: Projection, dst_shape: Shape, m, max_samples: int
) -> int:
    """``k = ceil(sqrt(r90))``, ``r90`` the 90th percentile of the target/source texel
    solid-angle ratio, in ``[1, max_samples]``."""
    ratio, valid0 = _footprint_ratio(src, src_shape, dst, dst_shape, m)
    finite = ratio[valid0 & np.isfinite(ratio)]
    return _k_of_r90(finite, max_samples)


def _k_of_r90(finite: NDArray, max_samples: int) -> int:
    """``clip(ceil(sqrt(max(r90, 1)) − 1e-6), 1, max_samples)`` for ``r90`` the 90th
    percentile of ``finite`` (numpy's linear rule), by counting instead of sorting where
    the counts decide: ``k ≤ j`` when at least ``⌊h⌋ + 2`` values are ``≤ (j + 1e-6)²``
    (then so is the percentile), ``k > j`` when at most ``⌊h⌋`` are, ``h = 0.9 (n − 1)``;
    the percentile itself only when the threshold falls between the two order
    statistics it interpolates (a 393 k-texel table: 15 ms of partitions → ~1 ms)."""
    n = finite.size
    if n == 0:
        return 1
    lo = int(np.floor((n - 1) * 0.9))
    for j in range(1, max_samples):
        c = int(np.count_nonzero(finite <= np.float64((j + 1e-6) ** 2)))  # (in float64)
        if c >= lo + 2:
            return j
        if c == lo + 1:  # a[lo] ≤ threshold < a[lo + 1]: the interpolation decides
            r90 = float(np.percentile(finite, 90))
            return int(np.clip(np.ceil(np.sqrt(max(r90, 1.0)) - 1e-6), 1, max_samples))
    return max_samples


def _plan_terms(
    src: Projection,
    src_shape: Shape,
    dst: Projection,
    dst_shape: Shape,
    m: NDArray | None,
    k: int,
    n_levels: int,
    pad: int,
    norm: NDArray[np.float32],
    chunk: int | None = None,
) -> Iterator[tuple[int, int, list[tuple[int, int, int, NDArray, NDArray]]]]:
    """The groups of :func:`footprint_plan`, one at a time (``norm``, the target shape,
    accumulates the sample weights as they are made), over chunks of about ``chunk``
    target texels (default :data:`_PLAN_CHUNK`)."""
    sgh, sgw = src.uv_grid_shape(src_shape)
    om_dst = dst.texel_solid_angle(dst_shape).astype(np.float32)
    level_shapes = [
        src_shape[:-2] + (src_shape[-2] >> lv, src_shape[-1] >> lv) for lv in range(n_levels)
    ]
    foot = om_dst * np.float32(sgh * sgw / (k * k))  # sample footprint in source grid units
    offs = (np.arange(k) + 0.5) / k - 0.5
    # target texels in chunks of whole rows of the remap grid (cube faces stacked): the
    # per-sample temporaries stay a few MB for any target; each texel's terms and their
    # order are those of one pass over the whole target
    rows, per = _remap_shape(dst, dst_shape)  # (cube faces stacked: views, no copies)
    step = max(1, (chunk or _PLAN_CHUNK) // max(1, per))
    foot = foot.reshape(rows, per)
    points = [(float(ox), float(oy)) for oy in offs for ox in offs]
    work = k * k * rows * per
    for d_all, valid_all, dens_all in _prefetched(dst.subtexel_samples, dst_shape, points, work):
        w_all = np.where(valid_all, dens_all, np.float32(0))
        norm += w_all
        d_all, w_all = d_all.reshape(rows, per, 3), w_all.reshape(rows, per)

        def terms_of(r0: int, d_all=d_all, w_all=w_all) -> tuple:
            rs = slice(r0, r0 + step)
            terms = _sample_terms(
                src, d_all[rs], w_all[rs], foot[rs], m, n_levels, level_shapes, pad
            )
            return r0 * per, w_all[rs].size, terms

        # the chunks of one supersample on the map pool (each chunk's terms are
        # the same numbers as alone; they come back in order)
        yield from _imap(terms_of, range(0, rows, step), work)


def _prefetched(make, shape: Shape, points: list, work: int) -> Iterator:
    """``make(shape, p)`` for each point, in order; on the map pool, the next point's
    is made while the caller works on this one (one ahead: two target-sized sample
    tables alive at most), when ``work`` samples make threads pay."""
    if work < 4 * _MAP_BLOCK or _threads.threads() <= 1 or _in_pool():
        for p in points:
            yield make(shape, p)
        return
    pool = _pool()
    nxt = pool.submit(make, shape, points[0])
    for i in range(len(points)):
        cur = nxt.result()
        if i + 1 < len(points):
            nxt = pool.submit(make, shape, points[i + 1])
        yield cur
        del cur


def _sample_terms(
    src: Projection,
    d: NDArray,
    w: NDArray,
    foot: NDArray,
    m: NDArray | None,
    n_levels: int,
    level_shapes: list,
    pad: int,
) -> list[tuple[int, int, int, NDArray, NDArray]]:
    """The terms of one supersample over a chunk of target rows ``(rows, per)``: source
    mip level from the sample footprint, trilinear between levels; per level, the rows
    that read it, densely (see :func:`footprint_plan`)."""
    uv_s = src._dir_to_uv(_source_dirs(d, m))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = foot / src.uv_density(uv_s)  # sample footprint / source texel
        # (rho > 1 finite; NaN and inf compare False / not below inf)
        lod = 0.5 * np.log2(np.where((rho > 1) & (rho < np.inf), rho, 1.0))
    lod = np.clip(lod, 0.0, n_levels - 1, out=lod if lod.dtype == np.float32 else None)
    lod = lod.astype(np.float32, copy=False)
    lo = np.floor(lod)
    frac = np.subtract(lod, lo, out=lod)
    lo[w <= 0] = -1  # (weightless samples read nothing)
    if lo.size == 0:
        return []
    one = np.float32(1)
    w_lo = w * (one - frac)  # the sample's lower level's weight, its upper level's
    w_hi = np.multiply(w, frac, out=frac)
    finite = bool(np.isfinite(uv_s).all())  # (then every level's coordinates are)
    per = lo.shape[-1]
    lo_row_max = lo.max(axis=-1)  # per row: the levels its samples read
    lo_row_min = np.where(lo >= 0, lo, np.float32(n_levels)).min(axis=-1)
    lo_min, lo_max = int(lo_row_min.min()), int(lo_row_max.max())
    terms = []
    for lev in range(max(lo_min, 0), min(lo_max + 1, n_levels - 1) + 1):
        # the rows with samples reading level ``lev`` as their lower (1 − frac) or upper
        # (frac) level; each texel's sample reads level lo, then lo + 1, so the group's
        # sum over terms is the two-level sum of the sample (the other terms add 0)
        rows = np.flatnonzero((lo_row_min <= lev) & (lo_row_max >= lev - 1))
        if rows.size == 0:
            continue
        rs = slice(int(rows[0]), int(rows[-1]) + 1)
        lo_r = lo[rs]
        wt = np.where(lo_r == lev, w_lo[rs], np.float32(0))
        if lev > 0:
            upper = lo_r == lev - 1
            if upper.any():
                np.copyto(wt, w_hi[rs], where=upper)
        if not wt.any():
            continue
        xy = src.uv_to_atlas_xy(uv_s[rs], level_shapes[lev], pad).astype(np.float32, copy=False)
        # points of weight 0 (other levels' samples) and non-finite ones read nothing
        # (outside the atlas: cv2.remap's constant border, ~1 ns a point)
        bad = wt == 0
        if not finite:
            bad |= ~np.isfinite(xy[..., 0] + xy[..., 1])  # (either non-finite)
        outside_where(xy, bad)
        terms.append((lev, rs.start * per, rs.stop * per, xy.reshape(-1, 2), wt.reshape(-1)))
    return terms


def _pack_groups(groups: list) -> tuple[NDArray, ...]:
    """The plan's groups as arrays, for :data:`MAP_CACHE` (it counts array bytes)."""
    out: list[NDArray] = []
    for base, n, terms in groups:
        out.append(np.array([base, n, len(terms)]))
        for lv, a, b, xy, wt in terms:
            out += [np.array([lv, a, b]), xy, wt]
    return tuple(out)


def _unpack_groups(arrays: tuple) -> list:
    groups, i = [], 0
    while i < len(arrays):
        base, n, nt = (int(v) for v in arrays[i])
        i += 1
        terms = []
        for _ in range(nt):
            lv, a, b = (int(v) for v in arrays[i])
            terms.append((lv, a, b, arrays[i + 1], arrays[i + 2]))
            i += 3
        groups.append((base, n, terms))
    return groups


def source_atlas(em: EnvMap, pad: int) -> NDArray[np.float32]:
    """The padded sampling atlas of ``em`` (cached on the immutable map)."""
    return em.derived(("atlas", pad), lambda: build_atlas(em.pixels, em.projection, pad))


def footprint_needed(
    src: Projection, src_shape: Shape, dst: Projection, dst_shape: Shape, m: NDArray | None
) -> bool:
    """Whether any valid target texel covers more than one source texel (else the
    ``area`` filter is exactly its single centre sample, i.e. bilinear)."""
    key = ("footprint?", src, src_shape, dst, dst_shape, _matrix_key(m))
    hit = MAP_CACHE.get(key)
    if hit is not None:
        return bool(hit[0])
    ratio, valid = _footprint_ratio(src, src_shape, dst, dst_shape, m)
    need = bool(np.any((ratio > 1.0 + 1e-6) & valid))
    if not need:
        _LAST_RATIO[0] = None  # (no plan will ask for it)
    MAP_CACHE.put(key, (np.array(need),))
    return need


#: the last :func:`_footprint_ratio` (key, ratio, valid): :func:`footprint_needed` and
#: :func:`_samples_per_axis` of one conversion need the same target-sized table
_LAST_RATIO: list = [None]


def _footprint_ratio(
    src: Projection, src_shape: Shape, dst: Projection, dst_shape: Shape, m: NDArray | None
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Target texel solid angle over the source texel's at the texel centres (float32,
    target shape) and the target's validity (one entry kept, :data:`_LAST_RATIO`)."""
    key = (src, src_shape, dst, dst_shape, _matrix_key(m))
    last = _LAST_RATIO[0]
    if last is not None and last[0] == key:
        return last[1], last[2]
    # the texel centres from the separable float32 generator (the point maps' own): no
    # cached float64 direction table (a disk's 1024² one took 0.1 s of a first call);
    # the same directions to float32 rounding, and only where ``valid`` is read
    n = int(np.prod(dst_shape))
    d = dst.texel_dirs_block(dst_shape, 0, n, np.float32)
    valid = dst.valid_mask(dst_shape)
    gh, gw = src.uv_grid_shape(src_shape)
    om = dst.texel_solid_angle(dst_shape).astype(np.float32) * np.float32(gh * gw)
    with np.errstate(invalid="ignore", divide="ignore"):
        dens = src.uv_density(src._dir_to_uv(_source_dirs(d, m)))
        ratio = om / dens.reshape(dst_shape)
    _LAST_RATIO[0] = (key, ratio, valid)
    return ratio, valid


def mip_atlas(em: EnvMap, level: int, top: int, pad: int) -> NDArray[np.float32]:
    """Padded atlas of mip level ``level`` of ``em`` (pyramid and atlases cached on the
    immutable map, so repeated conversions of one source pay for them once)."""
    if level == 0:
        return source_atlas(em, pad)
    pyramid = _pyramid(em, top)
    return em.derived(
        ("mip_atlas", level, pad), lambda: build_atlas(pyramid[level], em.projection, pad)
    )


def _pyramid(em: EnvMap, top: int) -> list[NDArray[np.float32]]:
    """Levels ``0 … top`` of ``em``'s mip pyramid (cached on the map): a pyramid held
    with more levels serves (each level is made from the one below, so its first levels
    are the same numbers)."""
    key = _held_pyramid(em, top)
    if key is not None:
        return em.derived(key, list)[: top + 1]
    return em.derived(("mip", top), lambda: mip_pyramid(em.pixels, em.projection, top + 1))


def _held_pyramid(em: EnvMap, top: int = 0) -> tuple | None:
    """The :meth:`~envmap.EnvMap.derived` key of a mip pyramid of ``em`` with levels up
    to at least ``top``, or None."""
    for key in em.derived_keys():
        if isinstance(key, tuple) and key[:1] == ("mip",) and key[1] >= top:
            return key
    return None


def warm_source(em: EnvMap, filter: str | _filters.Filter) -> None:  # noqa: A002
    """Make what a conversion of ``em`` with ``filter`` reads from the source, before
    its maps are known: the padded atlas and, for the ``area`` filter, the whole mip
    pyramid and its levels' atlases (all cached on the map; the CLI's ``convert`` does
    this while its maps are still being made on another thread)."""
    filt = _filters.get(filter)
    source_atlas(em, filt.pad)
    if filt.footprint:
        n_levels = _levels_needed(em.projection, em.shape)
        for level in range(1, n_levels):
            mip_atlas(em, level, n_levels - 1, filt.pad)


#: target texels per chunk of :func:`_plan_terms` (its per-sample temporaries): a
#: level's term covers the chunk's rows that read it, so smaller chunks waste fewer
#: points on other levels (one cube face of 256²: 2048×1024 → 6×256² plan and
#: resample 0.49 → 0.38 s CPU against 2^18 texels)
_PLAN_CHUNK = 1 << 16
#: target texels per chunk of a streamed (one-shot) plan
_STREAM_CHUNK = 1 << 18

#: bytes of the ``area`` plan per target texel and supersample (an int64 index and two
#: levels' float32 coordinates and weights)
_PLAN_BYTES_PER_SAMPLE = 32

#: a one-shot conversion (:meth:`MAP_CACHE.bypass`, or a plan too large for the cache)
#: reads a level whose pixels are larger than this from row bands and straight from
#: the pixels instead (:class:`~.atlas.BandedAtlas`, the same numbers): an 8192×4096
#: input (0.4 GB) converted to a chain's working cube holds no second copy of itself.
#: Smaller levels get their whole padded atlas, the faster path: a 4096×2048 HDR
#: (0.1 GB) → 6×512² ``area`` 1.45 s banded, 1.10 s whole, at the same 580 MB peak (two
#: threads, the reads from the pixels in both; BENCHMARKS.md "Whole processes")
BANDED_ATLAS_BYTES = 256 * 2**20


def _level_atlas(
    em: EnvMap, level: int, top: int, pad: int, one_shot: bool
) -> NDArray | BandedAtlas:
    """:func:`mip_atlas`, or for a large level in a one-shot conversion (its plan not
    kept) a :class:`~.atlas.BandedAtlas` of the level's pixels (the same lookups, no
    whole padded copy; the pyramid's levels themselves are kept as before)."""
    if one_shot:
        pixels = em.pixels
        if level > 0:
            pixels = _pyramid(em, top)[level]
        if pixels.nbytes > BANDED_ATLAS_BYTES:
            return BandedAtlas(pixels, em.projection, pad)
    return mip_atlas(em, level, top, pad)


def _levels_needed(src: Projection, src_shape: Shape) -> int:
    """Levels :func:`mip_pyramid` can build: halve while both sides are even and the
    projection accepts the half shape (an octahedral 206² halves to 103², which it
    rejects: counting that level made ``area`` read a missing pyramid level)."""
    n = 1
    lead, (h, w) = tuple(src_shape[:-2]), src_shape[-2:]
    while h % 2 == 0 and w % 2 == 0 and min(h, w) >= 2:
        h, w = h // 2, w // 2
        try:
            src.check_shape(lead + (h, w))
        except UsageError:
            break
        n += 1
    return n


def _one_shot(k: int, dst_shape: Shape) -> bool:
    """Whether an ``area`` plan of ``k × k`` samples per target texel is applied as it
    is made and not kept: inside :meth:`MAP_CACHE.bypass`, or a plan the cache would
    refuse (an 8192×4096 → 6×1024² plan is ~2 GB)."""
    plan_bytes = k * k * int(np.prod(dst_shape)) * _PLAN_BYTES_PER_SAMPLE
    return MAP_CACHE.bypassed or plan_bytes > MAP_CACHE.max_bytes // 2


def prepare_plan(
    src: Projection,
    src_shape: Shape,
    dst: Projection,
    dst_shape: Shape,
    m: NDArray | None,
    filt: _filters.Filter,
    max_samples: int,
) -> None:
    """Make and keep the ``area`` plan that :func:`_footprint_resample` of these
    arguments will look up (nothing for a one-shot plan, which is never kept)."""
    n_levels = _levels_needed(src, src_shape)
    if MAP_CACHE.get(_plan_key(src, src_shape, dst, dst_shape, m, max_samples, n_levels, filt.pad)):
        return
    if not _one_shot(_samples_per_axis(src, src_shape, dst, dst_shape, m, max_samples), dst_shape):
        footprint_plan(src, src_shape, dst, dst_shape, m, max_samples, n_levels, filt.pad)


def _pyramid_ahead(em: EnvMap, n_levels: int, k: int, args: tuple):
    """A future of ``em``'s whole mip pyramid, started on the map pool while this
    thread makes the ``area`` plan, when threads pay and the plan will read a level
    above 0 (a sample footprint over one source texel somewhere: the ratio table of
    :func:`_samples_per_axis`); else None.  The levels are those :func:`mip_atlas`
    builds itself (each from the one below, whatever the count)."""
    last = _LAST_RATIO[0]
    key = (*args[:4], _matrix_key(args[4]))
    if n_levels < 2 or _threads.threads() <= 1 or _in_pool() or last is None or last[0] != key:
        return None
    if em.pixels[..., 0].size < 4 * _MAP_BLOCK or _held_pyramid(em) is not None:
        return None
    ratio, valid = last[1], last[2]
    with np.errstate(invalid="ignore"):
        if not np.any(valid & (ratio > k * k) & np.isfinite(ratio)):
            return None
    return _pool().submit(mip_pyramid, em.pixels, em.projection, n_levels)


def _footprint_resample(
    em: EnvMap,
    dst: Projection,
    dst_shape: Shape,
    m: NDArray | None,
    filt: _filters.Filter,
    max_samples: int,
) -> tuple[NDArray, int]:
    src, src_shape = em.projection, em.shape
    n_levels = _levels_needed(src, src_shape)
    args = (src, src_shape, dst, dst_shape, m)
    one_shot = False
    pyramid = None
    if MAP_CACHE.get(_plan_key(*args, max_samples, n_levels, filt.pad)) is None:
        k = _samples_per_axis(*args, max_samples)
        one_shot = _one_shot(k, dst_shape)
        pyramid = _pyramid_ahead(em, n_levels, k, args)
    if one_shot:
        # apply each term as it is made (the plan is never whole)
        norm = np.zeros(dst_shape, dtype=np.float32)
        # (larger chunks: a large source's levels are read from row bands, rebuilt when
        # the points of many small chunks come back to them; 8192×4096 → 6×1024²:
        # 1388 band builds with 2^16-texel chunks, 794 with these)
        groups: Iterable = _plan_terms(*args, k, n_levels, filt.pad, norm, _STREAM_CHUNK)
        top = n_levels - 1  # the pyramid's levels do not depend on how many are built
    else:
        k, groups, norm = footprint_plan(*args, max_samples, n_levels, filt.pad)
        top = max((t[0] for _, _, ts in groups for t in ts), default=0)
    if pyramid is not None and top > 0:  # the levels made while the plan was
        em.derived(("mip", top), lambda: pyramid.result()[: top + 1])
    elif pyramid is not None:
        pyramid.cancel()  # (no level above 0 is read after all)
    per = _remap_shape(dst, dst_shape)[1]
    atlases: dict[int, NDArray | BandedAtlas] = {}
    c = em.channels
    n_out = int(np.prod(dst_shape))
    out = np.zeros((n_out, c), dtype=np.float32)

    def group_sum(group: tuple) -> tuple[int, int, NDArray]:
        # a group's terms are summed, then added once (each texel: its sample's lower
        # level, then its upper one; the others add 0), as one index array's were
        base, n, terms = group
        acc = np.zeros((n, c), dtype=np.float32)
        for lev, a, b, xy, wt in terms:
            at = atlases[lev]
            if isinstance(at, BandedAtlas):
                res = at.weighted_lookup(xy, wt, filt.interpolation)
                if res is not None:  # (its weightless points read 0, as the atlas's do)
                    np.multiply(res, wt[:, None], out=res)
                    acc[a:b] += res
                    continue
                # only the weighted points (it sorts them)
                sel = np.flatnonzero(wt)
                res = at.lookup(xy[sel], filt.interpolation)
                np.multiply(res, wt[sel, None], out=res)
                part = acc[a:b]
                part[sel] += res  # (the same sum per texel: its other terms add 0)
                continue
            if per < _REMAP_ROW:
                res = remap(at, xy.reshape(-1, per, 2), filt.interpolation).reshape(-1, c)
            else:  # (rows too wide for one cv2.remap call)
                res = remap_points(at, xy, filt.interpolation)
            np.multiply(res, wt[:, None], out=res)
            acc[a:b] += res
        return base, n, acc

    def with_atlases(groups: Iterable) -> Iterator[tuple]:
        # each level's atlas made here, before a group that reads it goes to the pool
        for group in groups:
            for lev, *_ in group[2]:
                if lev not in atlases:
                    one = one_shot or MAP_CACHE.bypassed
                    atlases[lev] = _level_atlas(em, lev, top, filt.pad, one)
            yield group

    # the groups' sums on the map pool; each sum is added to the target in the groups'
    # order, so every texel is the same numbers as a serial run.  A banded atlas
    # rebuilds its bands as it is read: where it reads no points straight from the
    # pixels (the disks, the dual paraboloid) the sums stay on this thread
    serial = one_shot and em.pixels.nbytes > BANDED_ATLAS_BYTES
    serial = serial and not BandedAtlas(em.pixels, src, filt.pad)._direct_blocks()
    work = 0 if serial else k * k * n_out
    for base, n, acc in _imap(group_sum, with_atlases(groups), work):
        out[base : base + n] += acc
    _LAST_RATIO[0] = None  # (a target-sized table: not kept past the conversion)
    flat_norm = norm.reshape(-1)
    norm = norm.reshape(_remap_shape(dst, dst_shape))
    # the solid-angle average, in place (the same quotients as a new array's); texels
    # with no weight (outside the target's domain) are 0
    weighted = flat_norm > 0
    np.divide(out, flat_norm[:, None], out=out, where=weighted[:, None])
    out[~weighted] = 0.0
    return out.reshape(norm.shape + (em.channels,)), k
