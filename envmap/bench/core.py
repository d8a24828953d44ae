"""The benchmark suite's building blocks: run configuration, section results, the
section registry and small numeric helpers (Pareto front, power-law fit)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..registry import Registry
from .timing import Timing, median_time


@dataclass(frozen=True)
class Config:
    """How big and how careful a run is.

    Attributes
    ----------
    scale : float
        Multiplies every image size of the full run (``1`` full, ``0.5`` quick, ``0.125``
        the smoke test's tiny run); sizes never go below a few texels.
    repeats : int
        Timed runs per measurement after one untimed warm-up (the median is quoted).
    quick : bool
        Fewer settings (fewer sizes, filters, exponents).
    probes : tuple of str
        Paths of real HDR probes for the irradiance section (may be empty).
    """

    scale: float = 1.0
    repeats: int = 5
    quick: bool = False
    probes: tuple[str, ...] = ()

    def size(self, full: int, minimum: int = 4) -> int:
        """``full × scale`` rounded down to an even number ≥ ``minimum``."""
        return max(minimum, int(full * self.scale) // 2 * 2)

    def time(self, fn: Callable[[], Any], budget_s: float = 20.0, cold: bool = False) -> Timing:
        """Median wall time of ``fn``: 1 untimed warm-up, then ``repeats`` timed runs
        (stopping after ``budget_s`` of timed runs, but never before 5 runs).

        ``cold``: every cache of envmap (:func:`clear_caches`) is emptied before each
        run, untimed — a first call; otherwise caches filled by the warm-up stay (the
        steady state of a batch over maps of one geometry)."""
        if not cold:
            return median_time(
                fn, self.repeats, warmup=1, budget_s=budget_s, min_runs=min(5, self.repeats)
            )
        return median_time(lambda _: fn(), self.repeats, warmup=1, setup=clear_caches,
                           budget_s=budget_s, min_runs=min(5, self.repeats))  # fmt: skip


def clear_caches() -> None:
    """Empty every cache of the loaded envmap modules: ``functools.lru_cache`` tables
    (texel directions, solid angles, atlas plans, cube symmetry tables), the remap map
    cache and the spatial method's sparse kernels."""
    import sys

    from ..prefilter.spatial import clear_cache
    from ..sampling import MAP_CACHE

    MAP_CACHE.clear()
    clear_cache()
    seen: set[int] = set()
    for name, mod in list(sys.modules.items()):
        if mod is None or not (name == "envmap" or name.startswith("envmap.")):
            continue
        for obj in list(vars(mod).values()):
            cands = [obj]
            if isinstance(obj, type) and obj.__module__ == name:
                cands += [getattr(a, "__func__", a) for a in vars(obj).values()]
            for c in cands:
                if callable(getattr(c, "cache_clear", None)) and id(c) not in seen:
                    seen.add(id(c))
                    c.cache_clear()


@dataclass(frozen=True)
class Chart:
    """One log-log chart: ``series`` label → list of points ``(x, y, label)``.

    ``marked`` labels points drawn with a ring (e.g. the planner's choice); ``pareto``
    draws the lower-left front over all points; ``lines`` joins each series' points.
    """

    name: str
    title: str
    xlabel: str
    ylabel: str
    series: dict[str, list[tuple[float, float, str]]]
    marked: tuple[tuple[float, float], ...] = ()
    pareto: bool = True
    lines: bool = False


@dataclass
class SectionResult:
    """Rows (one dict per measurement), charts, Markdown tables and notes of a section."""

    name: str
    rows: list[dict[str, Any]] = field(default_factory=list)
    charts: list[Chart] = field(default_factory=list)
    tables: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0


#: ``section(config) → SectionResult``, run in registry order
SECTIONS: Registry[Callable[[Config], SectionResult]] = Registry("benchmark section")


def pareto_front(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points no other point beats in both coordinates (smaller is better),
    sorted by x; non-finite or non-positive points are ignored."""
    pts = sorted(
        (float(x), float(y))
        for x, y in points
        if math.isfinite(x) and math.isfinite(y) and x > 0 and y > 0
    )
    front: list[tuple[float, float]] = []
    for x, y in pts:
        if not front or y < front[-1][1]:
            front.append((x, y))
    return front


def power_law(sizes: list[float], values: list[float]) -> float:
    """Least-squares exponent ``k`` of ``value ∝ size^k`` (log-log fit)."""
    x = np.log(np.asarray(sizes, float))
    y = np.log(np.asarray(values, float))
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(x[ok], y[ok], 1)[0])


def md_table(head: list[str], rows: list[list[Any]]) -> str:
    """A GitHub Markdown table; floats printed with 3 significant digits."""

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            if not math.isfinite(v):
                return "—"
            return f"{v:.3g}"
        return str(v)

    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)
