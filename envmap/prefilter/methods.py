"""Prefilter methods of mip chains: registries of per-level filters (one level from a
source map) for Phong-type lobes (:data:`METHODS`, ``method(source, phong n,
projection, size)``) and for GGX (:data:`GGX_METHODS`, ``method(source, α, projection,
size)``); used by :func:`envmap.prefilter.build_mipchain`."""

from __future__ import annotations

from collections.abc import Callable

from ..envmap import EnvMap
from ..errors import UsageError
from ..registry import Registry
from .brute import prefilter_brute

#: ``method(source EnvMap, phong n, projection, size) → EnvMap`` (one level)
METHODS: Registry[Callable[..., EnvMap]] = Registry("prefilter method")
METHODS.add("brute", lambda src, n, proj, size: prefilter_brute(src, n, proj, size))


def _sh_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .shfilter import prefilter_sh

    return prefilter_sh(src, n, proj, size)


METHODS.add("sh", _sh_method)


def _fis_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .fis import prefilter_fis

    return prefilter_fis(src, n, proj, size)


METHODS.add("fis", _fis_method)


def _spatial_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .spatial import prefilter_spatial

    return prefilter_spatial(src, n, proj, size, source_size=src.size)


METHODS.add("spatial", _spatial_method)


def _cube_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .. import projections
    from .cubesym import prefilter_cube

    proj = projections.get(proj) if isinstance(proj, str) else proj
    if proj.name != "cubemap" or src.projection.name != "cubemap":
        raise UsageError("method 'cube' filters cube maps to cube maps (use --to cubemap)")
    return prefilter_cube(src, n, size)


METHODS.add("cube", _cube_method)


def _auto_method(src: EnvMap, n: float, proj, size: int) -> EnvMap:
    from .planner import prefilter_auto

    return prefilter_auto(src, n, proj, size)


METHODS.add("auto", _auto_method)


#: ``method(source EnvMap, GGX α, projection, size) → EnvMap`` (one ggx level)
GGX_METHODS: Registry[Callable[..., EnvMap]] = Registry("ggx prefilter method")


def _ggx_brute(src: EnvMap, alpha: float, proj, size: int) -> EnvMap:
    from .ggx import prefilter_ggx_brute

    return prefilter_ggx_brute(src, alpha, proj, size)


def _ggx_fis(src: EnvMap, alpha: float, proj, size: int) -> EnvMap:
    from .ggx import prefilter_ggx_fis

    return prefilter_ggx_fis(src, alpha, proj, size)


def _ggx_cube(src: EnvMap, alpha: float, proj, size: int) -> EnvMap:
    from .ggx import prefilter_ggx_cube

    if proj.name != "cubemap" or src.projection.name != "cubemap":
        raise UsageError("method 'cube' filters cube maps to cube maps (use --to cubemap)")
    return prefilter_ggx_cube(src, alpha, size)


def _ggx_auto(src: EnvMap, alpha: float, proj, size: int) -> EnvMap:
    if proj.name == "cubemap" and src.projection.name == "cubemap":
        return _ggx_cube(src, alpha, proj, size)
    return _ggx_brute(src, alpha, proj, size)


GGX_METHODS.add("brute", _ggx_brute)
GGX_METHODS.add("fis", _ggx_fis)
GGX_METHODS.add("cube", _ggx_cube)
GGX_METHODS.add("auto", _ggx_auto)
