"""Any → any conversion through direction space (DESIGN.md §4).

``convert(src, "cubemap", size=512)``: target texel centres → ``uv_to_dir`` → rotate
→ ``src.projection.dir_to_atlas_xy`` → ``cv2.remap`` on the padded source atlas
(seams handled once, by the atlas) → invalid target texels = 0 → new :class:`EnvMap`.
Maps for a (source grid, target grid, transform, filter) key are cached in a bounded
LRU cache, so a second conversion with the same shapes only pays for the remap.
"""

from __future__ import annotations

import logging
import os
import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import projections
from ..envmap import EnvMap, _wrap_owned
from ..errors import UsageError
from ..geometry import as_rotation, rotation_is_identity
from ..projections.base import Projection, Shape
from . import filters as _filters
from .atlas import build_atlas, remap, remap_points
from .mip import mip_pyramid

log = logging.getLogger("envmap")

#: value written into map coordinates of invalid target texels (reads 0)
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
        if n > self.max_bytes // 2:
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

    starts = range(0, n, block)
    if n >= 4 * block and _WORKERS > 1:
        # numpy releases the GIL inside ufuncs: blocks run in parallel on threads
        list(_pool().map(work, starts))
    else:
        for i in starts:
            work(i)
    return out


_WORKERS = max(1, min(8, os.cpu_count() or 1))
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=_WORKERS, thread_name_prefix="envmap-maps")
    return _POOL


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
    if dst.texel_dirs_cached(dst_shape, np.float32):
        d, _ = dst.texel_dirs(dst_shape, np.float32)
        xy = directions_to_atlas_xy(src, src_shape, d.reshape(-1, 3), m, filt.pad)
    else:  # first use of this target grid: generate its directions block by block
        xy = directions_to_atlas_xy(src, src_shape, None, m, filt.pad, dst, dst_shape)
    if filt.snap:
        np.floor(xy + np.float32(0.5), out=xy)
    if dst.has_invalid_texels:
        xy[~dst.valid_mask(dst_shape).ravel()] = _OUTSIDE
    xy = xy.reshape(_remap_shape(dst, dst_shape) + (2,))
    xy.setflags(write=False)
    MAP_CACHE.put(key, (xy,))
    return xy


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
) -> tuple[int, list[tuple[int, NDArray, NDArray]], NDArray]:
    """Supersampling plan of the ``area`` filter.

    Returns ``(k, terms, norm)``: ``k`` samples per axis; ``terms`` a list of
    ``(level, xy, weight)`` — remap the level-``level`` atlas at ``xy`` and add
    ``weight ×`` the result; ``norm`` the per-texel sum of weights (0 → invalid).
    Sample weights are the target's solid-angle density at each sub-texel point, so
    the result is the texel's solid-angle average; each sample reads the source mip
    level whose texel matches the sample's footprint (trilinear between levels).
    """
    key = ("area", src, src_shape, dst, dst_shape, _matrix_key(m), max_samples, n_levels, pad)
    hit = MAP_CACHE.get(key)
    if hit is not None:
        return hit[0], hit[2], hit[1]  # type: ignore[return-value]

    sgh, sgw = src.uv_grid_shape(src_shape)
    om_dst = dst.texel_solid_angle(dst_shape).astype(np.float32)
    d0, valid0 = dst.texel_dirs(dst_shape, np.float32)
    ds0 = _source_dirs(d0, m)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = om_dst * (sgh * sgw) / src.uv_density(src._dir_to_uv(ds0))
    finite = ratio[valid0 & np.isfinite(ratio)]
    r90 = float(np.percentile(finite, 90)) if finite.size else 1.0
    k = int(np.clip(np.ceil(np.sqrt(max(r90, 1.0)) - 1e-6), 1, max_samples))

    gh, gw = dst.uv_grid_shape(dst_shape)
    uv0 = dst.texel_uv(dst_shape, np.float32)
    rshape = _remap_shape(dst, dst_shape)
    level_shapes = [
        src_shape[:-2] + (src_shape[-2] >> lv, src_shape[-1] >> lv) for lv in range(n_levels)
    ]
    terms: list[tuple[int, NDArray, NDArray]] = []
    norm = np.zeros(dst_shape, dtype=np.float32)
    foot = om_dst * np.float32(sgh * sgw / (k * k))  # sample footprint in source grid units
    offs = (np.arange(k) + 0.5) / k - 0.5
    for oy in offs:
        for ox in offs:
            uv = uv0 + np.array([ox / gw, oy / gh], dtype=np.float32)
            d, valid = dst.uv_to_dir(uv)
            w = np.where(valid, dst.uv_density(uv), 0.0).astype(np.float32)
            uv_s = src._dir_to_uv(_source_dirs(d, m))
            with np.errstate(divide="ignore", invalid="ignore"):
                rho = foot / src.uv_density(uv_s)  # sample footprint / source texel
                lod = 0.5 * np.log2(np.where(np.isfinite(rho) & (rho > 1), rho, 1.0))
            lod = np.clip(lod, 0.0, n_levels - 1).astype(np.float32)
            lo = np.floor(lod)
            frac = lod - lo
            norm += w
            lo_min, lo_max = (int(v) for v in (lo.min(), lo.max())) if lo.size else (0, 0)
            for lv in range(lo_min, min(lo_max + 2, n_levels)):
                wt = w * np.where(lo == lv, 1.0 - frac, np.where(lo == lv - 1, frac, 0.0))
                if not np.any(wt > 0):
                    continue
                xy = src.uv_to_atlas_xy(uv_s, level_shapes[lv], pad).astype(np.float32)
                xy[~(wt > 0) | ~np.all(np.isfinite(xy), axis=-1)] = _OUTSIDE
                terms.append((lv, xy.reshape(rshape + (2,)), wt.astype(np.float32).reshape(rshape)))
    norm_r = norm.reshape(rshape)
    MAP_CACHE.put(key, (k, norm_r, terms))  # type: ignore[arg-type]
    return k, terms, norm_r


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
    d, valid = dst.texel_dirs(dst_shape, np.float32)
    gh, gw = src.uv_grid_shape(src_shape)
    om = dst.texel_solid_angle(dst_shape).astype(np.float32) * np.float32(gh * gw)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = om / src.uv_density(src._dir_to_uv(_source_dirs(d, m)))
    need = bool(np.any((ratio > 1.0 + 1e-6) & valid))
    MAP_CACHE.put(key, (np.array(need),))
    return need


