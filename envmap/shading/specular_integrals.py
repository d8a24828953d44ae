"""The specular integrals of :class:`~envmap.shading.ibl.Environment`
(:data:`SPECULAR_INTEGRALS`, ``prepare_environment(specular_integral=...)``).

* ``chain`` — §5.3: ``P_{n(h)}(R_E)`` from the chain, the lobe over the whole sphere,
  Blinn–Phong read as Phong at ``n = h/4`` (what engines do);
* ``exact`` — the reflectance integral of docs/conventions.md §5.1, stopped at the
  surface's horizon like :func:`probes_synth.reference_shading`: Phong is the chain
  lookup less the lobe's part below the horizon, Blinn–Phong the view-dependent lobe
  integrated over the half vector, and the chain's suns over their caps
  (:mod:`~envmap.shading.lobe_quadrature`).  docs/shading.md gives the measured error
  and cost of each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..envmap import EnvMap
from ..registry import Registry
from .materials import SPECULAR_MODELS

F64 = NDArray[np.float64]
Env = Any  # an envmap.shading.ibl.Environment (not imported: ibl imports this module)


#: face-centre texels per lobe half width of the residual copies the quadrature reads
TEXELS_PER_HWHM = 4.0


def face_for(hwhm: float) -> int:
    """Smallest power-of-two cube face (≥ 8) whose centre texel (≈ 2/N rad) is at most
    ``hwhm / TEXELS_PER_HWHM``."""
    need = 2.0 * TEXELS_PER_HWHM / max(hwhm, 1e-6)
    return int(2 ** max(3, math.ceil(math.log2(need))))


def equivalent_face(em: EnvMap) -> int:
    """Cube face of as many valid texels as ``em``."""
    return int(math.sqrt(float(np.count_nonzero(em.valid)) / 6.0))


def _map_frame(env: Env, *vecs: F64) -> list[F64]:
    lv0 = env.chain.levels[0]
    return [env._to_map(lv0, v) for v in vecs]


def _chain_reader(model: str):
    """The chain's full-sphere Phong lobe at ``n(h)`` of ``model`` (Blinn–Phong: ``h/4``)."""
    phong_n = SPECULAR_MODELS.get(model).phong_n

    def spec(env: Env, n: F64, e: F64, h: F64, vis: F64 | None) -> F64:
        r = 2.0 * np.einsum("ij,ij->i", n, e)[:, None] * n - e
        return env.specular(r, phong_n(h), n, vis)

    return spec


def _phong_gated(env: Env, n: F64, e: F64, h: F64, vis: F64 | None) -> F64:
    """The chain's Phong lobe less its part below the horizon
    (:func:`~envmap.shading.lobe_quadrature.phong_below_horizon` of the residual, per
    distinct exponent); the chain's suns are already gated."""
    from .lobe_quadrature import phong_below_horizon

    r = 2.0 * np.einsum("ij,ij->i", n, e)[:, None] * n - e
    out = env.specular(r, h, n, vis)
    rm, nm = _map_frame(env, r, n)
    for hv in np.unique(h):
        sel = np.flatnonzero(h == hv)
        below = phong_below_horizon(env.residual_reader(hv), rm[sel], nm[sel], float(hv))
        out[sel] -= env.scale * below[:, :3]
    return np.maximum(out, 0.0)


def _blinn_exact(env: Env, n: F64, e: F64, h: F64, vis: F64 | None) -> F64:
    """``S(h) (1/π) ∫_{N·ω>0} L (N·H)ʰ dω`` of the residual
    (:func:`~envmap.shading.lobe_quadrature.blinn_gated`) plus the chain's suns over
    their caps (:func:`~envmap.shading.lobe_quadrature.blinn_sun`, shadowed by ``vis``)."""
    from .lobe_quadrature import blinn_gated, blinn_sun
    from .materials import blinn_scale

    nm, em_ = _map_frame(env, n, e)
    suns = env.chain.suns if env.sun_in_chain else ()
    out = np.zeros((len(n), 3))
    for hv in np.unique(h):
        sel = np.flatnonzero(h == hv)
        val = blinn_gated(env.residual_reader(hv / 4.0), nm[sel], em_[sel], float(hv))[:, :3]
        for sun in suns:
            w = blinn_sun(nm[sel], em_[sel], float(hv), np.asarray(sun.direction),
                          sun.solid_angle)  # fmt: skip
            if vis is not None:
                w = w * np.asarray(vis, dtype=np.float64)[sel]
            val += w[:, None] * np.asarray(sun.radiance, dtype=np.float64)[:3]
        out[sel] = env.scale * float(blinn_scale(hv)) * val
    return out


@dataclass(frozen=True)
class SpecularIntegral:
    """How :meth:`Environment.model_specular` integrates: ``models`` maps each
    :data:`~envmap.shading.materials.SPECULAR_MODELS` name to its function;
    ``reads_residual``: whether it reads the map less the chain's suns."""

    models: dict[str, Any]
    reads_residual: bool


#: the specular integrals of :class:`Environment` (module doc of :mod:`lobe_quadrature`)
SPECULAR_INTEGRALS: Registry[SpecularIntegral] = Registry("specular integral")
SPECULAR_INTEGRALS.add(
    "exact", SpecularIntegral({"phong": _phong_gated, "blinn_phong": _blinn_exact}, True)
)
SPECULAR_INTEGRALS.add(
    "chain",
    SpecularIntegral(
        {"phong": _chain_reader("phong"), "blinn_phong": _chain_reader("blinn_phong")}, False
    ),
)
