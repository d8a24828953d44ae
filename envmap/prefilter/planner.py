"""The ``auto`` prefilter method: per level, the cheapest method predicted to meet a
tolerance ("model no more than the scene needs").

For a level with Phong exponent ``n`` the candidates are

* ``sh`` with the smallest order whose dropped bands all have ``|â_l(n)| < tol``
  (docs/conventions.md §4.5) — allowed up to order 24; cost ≈ ``(L+1)² (S + T)`` (×25 for a
  source that is not a lat-long: no separable projection);
* ``spatial`` with cut-off ``ε = tol / 10`` (§3.4; its error is bounded by the dropped
  lobe mass ``ε^{(n+1)/n}``) — cost ≈ ``30 × T × S × Ω_cone / 4π`` (a sparse-kernel
  entry costs ~30 dense multiply-adds), plus ``20 S log2 S`` for the KD-tree;
* ``brute`` (:func:`~envmap.prefilter.prefilter_brute`, exact) — cost ≈
  ``T · S · (C + 20)``; it wins only for a handful of targets (the 1×1 faces);
* ``cube`` (cube → cube with an even target face size only) — the cut-off discrete
  integral with the cube's 24-fold rotational symmetry
  (:func:`~envmap.prefilter.cubesym.prefilter_cube`, ε = min(tolerance/100, 1e-5)):
  cost ≈ ``T · K · (0.2 C + 20/24)`` with ``K`` the source texels in a tile's cone
  (the weights are computed for T/24 targets, ~20 units each; the application is a
  BLAS product over the 24 rotated copies, ~0.2 units per multiply-add);

(``S``, ``T``: source and target texels, ``C`` channels).  The cheapest is used and the
choice, its cost estimate and its predicted error go into the level's provenance.  The prediction
for ``sh`` is the band criterion, not a bound: environments with a very bright, compact
sun ring beyond it — extract the sun first (:func:`envmap.prefilter.extract_sun`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..envmap import EnvMap
from ..registry import Registry
from .lobes import phong_cutoff
from .shfilter import prefilter_sh, sh_order_for
from .spatial import prefilter_spatial

MAX_SH_ORDER = 24
DEFAULT_TOLERANCE = 1e-3
#: cost of one sparse-kernel entry relative to one BLAS multiply-add (measured here: the
#: cKDTree pairs + CSR assembly cost ~30× a dense SH multiply-add per element)
SPATIAL_ENTRY_COST = 30.0
#: cost of one SH coefficient × texel when the source is not a lat-long (basis evaluated
#: per texel: measured ~30 ns, like one brute pair at ~23 units)
SH_UNIT_OTHER = 25.0


@dataclass(frozen=True)
class Plan:
    """The method chosen for one level, with its cost estimate and predicted error."""

    method: str
    cost: float
    predicted_error: float
    sh_order: int | None = None
    eps: float | None = None


def plan_level(
    lobe_exponent: float,
    src_texels: int,
    dst_texels: int,
    tolerance: float,
    *,
    cube: bool = False,
    channels: int = 3,
    sh_unit: float = 1.0,
) -> Plan:
    """Choose the cheapest method predicted to meet ``tolerance`` for the Phong lobe
    exponent ``n = lobe_exponent``
    (``cube``: the level is cube → cube with an even face size, so ``cube`` is a
    candidate; ``sh_unit``: cost of one SH coefficient × texel in these units — 1 for
    a lat-long source, whose projection is separable, :data:`SH_UNIT_OTHER` else)."""
    n = float(lobe_exponent)
    plans = []
    if cube:
        ceps = min(tolerance / 100.0, 1e-5)
        theta = min(math.pi, float(phong_cutoff(n, ceps)) * 1.5)  # tile dilation ≲ 1.5×
        k = max(1.0, src_texels * (1.0 - math.cos(theta)) / 2.0)
        plans.append(
            Plan(
                "cube",
                dst_texels * k * (0.2 * channels + 20.0 / 24.0),
                ceps ** ((n + 1) / max(n, 1e-9)),
                eps=ceps,
            )
        )
    order = sh_order_for(n, tolerance)
    if order <= MAX_SH_ORDER:
        plans.append(
            Plan(
                "sh",
                sh_unit * (order + 1) ** 2 * (src_texels + dst_texels),
                tolerance,
                sh_order=order,
            )
        )
    eps = tolerance / 10.0
    theta = float(phong_cutoff(n, eps))
    cone = src_texels * (1.0 - math.cos(theta)) / 2.0  # texels inside the cut-off cone
    build = 20.0 * src_texels * math.log2(max(src_texels, 2))  # the KD-tree and CSR set-up
    plans.append(
        Plan(
            "spatial",
            SPATIAL_ENTRY_COST * dst_texels * max(cone, 1.0) + build,
            eps ** ((n + 1) / max(n, 1e-9)),
            eps=eps,
        )
    )
    # the dense reference itself: ~20 units per weight (log, exp) + C multiply-adds
    plans.append(Plan("brute", dst_texels * src_texels * (channels + 20.0), 0.0))
    return min(plans, key=lambda p: p.cost)


def _run_cube(src: EnvMap, n: float, proj, size: int, plan: Plan, tolerance: float) -> EnvMap:
    from .cubesym import prefilter_cube

    return prefilter_cube(src, n, size, eps=plan.eps)


def _run_brute(src: EnvMap, n: float, proj, size: int, plan: Plan, tolerance: float) -> EnvMap:
    from .brute import prefilter_brute

    return prefilter_brute(src, n, proj, size)


def _run_sh(src: EnvMap, n: float, proj, size: int, plan: Plan, tolerance: float) -> EnvMap:
    return prefilter_sh(src, n, proj, size, eps=tolerance, max_order=MAX_SH_ORDER)


def _run_spatial(src: EnvMap, n: float, proj, size: int, plan: Plan, tolerance: float) -> EnvMap:
    from .spatial import _equivalent_face_size

    full = _equivalent_face_size(src)  # the input itself (a lat-long's size is its height)
    return prefilter_spatial(src, n, proj, size, eps=plan.eps, source_size=full)


#: how a :class:`Plan` is carried out: method name → ``run(src, n, proj, size, plan, tol)``
PLAN_RUNNERS: Registry = Registry("plan runner")
PLAN_RUNNERS.add("cube", _run_cube)
PLAN_RUNNERS.add("brute", _run_brute)
PLAN_RUNNERS.add("sh", _run_sh)
PLAN_RUNNERS.add("spatial", _run_spatial)


def prefilter_auto(
    em: EnvMap, lobe_exponent: float, to, size: int, tolerance: float = DEFAULT_TOLERANCE
) -> EnvMap:
    """``P_n`` (``n = lobe_exponent``) of ``em`` on the ``to``/``size`` grid by the method
    :func:`plan_level` picks (see the module doc)."""
    from .. import projections

    src, n = em, float(lobe_exponent)
    proj = projections.get(to)
    dst_texels = int(proj.valid_mask(proj.shape(size)).sum())
    cube = src.projection.name == "cubemap" and proj.name == "cubemap" and size % 2 == 0
    plan = plan_level(
        n,
        int(src.valid.sum()),
        dst_texels,
        tolerance,
        cube=cube,
        channels=src.channels,
        sh_unit=1.0 if src.projection.name == "latlong" else SH_UNIT_OTHER,
    )
    out = PLAN_RUNNERS.get(plan.method)(src, n, proj, size, plan, tolerance)
    return out.add_provenance(
        f"auto: {plan.method} (cost ~{plan.cost:.3g}, predicted error {plan.predicted_error:.2g}"
        f", tolerance {tolerance:g})"
    )