def mip_atlas(em: EnvMap, level: int, top: int, pad: int) -> NDArray[np.float32]:
    """Padded atlas of mip level ``level`` of ``em`` (pyramid and atlases cached on the
    immutable map, so repeated conversions of one source pay for them once)."""
    if level == 0:
        return source_atlas(em, pad)
    pyramid = em.derived(("mip", top), lambda: mip_pyramid(em.pixels, em.projection, top + 1))
    return em.derived(
        ("mip_atlas", level, pad), lambda: build_atlas(pyramid[level], em.projection, pad)
    )


def _levels_needed(src: Projection, src_shape: Shape) -> int:
    n = 1
    h, w = src_shape[-2:]
    while h % 2 == 0 and w % 2 == 0 and min(h, w) >= 2:
        h, w = h // 2, w // 2
        n += 1
    return n


def _footprint_resample(
    em: EnvMap,
    dst: Projection,
    dst_shape: Shape,
    m: NDArray | None,
    filt: _filters.Filter,
    max_samples: int,
) -> tuple[NDArray, int]:
    src, src_shape = em.projection, em.shape
    k, terms, norm = footprint_plan(
        src, src_shape, dst, dst_shape, m, max_samples, _levels_needed(src, src_shape), filt.pad
    )
    top = max((lev for lev, _, _ in terms), default=0)
    atlases: dict[int, NDArray] = {}
    out = np.zeros(norm.shape + (em.channels,), dtype=np.float32)
    for lev, xy, wt in terms:
        if lev not in atlases:
            atlases[lev] = mip_atlas(em, lev, top, filt.pad)
        res = remap(atlases[lev], xy, filt.interpolation)
        np.multiply(res, wt[..., None], out=res)
        out += res
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(norm[..., None] > 0, out / norm[..., None], 0.0).astype(np.float32)
    return out, k


# ------------------------------------------------------------------------------------
# public API
# ------------------------------------------------------------------------------------
def auto_size(
    src: Projection, src_shape: Shape, dst: Projection, rotation: NDArray | None = None
) -> int:
    """Target ``size`` that keeps about the source's angular resolution at the
    target's densest point.

    The target's densest texels (largest solid-angle density, i.e. smallest texels)
    are made as small as the source texels at the same directions, so the target
    does not lose resolution where it has the most of it.
    """
    s0 = 64
    shape0 = dst.shape(s0)
    uv = dst.texel_uv(shape0)
    d, valid = dst.uv_to_dir(uv)
    dens = np.where(valid, dst.uv_density(uv), 0.0)
    gh, gw = dst.uv_grid_shape(shape0)
    sel = valid & (dens >= 0.98 * dens.max())
    om_dst = dens[sel] / (gh * gw)
    om_src = _src_texel_solid_angle(src, src_shape, _source_dirs(d[sel], rotation))
    ok = np.isfinite(om_src) & (om_src > 0)
    if not np.any(ok):
        return dst.size_of(src_shape)
    ratio = float(np.median(om_dst[ok] / om_src[ok]))
    size = max(1, int(round(s0 * np.sqrt(ratio))))
    try:
        dst.check_shape(dst.shape(size))
    except UsageError:
        size += 1  # e.g. octahedral needs an even size
    return size


