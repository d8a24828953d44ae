"""Prefiltering: lobes, Phong / Blinn–Phong / GGX prefiltering and mip chains
(docs/conventions.md §3, §4.1), spherical harmonics (§4.3–4.6)."""

from __future__ import annotations

import importlib

#: public name → the submodule defining it; loaded on first use (PEP 562), so ``envmap
#: sh`` does not import the mip-chain, planner and EXR-chain modules it never calls
_EXPORTS = {
    "BlinnTable": "blinn",
    "blinn_exact_at": "blinn",
    "build_blinn_table": "blinn",
    "prefilter_brute": "brute",
    "prefilter_brute_at": "brute",
    "prefilter_cube": "cubesym",
    "prefilter_fis": "fis",
    "level_roughness": "ggx",
    "prefilter_ggx_brute": "ggx",
    "prefilter_ggx_cube": "ggx",
    "prefilter_ggx_fis": "ggx",
    "roughness_level": "ggx",
    "LOBES": "lobes",
    "Lobe": "lobes",
    "get_lobe": "lobes",
    "GGX_METHODS": "mipchain",
    "PREFILTER_METHODS": "mipchain",
    "SUN_MODES": "mipchain",
    "MipChain": "mipchain",
    "build_mipchain": "mipchain",
    "load_mipchain": "mipchain",
    "save_mipchain": "mipchain",
    "load_mipchain_exr": "mipchain_exr",
    "save_mipchain_exr": "mipchain_exr",
    "plan_level": "planner",
    "prefilter_auto": "planner",
    "SH": "sh",
    "SH_METHODS": "sh",
    "SH_WINDOWS": "sh",
    "band_of": "sh",
    "cos_power_integrals": "sh",
    "irradiance_band_factors": "sh",
    "n_coeffs": "sh",
    "sh_basis": "sh",
    "sh_convolve_cos_power": "sh",
    "sh_evaluate": "sh",
    "sh_irradiance_map": "sh",
    "sh_project": "sh",
    "sh_to_diffuse": "sh",
    "sh_to_irradiance": "sh",
    "sh_window": "sh",
    "sh_to_filament": "sh_export",
    "sh_to_json": "sh_export",
    "sh_to_threejs": "sh_export",
    "prefilter_sh": "shfilter",
    "sh_order_for": "shfilter",
    "prefilter_spatial": "spatial",
    "DirectionalLight": "sun",
    "extract_sun": "sun",
    "extract_suns": "sun",
    "irradiance_with_sun": "sun",
}


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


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
        from .mipchain import build_mipchain

        return build_mipchain(em, *args, **kwargs)


__import__("sys").modules[__name__].__class__ = _CallablePackage
