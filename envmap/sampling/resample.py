"""Any → any conversion through direction space (DESIGN.md §4).

``convert(src, "cubemap", size=512)``: target texel centres → ``uv_to_dir`` → rotate
→ ``src.projection.dir_to_atlas_xy`` → ``cv2.remap`` on the padded source atlas
(seams handled once, by the atlas) → invalid target texels = 0 → new :class:`EnvMap`.
Maps for a (source grid, target grid, transform, filter) key are cached in a bounded
LRU cache, so a second conversion with the same shapes only pays for the remap.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import projections
from ..envmap import DELEGATES, EnvMap, _wrap_owned
from ..errors import UsageError
from ..projections.base import Projection, Shape
from . import filters as _filters
from .atlas import remap, remap_points
from .footprint import (
    _footprint_resample,
    _src_texel_solid_angle,
    footprint_needed,
    prepare_plan,
    source_atlas,
)
from .maps import _OUTSIDE, MAP_CACHE, _as_transform, _source_dirs, point_maps

__all__ = ["MAP_CACHE", "auto_size", "convert", "prepare", "sample"]

log = logging.getLogger("envmap")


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
    filter: str | _filters.Filter = "area",  # noqa: A002 - public API name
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
    filter : {'area', 'nearest', 'bilinear', 'bicubic'}
        Reconstruction filter (see :data:`envmap.sampling.filters.FILTERS`), default
        ``area``: it keeps the flux of HDR probes with a compact sun (point filters
        change it by up to 11 %, e.g. esplanade lat-long → mirror ball × 1.115 with
        ``bilinear``, docs/projections.md); ``bilinear`` is the faster point filter.  ``area``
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
    src = em.projection
    dst, filt, m, dst_shape, auto = _target(src, em.shape, to, size, filter, rotation, transform)
    chosen = ""
    if auto is not None:
        chosen = f" (size {auto} chosen to keep the source resolution)"
        log.info("convert: %s → %s: size %d chosen automatically", src, dst, auto)

    if _is_identity(src, em.shape, dst, dst_shape, m):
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


DELEGATES["convert"] = convert  # EnvMap.to


def _target(
    src: Projection,
    src_shape: Shape,
    to: str | Projection,
    size: int | None,
    filter: str | _filters.Filter,  # noqa: A002
    rotation: Any,
    transform: ArrayLike | None,
) -> tuple[Projection, _filters.Filter, NDArray | None, Shape, int | None]:
    """:func:`convert`'s arguments resolved: ``(dst, filter, transform matrix, target
    shape, the size auto_size chose or None)``."""
    dst = projections.get(to)
    filt = _filters.get(filter)
    m = _as_transform(rotation, transform)
    auto = None
    if size is None:
        size = auto = auto_size(src, src_shape, dst, m)
    size = int(size)
    if size < 1:
        raise UsageError(f"size must be ≥ 1, got {size}")
    return dst, filt, m, dst.check_shape(dst.shape(size)), auto


def _is_identity(src: Projection, src_shape: Shape, dst: Projection, dst_shape: Shape, m) -> bool:
    return m is None and dst == src and dst_shape == src_shape


def prepare(
    src: str | Projection,
    src_shape: Shape,
    to: str | Projection,
    size: int | None = None,
    filter: str | _filters.Filter = "area",  # noqa: A002 - public API name
    rotation: Any = None,
    *,
    transform: ArrayLike | None = None,
    max_samples: int = 4,
) -> None:
    """Make and keep (in :data:`MAP_CACHE`) the maps that :func:`convert` of a map of
    projection ``src`` and shape ``src_shape`` with these arguments will use, before
    its pixels exist: they depend on the grids and the transform only.  The CLI's
    ``convert`` runs this on a thread while the input file is read.

    Parameters are those of :func:`convert` (``src_shape``: the map's image shape,
    e.g. ``(1024, 2048)`` or ``(6, 512, 512)``).  A conversion too large for the cache
    (applied as it is made) keeps nothing, and nothing is made for an identity.
    """
    src_p = projections.get(src)
    src_shape = src_p.check_shape(tuple(int(n) for n in src_shape))
    dst, filt, m, dst_shape, _ = _target(src_p, src_shape, to, size, filter, rotation, transform)
    if _is_identity(src_p, src_shape, dst, dst_shape, m):
        return
    if filt.footprint and footprint_needed(src_p, src_shape, dst, dst_shape, m):
        prepare_plan(src_p, src_shape, dst, dst_shape, m, filt, int(max_samples))
    else:
        point_maps(src_p, src_shape, dst, dst_shape, m, filt)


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
