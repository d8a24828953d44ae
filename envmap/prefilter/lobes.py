"""Filter lobes of prefiltered radiance maps (docs/conventions.md §3, §3.5).

Every lobe is reduced to the **normalised Phong lobe** about the reflected direction R,
``D_n(ω) = (n+1)/(2π) · max(R·ω, 0)^n`` (a density on the sphere, §3.1), with a Phong
exponent ``n = conv(h)`` computed from the material exponent ``h`` (§3.5):

============  ==============  ======================================================
name          ``conv(h)``     meaning
============  ==============  ======================================================
phong         ``h``           Phong lobe (cmft ``phong``)
phongbrdf     ``h + 1``       Phong lobe times the cosine (cmft ``phongbrdf``)
blinn_phong   ``h / 4``       Blinn–Phong exponent → Phong (§3.3; cmft ``blinn``)
blinnbrdf     ``h / 4 + 1``   Blinn–Phong times the cosine (cmft ``blinnbrdf``)
cosine        ``1``           irradiance: ``P_1 = Ē = E/π`` (§4.2), ``h`` ignored
ggx           —               GGX, parametrised by roughness (:mod:`.ggx`)
============  ==============  ======================================================

The ``ggx`` lobe (``kind = "ggx"``) is not a Phong lobe: its levels are parametrised
by perceptual roughness ``r`` (Filament's level ↔ roughness map) and filtered with the
split-sum GGX kernel of :mod:`envmap.prefilter.ggx`; ``conv`` raises for it.

Names are resolved through :data:`LOBES` (a :class:`~envmap.registry.Registry`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import UsageError
from ..registry import Registry

#: default relative threshold ε of the support cut-off (cmft's value, §3.4)
DEFAULT_EPS = 1e-5

GGX_NOTE = """GGX (Trowbridge–Reitz) lobes: see :mod:`envmap.prefilter.ggx`.

Roughness ↔ level mappings of the common runtimes (for a chain of M levels):

* Filament (used by envmap): ``lod = L₁ · r · (2 − r)`` with ``L₁ = iblRoughnessOneLevel``
  = ``M − 1`` (``perceptualRoughnessToLod``, a quadratic fit of ``log2(r) + L₁``), i.e.
  level ``m`` holds ``r = 1 − sqrt(1 − m/(M − 1))``; GGX ``α = r²``.
* glTF Sample Viewer / Khronos IBL sampler: ``lod = r · (M − 1)`` (linear).

Equivalent Phong exponent (Walter et al. 2007): Blinn–Phong ``n_B ≈ 2/α² − 2``, i.e.
Phong ``n ≈ (2/α² − 2) / 4`` near normal incidence (§3.3).  The GGX lobe has much longer
tails than any Phong lobe, so this is only a width match.
"""


def _as_exponent(h: ArrayLike) -> NDArray[np.float64]:
    a = np.asarray(h, dtype=np.float64)
    if np.any(~np.isfinite(a)) or np.any(a < 0):
        raise UsageError(f"exponents must be finite and ≥ 0, got {h!r}")
    return a


def phong_hwhm(lobe_exponent: ArrayLike) -> NDArray[np.float64]:
    """Half width at half maximum of ``max(cos θ, 0)^n`` (radians), §3.2, for the lobe's
    own Phong exponent ``n = lobe_exponent``.

    ``θ½ = acos(2^{−1/n})``; ``n = 0`` (a flat hemisphere) gives π/2.
    """
    a = _as_exponent(lobe_exponent)
    with np.errstate(divide="ignore"):
        return np.where(a > 0, np.arccos(np.exp2(-1.0 / np.maximum(a, 1e-300))), np.pi / 2)


def source_size_for(lobe_exponent: float, max_size: int, texels_per_hwhm: float = 4.0) -> int:
    """Cube face size of a reduced source for a level with Phong lobe exponent
    ``n = lobe_exponent`` — the rule :func:`build_mipchain` used before it filtered every
    level from the full-resolution input (kept for benchmarks and to measure what such a
    reduction costs in accuracy, docs/prefilter.md "Every level from the full-resolution
    source").

    Rule: the largest (centre) texel of the face, ``atan(2/N)``, spans at most
    ``1/texels_per_hwhm`` of the lobe HWHM θ½ (§3.2), ``N ≥ k / tan(θ½ / 2)`` with
    ``k = texels_per_hwhm`` (default 4); and ``N`` is the input's size halved a whole
    number of times (``max_size >> j``), so the antialiased downsampling is an exact
    solid-angle-weighted box average.  Never above ``max_size``; ``k = ∞`` gives
    ``max_size``.  The box average keeps each coarse texel's flux but moves it to the
    texel centre — up to half a coarse texel for a compact sun — so the filtered levels
    are off the full-resolution integral by a first-order error that does not shrink
    with the sun's size (a 2° sun at 1000 × the sky, 6×64² input, k = 4: 2.3e-3 at
    n = 8 from 32², 4.7e-2 at n = 1 from 8², ``tests/test_chain_fullres.py``; 31 % at
    n = 1 near the terminator on a real probe).
    """
    if not math.isfinite(texels_per_hwhm):
        return int(max_size)
    half = float(phong_hwhm(lobe_exponent)) / 2.0
    need = math.ceil(texels_per_hwhm / math.tan(half)) if half > 0 else max_size
    size = int(max_size)
    while size % 2 == 0 and size // 2 >= max(1, need):
        size //= 2
    return size


def phong_cutoff(lobe_exponent: ArrayLike, eps: float = DEFAULT_EPS) -> NDArray[np.float64]:
    """Support cut-off ``θ_ε = acos(ε^{1/n})`` (radians), §3.4, ``n = lobe_exponent``;
    π/2 for ``n = 0``.

    The normalised lobe holds mass ``ε^{(n+1)/n}`` beyond ``θ_ε``.
    """
    if not 0.0 < eps < 1.0:
        raise UsageError(f"eps must be in (0, 1), got {eps}")
    a = _as_exponent(lobe_exponent)
    return np.where(a > 0, np.arccos(np.power(eps, 1.0 / np.maximum(a, 1e-300))), np.pi / 2)


def phong_exponent_from_hwhm(theta: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`phong_hwhm`: ``n = −ln 2 / ln cos θ½`` (θ½ in radians)."""
    t = np.asarray(theta, dtype=np.float64)
    return -math.log(2.0) / np.log(np.cos(t))


