"""What a batch is: :class:`BatchSpec`, from a SPEC.toml file or from keyword values.

SPEC.toml (``docs/batch.md`` has the full reference)::

    step = "convert"                  # convert | prefilter | irradiance | preview
    inputs = ["probes/*.exr"]         # globs (``**`` recursive), relative to this file
    out = "out/cubes"                 # output folder, relative to this file
    jobs = 4                          # worker processes (default: the CPU count)
    max_memory = "8GiB"               # memory budget (default 75 % of physical memory)
    # dask = "tcp://scheduler:8786"   # or "local"; default: a local process pool
    # report = "out/cubes/report.json"

    [read]                            # how every input is read (envmap.load)
    from = "latlong"
    nonfinite = "repair"

    [options]                         # the step's options
    to = "cubemap"
    size = 256
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..errors import UsageError
from .steps import STEPS, parse_options

__all__ = ["REPORT_NAME", "BatchSpec", "default_jobs", "default_max_memory", "parse_memory"]

REPORT_NAME = "envmap_batch_report.json"
_READ_KEYS = ("source", "convention", "nonfinite", "negative", "max_pixels", "ldr_fallback")
_TOP_KEYS = (
    "step",
    "inputs",
    "out",
    "jobs",
    "max_memory",
    "dask",
    "force",
    "report",
    "read",
    "options",
)
_UNITS = {
    "": 1,
    "b": 1,
    "k": 10**3,
    "kb": 10**3,
    "m": 10**6,
    "mb": 10**6,
    "g": 10**9,
    "gb": 10**9,
    "t": 10**12,
    "tb": 10**12,
    "kib": 2**10,
    "mib": 2**20,
    "gib": 2**30,
    "tib": 2**40,
}


def parse_memory(value: Any) -> int:
    """Bytes from ``8GiB``, ``500MB``, ``2e9`` or an integer."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        n = float(value)
    else:
        m = re.fullmatch(r"\s*([0-9.eE+]+)\s*([A-Za-z]*)\s*", str(value))
        if not m or m.group(2).lower() not in _UNITS:
            raise UsageError(f"bad memory size {value!r} (e.g. 8GiB, 500MB, 2000000000)")
        try:
            n = float(m.group(1)) * _UNITS[m.group(2).lower()]
        except ValueError:
            raise UsageError(f"bad memory size {value!r}") from None
    if not n > 0:
        raise UsageError(f"memory budget must be > 0, got {value!r}")
    return int(n)


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_max_memory() -> int:
    """75 % of the physical memory (the budget when none is given)."""
    try:
        return int(0.75 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def _has_magic(p: str) -> bool:
    return glob.has_magic(p)


def expand_inputs(patterns: Sequence[str], base: str = "") -> list[str]:
    """Sorted, de-duplicated files matching ``patterns``; a pattern without wildcards
    is kept even when it does not exist or is a folder (the job then fails with "no such
    file" / "not a regular file").  Folders a wildcard matches are left out with a
    logged warning naming them."""
    out: list[str] = []
    seen: set[str] = set()
    folders: list[str] = []
    for pat in patterns:
        full = os.path.join(base, os.path.expanduser(str(pat))) if base else str(pat)
        magic = _has_magic(full)
        hits = sorted(glob.glob(full, recursive=True)) if magic else [full]
        for h in hits:
            if magic and os.path.isdir(h):
                folders.append(h)
                continue
            key = os.path.normpath(os.path.abspath(h))
            if key not in seen:
                seen.add(key)
                out.append(h)
    if folders:
        import logging

        more = f" and {len(folders) - 3} more" if len(folders) > 3 else ""
        logging.getLogger("envmap").warning(
            "batch: leaving out %d folder(s) the inputs match: %s%s",
            len(folders),
            ", ".join(folders[:3]),
            more,
        )
    return out


@dataclass(frozen=True)
class BatchSpec:
    """A batch: one step over many inputs into one output folder.

    Attributes
    ----------
    step : str
        Registry name in :data:`envmap.batch.steps.STEPS`.
    inputs : tuple of str
        Input files (already expanded from globs).
    out : str
        Output folder (created if missing); outputs get deterministic names.
    options : mapping
        The step's options, resolved (defaults filled in).
    read : mapping
        Read options: ``source`` (projection), ``convention``, ``nonfinite``,
        ``negative``, ``max_pixels``, ``ldr_fallback``; ``None`` values are not passed
        to the reader.
    jobs : int
        Concurrent jobs (process-pool workers); 0 runs in this process.
    max_memory : int
        Budget in bytes for the predicted footprints of concurrent jobs.
    dask : str or None
        ``"local"`` or a scheduler address: run on Dask distributed.
    force : bool
        Redo jobs even when their outputs are up to date.
    report : str
        Path of the JSON report.
    """

    step: str
    inputs: tuple[str, ...]
    out: str
    options: Mapping[str, Any] = field(default_factory=dict)
    read: Mapping[str, Any] = field(default_factory=dict)
    jobs: int = 0
    max_memory: int = 0
    dask: str | None = None
    force: bool = False
    report: str = ""

    @classmethod
    def create(
        cls,
        step: str,
        inputs: Sequence[str],
        out: str,
        options: Mapping[str, Any] | None = None,
        read: Mapping[str, Any] | None = None,
        *,
        jobs: int | None = None,
        max_memory: Any = None,
        dask: str | None = None,
        force: bool = False,
        report: str | None = None,
        base: str = "",
    ) -> BatchSpec:
        """Validate and resolve everything (globs, step options, memory sizes).

        Raises
        ------
        UsageError
            Unknown step or option, bad value, no inputs.
        """
        st = STEPS.get(step)
        opts = parse_options(st, options or {})
        rd = {k: None for k in _READ_KEYS}
        for k, v in (read or {}).items():
            key = {"from": "source", "projection": "source"}.get(k, str(k).replace("-", "_"))
            if key not in rd:
                raise UsageError(
                    f"batch: unknown read option {k!r} (valid: {', '.join(_READ_KEYS)})"
                )
            rd[key] = v
        if rd["source"] is not None:
            from .. import projections

            rd["source"] = projections.PROJECTIONS.canonical(str(rd["source"]))
        if rd["convention"] is not None:
            from ..conventions import CONVENTIONS

            rd["convention"] = CONVENTIONS.canonical(str(rd["convention"]))
        for k, reg in (("nonfinite", "NONFINITE_POLICIES"), ("negative", "NEGATIVE_POLICIES")):
            if rd[k] is not None:
                from ..hdr import policy

                rd[k] = getattr(policy, reg).canonical(str(rd[k]))
        if rd["max_pixels"] is not None:
            rd["max_pixels"] = int(rd["max_pixels"])
        if rd["ldr_fallback"] is not None:
            rd["ldr_fallback"] = bool(rd["ldr_fallback"])
        files = expand_inputs([inputs] if isinstance(inputs, str) else list(inputs), base)
        if not files:
            raise UsageError(f"batch {st.name}: no input files match {list(inputs)}")
        n_jobs = default_jobs() if jobs is None else int(jobs)
        if n_jobs < 0:
            raise UsageError(f"batch: jobs must be ≥ 0, got {n_jobs}")
        out_dir = os.path.join(base, os.path.expanduser(str(out))) if base else str(out)
        rep = report if report is not None else os.path.join(out_dir, REPORT_NAME)
        if base and report is not None and not os.path.isabs(rep):
            rep = os.path.join(base, rep)
        mem = default_max_memory() if max_memory is None else parse_memory(max_memory)
        return cls(st.name, tuple(files), out_dir, opts, rd, n_jobs, mem, dask, bool(force), rep)

    @classmethod
    def from_toml(cls, path: str, **overrides: Any) -> BatchSpec:
        """Read a SPEC.toml (paths relative to its folder); ``overrides`` (not ``None``)
        replace top-level keys (the CLI's ``--jobs``, ``--dask`` …)."""
        import tomllib

        try:
            with open(path, "rb") as f:
                doc = tomllib.load(f)
        except OSError as e:
            raise UsageError(f"{path}: cannot read the batch spec: {e.strerror or e}") from None
        except tomllib.TOMLDecodeError as e:
            raise UsageError(f"{path}: not valid TOML: {e}") from None
        unknown = sorted(set(doc) - set(_TOP_KEYS))
        if unknown:
            raise UsageError(
                f"{path}: unknown key(s) {', '.join(unknown)} (valid: {', '.join(_TOP_KEYS)})"
            )
        for k in ("step", "inputs", "out"):
            if k not in doc:
                raise UsageError(f"{path}: the batch spec needs {k!r}")
        for k, v in overrides.items():
            if v is not None:
                doc[k] = v
        force = bool(doc.pop("force", False))
        for k in ("read", "options"):
            if not isinstance(doc.get(k, {}), dict):
                raise UsageError(f"{path}: [{k}] must be a table")
        return cls.create(
            doc["step"],
            doc["inputs"],
            doc["out"],
            doc.get("options"),
            doc.get("read"),
            jobs=doc.get("jobs"),
            max_memory=doc.get("max_memory"),
            dask=doc.get("dask"),
            force=force,
            report=doc.get("report"),
            base=os.path.dirname(os.path.abspath(path)),
        )
