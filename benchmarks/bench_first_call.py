"""First-call ``envmap.convert`` for every pair of projections, against ``cv2.remap``
on the same maps in the same run (issue 18: bilinear first call ≤ 3× remap, ``area``
first call ≤ 20× remap, at 2048×1024-class sizes).

Run::

    uv run python benchmarks/bench_first_call.py                 # every pair, both filters
    uv run python benchmarks/bench_first_call.py --quick         # sizes / 4, 2 repeats
    uv run python benchmarks/bench_first_call.py --filters bilinear --threads 1

Sizes: lat-long 2048×1024, cube 6×512², mirror ball / angular / octahedral 1024²,
dual paraboloid 2048×1024 (each about 1–2 M texels).  Sources are uniform noise (the
cost of a conversion does not depend on the pixel values).  For each ordered pair and
filter:

* **1st call** — the best of ``--repeats`` whole ``envmap.convert`` calls, each after
  every cache was cleared (``envmap.bench.core.clear_caches``: remap maps, area plans,
  texel tables, atlas plans) on a fresh ``EnvMap`` of the same pixels (no cached atlas
  or mip pyramid);
* **remap** — the best of 7 bare ``cv2.remap(atlas, xy, None, INTER_LINEAR)`` on the
  bilinear maps and padded atlas of the same pair (the floor), measured right after;
* the ratio of the two and PASS/MISS against the target (never fails the script).

Best-of timings, because the project VM is shared (2 cores, other jobs running): the
minimum is the least disturbed run; the load average and the thread settings are
printed and stored with the rows.  Both are timed in CPU seconds of this process
(``time.process_time``; with one thread, as by default, the work itself) and in wall
seconds; the ratio is of the CPU times (wall times at load 2–4 swing by 2× between
runs; the wall ratio is stored too).  No compiled path is used: the row ``import numba``
gives what a JIT kernel would add to each process before compiling anything (numba is
a dependency, imported by nothing on the convert path).

Output: a table on stdout and ``<out>/bench_first_call.json``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import command_line, machine_info, machine_summary, now_iso, write_json  # noqa: E402

import envmap  # noqa: E402
from envmap import threads as _threads  # noqa: E402
from envmap.bench.core import clear_caches  # noqa: E402
from envmap.sampling import filters as filters_mod  # noqa: E402
from envmap.sampling.footprint import source_atlas  # noqa: E402
from envmap.sampling.maps import point_maps  # noqa: E402

#: target size per projection (2048×1024 class)
SIZES = {"latlong": 1024, "cubemap": 512, "mirror_ball": 1024, "angular": 1024,
         "dual_paraboloid": 1024, "octahedral": 1024}  # fmt: skip
TARGETS = {"bilinear": 3.0, "area": 20.0}


def best(fn, repeats: int, setup=None) -> tuple[float, float]:
    """Smallest wall time and smallest CPU time (this process, ``time.process_time``)
    of ``repeats`` calls of ``fn(setup())``."""
    walls, cpus = [], []
    for _ in range(repeats):
        arg = setup() if setup is not None else None
        c0, t0 = time.process_time(), time.perf_counter()
        fn(arg)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus)


def measure(src: str, dst: str, filt: str, scale: int, repeats: int) -> dict:
    sp, dp = envmap.projections.get(src), envmap.projections.get(dst)
    ss, ds = SIZES[src] // scale, SIZES[dst] // scale
    pix = np.random.default_rng(0).random(sp.shape(ss) + (3,), dtype=np.float32)

    def fresh() -> envmap.EnvMap:
        clear_caches()
        return envmap.EnvMap(pix, src)

    first, first_cpu = best(lambda em: envmap.convert(em, dst, ds, filter=filt), repeats, fresh)
    out = envmap.convert(fresh(), dst, ds, filter=filt)
    em = envmap.EnvMap(pix, src)
    bil = filters_mod.get("bilinear")
    xy = np.ascontiguousarray(point_maps(sp, em.shape, dp, dp.shape(ds), None, bil))
    atlas = source_atlas(em, bil.pad)

    def bare(_: object) -> None:
        cv2.remap(atlas, xy, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    remap, remap_cpu = best(bare, 7)
    ratio = first_cpu / remap_cpu  # CPU seconds: the machine is shared (see the docstring)
    return {"src": src, "src_shape": list(em.shape), "dst": dst, "dst_shape": list(dp.shape(ds)),
            "filter": filt, "provenance": out.meta["provenance"][-1], "first_s": first,
            "first_cpu_s": first_cpu, "remap_s": remap, "remap_cpu_s": remap_cpu,
            "ratio": ratio, "ratio_wall": first / remap, "target": TARGETS[filt],
            "pass": bool(ratio <= TARGETS[filt])}  # fmt: skip


def numba_import_seconds(repeats: int = 3) -> dict:
    """Wall seconds of ``import numpy, cv2`` and of ``import numpy, cv2, numba`` in fresh
    interpreters (best of ``repeats``): numba's share of a process."""
    def run(mods: str) -> float:
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", f"import {mods}"], check=True)
            ts.append(time.perf_counter() - t0)
        return min(ts)

    base, with_numba = run("numpy, cv2"), run("numpy, cv2, numba")
    return {"numpy_cv2_s": base, "numpy_cv2_numba_s": with_numba, "numba_s": with_numba - base}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="sizes / 4, 2 repeats")
    ap.add_argument("--repeats", type=int, default=None, help="first calls per row (default 3)")
    ap.add_argument("--filters", default="bilinear,area")
    ap.add_argument("--pairs", default=None, help="comma-separated SRC:DST (default: all)")
    ap.add_argument("--threads", type=int, default=1, help="envmap/OpenCV/BLAS threads")
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    repeats = a.repeats or (2 if a.quick else 3)
    scale = 4 if a.quick else 1
    _threads.set_threads(a.threads)
    cv2.setNumThreads(a.threads)
    names = list(SIZES)
    pairs = [(s, d) for s in names for d in names if s != d]
    if a.pairs:
        pairs = [tuple(p.split(":")) for p in a.pairs.split(",")]
    filts = [f.strip() for f in a.filters.split(",") if f.strip()]
    info = machine_info()
    quick = " (--quick)" if a.quick else ""
    print("# first-call envmap.convert vs cv2.remap, every pair" + quick)
    print(machine_summary(info))
    print(f"threads: {_threads.thread_settings()}; load average {os.getloadavg()}")
    rows = []
    print("| source | target | filter | 1st call CPU ms | remap CPU ms | 1st / remap (CPU) "
          "| wall ms (1st, remap) | target |")
    print("|---|---|---|---|---|---|---|---|")
    for s, d in pairs:
        for f in filts:
            r = measure(s, d, f, scale, repeats)
            rows.append(r)
            mark = "PASS" if r["pass"] else "MISS"
            print(f"| {s} {r['src_shape']} | {d} {r['dst_shape']} | {f} | "
                  f"{r['first_cpu_s'] * 1e3:.0f} | {r['remap_cpu_s'] * 1e3:.1f} | "
                  f"{r['ratio']:.2f} | {r['first_s'] * 1e3:.0f}, {r['remap_s'] * 1e3:.1f} | "
                  f"≤ {r['target']:g}× {mark} |", flush=True)  # fmt: skip
    load_after = os.getloadavg()
    nb = numba_import_seconds()
    print(f"\nimport numpy, cv2: {nb['numpy_cv2_s']:.2f} s; + numba: "
          f"{nb['numpy_cv2_numba_s']:.2f} s (numba alone ≈ {nb['numba_s']:.2f} s per process, "
          "before any compile)")  # fmt: skip
    for f in filts:
        rs = [r["ratio"] for r in rows if r["filter"] == f]
        ok = sum(r["pass"] for r in rows if r["filter"] == f)
        print(f"{f}: {ok}/{len(rs)} pairs within {TARGETS[f]:g}× remap; ratios "
              f"{min(rs):.2f}–{max(rs):.2f}")  # fmt: skip
    print(f"load average after: {load_after}")
    path = write_json(Path(a.out) / "bench_first_call.json",
                      {"benchmark": "first_call", "date": now_iso(), "command_line": command_line(),
                       "machine": info, "threads": _threads.thread_settings(),
                       "load_after": load_after, "numba_import": nb, "rows": rows})  # fmt: skip
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
