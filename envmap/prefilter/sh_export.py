"""Export of SH coefficients for other tools (JSON; three.js; Filament).

Conventions (what was checked, and how):

* **envmap** (docs/conventions.md §4.3): real SH, no Condon–Shortley phase, polar axis +Z,
  ``k = l² + l + m``; coefficients are radiance projections ``L_lm``.
* **three.js** ``SphericalHarmonics3``: the same basis, order and constants (docs/conventions.md
  §1.3, compared by reading); order 2 only, so the export is the first 9 coefficients
  (truncation of an orthonormal expansion; zero-padded below order 2), flattened as
  ``SphericalHarmonics3.fromArray`` expects (27 floats, coefficient-major, RGB).
* **Filament** (read from ``google/filament`` ``libs/ibl/src/CubemapSH.cpp``):
  ``computeShBasis`` carries the Condon–Shortley phase (``Pmm = (1 − 2m) Pmm``, so odd-m
  basis functions have the opposite sign), ``computeSH(…, irradiance=true)`` multiplies
  by the band factors ``Â_l``, and ``preprocessSHForShader`` multiplies coefficient i by
  the polynomial constant ``A_i`` of its (also sign-flipped) basis and by 1/π.  The two
  sign flips cancel, so the values cmgen writes with ``--sh-shader`` (and the engine's
  ``iblSH`` uniform) are ``f_k = (Â_l/π) · c'_k · L_lm`` in envmap's basis, to be
  evaluated as ``Ē(n) = Σ_k f_k · p_k(n)`` with ``p = (1, y, z, x, yx, yz, 3z² − 1, zx,
  x² − y²)`` and ``c' = (c₀, c₁, c₁, c₁, c₂, c₂, c₃, c₂, c₄)``.  Filament's
  ``Cubemap::getDirectionFor`` is the OpenGL face table, i.e. envmap's cube table
  (§2.2), so the directions are envmap world directions **provided the cube faces are
  the same images**; whether cmgen mirrors its input when it builds those faces (its
  ``--mirror`` / ``--no-mirror`` handling) was **not** verified.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .sh import SH, irradiance_band_factors

BASIS_TEXT = "envmap (docs/conventions.md §4.3: real, no Condon–Shortley phase, polar axis +Z)"

_C0 = 0.5 / math.sqrt(math.pi)
_C1 = math.sqrt(3.0 / (4.0 * math.pi))
_C2 = 0.5 * math.sqrt(15.0 / math.pi)
_C3 = 0.25 * math.sqrt(5.0 / math.pi)
_C4 = 0.25 * math.sqrt(15.0 / math.pi)
#: polynomial constant of each order-2 basis function, Y_k = c'_k p_k(d)
POLY_CONSTANTS = np.array([_C0, _C1, _C1, _C1, _C2, _C2, _C3, _C2, _C4])


def _order2(sh: SH) -> np.ndarray:
    c = np.zeros((9, sh.channels))
    n = min(9, sh.coeffs.shape[0])
    c[:n] = sh.coeffs[:n]
    return c


def sh_to_threejs(sh: SH) -> list[float]:
    """Flat 27-float array for three.js ``SphericalHarmonics3.fromArray`` (order 2)."""
    return (
        [float(v) for v in _order2(sh)[:, :3].reshape(-1)]
        if sh.channels >= 3
        else [float(v) for v in np.repeat(_order2(sh)[:, :1], 3, axis=1).reshape(-1)]
    )


def sh_to_filament(sh: SH) -> list[list[float]]:
    """9 × C pre-scaled irradiance coefficients as Filament's ``iblSH`` / cmgen
    ``--sh-shader`` (module docstring): ``Ē(n) = Σ_k f_k p_k(n)``."""
    a = np.repeat(irradiance_band_factors(2), [1, 3, 5]) / math.pi
    f = _order2(sh) * (a * POLY_CONSTANTS)[:, None]
    return [[float(v) for v in row] for row in f]


def sh_to_json(sh: SH) -> dict[str, Any]:
    """JSON-ready dict: ``order``, ``basis``, ``coefficients`` (k = l² + l + m order,
    one list of C values each), ``threejs`` (27 floats) and ``filament`` (9 × C)."""
    return {
        "order": sh.order,
        "basis": BASIS_TEXT,
        "coefficients": [[float(v) for v in row] for row in sh.coeffs],
        "threejs": sh_to_threejs(sh),
        "filament": sh_to_filament(sh),
    }
