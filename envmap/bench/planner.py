"""Section ``planner``: "model no more than the scene needs" — the cost of a whole
Phong chain built level by level with ``prefilter_auto`` at a tolerance, against fixed
full-resolution settings (brute, order-24 SH, spatial ε = 1e-4, each from the input
cube at every level).

Error: the largest per-level relative RMSE of luminance against ``prefilter_brute``
of the input (docs/conventions.md §4.1, §6); time: the whole chain.
"""

from __future__ import annotations

from typing import Any

from ..metrics import rel_rmse_luminance
from ..prefilter import prefilter_auto, prefilter_brute, prefilter_sh, prefilter_spatial
from ..prefilter.mipchain import chain_source, level_material_exponent
from .core import SECTIONS, Chart, Config, SectionResult, md_table
from .prefilter import auto_choice, source_probe

TOLERANCES = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4)

#: fixed settings: name → level(em, n, size)
FIXED = {
    "brute (full source)": lambda em, n, size: prefilter_brute(em, n, "cubemap", size),
    "sh order ≤ 24 (full source)": lambda em, n, size: prefilter_sh(
        em, n, "cubemap", size, eps=1e-4, max_order=24
    ),
    "spatial ε=1e-4 (full source)": lambda em, n, size: prefilter_spatial(
        em, n, "cubemap", size, eps=1e-4, source_size=em.size
    ),
}


def chain_plan(em, n0: int, levels: int) -> list[tuple[float, int, Any]]:
    """(Phong n, target size, source cube) per level, as ``build_mipchain`` picks them."""
    src = chain_source(em, "auto", "cubemap")  # the full-resolution input, as the chain
    out = []
    for m in range(levels):
        n = float(level_material_exponent(m, levels))
        out.append((n, max(1, n0 >> m), src))
    return out


@SECTIONS.register("planner")
def run(cfg: Config) -> SectionResult:
    res = SectionResult("planner")
    n_in = cfg.size(64, 8)
    n0 = max(2, n_in // 2)
    levels = 4 if cfg.quick else 6
    em = source_probe(n_in)
    plan = chain_plan(em, n0, levels)
    refs = [prefilter_brute(em, n, "cubemap", size) for n, size, _ in plan]
    # brute on each level's own (reduced) source: isolates the method's error from the
    # chain's source reduction (build_mipchain's HWHM ≥ 4 texels rule)
    same = [r if src is em else prefilter_brute(src, n, "cubemap", size)
            for (n, size, src), r in zip(plan, refs, strict=True)]  # fmt: skip
    tols = TOLERANCES[::2] if cfg.quick else TOLERANCES
    table = []
    series: dict[str, list[tuple[float, float, str]]] = {}
    for tol in tols:

        def chain(tol: float = tol) -> list:
            return [prefilter_auto(src, n, "cubemap", size, tolerance=tol) for n, size, src in plan]

        outs = chain()
        t = cfg.time(chain, budget_s=10.0, cold=True)
        err = max(rel_rmse_luminance(o, r) for o, r in zip(outs, refs, strict=True))
        own = max(rel_rmse_luminance(o, r) for o, r in zip(outs, same, strict=True))
        choices = [auto_choice(o) for o in outs]  # what prefilter_auto did, per level
        picks = [c[0] for c in choices]
        cost = sum(c[1] for c in choices)
        res.rows.append(
            {
                "method": "auto",
                "tolerance": tol,
                "time_s": t.median,
                "runs": t.n,
                "error": err,
                "method_error": own,
                "picks": picks,
                "predicted_cost": cost,
            }
        )
        series.setdefault("auto (tolerance): vs brute of the input", []).append(
            (t.median, err, f"{tol:g}")
        )
        series.setdefault("auto (tolerance): vs brute of the same source", []).append(
            (t.median, own, f"{tol:g}")
        )
        table.append([f"auto tol={tol:g}", 1e3 * t.median, err, own, " ".join(picks), cost])
    for name, fn in FIXED.items():

        def chain_fixed(fn=fn) -> list:
            return [fn(em, n, size) for n, size, _ in plan]

        outs = chain_fixed()
        t = cfg.time(chain_fixed, budget_s=10.0, cold=True)
        err = max(rel_rmse_luminance(o, r) for o, r in zip(outs, refs, strict=True))
        res.rows.append(
            {"method": name, "time_s": t.median, "runs": t.n, "error": err, "method_error": err}
        )
        series[name] = [(t.median, max(err, 1e-7), "")]
        table.append([name, 1e3 * t.median, err, err, "", float("nan")])
    base = next(r["time_s"] for r in res.rows if r["method"] == "brute (full source)")
    for r in res.rows:
        r["baseline"] = "brute (full source) chain"
        r["baseline_s"] = base
        r["ratio"] = r["time_s"] / base
    for row, r in zip(table, res.rows, strict=True):
        row.insert(2, r["ratio"])
    res.tables.append(
        md_table(
            [
                "setting",
                "chain ms",
                "× brute",
                "max level e_rel",
                "vs same-source brute",
                "per-level picks",
                "pred. cost",
            ],
            table,
        )
    )
    res.charts.append(
        Chart(
            "planner_tolerance",
            f"chain of {levels} levels (N0={n0}, input cube {n_in}): "
            "auto at each tolerance vs fixed settings",
            "chain time [s]",
            "max per-level relative RMSE vs brute",
            series,
            lines=True,
        )
    )
    res.notes.append("brute (full source) is the reference itself: its error is shown as 1e-7.")
    res.notes.append(
        "max level e_rel: against brute of the input cube (what a user gets); vs same-source "
        "brute: against brute of the reduced source build_mipchain filters each level from "
        "(the method's own error).  The difference is the source reduction's error."
    )
    return res