def convert(
    em: EnvMap,
    to: str | Projection,
    size: int | None = None,
    filter: str | _filters.Filter = "bilinear",  # noqa: A002 - public API name
    rotation: Any = None,
    *,
    transform: ArrayLike | None = None,
    max_samples: int = 4,
    meta: dict | None = None,
) -> EnvMap:
    """Resample an environment map into another projection (any → any).

    Parameters
    ----------
    em : EnvMap
        Source map.
    to : str or Projection
        Target projection (registry name or instance).
    size : int, optional
        Target height in texels (lat-long and dual paraboloid are ``size × 2·size``,
        a cube face ``size × size``, disks and octahedral ``size × size``).  Default:
        :func:`auto_size` (logged, and recorded in the provenance).
    filter : {'nearest', 'bilinear', 'bicubic', 'area'}
        Reconstruction filter (see :data:`envmap.sampling.filters.FILTERS`).  ``area``
        antialiases: ``k × k`` stratified samples per target texel with ``k =
        ceil(sqrt(footprint ratio))`` capped at ``max_samples`` (so ≤ 16 samples),
        each read trilinearly from a solid-angle weighted mip pyramid of the source at
        the level matching the sample's footprint; samples are weighted by the target's
        solid-angle density, so each texel is a solid-angle average.
    rotation : optional
        Rotation applied to the content: ``out(d) = in(Q⁻¹ d)``.  A 3×3 matrix,
        ``(yaw, pitch, roll)`` degrees (:func:`envmap.geometry.yaw_pitch_roll`), a
        ``"yaw,pitch,roll"`` string or a scipy ``Rotation``.
    transform : array_like, optional
        An extra orthogonal 3×3 matrix (mirrors allowed, for handedness conventions),
        applied after ``rotation`` the same way.
    max_samples : int
        Cap on supersamples per axis of the ``area`` filter.
    meta : dict, optional
        Metadata updates for the result.

    Returns
    -------
    EnvMap
        New map; texels outside the target's valid domain are 0.  Metadata is
        carried over with a provenance entry.

    Notes
    -----
    Cube sampling is seamless, lat-long wraps in u and continues across the poles,
    disks never blend across the rim (see :mod:`envmap.sampling.atlas`).
    """
    if not isinstance(em, EnvMap):
        raise UsageError(f"convert needs an EnvMap, got {type(em).__name__}")
    dst = projections.get(to)
    filt = _filters.get(filter)
    m = _as_transform(rotation, transform)
    chosen = ""
    if size is None:
        size = auto_size(em.projection, em.shape, dst, m)
        chosen = f" (size {size} chosen to keep the source resolution)"
        log.info("convert: %s → %s: size %d chosen automatically", em.projection, dst, size)
    size = int(size)
    if size < 1:
        raise UsageError(f"size must be ≥ 1, got {size}")
    dst_shape = dst.check_shape(dst.shape(size))
    src = em.projection

    if m is None and dst == src and dst_shape == em.shape:
        out = em.pixels
        k = 1
    elif filt.footprint and footprint_needed(src, em.shape, dst, dst_shape, m):
        out, k = _footprint_resample(em, dst, dst_shape, m, filt, int(max_samples))
    else:  # point filters, and `area` where no target texel covers > 1 source texel
        xy = point_maps(src, em.shape, dst, dst_shape, m, filt)
        out = remap(source_atlas(em, filt.pad), xy, filt.interpolation)
        k = 1
    out = out.reshape(dst_shape + (em.channels,))
    step = f"convert {src.name}{list(em.shape)} → {dst.name}{list(dst_shape)} filter={filt.name}"
    if filt.footprint:
        step += f" samples={k}x{k}"
    if m is not None:
        step += " rotated"
    md = {**dict(em.meta), **(meta or {})}
    md["provenance"] = tuple(md.get("provenance", ())) + (step + chosen,)
    if out is em.pixels:
        return EnvMap(out, dst, md)
    return _wrap_owned(np.ascontiguousarray(out, dtype=np.float32), dst, md)


def sample(
    em: EnvMap,
    dirs: ArrayLike,
    filter: str | _filters.Filter = "bilinear",  # noqa: A002
) -> NDArray[np.float32]:
    """Look up ``em`` at directions ``(..., 3)`` of its own frame → ``(..., C)``.

    Uses the same seam-aware atlas as :func:`convert`; ``area`` falls back to bilinear
    (a point has no footprint).  Zero / non-finite directions read 0.
    """
    filt = _filters.get(filter)
    d = np.asarray(dirs, dtype=np.float64)
    if d.shape[-1:] != (3,):
        raise UsageError(f"directions must have shape (..., 3), got {d.shape}")
    xy = em.projection.dir_to_atlas_xy(d, em.shape, filt.pad)
    if filt.snap:
        xy = np.floor(xy + 0.5)
    xy = np.where(np.isfinite(xy), xy, _OUTSIDE).astype(np.float32)
    return remap_points(source_atlas(em, filt.pad), xy, filt.interpolation)
