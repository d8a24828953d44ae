"""Shared helpers of the benchmark scripts: machine info, timing, JSON output.

The implementation lives in the package (:mod:`envmap.bench.machine`,
:mod:`envmap.bench.timing`) so that ``envmap bench`` can use it from an installed
wheel; this module re-exports it for the scripts, which put this folder on
``sys.path`` (``uv run python benchmarks/bench_*.py``).
"""

from __future__ import annotations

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

__all__ = [
    "Timing",
    "command_line",
    "cpu_model",
    "library_versions",
    "machine_info",
    "machine_summary",
    "median_time",
    "now_iso",
    "write_json",
]
