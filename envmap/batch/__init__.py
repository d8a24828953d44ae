"""Batch processing: one pipeline step over many files, safely and in parallel.

::

    from envmap.batch import BatchSpec, run_batch
    spec = BatchSpec.create("convert", ["probes/*.exr"], "out", {"to": "cubemap", "size": 64})
    report = run_batch(spec)          # also writes out/envmap_batch_report.json
    report.exit_code                  # 0 all ok (or up to date), 1 some failed

A process pool (``jobs``), a memory budget on predicted footprints (``max_memory``),
per-file error isolation, a resumable manifest (:mod:`envmap.batch.manifest`) and atomic
outputs; Dask distributed with ``dask="local"`` or a scheduler address.  See
``docs/batch.md``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports

if TYPE_CHECKING:  # the names the package exports, loaded on first use (below)
    from .footprint import Header, read_header
    from .job import Job, Result, execute
    from .report import Report
    from .runner import MemoryScheduler, plan_jobs, run_batch
    from .spec import BatchSpec, parse_memory
    from .steps import STEPS, Step

#: submodule → the names the package exports from it, loaded on first use: every
#: command's memory check reads ``envmap.batch.footprint`` and ``steps`` without
#: loading the pool, the jobs, the report and the spec (≈ 8 ms of each process; issue 18)
_EXPORTS = {
    "footprint": "Header read_header",
    "job": "Job Result execute",
    "report": "Report",
    "runner": "MemoryScheduler plan_jobs run_batch",
    "spec": "BatchSpec parse_memory",
    "steps": "STEPS Step",
}
_LAZY, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "STEPS",
    "BatchSpec",
    "Header",
    "Job",
    "MemoryScheduler",
    "Report",
    "Result",
    "Step",
    "execute",
    "parse_memory",
    "plan_jobs",
    "read_header",
    "run_batch",
]
