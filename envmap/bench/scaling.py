"""Section ``scaling``: time and memory vs resolution, with the fitted exponent
``time ∝ N^k`` (``N`` = output texels or shaded pixels).

Cases: ``convert`` lat-long → cube (bilinear, first call: maps computed), a whole
Phong chain ``build_mipchain(method='auto')`` (N = input cube texels), SH projection of
order 8 (N = source texels) and per-pixel shading — ``MipChain.lookup`` at reflected
directions plus SH irradiance evaluation for an image of N pixels.  Memory: the peak of
numpy allocations under :mod:`tracemalloc` in a separate, untimed run (OpenCV's own
buffers are not traced).  Content: random radiance (costs do not depend on it).
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from typing import Any

import numpy as np

from ..envmap import EnvMap
from ..prefilter import build_mipchain, sh_evaluate, sh_project
from ..sampling import MAP_CACHE, convert
from .core import SECTIONS, Chart, Config, SectionResult, md_table, power_law


def _random_map(proj: str, size: int, seed: int = 0) -> EnvMap:
    from .. import projections

    shape = projections.get(proj).shape(size)
    rng = np.random.default_rng(seed)
    return EnvMap(rng.uniform(0.0, 2.0, shape + (3,)).astype(np.float32), proj)


def peak_bytes(fn: Callable[[], Any]) -> int:
    """Peak traced (numpy / Python) allocation of one call, in bytes."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def cases(cfg: Config) -> dict[str, tuple[list[int], Callable[[int], tuple[int, Callable]]]]:
    """name → (sizes, make(size) → (N, fn))."""
    sc = cfg.scale

    def sizes(full: list[int]) -> list[int]:
        out = sorted({max(4, int(s * sc) // 2 * 2) for s in full})
        return out[:3] if cfg.quick else out

    def conv(size: int):
        src = _random_map("latlong", size)

        def fn():
            MAP_CACHE.clear()
            return convert(src, "cubemap", size // 2, filter="bilinear")

        return 6 * (size // 2) ** 2, fn

    def chain(size: int):
        src = _random_map("cubemap", size)
        return 6 * size * size, lambda: build_mipchain(
            src, "phong", levels=5, size=size, method="auto"
        )

    def sh(size: int):
        src = _random_map("latlong", size)
        return 2 * size * size, lambda: sh_project(src, order=8)

    def shade(size: int):
        src = _random_map("cubemap", 32)
        ch = build_mipchain(src, "phong", levels=5, size=32, method="sh")
        coef = sh_project(src, order=2)
        rng = np.random.default_rng(2)
        nrm = rng.normal(size=(size, size, 3))
        nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
        view = np.array([0.0, 0.0, 1.0])
        refl = 2.0 * (nrm @ view)[..., None] * nrm - view
        hmap = np.full((size, size), 64.0)

        def fn():
            return ch.lookup(refl, hmap) + sh_evaluate(coef, nrm).astype(np.float32)

        return size * size, fn

    return {
        "convert latlong→cube (1st call)": (sizes([128, 256, 512, 1024]), conv),
        "prefilter chain (auto, 5 levels)": (sizes([16, 32, 64]), chain),
        "SH projection order 8": (sizes([64, 128, 256, 512]), sh),
        "shading (chain lookup + SH) per pixel": (sizes([64, 128, 256, 512]), shade),
    }


@SECTIONS.register("scaling")
def run(cfg: Config) -> SectionResult:
    res = SectionResult("scaling")
    series: dict[str, list[tuple[float, float, str]]] = {}
    table = []
    for name, (sizes, make) in cases(cfg).items():
        ns, ts = [], []
        for s in sizes:
            n, fn = make(s)
            t = cfg.time(fn, budget_s=8, cold=True)
            mem = peak_bytes(fn)
            ns.append(n)
            ts.append(t.median)
            res.rows.append(
                {
                    "case": name,
                    "method": name,
                    "size": s,
                    "N": n,
                    "time_s": t.median,
                    "runs": t.n,
                    "peak_bytes": mem,
                    "bytes_per_N": mem / n,
                }
            )
            series.setdefault(name, []).append((n, t.median, f"{s}"))
        k = power_law(ns, ts)
        k_mem = power_law(ns, [r["peak_bytes"] for r in res.rows if r["case"] == name])
        for r in res.rows:
            if r["case"] == name:
                r["fitted_k_time"] = k
                r["fitted_k_memory"] = k_mem
        small = ts[0]
        for r in res.rows:
            if r["case"] == name:
                r["baseline"] = f"same case at N={ns[0]}"
                r["baseline_s"] = small
                r["ratio"] = r["time_s"] / small
        table.append(
            [
                name,
                f"{ns[0]}…{ns[-1]}",
                1e3 * ts[0],
                1e3 * ts[-1],
                k,
                k_mem,
                max(r["peak_bytes"] for r in res.rows if r["case"] == name) / 2**20,
            ]
        )
    res.tables.append(
        md_table(
            [
                "case",
                "N range",
                "ms (smallest)",
                "ms (largest)",
                "k (time ∝ N^k)",
                "k (memory)",
                "peak MiB",
            ],
            table,
        )
    )
    res.charts.append(
        Chart(
            "scaling",
            "time vs problem size (log-log)",
            "N (texels or pixels)",
            "time [s]",
            series,
            pareto=False,
            lines=True,
        )
    )
    res.notes.append(
        "k ≈ 1: cost proportional to the output; k < 1: fixed per-call costs dominate the "
        "small sizes.  A chain level costs ∝ target texels × source texels inside the "
        "lobe's cut-off cone (SH: (L+1)² (S + T)), so the chain's memory (and, past the "
        "overhead, its time) grows faster than its output.  The SH evaluation in "
        "'shading' runs a skinny BLAS product: with 2 OpenBLAS threads on a busy machine "
        "it grows faster than linearly (docs/benchmarks.md)."
    )
    return res
