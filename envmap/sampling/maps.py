"""Remap coordinate maps: direction → source-atlas coordinates, computed block by block
on worker threads, and their bounded LRU cache."""

from __future__ import annotations

import contextlib
import itertools
import threading
from collections import OrderedDict
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import threads as _threads
from ..errors import UsageError
from ..geometry import as_rotation, rotation_is_identity
from ..projections.base import Projection, Shape, runs_mask, soa_dirs
from . import filters as _filters

_OUTSIDE = -10.0


# ------------------------------------------------------------------------------------
# bounded map cache
# ------------------------------------------------------------------------------------
class MapCache:
    """LRU cache of remap coordinate maps, bounded by total bytes."""

    def __init__(self, max_bytes: int = 512 * 2**20) -> None:
        self.max_bytes = int(max_bytes)
        self._d: OrderedDict[tuple, tuple] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0
        self._bypass = 0

    @staticmethod
    def _size(v: tuple) -> int:
        return sum(a.nbytes for a in v if isinstance(a, np.ndarray))

    def get(self, key: tuple):
        with self._lock:
            v = self._d.get(key)
            if v is None:
                self.misses += 1
                return None
            self._d.move_to_end(key)
            self.hits += 1
            return v

    def put(self, key: tuple, value: tuple) -> None:
        n = self._size(value)
        if n > self.max_bytes // 2 or self._bypass:
            return
        with self._lock:
            if key in self._d:
                return
            self._d[key] = value
            self._bytes += n
            while self._bytes > self.max_bytes and self._d:
                _, old = self._d.popitem(last=False)
                self._bytes -= self._size(old)

    def clear(self) -> None:
        with self._lock:
            self._d.clear()
            self._bytes = 0

    @property
    def bypassed(self) -> bool:
        """Inside :meth:`bypass`: nothing new is kept."""
        return self._bypass > 0

    @contextlib.contextmanager
    def bypass(self) -> Iterator[None]:
        """Keep nothing new inside the block (one-shot conversions whose maps will not
        be reused, e.g. a chain's working cube: its area plan is ~2·k² target sizes)."""
        self._bypass += 1
        try:
            yield
        finally:
            self._bypass -= 1

    @property
    def nbytes(self) -> int:
        return self._bytes


MAP_CACHE = MapCache()


def _matrix_key(m: NDArray | None) -> bytes:
    return b"" if m is None else np.round(m, 14).tobytes()


def _as_transform(rotation: Any, transform: Any) -> NDArray[np.float64] | None:
    """Combine ``rotation`` (proper) and ``transform`` (orthogonal, det ±1)."""
    m = as_rotation(rotation)
    if transform is not None:
        t = np.asarray(transform, dtype=np.float64)
        if t.shape != (3, 3) or not np.allclose(t @ t.T, np.eye(3), atol=1e-6):
            raise UsageError("transform must be an orthogonal 3×3 matrix")
        m = t if m is None else m @ t
    return None if rotation_is_identity(m) else m


def _source_dirs(dst_dirs: NDArray, m: NDArray | None) -> NDArray:
    """``M⁻¹ d`` for target directions (row form ``d @ M``; M orthogonal)."""
    if m is None:
        return dst_dirs
    return dst_dirs @ m.astype(dst_dirs.dtype)


def _remap_shape(proj: Projection, shape: Shape) -> tuple[int, int]:
    """2-D shape of a target image for remap (cube faces stacked vertically)."""
    if len(shape) == 3:
        return shape[0] * shape[1], shape[2]
    return shape


_BLOCK = 1 << 17  # texels per block (measured best on 2 cores: 128k, 2 threads)
#: texels per job of mirrored map building: the float64 temporaries of a block of texel
#: directions (256 KiB each) stay in a core's L2 — octahedral directions of 64k texels
#: 2.5 ms, of two 32k halves 0.67 ms (measured); narrower bands also follow a disk's
#: valid runs closer
_JOB = 1 << 15


