"""Frequency-space prefiltering of wide lobes: P_n by SH convolution (docs/conventions.md §4.5).

``P_n(R) = Σ_l â_l(n) Σ_m L_lm Y_lm(R)`` with the normalised Phong lobe's zonal
coefficients ``â_l(n) = (n + 1) I_l(n)`` (exact recurrence).  The band limit is chosen
from the lobe: every truncated band has ``|â_l(n)| < ε`` (exact coefficients), capped at
``max_order`` — above the cap the lobe is too narrow for SH (its truncation rings, as
around suns) and the spatial/brute methods should be used; the provenance records the
order and whether it was capped.
"""

from __future__ import annotations

import numpy as np

from .. import projections
from ..envmap import EnvMap
from .sh import sh_convolve_cos_power, sh_evaluate, sh_project


def sh_order_for(lobe_exponent: float, eps: float = 1e-3, limit: int = 256) -> int:
    """Smallest order ``L`` with ``|â_l(n)| < ε`` for every band ``l > L`` up to ``limit``
    (exact coefficients, §4.5 recurrence; ``n`` = ``lobe_exponent``, the Phong exponent
    of the normalised lobe).  The Gaussian estimate ``sqrt(−2 n ln ε)``
    is close for large n but far too small for wide lobes, whose â_l decay only
    polynomially (n = 1: â_l ~ l⁻²)."""
    from .sh import cos_power_integrals

    n = float(lobe_exponent)
    a = np.abs((n + 1.0) * cos_power_integrals(n, limit))
    big = np.flatnonzero(a >= eps)
    return max(2, int(big[-1]) if big.size else 0)


def prefilter_sh(
    em: EnvMap,
    lobe_exponent: float,
    to=None,
    size: int | None = None,
    *,
    eps: float = 1e-3,
    max_order: int = 24,
) -> EnvMap:
    """``P_n`` of ``em`` at the texel centres of ``to``/``size`` via SH.

    Parameters
    ----------
    em : EnvMap
    lobe_exponent : float
        Phong exponent of the normalised lobe.
    to, size
        Target projection and size (default: the source's).
    eps : float
        Band-limit tolerance on â_l (see the module doc).
    max_order : int
        Cap on the SH order (cost grows as order²·texels).
    """
    n = float(lobe_exponent)
    proj = projections.get(to if to is not None else em.projection)
    size = em.size if size is None else int(size)
    shape = proj.check_shape(proj.shape(size))
    want = sh_order_for(n, eps)
    order = min(want, max_order)
    sh = sh_convolve_cos_power(sh_project(em, order=order), n, normalized=True)
    dirs, valid = proj.texel_dirs(shape)
    flat = dirs.reshape(-1, 3)
    out = np.zeros((flat.shape[0], em.channels), dtype=np.float64)
    step = 1 << 15
    for i in range(0, flat.shape[0], step):
        out[i : i + step] = sh_evaluate(sh, flat[i : i + step])
    px = np.where(valid[..., None], out.reshape(shape + (em.channels,)), 0.0)
    capped = " (capped: lobe too narrow for SH)" if want > order else ""
    md = dict(em.meta)
    md["provenance"] = tuple(md.get("provenance", ())) + (
        f"prefilter_sh n={n:g} order={order}{capped}",
    )
    return EnvMap(px.astype(np.float32), proj, md)
