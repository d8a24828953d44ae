"""Section ``prefilter``: every level of a §3.5 Phong mip chain by every method of
:data:`envmap.prefilter.PREFILTER_METHODS` (brute, sh, fis, spatial, auto), time vs error against
``brute`` from the full-resolution source, with the planner's choice marked.

Each level is filtered from the source ``build_mipchain`` uses
(:func:`envmap.prefilter.mipchain.chain_source`: the full-resolution input cube), so
the times are those of a real chain build; the reference is ``prefilter_brute`` of the
same input at the level's exponent and size — the direct discrete integral
(docs/conventions.md §4.1).
"""

from __future__ import annotations

from typing import Any

from ..metrics import rel_rmse_luminance
from ..prefilter import PREFILTER_METHODS, get_lobe, prefilter_auto, prefilter_brute
from ..prefilter.mipchain import chain_source, level_material_exponent
from ..projections import get as _get_projection
from .core import SECTIONS, Chart, Config, SectionResult, md_table


def auto_choice(out) -> tuple[str, float]:
    """(method, predicted cost) ``prefilter_auto`` recorded in ``out``'s provenance."""
    import re

    for step in reversed(out.meta.get("provenance", ())):
        m = re.match(r"auto: (\w+) \(cost ~([0-9.eE+-]+)", step)
        if m:
            return m.group(1), float(m.group(2))
    raise ValueError("no 'auto:' provenance step")


def method_names() -> tuple[str, ...]:
    """Every registered prefilter method (brute, spatial, sh, fis, auto, … as added)."""
    return tuple(PREFILTER_METHODS.names())


#: the cube projection object (PREFILTER_METHODS take a Projection)
CUBE = _get_projection("cubemap")


def source_probe(size: int):
    """The analytic probe (sky, 3° sun of radiance 60, patches) as a cube map."""
    import probes_synth

    return probes_synth.render(probes_synth.DEFAULT_PROBE, "cubemap", size, samples_per_axis=3)


def prefilter_levels(
    em, n0: int, levels: int, cfg: Config, methods=None, lobe: str = "phong"
) -> list[dict[str, Any]]:
    """One row per (level, method): seconds, error vs brute, the planner's choice."""
    lob = get_lobe(lobe)
    rows = []
    for m in range(levels):
        h = level_material_exponent(m, levels)
        n = float(lob.conv(h))
        size = max(1, n0 >> m)
        src = chain_source(em, "brute", CUBE)  # every method: the full-resolution input
        ref = prefilter_brute(em, n, "cubemap", size)
        # the planner's choice, as prefilter_auto makes it (from its provenance)
        choice, cost = auto_choice(prefilter_auto(src, n, CUBE, size))
        for meth in methods or method_names():
            fn = PREFILTER_METHODS.get(meth)
            out = fn(src, n, CUBE, size)

            def call(fn=fn, src=src, n=n, size=size):
                return fn(src, n, CUBE, size)

            t = cfg.time(call, budget_s=6.0, cold=True)
            # brute keeps no cache: its cached time is its 1st-call time (not re-timed)
            warm = t if meth == "brute" else cfg.time(call, budget_s=3.0)
            rows.append(
                {
                    "level": m,
                    "material_exponent": h,
                    "phong_n": n,
                    "size": size,
                    "source_size": src.size,
                    "method": meth,
                    "time_s": t.median,
                    "runs": t.n,
                    "warm_s": warm.median,
                    "error": rel_rmse_luminance(out, ref),
                    "planner_choice": choice,
                    "planner_cost": cost,
                    "chosen": meth == choice,
                    "error_metric": "rel_rmse_luminance vs brute from the input cube",
                }
            )
    brute_t = {r["level"]: r["time_s"] for r in rows if r["method"] == "brute"}
    for r in rows:
        r["baseline"] = "brute (same level, same source)"
        r["baseline_s"] = brute_t.get(r["level"], float("nan"))
        r["ratio"] = r["time_s"] / r["baseline_s"]
    return rows


def chart_and_table(rows: list[dict[str, Any]], name: str, title: str) -> tuple[Chart, str]:
    """Time-vs-error chart (series = method, one point per level) and its table."""
    series: dict[str, list[tuple[float, float, str]]] = {}
    marked = []
    for r in rows:
        series.setdefault(r["method"], []).append((r["time_s"], r["error"], f"m{r['level']}"))
        if r["chosen"]:
            marked.append((r["time_s"], r["error"]))
    chart = Chart(
        name,
        title,
        "time per level [s]",
        "relative RMSE vs brute (input cube)",
        series,
        marked=tuple(marked),
        lines=True,
    )
    table = md_table(
        [
            "level",
            "n",
            "size",
            "method",
            "ms (1st call)",
            "ms (cached)",
            "× brute",
            "e_rel",
            "planner",
        ],
        [
            [
                r["level"],
                r["phong_n"],
                r["size"],
                r["method"],
                1e3 * r["time_s"],
                1e3 * r["warm_s"],
                r["ratio"],
                r["error"],
                "**chosen**" if r["chosen"] else "",
            ]
            for r in rows
        ],
    )
    return chart, table


@SECTIONS.register("prefilter")
def run(cfg: Config) -> SectionResult:
    res = SectionResult("prefilter")
    n_in = cfg.size(64, 8)
    n0 = max(2, n_in // 2)
    levels = 4 if cfg.quick else 6
    em = source_probe(n_in)
    rows = prefilter_levels(em, n0, levels, cfg)
    res.rows = rows
    chart, table = chart_and_table(
        rows,
        "prefilter_levels",
        f"Phong chain levels 0..{levels - 1} (N0={n0}, input cube {n_in}); ring = planner",
    )
    res.charts.append(chart)
    res.tables.append(table)
    res.notes.append(
        "1st call: every envmap cache emptied before each run (the spatial method's sparse "
        "kernel, texel tables); cached: the same call again (a batch over probes of one "
        "size reuses the kernel).  × brute is on 1st-call times."
    )
    res.notes.append(
        "brute's own error is that of the reduced source (0 where the level uses the "
        "input itself; such points are off the log chart)."
    )
    return res
