"""The whole benchmark suite — a thin script over ``envmap bench`` (:mod:`envmap.bench`).

Run::

    uv run python benchmarks/bench_suite.py            # full run (≤ 20 min on 2 cores)
    uv run python benchmarks/bench_suite.py --quick    # ≤ 2 min
    uv run python benchmarks/bench_suite.py --out DIR --sections prefilter,planner

Writes ``bench.json`` (every measurement, machine info), ``bench.csv``, ``bench.md``
and PNG charts into ``--out`` (default ``bench_out``).
"""

from __future__ import annotations

import sys

from envmap.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", *sys.argv[1:]]))
