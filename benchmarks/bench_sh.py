"""Benchmark of SH projection from a 2048×1024 lat-long: separable path vs brute einsum.

Run::

    uv run python benchmarks/bench_sh.py            # 2048×1024, median of 7
    uv run python benchmarks/bench_sh.py --quick    # 512×256, median of 3

Rows: ``sh_project`` (lat-long separable fast path, docs/conventions.md §4.3) for orders 2, 4, 8,
and the baseline measured in the same run: ``np.einsum`` of the full basis table
``(H, W, (L+1)²)`` with ``Ω · L`` over all texels (basis evaluation included).  Both use
float64.  Target (issue): order 2 ≲ 30 ms.

Second table: the irradiance cube 6×32² (Ē = E/π, order-2 SH, docs/conventions.md §4.4) from the
same lat-long, ``sh_irradiance_map(em, "cubemap", 32)`` (projection + evaluation), target
≤ 200 ms; baseline in the same run: the brute-force cosine convolution
(``prefilter_brute(n = 1)``, the exact discrete Ē) from the lat-long reduced to 256×128
by the area filter, with its time and the SH map's relative RMSE
against it (the order-2 truncation error of this environment plus the reduction).
Output: tables and ``<out>/bench_sh.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import machine_info, machine_summary, median_time, now_iso, write_json  # noqa: E402

import envmap  # noqa: E402
from envmap import metrics  # noqa: E402
from envmap.prefilter import prefilter_brute, sh_basis, sh_irradiance_map, sh_project  # noqa: E402

TARGET_MS = 30.0
TARGET_IRR_MS = 200.0


def brute(em: envmap.EnvMap, order: int) -> np.ndarray:
    """Baseline: basis at every texel, one einsum over all texels (float64)."""
    y = sh_basis(em.directions(), order)
    wl = em.pixels.astype(np.float64) * em.solid_angle[..., None]
    return np.einsum("hwk,hwc->kc", y, wl, optimize=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    h = 256 if a.quick else 1024
    reps = a.repeats or (3 if a.quick else 7)
    px = np.random.default_rng(0).random((h, 2 * h, 3), dtype=np.float32)
    em = envmap.EnvMap(px, "latlong")
    info = machine_info()
    print(machine_summary(info))
    print(f"lat-long {2 * h}×{h}, median of {reps}")
    print(f"{'order':>5s} {'fast ms':>9s} {'brute ms':>9s} {'speed-up':>9s} {'max rel diff':>13s}")
    rows = []
    for order in (2, 4, 8):
        fast = median_time(lambda o=order: sh_project(em, o), repeats=reps)
        base = median_time(lambda o=order: brute(em, o), repeats=reps, budget_s=20.0)
        ref = brute(em, order)
        diff = float(np.abs(sh_project(em, order).coeffs - ref).max() / np.abs(ref).max())
        mark = ("PASS" if fast.median_ms <= TARGET_MS else "MISS") if order == 2 else ""
        print(
            f"{order:5d} {fast.median_ms:9.2f} {base.median_ms:9.1f} "
            f"{base.median / fast.median:9.1f} {diff:13.2e} {mark}"
        )
        rows.append({"order": order, "fast": fast.as_dict(), "brute_einsum": base.as_dict(),
                     "speedup": base.median / fast.median, "max_rel_diff": diff})  # fmt: skip
    irr = median_time(lambda: sh_irradiance_map(em, "cubemap", 32, order=2), repeats=reps)
    small = em.to("latlong", size=128, filter="area")  # 256×128: the brute stays ~5 s
    base = median_time(lambda: prefilter_brute(small, 1.0, "cubemap", 32), repeats=1)
    err = metrics.rel_rmse_luminance(
        sh_irradiance_map(em, "cubemap", 32, order=2), prefilter_brute(small, 1.0, "cubemap", 32)
    )
    mark = "PASS" if irr.median_ms <= TARGET_IRR_MS else "MISS"
    print(f"\nirradiance cube 6×32² (order 2) from {2 * h}×{h}: {irr.median_ms:.2f} ms {mark}")
    print(
        f"  baseline brute Ē from {small.shape[1]}×{small.shape[0]}: {base.median_ms:.0f} ms"
        f" ({base.median / irr.median:.0f}× slower); SH vs brute e_rel {err:.2e}"
    )
    irr_row = {"sh_order2": irr.as_dict(), "brute_reduced": base.as_dict(),
               "brute_source_shape": list(small.shape), "e_rel_vs_brute": err,
               "target_ms": TARGET_IRR_MS, "pass": irr.median_ms <= TARGET_IRR_MS}  # fmt: skip
    out = write_json(Path(a.out) / "bench_sh.json", {
        "date": now_iso(), "machine": info, "shape": [h, 2 * h], "repeats": reps,
        "target_order2_ms": TARGET_MS, "results": rows, "irradiance_cube32": irr_row})  # fmt: skip
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
