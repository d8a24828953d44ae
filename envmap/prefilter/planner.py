"""The ``auto`` prefilter method: per level, the cheapest method predicted to meet a
tolerance ("model no more than the scene needs").

For a level with Phong exponent ``n`` the candidates are

* ``sh`` with the smallest order whose dropped bands all have ``|â_l(n)| < tol``
  (CONVENTIONS §4.5) — allowed up to order 24; cost ≈ ``(L+1)² (S + T)``;
* ``spatial`` with cut-off ``ε = tol / 10`` (§3.4; its error is bounded by the dropped
  lobe mass ``ε^{(n+1)/n}``) — cost ≈ ``30 × T × S × Ω_cone / 4π`` (a sparse-kernel
  entry costs ~30 dense multiply-adds);

(``S``, ``T``: source and target texels).  The cheaper one is used and the choice, its
cost estimate and its predicted error go into the level's provenance.  The prediction
for ``sh`` is the band criterion, not a bound: environments with a very bright, compact
sun ring beyond it — extract the sun first (:func:`envmap.prefilter.extract_sun`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..envmap import EnvMap
from .lobes import phong_cutoff
from .shfilter import prefilter_sh, sh_order_for
from .spatial import prefilter_spatial

MAX_SH_ORDER = 24
DEFAULT_TOLERANCE = 1e-3
#: cost of one sparse-kernel entry relative to one BLAS multiply-add (measured here: the
#: cKDTree pairs + CSR assembly cost ~30× a dense SH multiply-add per element)
SPATIAL_ENTRY_COST = 30.0


@dataclass(frozen=True)
class Plan:
    """The method chosen for one level, with its cost estimate and predicted error."""

    method: str
    cost: float
    predicted_error: float
    sh_order: int | None = None
    eps: float | None = None


def plan_level(n: float, src_texels: int, dst_texels: int, tolerance: float) -> Plan:
    """Choose the cheapest method predicted to meet ``tolerance`` for exponent ``n``."""
    plans = []
    order = sh_order_for(n, tolerance)
    if order <= MAX_SH_ORDER:
        plans.append(
            Plan("sh", (order + 1) ** 2 * (src_texels + dst_texels), tolerance, sh_order=order)
        )
    eps = tolerance / 10.0
    theta = float(phong_cutoff(n, eps))
    cone = src_texels * (1.0 - math.cos(theta)) / 2.0  # texels inside the cut-off cone
    plans.append(
        Plan("spatial", dst_texels * max(cone, 1.0), eps ** ((n + 1) / max(n, 1e-9)), eps=eps)
    )
    return min(plans, key=lambda p: p.cost)


def prefilter_auto(
    src: EnvMap, n: float, projection, size: int, tolerance: float = DEFAULT_TOLERANCE
) -> EnvMap:
    """``P_n`` by the method :func:`plan_level` picks (see the module doc)."""
    from .. import projections

    proj = projections.get(projection)
    dst_texels = int(proj.valid_mask(proj.shape(size)).sum())
    plan = plan_level(n, int(src.valid.sum()), dst_texels, tolerance)
    if plan.method == "sh":
        out = prefilter_sh(src, n, proj, size, eps=tolerance, max_order=MAX_SH_ORDER)
    else:
        out = prefilter_spatial(src, n, proj, size, eps=plan.eps, source_size=src.size)
    return out.add_provenance(
        f"auto: {plan.method} (cost ~{plan.cost:.3g}, predicted error {plan.predicted_error:.2g}"
        f", tolerance {tolerance:g})"
    )
