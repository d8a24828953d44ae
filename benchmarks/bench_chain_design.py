"""Lookup error against chain memory and build time: fixed chains vs ``levels="auto"``.

Run::

    OPENBLAS_NUM_THREADS=1 uv run python benchmarks/bench_chain_design.py
    uv run python benchmarks/bench_chain_design.py --quick      # smoke test
    uv run python benchmarks/bench_chain_design.py --build-only --rounds 4 --threads 2

Source: the real ``esplanade`` probe (``tests/data/probes``, a sun at ~2.5e4, 67 % of
the flux in 0.1 % of the texels) reduced to a ``--width`` × width/2 lat-long (area
filter, negatives clamped), and its 6 × N² cube copy for the fixed chains (the
cmft-compatible preset: ``levels = log2 N + 1``, §3.5's s = 10, b = 1, bilinear reads,
two-level blend) at N = 32 … 256, without and with the analytic sun (``sun="auto"``),
and ``levels="auto"`` chains at tolerances 1e-1 … 3e-3 (from the lat-long itself).
Build time at scale (issue 13's "6×256² at T = 1e-2 in ≤ 3 s"): esplanade's 6 ×
``--cube-size``² cube (area filter from the full probe, negatives clamped), the fixed
cmft-compatible chain from it (``levels = log2 N + 1``, the baseline, same run) and the
``levels="auto"`` chains at T = 1e-1 … 3e-3 (their default ``sun="auto"``), measured
like the others against that cube; each row's CPU and wall time are also given as
ratios to the fixed chain's (``cpu_vs_fixed``, ``wall_vs_fixed``), all under
``--threads`` (default 1) envmap and BLAS threads; ``--rounds R`` then builds the fixed
and the T = 1e-2 auto chain R − 1 more times, interleaved, each from a fresh copy of the
cube (``rounds`` in the JSON).  scipy.spatial is imported before the
first timed build, so no row pays the import.

Error: ``--lookups`` random directions × material exponents log-uniform in the fixed
chain's range [2, 2048], ``|lookup − ref| / max(ref, 1e-3 × mean radiance)`` (largest
channel), against the full-resolution integral over the map each chain was built from
— the residual plus each sun's exact cap integral for chains with suns (the same
measure as ``tests/test_chain_auto.py``).  Max and median per chain; memory is the
levels' float32 bytes; build time wall and CPU (``time.process_time``), one run.
Writes ``bench_out/chain_design.json`` and ``docs/images/chain_design.png``.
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
from common import command_line, machine_info, now_iso, write_json  # noqa: E402

import envmap  # noqa: E402
from envmap.prefilter.mipchain import SUN_MODES  # noqa: E402
from envmap.prefilter.sun import sun_lobe_integral  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
LABELS = {"sun=off": "fixed, sun in levels", "sun=auto": "fixed, sun analytic",
          "auto": 'levels="auto"'}  # fmt: skip


def reference(em, dirs, h, chunk=256):
    """((n+1)/2π) Σ Ω L max(R·d, 0)^n over ``em``'s texels (n = h for the Phong lobe)."""
    px = em.pixels.reshape(-1, em.channels).astype(np.float64)
    om = (em.solid_angle * em.valid).reshape(-1)
    d = em.directions().reshape(-1, 3).astype(np.float64)
    keep = om > 0
    px, om, d = px[keep], om[keep], d[keep]
    out = np.zeros((len(dirs), em.channels))
    for i in range(0, len(dirs), chunk):
        c = np.maximum(dirs[i : i + chunk] @ d.T, 0.0)
        n = h[i : i + chunk, None]
        with np.errstate(divide="ignore"):
            out[i : i + chunk] = ((n + 1) / (2 * math.pi) * np.exp(n * np.log(c)) * om) @ px
    return out