def directions_to_atlas_xy(
    src: Projection,
    src_shape: Shape,
    d: NDArray | None,
    m: NDArray | None,
    pad: int,
    dst: Projection | None = None,
    dst_shape: Shape | None = None,
) -> NDArray[np.float32]:
    """Float32 atlas coordinates ``(n, 2)`` of unit directions after the transform
    ``M⁻¹``, computed block by block on worker threads (cache-resident temporaries);
    non-finite results are moved outside the atlas (read 0).

    The directions are ``d (n, 3)``, or, with ``d=None``, the texel centres of
    ``dst``/``dst_shape`` generated block by block (no full direction table is built).
    """
    if d is not None:
        n = d.shape[0]
        dtype = d.dtype
    else:
        n = int(np.prod(dst_shape))
        dtype = np.dtype(np.float32)
    out = np.empty((n, 2), dtype=np.float32)
    mt = None if m is None else m.astype(dtype)
    block = _BLOCK
    if d is None:  # whole image rows per block, so grids can be generated separably
        row = int(dst_shape[-1])
        block = max(1, _BLOCK // row) * row

    def work(i: int) -> None:
        if d is not None:
            blk = d[i : i + block]
        else:
            blk = dst.texel_dirs_block(dst_shape, i, min(i + block, n), dtype)
        if mt is not None:
            blk = blk @ mt
        r = src.dir_to_atlas_xy(blk, src_shape, pad, trusted=True)
        r[~np.isfinite(r)] = _OUTSIDE
        out[i : i + block] = r

    _run(work, range(0, n, block), n)
    return out


#: ``(_OUTSIDE, _OUTSIDE)`` as one uint64, for :func:`_pairs`
_OUTSIDE_PAIR = np.array([_OUTSIDE, _OUTSIDE], dtype=np.float32).view(np.uint64)[0]


def _pairs(xy: NDArray[np.float32]) -> NDArray[np.uint64]:
    """A C-contiguous ``(..., 2)`` float32 array as ``(...)`` uint64, one element per
    coordinate pair (a masked store of both coordinates at once, without broadcasting
    the mask over the last axis)."""
    return xy.view(np.uint64)[..., 0]


def outside_where(xy: NDArray[np.float32], mask: NDArray[np.bool_]) -> None:
    """``xy[mask] = (_OUTSIDE, _OUTSIDE)`` in place for float32 ``xy (..., 2)``: as one
    8-byte store per pair (:func:`_pairs`) when ``xy`` is C-contiguous (3× faster than a
    copy broadcast over the pair's axis; the same bits), else that copy."""
    if xy.flags.c_contiguous and xy.dtype == np.float32:
        np.copyto(_pairs(xy), _OUTSIDE_PAIR, where=mask)
    else:
        np.copyto(xy, np.float32(_OUTSIDE), where=mask[..., None])


def _swapped(v: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """Coordinate pairs as uint64 with their two float32 halves swapped."""
    t = v >> np.uint64(32)
    t |= v << np.uint64(32)
    return t


def _transpose_upper(q: NDArray[np.uint64], tile: int = 64) -> None:
    """In place: the strict upper triangle of the square ``q`` (pairs as uint64) from
    its lower triangle, transposed and the pairs swapped — tile by tile of ``tile``
    rows (a transposed read of a few hundred KiB stays in cache)."""
    m = q.shape[0]
    for i0 in range(0, m, tile):
        i1 = min(i0 + tile, m)
        q[i0:i1, i1:] = _swapped(q[i1:, i0:i1].T)
        d = q[i0:i1, i0:i1]
        upper = np.triu(np.ones((i1 - i0, i1 - i0), dtype=bool), 1)
        np.copyto(d, _swapped(d.T), where=upper)


def _mirror_plan(src: Projection, dst: Projection, dst_shape: Shape):
    """The target grid's mirrors that the source can apply to atlas coordinates: a
    column mirror ``(axis, rows or None, p)`` (columns reversed within blocks of
    ``p``, the whole row: ``p = W``) and a row mirror ``(axis, rows)`` (either None),
    and the rows of the fundamental domain (``r ≤ rows[r]`` of the row mirror, closed
    under the column mirror's row map, or every row)."""
    h, w = _remap_shape(dst, dst_shape)
    mirrors = dst.texel_mirrors(dst_shape)
    ok = {k: v for k, v in mirrors.items() if k in src.atlas_mirror_axes}
    col = next(
        ((k, r, w if rev is True else int(rev)) for k, (r, rev) in ok.items() if rev), None
    )
    row = next(((k, r) for k, (r, rev) in ok.items() if not rev and r is not None), None)
    rows = np.arange(h)
    if row is not None:
        rows = np.flatnonzero(rows <= row[1])
    if col is not None and col[1] is not None:
        inside = np.zeros(h, dtype=bool)
        inside[rows] = True
        if not inside[col[1][rows]].all():  # the column mirror leaves the domain
            col = None
    return col, row, rows


def _row_runs(rows: NDArray) -> list[tuple[int, int]]:
    """Sorted row indices as ``[start, stop)`` runs of consecutive rows."""
    cut = np.flatnonzero(np.diff(rows) != 1) + 1
    return [(int(r[0]), int(r[-1]) + 1) for r in np.split(rows, cut) if r.size]


def _mirrored_atlas_xy(
    src: Projection, src_shape: Shape, dst: Projection, dst_shape: Shape, pad: int
) -> NDArray[np.float32] | None:
    """:func:`directions_to_atlas_xy` of the target's texel centres (no transform)
    computed on the fundamental domain of the mirrors that both projections share
    (a quarter of a lat-long, disk or dual paraboloid grid, half of a cube's) and
    mirrored to the rest by :meth:`~envmap.projections.Projection.mirror_atlas_xy`:
    the same coordinates to float rounding (the mirrored directions are exact, the
    coordinates' rounding is not symmetric).  Where the target has
    :meth:`~envmap.projections.Projection.valid_runs`, each band of rows is computed
    only between its first and last valid column of each block (the rest is set
    outside).  None when no mirror applies."""
    col, row, rows = _mirror_plan(src, dst, dst_shape)
    h, w = _remap_shape(dst, dst_shape)
    # the target's row flip that the source cannot apply to its coordinates: where the
    # target's texel directions are exactly mirrored (integer texel-centre grids), the
    # flipped rows' directions are the domain rows' with one component negated —
    # computed once, mapped twice (the same numbers as computing them)
    drow = None
    if row is None and dst.texel_dirs_mirror_exact:
        flip = np.arange(h)[::-1]
        drow = next(
            (k for k, (r, rev) in dst.texel_mirrors(dst_shape).items()
             if not rev and r is not None and np.array_equal(r, flip)),
            None,
        )  # fmt: skip
        if drow is not None:
            rows = np.flatnonzero(np.arange(h) <= flip)
    if col is None and row is None and drow is None:
        return None
    out = np.empty((h, w, 2), dtype=np.float32)
    p = w if col is None else col[2]  # column blocks (mirrored each within itself)
    wd = (p + 1) // 2 if col is not None else p  # domain columns (with the middle one)
    spans = [(a, a + wd) for a in range(0, w, p)]
    band = max(1, _JOB // wd)
    valid = runs = None
    if dst.has_invalid_texels:
        runs = dst.valid_runs(dst_shape)
        if runs is None:
            valid = dst.valid_mask(dst_shape).reshape(h, w)
    bands = [(r0, min(r0 + band, r1)) for a, r1 in _row_runs(rows) for r0 in range(a, r1, band)]
    # disk → disk with both flips: the quarter's transpose maps (x, y, z) to (−y, −x, z),
    # which swaps the source's coordinates — bit for bit, so only the quarter's texels
    # c ≤ r are computed (those of c < r1 in each band) and the rest transposed
    tri = (
        col is not None and row is not None and col[1] is None and (col[0], row[0]) == (0, 1)
        and h == w and dst.texel_transpose and src.atlas_transpose
    )  # fmt: skip
    jobs = []
    flipped = []  # the bands' flipped rows (direction row mirror)
    for r0, r1 in bands:
        # rows r < h − 1 − r of the band, flipped: [h − min(r1, h//2), h − r0)
        m0, m1 = (h - min(r1, h // 2), h - r0) if drow is not None and r0 < h // 2 else (0, 0)
        if m1 > m0:
            flipped.append((m0, m1))
        for a, e in spans:
            c0, c1 = a, e
            if runs is not None:  # the bands' valid columns in [a, e); the others invalid
                sl = [slice(r0, r1)] + ([slice(m0, m1)] if m1 > m0 else [])
                st = np.maximum(np.concatenate([runs[0][q] for q in sl]), a)
                sp = np.minimum(np.concatenate([runs[1][q] for q in sl]), e)
                hit = sp > st
                c0, c1 = (int(st[hit].min()), int(sp[hit].max())) if hit.any() else (a, a)
                for q in sl:
                    _pairs(out)[q, a:c0] = _OUTSIDE_PAIR
                    _pairs(out)[q, c1:e] = _OUTSIDE_PAIR
            if tri:
                c1 = min(c1, r1)
            if c1 > c0:
                jobs.append((r0, r1, c0, c1, m0, m1))

    def store(r0: int, r1: int, c0: int, c1: int, d: NDArray) -> None:
        r = src.dir_to_atlas_xy(d, src_shape, pad, trusted=True).reshape(r1 - r0, c1 - c0, 2)
        if not np.isfinite(r.sum()):  # (one pass: a NaN or ±inf makes the sum non-finite)
            r[~np.isfinite(r)] = _OUTSIDE
        # invalid target texels read 0 (the mask is symmetric too)
        if runs is not None:  # from the rows' runs, both coordinates at once
            bad = ~runs_mask(runs[0][r0:r1], runs[1][r0:r1], c1 - c0, col0=c0)
            outside_where(r, bad)
        elif valid is not None:
            np.copyto(r, np.float32(_OUTSIDE), where=~valid[r0:r1, c0:c1, None])
        out[r0:r1, c0:c1] = r

    def work(job: tuple[int, ...]) -> None:
        r0, r1, c0, c1, m0, m1 = job
        d = dst.texel_dirs_block(dst_shape, r0 * w, r1 * w, np.float32, ncols=c1, col0=c0)
        store(r0, r1, c0, c1, d)
        if m1 > m0:  # the flipped rows: the first m1 − m0 rows reversed, drow negated
            g = d.reshape(r1 - r0, c1 - c0, 3)[m1 - m0 - 1 :: -1]
            f = np.empty((3, m1 - m0, c1 - c0), dtype=np.float32)  # components apart
            for k in range(3):
                f[k] = g[..., k]
            np.negative(f[drow], out=f[drow])
            store(m0, m1, c0, c1, soa_dirs(f))

    _run(work, jobs, rows.size * wd * len(spans))
    if tri:  # the quarter's texels c > r: those of (c, r), coordinates swapped
        _transpose_upper(_pairs(out)[:wd, :wd])
    if col is not None:  # each block's right half from its left half
        k, rmap, _ = col
        cs = p // 2  # columns c < p − 1 − c of a block (the middle column maps to itself)
        pairs = _pairs(out)
        for r0, r1 in bands + flipped:
            srows = slice(r0, r1) if rmap is None else rmap[r0:r1]
            for a in range(0, w, p) if cs else ():
                # copied reversed into place, then mirrored there (one pass less than
                # through a temporary); as uint64 pairs: numpy copies reversed 8-byte
                # elements 10× faster than reversed float32 pairs (measured)
                rev = slice(a + cs - 1, a - 1 if a else None, -1)
                pairs[r0:r1, a + p - cs : a + p] = pairs[srows, rev]
                src.mirror_atlas_xy(out[r0:r1, a + p - cs : a + p], src_shape, pad, k)
    if row is not None:  # the other rows from the domain's
        k, rmap = row
        strict = rows[rows < rmap[rows]]
        for i in range(0, strict.size, band):
            part = strict[i : i + band]
            to = rmap[part]
            if part[-1] - part[0] == part.size - 1 and (np.diff(to) == -1).all():
                # consecutive rows onto consecutive rows, reversed (the usual case):
                # copied into place, then mirrored there
                blk = out[to[-1] : to[0] + 1]
                blk[...] = out[part[0] : part[-1] + 1][::-1]
                src.mirror_atlas_xy(blk, src_shape, pad, k)
                continue
            blk = out[part]
            src.mirror_atlas_xy(blk, src_shape, pad, k)
            out[to] = blk
    return out.reshape(-1, 2)


def _run(work, jobs: list, n: int) -> None:
    """``work(job)`` for every job, on the map pool when ``n`` texels make it pay."""
    if n >= 4 * _BLOCK and _threads.threads() > 1 and not _in_pool():
        # numpy releases the GIL inside ufuncs: blocks run in parallel on threads
        list(_pool().map(work, jobs))
    else:
        for j in jobs:
            work(j)


def _imap(work, jobs: Iterable, n: int, window: int | None = None) -> Iterator:
    """``work(job)`` for every job, results in the jobs' order: on the map pool, a
    window of ``window`` (default twice the workers) jobs at a time, when ``n`` texels
    make it pay; else one after the other.  The window bounds what is held at once (a
    streamed conversion's chunks), and the order keeps every sum the same numbers as a
    serial run."""
    workers = _threads.threads()
    if n < 4 * _BLOCK or workers <= 1 or _in_pool():
        for j in jobs:
            yield work(j)
        return
    pool = _pool()
    size = window or 2 * min(8, workers)
    it = iter(jobs)
    while True:
        batch = list(itertools.islice(it, size))
        if not batch:
            return
        yield from pool.map(work, batch)


def _in_pool() -> bool:
    """Whether this thread is one of the map pool's (its jobs never wait on the pool:
    they run their own parts one after the other)."""
    return threading.current_thread().name.startswith(_POOL_PREFIX)


_POOL_PREFIX = "envmap-maps"
_POOL: tuple[int, ThreadPoolExecutor] | None = None


def _pool() -> ThreadPoolExecutor:
    """The map-building pool, :func:`envmap.threads.threads` workers (at most 8)."""
    global _POOL
    workers = max(1, min(8, _threads.threads()))
    if _POOL is None or _POOL[0] != workers:
        if _POOL is not None:
            _POOL[1].shutdown(wait=False)
        _POOL = (workers, ThreadPoolExecutor(max_workers=workers, thread_name_prefix=_POOL_PREFIX))
    return _POOL[1]


# ------------------------------------------------------------------------------------
# point filters
# ------------------------------------------------------------------------------------
def point_maps(
    src: Projection,
    src_shape: Shape,
    dst: Projection,
    dst_shape: Shape,
    m: NDArray | None,
    filt: _filters.Filter,
) -> NDArray[np.float32]:
    """Cached float32 atlas coordinates ``(h, w, 2)`` of every target texel centre."""
    key = ("point", src, src_shape, dst, dst_shape, _matrix_key(m), filt.pad, filt.snap)
    hit = MAP_CACHE.get(key)
    if hit is not None:
        return hit[0]
    # always the block generator (separable grids build rows without a full table): a
    # full float32 table left in the cache by other code rounds differently in the last
    # bit, and a conversion must not depend on what an earlier call cached
    # (tests/test_convert_determinism.py)
    xy = None if m is not None else _mirrored_atlas_xy(src, src_shape, dst, dst_shape, filt.pad)
    masked = xy is not None  # (the mirrored maps come with invalid texels outside)
    if xy is None:
        xy = directions_to_atlas_xy(src, src_shape, None, m, filt.pad, dst, dst_shape)
    if filt.snap:
        np.floor(xy + np.float32(0.5), out=xy)
    if dst.has_invalid_texels and not masked:
        xy[~dst.valid_mask(dst_shape).ravel()] = _OUTSIDE
    xy = xy.reshape(_remap_shape(dst, dst_shape) + (2,))
    xy.setflags(write=False)
    MAP_CACHE.put(key, (xy,))
    return xy