@dataclass(frozen=True)
class Lobe:
    """A prefilter lobe: how a material exponent maps to the Phong filter exponent.

    Parameters
    ----------
    name : str
        Registry name.
    conv_fn : callable
        ``h (float64 array) → n`` Phong exponent (§3.5).
    description : str
        One line for docs and ``--help``.
    """

    name: str
    conv_fn: Callable[[NDArray[np.float64]], NDArray[np.float64]]
    description: str
    kind: str = "phong"  #: ``phong`` (a Phong lobe of exponent conv(h)) or ``ggx``

    def conv(self, exponent: ArrayLike) -> NDArray[np.float64] | float:
        """Phong lobe exponent ``n`` used to filter for material exponent
        ``h = exponent`` (§3.5).

        Returns a float for a scalar ``exponent``, else an array of its shape.
        """
        n = self.conv_fn(_as_exponent(exponent))
        return float(n) if np.ndim(n) == 0 else n

    def cutoff(self, exponent: ArrayLike, eps: float = DEFAULT_EPS) -> NDArray[np.float64] | float:
        """Angle about R (radians) beyond which the filter lobe for material exponent
        ``exponent`` is below ``ε`` × peak."""
        c = phong_cutoff(self.conv(exponent), eps)
        return float(c) if np.ndim(c) == 0 else c

    def hwhm(self, exponent: ArrayLike) -> NDArray[np.float64] | float:
        """Half width at half maximum (radians) of the filter lobe about R for material
        exponent ``exponent``."""
        w = phong_hwhm(self.conv(exponent))
        return float(w) if np.ndim(w) == 0 else w


def _ggx(h: NDArray[np.float64]) -> NDArray[np.float64]:
    raise UsageError(
        "the ggx lobe is parametrised by roughness, not by a material exponent "
        "(envmap.prefilter.ggx.level_roughness)"
    )


#: lobe registry (``phong``, ``phongbrdf``, ``blinn_phong``, ``blinnbrdf``, ``cosine``,
#: ``ggx``); aliases ``blinn`` and ``irradiance``
LOBES: Registry[Lobe] = Registry("lobe")
LOBES.add("phong", Lobe("phong", lambda h: h, "normalised Phong lobe, n = h"))
LOBES.add("phongbrdf", Lobe("phongbrdf", lambda h: h + 1.0, "Phong × cosine, n = h + 1"))
LOBES.add(
    "blinn_phong",
    Lobe("blinn_phong", lambda h: h / 4.0, "Blinn–Phong exponent h → Phong n = h/4"),
    "blinn",
)
LOBES.add(
    "blinnbrdf", Lobe("blinnbrdf", lambda h: h / 4.0 + 1.0, "Blinn–Phong × cosine, n = h/4 + 1")
)
LOBES.add(
    "cosine",
    Lobe("cosine", lambda h: np.ones_like(h), "irradiance Ē = E/π (n = 1, h ignored)"),
    "irradiance",
)
LOBES.add(
    "ggx",
    Lobe("ggx", _ggx, "GGX split-sum (N = V = R), Filament roughness ↔ level", kind="ggx"),
)


def get_lobe(lobe: str | Lobe) -> Lobe:
    """A :class:`Lobe` from a registry name (or the lobe itself)."""
    return lobe if isinstance(lobe, Lobe) else LOBES.get(lobe)
