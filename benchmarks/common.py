"""Shared helpers of the benchmark scripts: machine info, timing, JSON output.

The implementation lives in the package (:mod:`envmap.bench.machine`,
:mod:`envmap.bench.timing`) so that ``envmap bench`` can use it from an installed
wheel; this module re-exports it for the scripts, which put this folder on
``sys.path`` (``uv run python benchmarks/bench_*.py``).
"""

from __future__ import annotations

import argparse

from envmap.bench.machine import (
    cpu_model,
    library_versions,
    machine_info,
    machine_summary,
)
from envmap.bench.timing import (
    Timing,
    command_line,
    median_time,
    now_iso,
    write_json,
)


def quick_arguments(doc: str, argv: list[str] | None = None) -> argparse.Namespace:
    """The options of a script with a quick mode: ``--quick``, ``--repeats N`` (None:
    the script's default) and ``--out DIR`` (default ``bench_out``)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="bench_out")
    return ap.parse_args(argv)


__all__ = [
    "Timing",
    "command_line",
    "cpu_model",
    "library_versions",
    "machine_info",
    "machine_summary",
    "median_time",
    "now_iso",
    "quick_arguments",
    "write_json",
]
