"""One batch job and the function that runs it in a worker: :func:`execute`.

:func:`execute` never raises for a bad input: it returns a :class:`Result` whose
``status`` is ``ok`` (outputs written), ``skipped`` (outputs complete and up to date,
nothing done) or ``failed`` (a one-line ``error`` naming the file and the problem; no
output left at any output name).  It is a plain module-level function of picklable
values, so process pools and Dask workers run it alike.
"""

from __future__ import annotations

import logging
import os
import time
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from ..errors import EnvmapError

__all__ = ["Job", "Result", "execute"]


@dataclass(frozen=True)
class Job:
    """Everything a worker needs (picklable).

    Attributes
    ----------
    index : int
        Position in the batch (the report keeps this order).
    input : str
        Input path.
    output : str
        Primary output path (``out_dir/name``).
    step : str
    options, read : mapping
    key : str
        :func:`~envmap.batch.manifest.params_key` of step, options and read options.
    force : bool
        Redo even when up to date.
    footprint : int
        Predicted bytes (:mod:`envmap.batch.footprint`); 0 when unknown.
    """

    index: int
    input: str
    output: str
    step: str
    options: Mapping[str, Any]
    read: Mapping[str, Any]
    key: str
    force: bool = False
    footprint: int = 0

    @property
    def out_dir(self) -> str:
        return os.path.dirname(self.output)

    @property
    def name(self) -> str:
        return os.path.basename(self.output)


@dataclass
class Result:
    """What the report says about one input (see ``docs/batch.md`` for the keys)."""

    input: str
    status: str
    outputs: list[str] = field(default_factory=list)
    time_s: float = 0.0
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    predicted_bytes: int = 0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def one_line(e: BaseException) -> str:
    """The one-line message of an exception (envmap's own, or described as internal)."""
    msg = " ".join(str(e).split())
    if isinstance(e, EnvmapError):
        return msg or type(e).__name__
    if isinstance(e, MemoryError):
        return "out of memory (lower --jobs or --max-memory, or use a smaller --size)"
    return f"internal error: {type(e).__name__}: {msg}"


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(" ".join(record.getMessage().split()))


def execute(job: Job) -> Result:
    """Run one job: check the manifest, run the step, record its outputs.

    Returns
    -------
    Result
        Never raises for errors of the input, the options or the output folder
        (``KeyboardInterrupt`` and ``SystemExit`` propagate).
    """
    from . import manifest
    from .steps import STEPS

    t0 = time.perf_counter()
    res = Result(job.input, "failed", predicted_bytes=job.footprint)
    handler = _Collect()
    log = logging.getLogger("envmap")
    log.addHandler(handler)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sha = manifest.file_sha256(job.input)
            done = (
                None if job.force else manifest.is_up_to_date(job.out_dir, job.name, sha, job.key)
            )
            if done is not None:
                res.status, res.outputs = "skipped", done
            else:
                step = STEPS.get(job.step)
                outs = [
                    os.fspath(p) for p in step.run(job.input, job.output, job.options, job.read)
                ]
                manifest.write_record(job.out_dir, job.name, job.input, sha, job.key, outs)
                res.status, res.outputs = "ok", outs
        res.warnings = [" ".join(str(w.message).split()) for w in caught] + handler.lines
    except Exception as e:  # every failure becomes one line in the report
        msg = one_line(e)
        res.error = msg if msg.startswith(job.input + ":") else f"{job.input}: {msg}"
        res.warnings = handler.lines
    finally:
        log.removeHandler(handler)
        res.time_s = round(time.perf_counter() - t0, 6)
    return res
