"""Prefiltering: lobes, Phong / Blinn–Phong / GGX prefiltering and mip chains
(docs/conventions.md §3, §4.1), spherical harmonics (§4.3–4.6)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports

if TYPE_CHECKING:  # the names the package exports, loaded on first use (below)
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
    from .methods import GGX_METHODS, PREFILTER_METHODS
    from .mipchain import SUN_MODES, MipChain, build_mipchain, load_mipchain, save_mipchain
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

#: submodule → the names the package exports from it, loaded on first use (and
#: ``_LAZY``, name → submodule): ``envmap sh`` reads ``envmap.prefilter.sh_project``
#: without loading the chain builder, the planner, numpy.polynomial … (issue 18)
_EXPORTS = {
    "blinn": "BlinnTable blinn_exact_at build_blinn_table",
    "brute": "prefilter_brute prefilter_brute_at",
    "cubesym": "prefilter_cube",
    "fis": "prefilter_fis",
    "ggx": "level_roughness prefilter_ggx_brute prefilter_ggx_cube prefilter_ggx_fis "
           "roughness_level",
    "lobes": "LOBES Lobe get_lobe",
    "methods": "GGX_METHODS PREFILTER_METHODS",
    "mipchain": "SUN_MODES MipChain build_mipchain load_mipchain save_mipchain",
    "mipchain_exr": "load_mipchain_exr save_mipchain_exr",
    "planner": "plan_level prefilter_auto",
    "sh": "SH SH_METHODS SH_WINDOWS band_of cos_power_integrals irradiance_band_factors n_coeffs "
          "sh_basis sh_convolve_cos_power sh_evaluate sh_irradiance_map sh_project sh_to_diffuse "
          "sh_to_irradiance sh_window",
    "sh_export": "sh_to_filament sh_to_json sh_to_threejs",
    "shfilter": "prefilter_sh sh_order_for",
    "spatial": "prefilter_spatial",
    "sun": "DirectionalLight extract_sun extract_suns irradiance_with_sun",
}
_LAZY, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)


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


def prefilter(em, *args, negative: str = "clamp", **kwargs):  # type: ignore[no-untyped-def]
    """``envmap.prefilter(em, lobe='phong', levels=M, size=N0, to='cubemap', ...,
    negative='clamp')``: :func:`build_mipchain` after the negative value policy.

    Parameters
    ----------
    em : EnvMap
        Source radiance.
    *args, **kwargs
        Those of :func:`build_mipchain` (``lobe``, ``levels``, ``size``, ``to``,
        ``gloss_scale``, ``gloss_bias``, ``method``, ``sun``, ``show_progress``).
    negative : {'clamp', 'keep'}
        Negative texels (ringing of lossy EXR compression around a sun) would be spread
        by the lobe into every level; ``clamp`` (default) sets them to 0 first with a
        warning giving their count and the flux removed
        (:data:`envmap.hdr.policy.NEGATIVE_POLICIES`).

    Returns
    -------
    MipChain
    """
    from ..hdr.policy import check_values
    from .mipchain import build_mipchain

    em = check_values(em, nonfinite="keep", negative=negative, where=_source_name(em))
    return build_mipchain(em, *args, **kwargs)


def _source_name(em) -> str:  # type: ignore[no-untyped-def]
    """The file a map was read from (for message prefixes), else ''."""
    src = getattr(em, "meta", {}).get("source") if hasattr(em, "meta") else None
    return str(src) if isinstance(src, str) else ""


def _call_signature():  # type: ignore[no-untyped-def]
    """``build_mipchain``'s signature plus ``negative='clamp'`` (keyword-only)."""
    import inspect

    from .mipchain import build_mipchain

    sig = inspect.signature(build_mipchain)
    params = list(sig.parameters.values())
    params.insert(
        next(i for i, p in enumerate(params) if p.kind is p.KEYWORD_ONLY),
        inspect.Parameter("negative", inspect.Parameter.KEYWORD_ONLY, default="clamp"),
    )
    return sig.replace(parameters=params)


#: the package's own docstring (``__doc__`` below leads it with the call signature)
_CONTENTS = __doc__


def _package_doc() -> str:
    """The package docstring led by the callable's signature and parameters, so that
    ``help(envmap.prefilter)`` shows how to call it before the package contents."""
    import inspect

    call = f"envmap.prefilter{_call_signature()}"
    return (f"{call}\n\n{inspect.cleandoc(prefilter.__doc__ or '')}\n\n"
            f"Package contents\n----------------\n{_CONTENTS}")  # fmt: skip


class _CallablePackage(__import__("types").ModuleType):
    """``envmap.prefilter(em, ...)`` is :func:`prefilter` (build_mipchain after the
    negative value policy) — the package stays importable as ``envmap.prefilter``.
    Its ``__signature__`` (what ``inspect.signature`` shows) and ``__doc__`` are made
    on first access: they read :func:`build_mipchain`, which loads the chain code."""

    def __call__(self, em, *args, **kwargs):  # type: ignore[no-untyped-def]
        return prefilter(em, *args, **kwargs)

    @property
    def __signature__(self):  # type: ignore[no-untyped-def]
        return _call_signature()


_CallablePackage.__doc__ = property(lambda self: _package_doc())  # type: ignore[assignment]
__import__("sys").modules[__name__].__class__ = _CallablePackage
