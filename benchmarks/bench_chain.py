"""Benchmark of a Phong mip chain (docs/conventions.md §3.5): time and error per level vs brute.

Run::

    uv run python benchmarks/bench_chain.py                 # 6×256² and 6×512² sources
    uv run python benchmarks/bench_chain.py --sizes 256     # one size
    uv run python benchmarks/bench_chain.py --quick         # 6×64², for a smoke test
    OPENBLAS_NUM_THREADS=1 uv run python benchmarks/bench_chain.py   # see below

The chain is ``build_mipchain(src, "phong", size=N, levels=log2 N + 1, s=10, b=1,
method=METHOD)`` (default ``auto``: per level the planner's choice, which is the
24-fold symmetric cube filter for every cube level of even size).  Each level is
rebuilt alone for its wall and CPU (``time.process_time``) time, and compared with the
**brute-force discrete integral over the full-resolution source** (the chain's input, not
a level's downsampled source: the error includes any downsampling) at ``--probe-texels``
random target texels (``prefilter_brute_at``; all texels if fewer) with the same
normalisation mode the level used: the solid-angle weighted relative RMSE of luminance
over those texels (§6.1).  The brute time on those texels is measured in the same run
and extrapolated linearly to the level's full texel count (``brute_est_s``; the
reference is O(T·S), so linear in T is exact up to cache effects): the speed-up.

Scenes: the analytic sky + 3° sun (60× the sky) + patches (``probes_synth``), and the
real ``esplanade`` probe (``tests/data/probes``, resampled to the cube) unless ``--no-real``.
``--blinn`` adds the view-dependent Blinn–Phong table's error against the exact
half-vector integral, next to the h/4 Phong approximation (``envmap.prefilter.blinn``):
sky + sun + patches and the sunless sky on a 6×64² cube, tables of face 32 at N·V ∈
{1, 0.7, 0.3, 0.1}, Blinn exponents 16 … 1024, evaluated at 384 lobe axes on texel
centres (random planes of incidence), plus N·V = 0.5 (interpolated between slices);
relative RMSE of luminance.

Target (issue 5): 6×256², 9 levels ≤ 10 s with every level ≤ 1e-3; 6×512² ≤ 40 s.
Timings on a shared machine are noisy; both wall and CPU time are reported.  OpenBLAS's
threads spin badly when the other core is busy: ``OPENBLAS_NUM_THREADS=1`` gives stable
times there (the JSON records the setting).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import machine_info, machine_summary, now_iso, write_json  # noqa: E402

import envmap  # noqa: E402
import probes_synth as ps  # noqa: E402
from envmap.metrics import luminance  # noqa: E402
from envmap.prefilter import PREFILTER_METHODS, build_mipchain  # noqa: E402
from envmap.prefilter.brute import prefilter_brute_at  # noqa: E402
from envmap.prefilter.mipchain import chain_source  # noqa: E402

TARGET_S = {256: 10.0, 512: 40.0}
TOLERANCE = 1e-3
PROBES = Path(__file__).resolve().parents[1] / "tests" / "data" / "probes"


def scenes(size: int, real: bool) -> dict[str, envmap.EnvMap]:
    out = {"sky_sun_patches": ps.render(ps.DEFAULT_PROBE, "cubemap", size, samples_per_axis=1)}
    path = PROBES / "esplanade.exr"
    if real:  # shipped with the repository: a missing file is an error
        em = envmap.load(path, "latlong")
        out["esplanade"] = em.to("cubemap", size=size, filter="bilinear")
    return out


def level_error(
    src: envmap.EnvMap, lv: envmap.EnvMap, n: float, k: int, rng: np.random.Generator
) -> tuple[float, float, int]:
    """(relative RMSE of luminance at ≤ k random texels, brute seconds there, texels)."""
    dirs = lv.directions(np.float64).reshape(-1, 3)
    omega = lv.solid_angle.reshape(-1)
    idx = np.arange(dirs.shape[0]) if dirs.shape[0] <= k else rng.choice(dirs.shape[0], k, False)
    recent = " ".join(lv.meta["provenance"][-3:])
    mode = "discrete" if "normalization=discrete" in recent else "analytic"
    t0 = time.perf_counter()
    ref = prefilter_brute_at(src, n, dirs[idx], normalization=mode)
    tb = time.perf_counter() - t0
    got = lv.pixels.reshape(-1, lv.channels)[idx].astype(np.float64)
    ya, yb = luminance(got), luminance(ref)
    w = omega[idx]
    return float(math.sqrt(np.sum(w * (ya - yb) ** 2) / np.sum(w * yb**2))), tb, idx.size


def run_chain(name: str, src: envmap.EnvMap, size: int, method: str, k: int) -> dict:
    levels = int(math.log2(size)) + 1
    t0, c0 = time.perf_counter(), time.process_time()
    chain = build_mipchain(src, "phong", levels=levels, size=size, method=method)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rng = np.random.default_rng(0)
    rows = []
    print(f"\n{name}: cube 6×{size}², {levels} levels, method {method}")
    print(f"  chain: wall {wall:.2f} s, cpu {cpu:.2f} s (target ≤ {TARGET_S.get(size, '-')} s)")
    head = ("m", "face", "n", "src", "method", "wall s", "cpu s", "brute est s", "speed-up",
            "e_rel", "texels")  # fmt: skip
    print("  " + " ".join(f"{h:>11s}" for h in head))
    for m, (lv, n) in enumerate(zip(chain.levels, chain.lobe_exponents, strict=True)):
        lsrc = chain_source(src, method, lv.projection)  # every level: the full-resolution input
        s = lsrc.size
        t1, c1 = time.perf_counter(), time.process_time()
        PREFILTER_METHODS.get(method)(lsrc, n, lv.projection, lv.size)  # the level alone, timed
        lw, lc = time.perf_counter() - t1, time.process_time() - c1
        err, tb, used = level_error(src, lv, n, k, rng)
        est = tb * (6 * lv.size**2) / used
        prov = [p for p in lv.meta["provenance"] if p.startswith("auto:")]
        chosen = prov[-1].split(" (")[0][6:] if prov else method
        print(
            f"  {m:>11d} {lv.size:>11d} {n:>11.4g} {s:>11d} {chosen[:11]:>11s} {lw:>11.3f}"
            f" {lc:>11.3f} {est:>11.2f} {est / max(lw, 1e-9):>11.0f} {err:>11.2e} {used:>11d}"
        )
        rows.append({"level": m, "face": lv.size, "n": n, "source_face": s, "method": chosen,
                     "wall_s": lw, "cpu_s": lc, "brute_s_on_texels": tb, "texels": used,
                     "brute_est_s": est, "speedup": est / max(lw, 1e-9), "e_rel": err,
                     "meets_tolerance": err <= TOLERANCE})  # fmt: skip
    ok = all(r["meets_tolerance"] for r in rows) and wall <= TARGET_S.get(size, math.inf)
    print(f"  {'PASS' if ok else 'MISS'}: max e_rel {max(r['e_rel'] for r in rows):.2e}")
    return {"scene": name, "size": size, "levels": levels, "method": method,
            "chain_wall_s": wall, "chain_cpu_s": cpu, "target_s": TARGET_S.get(size),
            "tolerance": TOLERANCE, "pass": ok, "per_level": rows}  # fmt: skip


def blinn_errors(name: str, src: envmap.EnvMap, size: int = 32) -> list[dict]:
    """Table vs exact and h/4 vs exact (module notes, ``--blinn``)."""
    from envmap.prefilter import blinn_exact_at, build_blinn_table, prefilter_brute

    hs, mus = [16.0, 64.0, 256.0, 1024.0], (1.0, 0.7, 0.3, 0.1)
    t0 = time.perf_counter()
    table = build_blinn_table(src, hs, mus, size=size)
    print(f"\nBlinn–Phong table {name}: built in {time.perf_counter() - t0:.1f} s")
    print(f"  {'h':>6s} {'N·V':>5s} {'table':>9s} {'h/4':>9s}")
    rng = np.random.default_rng(3)
    d0 = table.maps[0][0].directions().reshape(-1, 3)[::16]
    rows = []
    for hi, h in enumerate(hs):
        approx = prefilter_brute(src, h / 4, "cubemap", size)
        for mu in (*mus, 0.5):
            mi = mus.index(mu) if mu in mus else None
            dl = table.delta[mi][hi] if mi is not None else 0.0
            v = np.cross(d0, rng.normal(size=d0.shape))
            v /= np.linalg.norm(v, axis=1)[:, None]
            r = math.cos(dl) * d0 - math.sin(dl) * v
            t = math.sin(dl) * d0 + math.cos(dl) * v
            n = math.cos(math.acos(mu)) * r + math.sin(math.acos(mu)) * t
            e = 2 * mu * n - r
            ex = luminance(blinn_exact_at(src, h, n, e))
            tb = luminance(table.lookup(n, e, h).astype(np.float64))
            ap = luminance(envmap.sample(approx, r).astype(np.float64))
            et = float(np.sqrt(np.sum((tb - ex) ** 2) / np.sum(ex**2)))
            ea = float(np.sqrt(np.sum((ap - ex) ** 2) / np.sum(ex**2)))
            note = "  (between slices)" if mi is None else ""
            print(f"  {h:6.0f} {mu:5.2f} {et:9.2e} {ea:9.2e}{note}")
            rows.append({"scene": name, "h": h, "nv": mu, "table": et, "h_over_4": ea})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    ap.add_argument("--method", default="auto")
    ap.add_argument("--probe-texels", type=int, default=400)
    ap.add_argument("--no-real", action="store_true", help="skip the esplanade probe")
    ap.add_argument("--quick", action="store_true", help="6×64², synthetic scene only")
    ap.add_argument("--blinn", action="store_true", help="also the Blinn–Phong table")
    ap.add_argument("--no-chain", action="store_true", help="skip the chain timings")
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    sizes = [64] if a.quick else a.sizes
    info = machine_info()
    print(machine_summary(info))
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}")
    results, blinn = [], []
    for size in [] if a.no_chain else sizes:
        for name, src in scenes(size, real=not (a.no_real or a.quick)).items():
            results.append(run_chain(name, src, size, a.method, a.probe_texels))
    if a.blinn:
        from probes_synth import SkySunPatches

        sky = SkySunPatches(sun_rgb=(0.0, 0.0, 0.0), sun_radius_deg=0.0, patches=())
        for name, fn in (("sky_sun_patches", ps.DEFAULT_PROBE), ("sky_only", sky)):
            blinn += blinn_errors(name, ps.render(fn, "cubemap", 64, samples_per_axis=4))
    out = write_json(Path(a.out) / "bench_chain.json", {
        "date": now_iso(), "machine": info,
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "results": results, "blinn": blinn})  # fmt: skip
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
