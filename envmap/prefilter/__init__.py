"""Prefiltering: spherical harmonics (CONVENTIONS §4.3–4.6)."""

from __future__ import annotations

from .sh import (
    PROJECT_METHODS,
    SH,
    WINDOWS,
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

__all__ = [
    "PROJECT_METHODS",
    "SH",
    "WINDOWS",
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
