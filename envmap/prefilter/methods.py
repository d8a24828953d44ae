"""Prefilter methods of mip chains: registries of per-level filters (one level from a
source map) for Phong-type lobes (:data:`PREFILTER_METHODS`, ``method(source, phong lobe
exponent n, target projection, size)``) and for GGX (:data:`GGX_METHODS`,
``method(source, perceptual roughness, target projection, size)``); used by
:func:`envmap.prefilter.build_mipchain`."""

from __future__ import annotations

from collections.abc import Callable

from ..envmap import EnvMap
from ..errors import UsageError
from ..registry import Registry
from .brute import prefilter_brute

#: ``method(source EnvMap, phong lobe exponent n, projection, size) → EnvMap`` (one level)
PREFILTER_METHODS: Registry[Callable[..., EnvMap]] = Registry("prefilter method")
PREFILTER_METHODS.add("brute", lambda src, n, proj, size: prefilter_brute(src, n, proj, size))


def _sh_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .shfilter import prefilter_sh

    return prefilter_sh(src, n, proj, size)


PREFILTER_METHODS.add("sh", _sh_method)


def _fis_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .fis import prefilter_fis

    return prefilter_fis(src, n, proj, size)


PREFILTER_METHODS.add("fis", _fis_method)


def _spatial_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .spatial import _equivalent_face_size, prefilter_spatial

    # the full-resolution input itself (a lat-long's ``size`` is its height, not a face)
    return prefilter_spatial(src, n, proj, size, source_size=_equivalent_face_size(src))


PREFILTER_METHODS.add("spatial", _spatial_method)


def _cube_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .. import projections
    from .cubesym import prefilter_cube

    proj = projections.get(proj) if isinstance(proj, str) else proj
    if proj.name != "cubemap" or src.projection.name != "cubemap":
        raise UsageError("method 'cube' filters cube maps to cube maps (use --to cubemap)")
    return prefilter_cube(src, n, size)


PREFILTER_METHODS.add("cube", _cube_method)


def _auto_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .planner import prefilter_auto

    return prefilter_auto(src, n, proj, size)


PREFILTER_METHODS.add("auto", _auto_method)


#: ``method(source EnvMap, perceptual roughness, projection, size) → EnvMap`` (one ggx
#: level; GGX α = roughness² inside the filters)
GGX_METHODS: Registry[Callable[..., EnvMap]] = Registry("ggx prefilter method")


def _ggx_brute(src: EnvMap, roughness: float, proj, size: int) -> EnvMap:
    from .ggx import prefilter_ggx_brute

    return prefilter_ggx_brute(src, roughness, proj, size)


def _ggx_fis(src: EnvMap, roughness: float, proj, size: int) -> EnvMap:
    from .ggx import prefilter_ggx_fis

    return prefilter_ggx_fis(src, roughness, proj, size)


def _ggx_cube(src: EnvMap, roughness: float, proj, size: int) -> EnvMap:
    from .ggx import prefilter_ggx_cube

    if proj.name != "cubemap" or src.projection.name != "cubemap":
        raise UsageError("method 'cube' filters cube maps to cube maps (use --to cubemap)")
    return prefilter_ggx_cube(src, roughness, size)


def _ggx_auto(src: EnvMap, roughness: float, proj, size: int) -> EnvMap:
    from .ggx import prefilter_ggx_auto

    return prefilter_ggx_auto(src, roughness, proj, size)


GGX_METHODS.add("brute", _ggx_brute)
GGX_METHODS.add("fis", _ggx_fis)
GGX_METHODS.add("cube", _ggx_cube)
GGX_METHODS.add("auto", _ggx_auto)
