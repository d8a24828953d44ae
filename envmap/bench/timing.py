"""Timing and strict-JSON output of the benchmarks (medians after warm-ups)."""

from __future__ import annotations

import datetime as _dt
import gc
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np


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
