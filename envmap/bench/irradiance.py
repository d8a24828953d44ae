"""Section ``irradiance``: SH irradiance (orders 2/4/8 × every window of
:data:`envmap.prefilter.SH_WINDOWS`, with and without sun extraction) against the brute
irradiance map ``prefilter_brute(em, 1)`` (the cosine lobe: ``Ē = E/π``, docs/conventions.md
§4.1, §4.4), on synthetic scenes and on the real probes.

Error: relative RMSE of luminance of the lat-long irradiance map (§6); ``neg`` is the
most negative luminance relative to the mean (SH ringing).  Time: projection +
evaluation at the target texels; baseline the brute map in the same run.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ..envmap import EnvMap
from ..errors import UsageError
from ..metrics import luminance, rel_rmse_luminance
from ..prefilter import (
    SH_WINDOWS,
    extract_sun,
    irradiance_with_sun,
    prefilter_brute,
    sh_project,
    sh_window,
)
from .core import SECTIONS, Chart, Config, SectionResult, md_table

ORDERS = (2, 4, 8)


def synthetic_scenes(size: int) -> dict[str, EnvMap]:
    """The analytic probe (sun 60) and the same with a 100× brighter sun."""
    import probes_synth

    p = probes_synth.DEFAULT_PROBE
    bright = dataclasses.replace(p, sun_rgb=tuple(100 * c for c in p.sun_rgb))
    return {
        "synthetic sun 60": probes_synth.render(p, "latlong", size, samples_per_axis=3),
        "synthetic sun 6000": probes_synth.render(bright, "latlong", size, samples_per_axis=3),
    }


def real_probes(paths: tuple[str, ...], size: int) -> dict[str, EnvMap]:
    """Real probes, area-downsampled to a lat-long of height ``size``."""
    from .. import load

    out = {}
    for p in paths:
        em = load(p)
        out[Path(p).stem] = em.to("latlong", size=size, filter="area")
    return out


#: the CC0 test probes of a source checkout (``tests/data/probes``); an installed
#: package has no tests folder, and then the section runs on synthetic scenes only
CHECKOUT_PROBES = Path(__file__).resolve().parents[2] / "tests" / "data" / "probes"


def default_probe_paths() -> tuple[str, ...]:
    """The real probes used when ``envmap bench`` gets no ``--probe``: the ``*.exr`` of
    :data:`CHECKOUT_PROBES` when running from a checkout, else none."""
    d = CHECKOUT_PROBES
    return tuple(str(p) for p in sorted(d.glob("*.exr"))) if d.is_dir() else ()


def sh_irradiance(em: EnvMap, order: int, window: str, sun: bool, target: EnvMap) -> EnvMap:
    """Ē at ``target``'s texels from order-``order`` SH (optionally after extracting the
    sun, added back as a directional light)."""
    light, resid = extract_sun(em) if sun else (None, em)
    sh = sh_window(sh_project(resid, order), window)
    dirs = target.directions()
    val = irradiance_with_sun(sh, light, dirs @ em.world_from_probe.T)
    return target.with_pixels(np.where(target.valid[..., None], val, 0).astype(np.float32))


def measure_scene(name: str, em: EnvMap, out_size: int, cfg: Config) -> list[dict[str, Any]]:
    rows = []
    ref = prefilter_brute(em, 1.0, "latlong", out_size)
    t_brute = cfg.time(lambda: prefilter_brute(em, 1.0, "latlong", out_size), budget_s=6)
    mean_y = float(np.mean(luminance(ref.pixels)))
    for order in ORDERS:
        for window in SH_WINDOWS.names():
            for sun in (False, True):
                try:
                    out = sh_irradiance(em, order, window, sun, ref)
                except UsageError as exc:  # a window undefined at this order (nonnegative: 2 only)
                    rows.append(
                        {
                            "scene": name,
                            "order": order,
                            "window": window,
                            "sun_extracted": sun,
                            "skipped": str(exc),
                        }
                    )
                    continue
                t = cfg.time(
                    lambda o=order, w=window, s=sun: sh_irradiance(em, o, w, s, ref), budget_s=4
                )
                rows.append(
                    {
                        "scene": name,
                        "order": order,
                        "window": window,
                        "sun_extracted": sun,
                        "method": f"{window}{' +sun' if sun else ''}",
                        "time_s": t.median,
                        "runs": t.n,
                        "error": rel_rmse_luminance(out, ref),
                        "neg": float(min(0.0, luminance(out.pixels).min()) / mean_y),
                        "baseline": "prefilter_brute n=1",
                        "baseline_s": t_brute.median,
                        "ratio": t.median / t_brute.median,
                        "error_metric": "rel_rmse_luminance vs brute irradiance",
                    }
                )
    return rows


@SECTIONS.register("irradiance")
def run(cfg: Config) -> SectionResult:
    res = SectionResult("irradiance")
    src_size = cfg.size(128, 8)
    out_size = cfg.size(32, 4)
    scenes = synthetic_scenes(src_size)
    paths = cfg.probes if cfg.probes else default_probe_paths()
    if cfg.quick:
        paths = paths[:1]
    scenes.update(real_probes(paths, src_size))
    if not paths:
        res.notes.append(
            "no real probes (none passed with --probe, not a checkout with tests/data/probes):"
            " synthetic scenes only"
        )
    table = []
    for name, em in scenes.items():
        rows = [r for r in measure_scene(name, em, out_size, cfg) if "skipped" not in r]
        res.rows += rows
        series: dict[str, list[tuple[float, float, str]]] = {}
        for r in rows:
            series.setdefault(r["method"], []).append((r["time_s"], r["error"], f"L{r['order']}"))
        res.charts.append(
            Chart(
                "irradiance_" + name.replace(" ", "_"),
                f"irradiance of {name}: SH order 2/4/8 × window (± sun extraction) vs brute",
                "time [s]",
                "relative RMSE vs brute irradiance",
                series,
                lines=True,
            )
        )
        best = min(rows, key=lambda r: r["error"])
        plain2 = next(
            r for r in rows if r["order"] == 2 and r["window"] == "none" and not r["sun_extracted"]
        )
        table.append(
            [
                name,
                plain2["error"],
                plain2["neg"],
                best["error"],
                f"L{best['order']} {best['method']}",
                plain2["baseline_s"] * 1e3,
                plain2["time_s"] * 1e3,
            ]
        )
    res.tables.append(
        md_table(
            [
                "scene",
                "e_rel L2 plain",
                "neg L2 plain",
                "best e_rel",
                "best setting",
                "brute ms",
                "SH L2 ms",
            ],
            table,
        )
    )
    res.notes.append(
        f"source lat-long {2 * src_size}×{src_size}, irradiance map {2 * out_size}×{out_size};"
        " neg = most negative luminance / mean luminance of the reference (ringing)."
    )
    return res
