"""Shared helpers of the benchmark scripts: machine info, timing, JSON output.

Not part of the ``envmap`` package; the scripts put this folder on ``sys.path``
(``uv run python benchmarks/bench_*.py``).
"""

from __future__ import annotations

import datetime as _dt
import gc
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np


# ------------------------------------------------------------------------------------
# machine information
# ------------------------------------------------------------------------------------
def cpu_model() -> str:
    """CPU model name from /proc/cpuinfo (``platform.processor()`` elsewhere)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _usable_cores() -> int | None:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def _numpy_blas() -> Any:
    """BLAS numpy uses: threadpoolctl's view if installed, else numpy's build config."""
    try:
        from threadpoolctl import threadpool_info

        info = [
            {
                k: d.get(k)
                for k in (
                    "internal_api",
                    "version",
                    "num_threads",
                    "threading_layer",
                    "architecture",
                    "filepath",
                )
            }
            for d in threadpool_info()
        ]
        return {"source": "threadpoolctl", "libraries": info}
    except ImportError:
        pass
    try:
        cfg = np.show_config(mode="dicts")  # numpy ≥ 1.26
        deps = (cfg or {}).get("Build Dependencies", {})
        blas = deps.get("blas", {})
        return {
            "source": "numpy.show_config",
            "name": blas.get("name"),
            "version": blas.get("version"),
            "configuration": blas.get("openblas configuration"),
        }
    except Exception as exc:  # noqa: BLE001 - informational only
        return {"source": "unavailable", "error": repr(exc)}


def _opencv_info() -> dict[str, Any]:
    try:
        import cv2
    except ImportError:
        return {"version": None}
    out: dict[str, Any] = {
        "version": cv2.__version__,
        "threads": cv2.getNumThreads(),
        "optimized": bool(cv2.useOptimized()),
    }
    for line in cv2.getBuildInformation().splitlines():
        s = line.strip()
        for key, name in (
            ("Baseline:", "simd_baseline"),
            ("Dispatched code generation:", "simd_dispatched"),
            ("Parallel framework:", "parallel_framework"),
        ):
            if s.startswith(key):
                out[name] = s[len(key) :].strip()
    return out


def _git_revision(root: Path) -> dict[str, Any]:
    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        rev = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
        return {"commit": rev, "dirty": bool(dirty)}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def machine_info() -> dict[str, Any]:
    """CPU, cores, Python / numpy / OpenCV / envmap versions, BLAS, load, git revision."""
    try:
        import envmap

        envmap_version = envmap.__version__
    except ImportError:
        envmap_version = None
    try:
        load = os.getloadavg()
    except (AttributeError, OSError):
        load = None
    return {
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "usable_cores": _usable_cores(),
        "machine": platform.machine(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numpy_blas": _numpy_blas(),
        "opencv": _opencv_info(),
        "envmap": envmap_version,
        "loadavg_at_start": load,
        "git": _git_revision(Path(__file__).resolve().parent.parent),
    }


def machine_summary(info: dict[str, Any]) -> str:
    """One-paragraph human-readable form of :func:`machine_info`."""
    blas = info.get("numpy_blas") or {}
    if blas.get("source") == "threadpoolctl":
        libs = blas.get("libraries") or []
        blas_s = (
            ", ".join(
                f"{d.get('internal_api')} {d.get('version')} ({d.get('num_threads')} threads)"
                for d in libs
            )
            or "none loaded"
        )
    else:
        blas_s = f"{blas.get('name')} {blas.get('version')}"
    cv = info.get("opencv") or {}
    load = info.get("loadavg_at_start")
    load_s = "n/a" if load is None else " ".join(f"{x:.2f}" for x in load)
    git = info.get("git") or {}
    return (
        f"CPU: {info['cpu_model']} — {info['usable_cores'] or info['cpu_count']} usable cores "
        f"({info['cpu_count']} online); load avg {load_s}\n"
        f"Python {info['python']}, numpy {info['numpy']} (BLAS: {blas_s}), "
        f"OpenCV {cv.get('version')} ({cv.get('threads')} threads, "
        f"{cv.get('parallel_framework', '?')}), envmap {info['envmap']} "
        f"(git {git.get('commit')}{'+dirty' if git.get('dirty') else ''})"
    )


# ------------------------------------------------------------------------------------
# timing
# ------------------------------------------------------------------------------------
@dataclass
class Timing:
    """Wall-clock timings (seconds) of repeated calls."""

    times: list[float] = field(default_factory=list)
    warmup: int = 0
    truncated: bool = False  # stopped before ``repeats`` because of ``budget_s``

    @property
    def n(self) -> int:
        return len(self.times)

    @property
    def median(self) -> float:
        return float(np.median(self.times)) if self.times else float("nan")

    @property
    def median_ms(self) -> float:
        return 1e3 * self.median

    def as_dict(self) -> dict[str, Any]:
        t = np.asarray(self.times) * 1e3
        return {
            "median_ms": self.median_ms,
            "min_ms": float(t.min()) if t.size else None,
            "max_ms": float(t.max()) if t.size else None,
            "runs": self.n,
            "warmup": self.warmup,
            "truncated_by_budget": self.truncated,
            "times_ms": [float(x) for x in t],
        }


def median_time(
    fn: Callable[..., Any],
    repeats: int,
    warmup: int = 1,
    setup: Callable[[], Any] | None = None,
    budget_s: float | None = None,
    min_runs: int = 3,
) -> Timing:
    """Time ``fn`` ``repeats`` times with :func:`time.perf_counter` after ``warmup`` untimed
    calls; the result's ``median`` is the statistic to quote.

    ``setup``, if given, runs untimed before every call (warm-ups included) and its
    return value is passed to ``fn``.  ``budget_s`` stops early, after at least
    ``min_runs`` timed runs, once the timed runs have taken that long in total — for
    very slow calls; the result then has ``truncated=True`` and fewer runs.
    """

    def one() -> float:
        arg = setup() if setup is not None else None
        gc.collect()
        t0 = time.perf_counter()
        if setup is not None:
            fn(arg)
        else:
            fn()
        return time.perf_counter() - t0

    for _ in range(max(0, warmup)):
        one()
    res = Timing(warmup=max(0, warmup))
    for _ in range(max(1, repeats)):
        res.times.append(one())
        if (
            budget_s is not None
            and res.n >= min_runs
            and res.n < repeats
            and sum(res.times) >= budget_s
        ):
            res.truncated = True
            break
    return res


# ------------------------------------------------------------------------------------
# output
# ------------------------------------------------------------------------------------
def _jsonable(o: Any) -> Any:
    if is_dataclass(o) and not isinstance(o, type):
        return asdict(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, (set, frozenset, tuple)):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _clean_floats(o: Any) -> Any:
    """NaN / ±inf → None (strict JSON)."""
    if isinstance(o, float) and not np.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _clean_floats(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean_floats(v) for v in o]
    return o


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented strict JSON (numpy values converted), creating parents;
    atomic (temporary file + rename).  Returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(
        _clean_floats(json.loads(json.dumps(obj, default=_jsonable))),
        indent=2,
        allow_nan=False,
        ensure_ascii=False,
    )
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, p)
    return p


def now_iso() -> str:
    """Local date and time with UTC offset, ISO 8601 (seconds)."""
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def command_line() -> str:
    """The command line that ran this script (for the JSON record)."""
    return " ".join([Path(sys.executable).name] + sys.argv)
