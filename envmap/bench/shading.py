"""Section ``shading``: prefiltered IBL against the reflectance integral.

A Phong mip chain (every method of :data:`envmap.prefilter.PREFILTER_METHODS`) is looked up with
:meth:`MipChain.lookup` at the reflected directions of a set of surface points and
compared with :func:`probes_synth.reference_shading` (material ``phong``, normalised,
``k_d = 0``; the sky integrated by importance sampling, the sun disk over its cap).
Views are the normals (``R = N``), where the gate ``N·ω > 0`` cuts nothing of the
Phong lobe: the reference is exactly ``P_h(R)`` and the error is the chain's
(discretisation + level interpolation).  Error: relative RMSE of luminance over the
points; time: chain build + lookup.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from ..metrics import luminance
from ..prefilter import build_mipchain
from .core import SECTIONS, Chart, Config, SectionResult, md_table
from .prefilter import method_names, source_probe

#: the level exponents of a 6-level chain (2, 8, …, 2048) and the geometric midpoints
#: between them (lookups interpolate two levels there)
EXPONENTS = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0, 512.0, 1024.0, 2048.0)


def surface_points(count: int, seed: int = 1) -> np.ndarray:
    """``count`` uniformly random unit normals ``(count, 3)``."""
    v = np.random.default_rng(seed).normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def reference(normals: np.ndarray, h: float, samples: int) -> tuple[np.ndarray, float]:
    """Reference ``P_h(N)`` ``(P, 3)`` and its relative 1σ (luminance RMS)."""
    import probes_synth
    from probes_synth import Material, Sun, reference_shading

    p = probes_synth.DEFAULT_PROBE
    sky = dataclasses.replace(p, sun_radius_deg=0.0)
    d = np.asarray(p.sun_dir, float)
    sun = Sun.from_degrees(tuple(d / np.linalg.norm(d)), p.sun_radius_deg, p.sun_rgb)
    mat = Material("phong", (1, 1, 1), (1, 1, 1), k_D=0.0, k_S=1.0, exponent=h, normalized=True)
    s = reference_shading(sky, normals, normals, mat, sun=sun, samples=samples, batches=8)
    y = luminance(s.value)
    sig = float(np.sqrt(np.mean(luminance(s.error) ** 2)) / np.sqrt(np.mean(y**2)))
    return s.value, sig


def rel_rmse_points(a: np.ndarray, b: np.ndarray) -> float:
    """Relative RMSE of luminance over a set of points (equal weights)."""
    ya, yb = luminance(a), luminance(b)
    return float(np.sqrt(np.mean((ya - yb) ** 2) / np.mean(yb**2)))


def convergence(cfg: Config, normals, exps, refs) -> list[dict[str, Any]]:
    """The ``auto`` chain at several N0 (input cube 2·N0): does the IBL error fall with
    the chain's resolution?  Rows carry ``study = 'convergence'``."""
    rows = []
    full = [16, 32, 64] if not cfg.quick else [16, 32]
    for n0 in sorted({max(2, cfg.size(s, 4)) for s in full}):
        em = source_probe(2 * n0)
        chain = build_mipchain(em, "phong", levels=6, size=n0, method="auto")
        tb = cfg.time(
            lambda em=em, n0=n0: build_mipchain(em, "phong", levels=6, size=n0, method="auto"),
            budget_s=8, cold=True,
        )  # fmt: skip
        for h in exps:
            err = rel_rmse_points(chain.lookup(normals, h), refs[h][0])
            rows.append({"study": "convergence", "method": f"auto N0={n0}", "n0": n0, "h": h,
                         "build_s": tb.median, "time_s": tb.median, "error": err,
                         "baseline": f"auto N0={n0} (itself)", "baseline_s": tb.median,
                         "ratio": 1.0})  # fmt: skip
    return rows


@SECTIONS.register("shading")
def run(cfg: Config) -> SectionResult:
    res = SectionResult("shading")
    n_in = cfg.size(64, 8)
    n0 = max(2, n_in // 2)
    levels = 6
    em = source_probe(n_in)
    normals = surface_points(64 if cfg.scale < 0.3 else 256)
    exps = EXPONENTS[::2] if cfg.quick else EXPONENTS
    refs = {h: reference(normals, h, 256 if cfg.scale < 0.3 else 1024) for h in exps}
    series: dict[str, list[tuple[float, float, str]]] = {}
    table = []
    for meth in method_names():
        chain = build_mipchain(em, "phong", levels=levels, size=n0, method=meth)
        tb = cfg.time(
            lambda m=meth: build_mipchain(em, "phong", levels=levels, size=n0, method=m),
            budget_s=8,
            cold=True,
        )
        for h in exps:
            t0 = time.perf_counter()
            val = chain.lookup(normals, h)
            t_look = time.perf_counter() - t0
            ref, sig = refs[h]
            err = rel_rmse_points(val, ref)
            row: dict[str, Any] = {
                "method": meth,
                "h": h,
                "on_level": bool(np.isclose(chain.material_exponents, h).any()),
                "levels": levels,
                "n0": n0,
                "source_size": n_in,
                "build_s": tb.median,
                "lookup_s": t_look,
                "time_s": tb.median + t_look,
                "error": err,
                "reference_rel_sigma": sig,
                "points": len(normals),
                "error_metric": "rel RMSE of luminance vs reference_shading",
            }
            res.rows.append(row)
            series.setdefault(meth, []).append((row["time_s"], err, f"h={h:g}"))
    conv = convergence(cfg, normals, exps, refs)
    brute = {r["h"]: r["time_s"] for r in res.rows if r["method"] == "brute"}
    for r in res.rows:
        r["baseline"] = "brute chain build + lookup (same h)"
        r["baseline_s"] = brute[r["h"]]
        r["ratio"] = r["time_s"] / r["baseline_s"]
        table.append(
            [
                r["method"],
                r["h"],
                "level" if r["on_level"] else "between",
                1e3 * r["build_s"],
                r["ratio"],
                r["error"],
                r["reference_rel_sigma"],
            ]
        )
    res.rows += conv
    sizes = sorted({r["n0"] for r in conv})
    res.tables.append(
        md_table(
            ["chain (auto)", "build ms (1st call)"] + [f"h={h:g}" for h in exps],
            [[f"N0={s}", 1e3 * next(r["build_s"] for r in conv if r["n0"] == s)]
             + [next(r["error"] for r in conv if r["n0"] == s and r["h"] == h) for h in exps]
             for s in sizes],
        )
    )  # fmt: skip
    res.charts.append(
        Chart(
            "shading_ibl",
            f"IBL: chain (N0={n0}, {levels} levels) lookup vs reference shading, per exponent h",
            "chain build + lookup [s]",
            "relative RMSE vs reference_shading",
            series,
        )
    )
    res.tables.append(
        md_table(
            ["method", "h", "h on a level?", "build ms (1st call)", "× brute", "e_rel", "ref σ"],
            table,
        )
    )
    res.notes.append(
        "level m of the chain has N0 >> m texels per face: the widest levels (h = 2, 8) "
        "are 1–2 texels per face, whatever the filter method — that, and blending two "
        "levels between level exponents, is the error floor all methods share here."
    )
    res.notes.append(
        "ref σ: the reference's own relative 1σ (importance sampling); errors below ~2σ "
        "are not resolved."
    )
    return res
