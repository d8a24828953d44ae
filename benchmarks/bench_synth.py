"""Benchmark of the probes_synth primary-hit path: rays/s for a 10-object scene.

Run::

    uv run python benchmarks/bench_synth.py            # 1 M rays, 5 repeats
    uv run python benchmarks/bench_synth.py --quick    # 64 k rays, 3 repeats

Scene: 4 spheres, 1 plane, 2 boxes (one an ``inside`` room), 3 rects.  Rays: 1 M random
directions from one origin.  Rows: ``intersect`` alone (primary hit: t, normal,
object id) and the whole ``trace`` (shading, shadow rays, area lights at 4 samples).
Target (issue): primary hits ≥ 2 M rays/s on a 2-core machine.  Output: a table and
``<out>/bench_synth.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import machine_info, machine_summary, median_time, now_iso, write_json  # noqa: E402

from probes_synth import scene as S  # noqa: E402
from probes_synth import tracer as T  # noqa: E402

TARGET = 2e6


def ten_object_scene() -> S.Scene:
    """4 spheres, 1 plane, 2 boxes, 3 rects (one emissive)."""
    d, e, m = S.Diffuse((0.6, 0.6, 0.6)), S.Emissive((5.0, 5.0, 5.0)), S.Mirror()
    return S.Scene(
        sky=S.GradientSky(),
        sun=S.Sun.from_degrees((0.3, 0.8, 0.5), 0.27),
        objects=(
            S.Sphere((0, 0, 4), 1.0, d), S.Sphere((2, 0.5, 3), 0.5, m),
            S.Sphere((-2, 0, -3), 0.8, d), S.Sphere((1, 2, -2), 0.3, e),
            S.Plane((0, -1, 0), (0, 1, 0), d),
            S.Box((-8, -1, -8), (8, 6, 8), True, d), S.Box((-3, -1, 1), (-2, 0, 2), False, d),
            S.Rect((0, 5.9, 0), (1, 0, 0), (0, 0, 1), e),
            S.Rect((5, 1, 0), (0, 1, 0), (0, 0, 1), d),
            S.Rect((0, 1, -6), (1, 0, 0), (0, 1, 0), d),
        ),
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rays", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--chunk", type=int, default=1 << 16)
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    n = a.rays or (1 << 16 if a.quick else 1 << 20)
    reps = a.repeats or (3 if a.quick else 5)
    sc = ten_object_scene()
    packed = T.pack(sc).geometry
    d = S.normalize(np.random.default_rng(0).normal(size=(n, 3)))
    o = np.broadcast_to(np.array([0.0, 0.5, 0.0]), d.shape)

    def primary() -> None:
        for s in range(0, n, a.chunk):
            T.intersect(packed, o[s : s + a.chunk], d[s : s + a.chunk])

    def primary_mt() -> None:
        T.primary_hits(sc, o, d, chunk=1 << 15)

    nt = min(n, 1 << 18)  # full shading is slower: time a quarter-million rays
    jobs = {
        "primary hit, 1 thread": (primary, n),
        "primary hit (primary_hits)": (primary_mt, n),
        "trace (shading + shadows)": (lambda: T.trace(sc, o[:nt], d[:nt], chunk=a.chunk), nt),
    }
    info = machine_info()
    print(machine_summary(info))
    print(f"{'job':28s} {'rays':>9s} {'median s':>9s} {'M rays/s':>9s}")
    rows = []
    for name, (fn, count) in jobs.items():
        tm = median_time(fn, repeats=reps)
        rate = count / tm.median
        ok = "" if "primary" not in name else ("PASS" if rate >= TARGET else "MISS")
        print(f"{name:28s} {count:9d} {tm.median:9.3f} {rate / 1e6:9.2f} {ok}")
        rows.append({"job": name, "rays": count, "rays_per_s": rate, "timing": tm.as_dict()})
    out = write_json(Path(a.out) / "bench_synth.json", {
        "date": now_iso(), "machine": info, "objects": len(sc.objects), "chunk": a.chunk,
        "target_primary_rays_per_s": TARGET, "results": rows})  # fmt: skip
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
