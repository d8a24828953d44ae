"""Benchmark: a Phong chain from a lat-long file — working cube size vs time, peak memory
and accuracy against the full-resolution integral over the lat-long texels (issue 18).

Run::

    uv run python benchmarks/bench_working_cube.py                 # 2048×1024 → 6×256², 9 levels
    uv run python benchmarks/bench_working_cube.py --width 512 --size 64 --levels 7   # quick

Input: the real ``esplanade`` probe (``tests/data/probes``, it has the sun), resampled
bilinearly to a ``width × width/2`` lat-long.  Each variant builds
``build_mipchain(src, "phong", levels, size, method="auto")`` in its own process (so its
peak RSS, ``ru_maxrss``, is its own) with the working cube of
``working_cube_size`` for ``k`` texels per HWHM of the narrowest lobe (``k = inf``: the
cube of as many texels as the input, the behaviour before this change).  Times are the
whole build (the area resampling to the working cube + every level) with the thread
count given (``--threads``, recorded).

Accuracy: per level, at ``--texels`` target texels (half of them random, half the
nearest to the sun), the relative error against
``P(R) = Σ Ω L max(R·d, 0)^n / Σ Ω max(R·d, 0)^n`` over the **lat-long** texels (written
here with numpy: the full-resolution integral the chain approximates), per channel
``|got − ref| / max(ref, 1e-3 × mean radiance)``, the largest channel; reported as the
max and the RMS over those texels.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import machine_info, machine_summary, now_iso, write_json  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT / "tests" / "data" / "probes" / "esplanade.exr"


def _input(width: int):
    import envmap

    return envmap.load(PROBE).to("latlong", size=width // 2, filter="bilinear")


def _one(args: argparse.Namespace) -> None:
    """Child process: build one chain, save its levels, print time/RSS as JSON."""
    import envmap.prefilter.mipchain as mc
    from envmap.threads import set_threads

    set_threads(args.threads)
    em = _input(args.width)
    k = float(args.one)
    mc.WORKING_TEXELS_PER_HWHM = k
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0, c0 = time.perf_counter(), time.process_time()
    chain = mc.build_mipchain(em, "phong", levels=args.levels, size=args.size, method="auto")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    np.savez(args.save, *[lv.pixels for lv in chain.levels])
    ns = [float(x) for x in chain.lobe_exponents]
    w = mc.working_cube_size(em, max(ns), args.size, k)
    out = {"k": k, "working": w, "wall_s": wall, "cpu_s": cpu, "peak_rss_mb": peak / 1024,
           "rss_before_mb": base / 1024, "exponents": ns}  # fmt: skip
    print(json.dumps(out))


def _reference(em, dirs: np.ndarray, n: float, chunk: int = 8) -> np.ndarray:
    """The discrete full-resolution integral over ``em``'s texels at ``dirs (m, 3)``."""
    px = em.pixels.reshape(-1, em.channels).astype(np.float64)
    om = (em.solid_angle * em.valid).reshape(-1).astype(np.float64)
    d = em.directions().reshape(-1, 3).astype(np.float64)
    out = np.zeros((len(dirs), px.shape[1]))
    for i in range(0, len(dirs), chunk):
        c = np.maximum(dirs[i : i + chunk] @ d.T, 1e-300)
        w = np.exp(n * np.log(c)) * om
        out[i : i + chunk] = (w @ px) / w.sum(axis=1, keepdims=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=2048)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--levels", type=int, default=9)
    ap.add_argument("--k", type=float, nargs="+", default=[math.inf, 3.0])
    ap.add_argument("--texels", type=int, default=64)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="bench_out/working_cube.json")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--save", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        _one(args)
        return

    from envmap import projections
    from envmap.metrics import luminance

    cube = projections.get("cubemap")
    em = _input(args.width)
    mean = float(np.mean(em.pixels))
    sun = em.directions().reshape(-1, 3)[np.argmax(luminance(em.pixels).reshape(-1))]
    rows = []
    refs: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # per level: the same texels for every k
    with tempfile.TemporaryDirectory() as tmp:
        for k in args.k:
            save = str(Path(tmp) / f"k{k}.npz")
            cmd = [sys.executable, __file__, "--one", str(k), "--save", save]
            cmd += ["--width", str(args.width), "--size", str(args.size)]
            cmd += ["--levels", str(args.levels), "--threads", str(args.threads)]
            res = json.loads(subprocess.run(cmd, check=True, capture_output=True,
                                            text=True).stdout.splitlines()[-1])  # fmt: skip
            levels = np.load(save)
            errs = []
            for m, n in enumerate(res["exponents"]):
                px = levels[f"arr_{m}"].reshape(-1, em.channels).astype(np.float64)
                if m not in refs:
                    nm = max(1, args.size >> m)
                    d = cube.texel_dirs(cube.shape(nm), np.float64)[0].reshape(-1, 3)
                    t = min(args.texels, d.shape[0])
                    near = np.argsort(-(d @ sun))[: t // 2]
                    rand = np.random.default_rng(m).choice(d.shape[0], t - near.size)
                    pick = np.unique(np.concatenate([near, rand]))
                    refs[m] = (pick, _reference(em, d[pick], n))
                pick, ref = refs[m]
                e = (np.abs(px[pick] - ref) / np.maximum(ref, 1e-3 * mean)).max(axis=1)
                errs.append({"level": m, "n": n, "max": float(e.max()),
                             "rms": float(np.sqrt(np.mean(e * e)))})  # fmt: skip
            res["errors"] = errs
            rows.append(res)

    info = machine_info()
    write_json(args.out, {"when": now_iso(), "machine": info, "args": vars(args), "rows": rows})
    print(f"# working cube, {args.width}×{args.width // 2} lat-long → {args.levels} levels "
          f"6×{args.size}², auto, threads {args.threads}; {machine_summary(info)}")  # fmt: skip
    print("| k (texels/HWHM) | working cube | wall s | CPU s | peak RSS MB | max err L0 | "
          "max err L1 | max err (all) | RMS err L0 |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        e = r["errors"]
        print(f"| {r['k']:g} | 6×{r['working']}² | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
              f"{r['peak_rss_mb']:.0f} | {e[0]['max']:.2e} | {e[min(1, len(e) - 1)]['max']:.2e} "
              f"| {max(x['max'] for x in e):.2e} | {e[0]['rms']:.2e} |")  # fmt: skip


if __name__ == "__main__":
    main()
