"""Prefilter methods per mip level: time vs error against brute (issue 5).

Run::

    uv run python benchmarks/bench_prefilter.py            # input cube 6×64², 6 levels
    uv run python benchmarks/bench_prefilter.py --quick    # input cube 6×32², 4 levels
    uv run python benchmarks/bench_prefilter.py --size 128 --levels 7 --repeats 7

For every level of a §3.5 Phong chain and every method of
``envmap.prefilter.PREFILTER_METHODS`` (brute, spatial, sh, fis, auto, …): the median time of the
level (each filtered from the source ``build_mipchain`` uses) and the relative RMSE of
luminance against ``prefilter_brute`` of the full input; the planner's choice is marked
(``**chosen**`` in the table, a ring on the chart).  Source: the analytic probe
(``probes_synth.DEFAULT_PROBE``: sky, 3° sun of radiance 60, six patches).

Output: a Markdown table on stdout, ``<out>/bench_prefilter.json`` (machine info, every
run time) and ``<out>/bench_prefilter.png`` (log-log time vs error, Pareto front).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import command_line, machine_info, machine_summary, now_iso, write_json  # noqa: E402

from envmap.bench.core import Config  # noqa: E402
from envmap.bench.prefilter import chart_and_table, prefilter_levels, source_probe  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="input cube 32, 4 levels")
    ap.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)  # smoke test
    ap.add_argument("--size", type=int, default=None, help="input cube face size (default 64)")
    ap.add_argument("--levels", type=int, default=None, help="chain levels (default 6)")
    ap.add_argument("--repeats", type=int, default=None, help="timed runs (default 5)")
    ap.add_argument("--out", default="bench_out", help="output folder (default bench_out)")
    ap.add_argument("--no-chart", action="store_true", help="skip the PNG chart")
    args = ap.parse_args(argv)
    size = args.size or (8 if args.tiny else 32 if args.quick else 64)
    levels = args.levels or (3 if args.tiny else 4 if args.quick else 6)
    repeats = args.repeats or (1 if args.tiny else 5)
    if size < 2 or levels < 1 or repeats < 1:
        ap.error("--size must be ≥ 2, --levels and --repeats ≥ 1")
    cfg = Config(repeats=repeats)
    info = machine_info()
    print(f"# prefilter methods per level vs brute (input cube 6×{size}², {levels} levels)")
    print(machine_summary(info))
    t0 = time.perf_counter()
    rows = prefilter_levels(source_probe(size), max(1, size // 2), levels, cfg)
    chart, table = chart_and_table(
        rows, "bench_prefilter", f"prefilter levels (input cube {size}, N0={size // 2})"
    )
    print(table)
    out = Path(args.out)
    path = write_json(
        out / "bench_prefilter.json",
        {
            "benchmark": "prefilter",
            "date": now_iso(),
            "command_line": command_line(),
            "args": vars(args),
            "machine": info,
            "results": rows,
            "total_seconds": time.perf_counter() - t0,
        },
    )
    if not args.no_chart:
        from envmap.bench.report import _draw
        from envmap.hdr.atomic import _write_atomically

        png = str(out / "bench_prefilter.png")
        _write_atomically([(png, lambda tmp: _draw(chart, tmp))])
    print(f"\nwrote {path} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
