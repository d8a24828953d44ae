"""The batch report: one JSON document, written atomically.

Keys (``docs/batch.md``): ``envmap`` (version), ``step``, ``options``, ``read``,
``out``, ``runner`` (``pool``, ``inline`` or ``dask``), ``jobs``, ``max_memory``,
``summary`` (counts of ``ok``, ``skipped``, ``failed``, ``interrupted`` and ``total``),
``wall_s`` and ``files``: per input, in input order, ``input``, ``status``,
``outputs``, ``time_s``, ``warnings``, ``error`` and ``predicted_bytes``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .job import Result

__all__ = ["STATUSES", "Report"]

STATUSES = ("ok", "skipped", "failed", "interrupted")


@dataclass(frozen=True)
class Report:
    """The outcome of a batch (``results`` in input order)."""

    spec: Any
    results: tuple[Result, ...]
    runner: str
    wall_s: float

    @property
    def summary(self) -> dict[str, int]:
        counts = {s: 0 for s in STATUSES}
        for r in self.results:
            counts[r.status] = counts.get(r.status, 0) + 1
        counts["total"] = len(self.results)
        return counts

    @property
    def ok(self) -> bool:
        """True when every input is ``ok`` or ``skipped``."""
        return all(r.status in ("ok", "skipped") for r in self.results)

    @property
    def exit_code(self) -> int:
        """0 all ok, 130 interrupted, 1 some failed."""
        if any(r.status == "interrupted" for r in self.results):
            return 130
        return 0 if self.ok else 1

    def failures(self) -> Sequence[Result]:
        return [r for r in self.results if r.status == "failed"]

    def to_json(self) -> dict[str, Any]:
        from .. import __version__

        s = self.spec
        return {
            "envmap": __version__,
            "step": s.step,
            "options": dict(s.options),
            "read": {k: v for k, v in s.read.items() if v is not None},
            "out": os.path.abspath(s.out),
            "runner": self.runner,
            "jobs": s.jobs,
            "max_memory": s.max_memory,
            "summary": self.summary,
            "wall_s": round(self.wall_s, 3),
            "files": [r.to_json() for r in self.results],
        }

    def write(self, path: str | None = None) -> str:
        """Write the report (default ``spec.report``) atomically; returns its path."""
        from ..hdr.atomic import _text_job, _write_atomically

        p = os.fspath(path or self.spec.report)
        os.makedirs(os.path.dirname(os.path.abspath(p)), exist_ok=True)
        text = json.dumps(self.to_json(), indent=2, ensure_ascii=False, default=str) + "\n"
        _write_atomically([(p, _text_job(text))])
        return p
