"""Prefiltering: lobes, Phong / Blinn–Phong / GGX prefiltering and mip chains
(docs/conventions.md §3, §4.1), spherical harmonics (§4.3–4.6)."""

from __future__ import annotations

from .blinn import BlinnTable, blinn_exact_at, build_blinn_table
from .brute import prefilter_brute, prefilter_brute_at
from .cubesym import prefilter_cube
from .fis import prefilter_fis
from .ggx import (
    level_roughness,
    prefilter_ggx_brute,
    prefilter_ggx_cube,
    prefilter_ggx_fis,
    roughness_level,
)
from .lobes import LOBES, Lobe, get_lobe
from .mipchain import (
    GGX_METHODS,
    PREFILTER_METHODS,
    SUN_MODES,
    MipChain,
    build_mipchain,
    load_mipchain,
    save_mipchain,
)
from .mipchain_exr import load_mipchain_exr, save_mipchain_exr
from .planner import plan_level, prefilter_auto
from .sh import (
    SH,
    SH_METHODS,
    SH_WINDOWS,
    band_of,
    cos_power_integrals,
    irradiance_band_factors,
    n_coeffs,
    sh_basis,
    sh_convolve_cos_power,
    sh_evaluate,
    sh_irradiance_map,
    sh_project,
    sh_to_diffuse,
    sh_to_irradiance,
    sh_window,
)
from .sh_export import sh_to_filament, sh_to_json, sh_to_threejs
from .shfilter import prefilter_sh, sh_order_for
from .spatial import prefilter_spatial
from .sun import DirectionalLight, extract_sun, extract_suns, irradiance_with_sun

__all__ = [
    "SUN_MODES",
    "extract_suns",
    "BlinnTable",
    "GGX_METHODS",
    "blinn_exact_at",
    "build_blinn_table",
    "level_roughness",
    "prefilter_brute_at",
    "prefilter_cube",
    "prefilter_ggx_brute",
    "prefilter_ggx_cube",
    "prefilter_ggx_fis",
    "roughness_level",
    "DirectionalLight",
    "LOBES",
    "plan_level",
    "prefilter_auto",
    "prefilter_spatial",
    "extract_sun",
    "irradiance_with_sun",
    "load_mipchain_exr",
    "prefilter_fis",
    "save_mipchain_exr",
    "PREFILTER_METHODS",
    "prefilter_sh",
    "sh_order_for",
    "Lobe",
    "MipChain",
    "build_mipchain",
    "get_lobe",
    "load_mipchain",
    "prefilter_brute",
    "save_mipchain",
    "SH_METHODS",
    "SH",
    "SH_WINDOWS",
    "band_of",
    "cos_power_integrals",
    "irradiance_band_factors",
    "n_coeffs",
    "sh_basis",
    "sh_convolve_cos_power",
    "sh_evaluate",
    "sh_irradiance_map",
    "sh_project",
    "sh_to_diffuse",
    "sh_to_filament",
    "sh_to_irradiance",
    "sh_to_json",
    "sh_to_threejs",
    "sh_window",
]


class _CallablePackage(__import__("types").ModuleType):
    """``envmap.prefilter(em, lobe=..., levels=M, size=N0, to=projection)`` is
    :func:`build_mipchain` — the package stays importable as ``envmap.prefilter``."""

    def __call__(self, em, *args, **kwargs):  # type: ignore[no-untyped-def]
        return build_mipchain(em, *args, **kwargs)


__import__("sys").modules[__name__].__class__ = _CallablePackage
