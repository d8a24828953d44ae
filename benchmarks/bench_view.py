"""Cost of the notebook displays on a 2048×1024 map: ``EnvMap._repr_png_`` and
``MipChain._repr_html_`` (target: ≤ 50 ms each).

Run::

    uv run python benchmarks/bench_view.py            # 2048×1024, median of 9
    uv run python benchmarks/bench_view.py --quick    # 512×256, median of 3

Rows: ``_repr_png_`` (256-wide tone-mapped PNG + exact Ω-weighted luminance statistics
for the alt text), ``_repr_html_`` of the 9-level phong chain of the map (cube, 256²
level 0; one 128-wide PNG per level), and the baselines measured in the same run:
``preview_image`` at full resolution (what ``envmap preview`` tone maps) and one
``cv2.resize(INTER_AREA)`` pass over the map (the floor: the shrink alone).  The page's
own timings (page ready, frame time) are measured by ``tests/test_view.py``.
Output: a table and ``<out>/bench_view.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import (  # noqa: E402
    machine_info,
    machine_summary,
    median_time,
    now_iso,
    quick_arguments,
    write_json,
)

import envmap  # noqa: E402
from envmap.hdr.tonemap import preview_image  # noqa: E402
from envmap.prefilter import build_mipchain  # noqa: E402

TARGET_MS = 50.0


def main(argv: list[str] | None = None) -> int:
    import cv2

    a = quick_arguments(__doc__, argv)
    h = 256 if a.quick else 1024
    reps = a.repeats or (3 if a.quick else 9)
    px = np.random.default_rng(0).random((h, 2 * h, 3), dtype=np.float32)
    em = envmap.EnvMap(px, "latlong")
    chain = build_mipchain(em, "phong", size=h // 4)
    info = machine_info()
    print(machine_summary(info))
    print(f"lat-long {2 * h}×{h}, chain {chain.num_levels} levels; median of {reps}")
    jobs = {
        "EnvMap._repr_png_": lambda: em._repr_png_(),
        "MipChain._repr_html_": lambda: chain._repr_html_(),
        "baseline: preview_image (full size)": lambda: preview_image(em),
        "baseline: cv2.resize INTER_AREA": lambda: cv2.resize(
            px, (256, 128), interpolation=cv2.INTER_AREA
        ),
    }
    times = {name: median_time(f, repeats=reps) for name, f in jobs.items()}
    base = times["baseline: preview_image (full size)"].median
    print(f"{'job':38s} {'ms':>8s} {'/ preview':>10s}")
    rows = []
    for name, t in times.items():
        mark = ""
        if not name.startswith("baseline"):
            mark = "PASS" if t.median_ms <= TARGET_MS else "MISS"
        print(f"{name:38s} {t.median_ms:8.2f} {t.median / base:10.3f} {mark}")
        rows.append({"job": name, "time": t.as_dict(), "ratio_to_preview": t.median / base})
    out = write_json(Path(a.out) / "bench_view.json", {
        "date": now_iso(), "machine": info, "shape": [h, 2 * h], "repeats": reps,
        "target_ms": TARGET_MS, "results": rows})  # fmt: skip
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
