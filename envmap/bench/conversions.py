"""Section ``conversions``: time vs accuracy of ``envmap.convert`` per pair of
projections, filter, supersampling (``area``'s ``max_samples``) and output size.

Ground truth: the analytic probe (:data:`probes_synth.DEFAULT_PROBE`) rendered straight
into the target grid as texel averages (3² samples per texel); the source is rendered the same way
(2²).  Error: docs/conventions.md §6 solid-angle weighted relative RMSE of luminance.
Times: repeated calls (coordinate maps cached — the steady state of a batch).
Baseline in the same run: ``cv2.remap`` alone on the same float32 maps and padded
atlas (bilinear); py360convert ``e2c`` for lat-long → cube when importable.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from .. import projections
from ..metrics import rel_rmse_luminance
from ..sampling import FILTERS, convert
from ..sampling import filters as filters_mod
from ..sampling.footprint import source_atlas
from ..sampling.maps import point_maps
from .core import SECTIONS, Chart, Config, SectionResult, md_table

#: (source projection, full-run source size, target projection, full-run target sizes)
PAIRS = (
    ("latlong", 512, "cubemap", (128, 256)),
    ("cubemap", 256, "latlong", (256, 512)),
    ("mirror_ball", 512, "latlong", (256, 512)),
    ("angular", 512, "cubemap", (128, 256)),
    ("latlong", 512, "octahedral", (256, 512)),
    ("latlong", 512, "dual_paraboloid", (128, 256)),
)


def settings(quick: bool) -> list[tuple[str, int]]:
    """(filter, max_samples) pairs: every filter; ``area`` at several supersamplings."""
    out = [(f, 0) for f in FILTERS.names() if not filters_mod.get(f).footprint]
    for f in FILTERS.names():
        if filters_mod.get(f).footprint:
            out += [(f, k) for k in ((2,) if quick else (1, 2, 4))]
    return out


def _label(filt: str, ss: int) -> str:
    return f"{filt} ss≤{ss}²" if ss else filt


class Renders:
    """Analytic probe renders, each (projection, size, samples per axis) once."""

    def __init__(self) -> None:
        self._d: dict[tuple[str, int, int], Any] = {}

    def get(self, proj: str, size: int, samples_per_axis: int):
        import probes_synth

        key = (proj, size, samples_per_axis)
        if key not in self._d:
            self._d[key] = probes_synth.render(
                probes_synth.DEFAULT_PROBE, proj, size, samples_per_axis=samples_per_axis
            )
        return self._d[key]


def remap_baseline(src, dst: str, size: int, cfg: Config) -> tuple[float, np.ndarray]:
    """Median seconds of a bare bilinear ``cv2.remap`` on the maps ``convert`` uses."""
    base = filters_mod.get("bilinear")
    dproj = projections.get(dst)
    xy = point_maps(src.projection, src.shape, dproj, dproj.shape(size), None, base)
    atlas = source_atlas(src, base.pad)
    xy = np.ascontiguousarray(xy, dtype=np.float32)

    def bare() -> np.ndarray:
        return cv2.remap(atlas, xy, None, base.interpolation, borderMode=cv2.BORDER_CONSTANT)

    return cfg.time(bare).median, bare()


def py360_baseline(src, size: int, cfg: Config) -> dict[str, Any] | None:
    """``py360convert.e2c`` (bilinear) on the same lat-long, or None if not importable."""
    try:
        import py360convert
    except ImportError:
        return None
    img = np.ascontiguousarray(src.pixels)
    t = cfg.time(lambda: py360convert.e2c(img, face_w=size, mode="bilinear", cube_format="dice"))
    return {"version": getattr(py360convert, "__version__", None), "seconds": t.median}


@SECTIONS.register("conversions")
def run(cfg: Config) -> SectionResult:
    res = SectionResult("conversions")
    renders = Renders()
    table = []
    py360_done = False
    for src_name, src_full, dst, dst_fulls in PAIRS:
        src = renders.get(src_name, cfg.size(src_full, 8), 2)
        sizes = [cfg.size(s, 4) for s in (dst_fulls[:1] if cfg.quick else dst_fulls)]
        pair = f"{src_name}→{dst}"
        series: dict[str, list[tuple[float, float, str]]] = {}
        for size in sizes:
            ref = renders.get(dst, size, 3)
            t_remap, _ = remap_baseline(src, dst, size, cfg)
            for filt, ss in settings(cfg.quick):
                kw = {"max_samples": ss} if ss else {}
                out = convert(src, dst, size, filter=filt, **kw)
                t = cfg.time(
                    lambda filt=filt, kw=kw, src=src, dst=dst, size=size: convert(
                        src, dst, size, filter=filt, **kw
                    )
                )
                err = rel_rmse_luminance(out, ref)
                lab = _label(filt, ss)
                res.rows.append(
                    {
                        "pair": pair,
                        "src_shape": list(src.shape),
                        "size": size,
                        "method": lab,
                        "filter": filt,
                        "max_samples": ss,
                        "time_s": t.median,
                        "runs": t.n,
                        "baseline": "cv2.remap bilinear",
                        "baseline_s": t_remap,
                        "ratio": t.median / t_remap,
                        "error": err,
                        "error_metric": "rel_rmse_luminance vs analytic texel averages",
                    }
                )
                series.setdefault(lab, []).append((t.median, err, f"{size}"))
                table.append([pair, size, lab, 1e3 * t.median, t.median / t_remap, err])
            bil = next(
                r
                for r in res.rows
                if r["pair"] == pair and r["size"] == size and r["method"] == "bilinear"
            )
            series.setdefault("cv2.remap (same maps)", []).append((t_remap, bil["error"], ""))
            if src_name == "latlong" and dst == "cubemap" and not py360_done:
                py360_done = True
                p = py360_baseline(src, size, cfg)
                if p is None:
                    res.notes.append(
                        "py360convert not installed — its baseline is skipped (install the "
                        "optional `bench` extra or `uv run --with py360convert`)."
                    )
                else:
                    res.rows.append(
                        {
                            "pair": pair,
                            "size": size,
                            "method": "py360convert e2c",
                            "time_s": p["seconds"],
                            "baseline_s": t_remap,
                            "ratio": p["seconds"] / t_remap,
                            "version": p["version"],
                        }
                    )
                    res.notes.append(
                        f"py360convert {p['version']} e2c bilinear, {pair} at {size}: "
                        f"{1e3 * p['seconds']:.1f} ms = {p['seconds'] / t_remap:.2f}× remap."
                    )
        res.charts.append(
            Chart(
                f"conversions_{src_name}_to_{dst}",
                f"convert {pair} (source {'×'.join(map(str, src.shape))}); sizes {sizes}",
                "time per call [s] (maps cached)",
                "relative RMSE of luminance",
                series,
            )
        )
    res.notes.append(
        "OpenImageIO: not benchmarked — it has no projection conversion; its "
        "TextureSystem.environment looks up one direction per Python call, which would "
        "time the binding, not the filtering."
    )
    res.notes.append(
        "ratio = time / cv2.remap on the same maps (bilinear); area ss≤k² = area filter "
        "with max_samples=k. References carry a hard-edged 3° sun: ~2 % error floor."
    )
    res.tables.append(md_table(["pair", "size", "filter", "ms", "× remap", "e_rel"], table))
    return res