def measure(name, build, src, dirs, h, floor):
    t0, c0 = time.perf_counter(), time.process_time()
    chain = build()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if chain.suns:
        _, res = SUN_MODES.get("auto")(src)
        ref = reference(res, dirs, h)
        for s in chain.suns:
            w = sun_lobe_integral(dirs, s.direction, s.solid_angle, h, "phong")
            ref += w[:, None] * np.asarray(s.radiance)
    else:
        ref = reference(src, dirs, h)
    got = chain.lookup(dirs, h).astype(np.float64)
    err = (np.abs(got - ref) / np.maximum(ref, floor)).max(axis=1)
    mem = sum(lv.pixels.nbytes for lv in chain.levels)
    row = {"chain": name, "levels": chain.num_levels, "suns": len(chain.suns),
           "memory_mib": mem / 2**20, "build_wall_s": wall, "build_cpu_s": cpu,
           "max_error": float(err.max()), "median_error": float(np.median(err)),
           "predicted_error": (chain.design or {}).get("predicted_error"),
           "load_average_1min": os.getloadavg()[0]}  # fmt: skip
    print(f"{name:<24} {row['levels']:>3} lv {row['suns']} suns {row['memory_mib']:8.2f} MiB "
          f"{wall:7.1f} s ({cpu:6.1f} s CPU)  max {row['max_error']:.2e}  median "
          f"{row['median_error']:.2e}", flush=True)  # fmt: skip
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=128, help="lat-long width (default 128)")
    ap.add_argument("--lookups", type=int, default=1000)
    ap.add_argument("--quick", action="store_true", help="64-wide source, 200 lookups, 3 chains")
    ap.add_argument("--cube-size", type=int, default=256,
                    help="face size of the build-time cube (0: skip; default 256)")  # fmt: skip
    ap.add_argument("--threads", type=int, default=1,
                    help="envmap's and BLAS's threads for the build-time rows (default 1: "
                         "fixed and auto chains alike, comparable CPU seconds)")  # fmt: skip
    ap.add_argument("--build-only", action="store_true",
                    help="only the build-time rows (no lat-long chains, no chart)")  # fmt: skip
    ap.add_argument("--rounds", type=int, default=1,
                    help="then the fixed and the T = 1e-2 auto build this many more times, "
                         "interleaved, each from a fresh copy of the cube (CPU and wall "
                         "ratios per round)")  # fmt: skip
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    width, count = (64, 200) if args.quick else (args.width, args.lookups)
    cube_size = min(args.cube_size, 32) if args.quick else args.cube_size
    import scipy.spatial  # noqa: F401  (the cube filter's KD-tree: imported before any timing)

    em = envmap.load(ROOT / "tests/data/probes/esplanade.exr")
    src = em.to("latlong", size=width // 2, filter="area")
    src = src.with_pixels(np.maximum(src.pixels, 0.0))
    om = src.solid_angle * src.valid
    floor = (
        1e-3
        * float(np.max(np.tensordot(om, src.pixels.astype(np.float64), om.ndim)))
        / (4 * math.pi)
    )
    rng = np.random.default_rng(5)
    dirs = rng.normal(size=(count, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    h = np.exp(rng.uniform(math.log(2.0), math.log(2048.0), count))
    rows = []
    sizes = () if args.build_only else (32,) if args.quick else (32, 64, 128, 256)
    for n0 in sizes:
        cube = src.to("cubemap", size=n0, filter="area")
        m = int(math.log2(n0)) + 1
        for sun in ("off", "auto"):
            rows.append(measure(f"fixed {n0}² sun={sun}", lambda c=cube, m=m, n=n0, s=sun:
                                envmap.prefilter(c, "phong", levels=m, size=n, sun=s),
                                cube, dirs, h, floor))  # fmt: skip
    tols = () if args.build_only else (1e-1,) if args.quick else (1e-1, 3e-2, 1e-2, 3e-3)
    for tol in tols:
        rows.append(measure(f"auto T={tol:g}", lambda t=tol: envmap.prefilter(
            src, "phong", levels="auto", tolerance=t, exponent_range=(2.0, 2048.0)),
            src, dirs, h, floor))  # fmt: skip
    build_threads, rounds = None, []
    if cube_size:
        from envmap.threads import limit_threads

        big = em.to("cubemap", size=cube_size, filter="area")
        big = big.with_pixels(np.maximum(big.pixels, 0.0))
        m = int(math.log2(cube_size)) + 1
        with limit_threads(args.threads) as build_threads:
            rows.append(measure(f"build {cube_size}² fixed", lambda: envmap.prefilter(
                big, "phong", levels=m, size=cube_size), big, dirs, h, floor))  # fmt: skip
            fixed = rows[-1]
            for tol in (1e-2,) if args.quick else (1e-1, 3e-2, 1e-2, 3e-3):
                rows.append(measure(f"build {cube_size}² auto T={tol:g}", lambda t=tol:
                                    envmap.prefilter(big, "phong", levels="auto", tolerance=t,
                                                     exponent_range=(2.0, 2048.0)),
                                    big, dirs, h, floor))  # fmt: skip
                rows[-1]["cpu_vs_fixed"] = rows[-1]["build_cpu_s"] / fixed["build_cpu_s"]
                rows[-1]["wall_vs_fixed"] = rows[-1]["build_wall_s"] / fixed["build_wall_s"]
                print(f"  auto T={tol:g} / fixed build: CPU {rows[-1]['cpu_vs_fixed']:.2f}, "
                      f"wall {rows[-1]['wall_vs_fixed']:.2f}")  # fmt: skip
            builds = {
                "fixed": lambda c: envmap.prefilter(c, "phong", levels=m, size=cube_size),
                "auto": lambda c: envmap.prefilter(
                    c, "phong", levels="auto", tolerance=1e-2, exponent_range=(2.0, 2048.0)
                ),
            }
            for r in range(max(0, args.rounds - 1)):
                q = {}
                for name, build in builds.items():
                    fresh = big.with_pixels(big.pixels.copy())  # no cached rotated copies
                    t0, c0 = time.perf_counter(), time.process_time()
                    build(fresh)
                    q[f"{name}_wall_s"] = time.perf_counter() - t0
                    q[f"{name}_cpu_s"] = time.process_time() - c0
                q["cpu_vs_fixed"] = q["auto_cpu_s"] / q["fixed_cpu_s"]
                q["wall_vs_fixed"] = q["auto_wall_s"] / q["fixed_wall_s"]
                q["load_average_1min"] = os.getloadavg()[0]
                rounds.append(q)
                print(
                    f"  round {r + 2}: fixed {q['fixed_wall_s']:.2f} s ({q['fixed_cpu_s']:.2f} "
                    f"CPU), auto T=0.01 {q['auto_wall_s']:.2f} s ({q['auto_cpu_s']:.2f} CPU): "
                    f"CPU {q['cpu_vs_fixed']:.2f}, wall {q['wall_vs_fixed']:.2f}",
                    flush=True,
                )
    out = {"when": now_iso(), "command": command_line(), "machine": machine_info(),
           "threads": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")},
           "build_threads": build_threads, "rounds": rounds,
           "source": f"esplanade {width}x{width // 2} lat-long", "lookups": count,
           "rows": rows}  # fmt: skip
    write_json(ROOT / "bench_out/chain_design.json", out)
    if not args.no_plot and not args.build_only:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for key, ax, label in (("memory_mib", axes[0], "chain memory (MiB)"),
                               ("build_cpu_s", axes[1], "build CPU time (s)")):  # fmt: skip
            for kind, mark in (("sun=off", "o"), ("sun=auto", "s"), ("auto", "^")):
                sel = [r for r in rows if (kind in r["chain"]) if kind != "auto"
                       or r["chain"].startswith("auto")]  # fmt: skip
                ax.loglog([r["max_error"] for r in sel], [r[key] for r in sel], mark + "-",
                          label=LABELS[kind])
                for r in sel:
                    ax.annotate(r["chain"].split()[1], (r["max_error"], r[key]), fontsize=7)
            ax.axvline(1e-2, color="grey", lw=0.5)
            ax.set_xlabel("max relative lookup error")
            ax.set_ylabel(label)
            ax.grid(True, which="both", lw=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"esplanade {width}×{width // 2}: {count} lookups, h log-uniform in [2, 2048]")
        fig.tight_layout()
        png = ROOT / "docs/images/chain_design.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(png, dpi=80)
        print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
