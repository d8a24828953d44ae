"""The benchmark suite behind ``envmap bench`` ("both speed and accuracy count").

Sections (registry :data:`SECTIONS`, run in this order): ``conversions``,
``prefilter``, ``irradiance``, ``shading``, ``planner``, ``scaling``, ``stability``.
Each measures time (median of ≥ 5 runs after a warm-up, also as a ratio to a baseline
timed in the same run) against error (docs/conventions.md §6 metrics vs probes_synth texel
averages, the reflectance integral or the ``brute`` reference) and returns rows,
charts (log-log, Pareto front) and Markdown tables; :func:`run_suite` runs them and
:func:`envmap.bench.report.write_outputs` writes ``bench.json``, ``bench.csv``,
``bench.md`` and the PNG charts.  Command: ``envmap bench [--quick] [--out DIR]``;
script: ``benchmarks/bench_suite.py``.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence
from typing import Any

from .core import SECTIONS, Chart, Config, SectionResult, pareto_front, power_law
from .machine import machine_info, machine_summary
from .timing import median_time, now_iso

#: section modules, imported (and so registered) in the order the suite runs them
ORDER = ("conversions", "prefilter", "irradiance", "shading", "planner", "scaling", "stability")
for _mod in ORDER:
    importlib.import_module(f".{_mod}", __name__)

#: run modes: name → (scale, repeats, quick)
MODES = {"full": (1.0, 5, False), "quick": (0.5, 3, True), "tiny": (0.125, 1, True)}


def run_suite(
    cfg: Config,
    sections: Sequence[str] | None = None,
    command_line: str = "",
    say: Callable[[str], None] | None = None,
) -> tuple[dict[str, Any], list[SectionResult]]:
    """Run ``sections`` (default all) → (JSON record, section results)."""
    names = [SECTIONS.canonical(s) for s in sections] if sections else SECTIONS.names()
    t0 = time.perf_counter()
    info = machine_info()
    results = []
    for name in names:
        if say:
            say(f"[bench] {name} …")
        t = time.perf_counter()
        r = SECTIONS.get(name)(cfg)
        r.name, r.seconds = name, time.perf_counter() - t
        results.append(r)
        if say:
            say(f"[bench] {name}: {len(r.rows)} measurements in {r.seconds:.1f} s")
    record = {
        "benchmark": "envmap suite",
        "date": now_iso(),
        "command_line": command_line,
        "config": {
            "scale": cfg.scale,
            "repeats": cfg.repeats,
            "quick": cfg.quick,
            "probes": list(cfg.probes),
        },
        "machine": info,
        "total_seconds": time.perf_counter() - t0,
        "sections": {
            r.name: {
                "seconds": r.seconds,
                "rows": r.rows,
                "notes": r.notes,
                "charts": [c.name for c in r.charts],
            }
            for r in results
        },
    }
    return record, results


__all__ = [
    "MODES",
    "SECTIONS",
    "Chart",
    "Config",
    "SectionResult",
    "machine_info",
    "machine_summary",
    "median_time",
    "pareto_front",
    "power_law",
    "run_suite",
]
