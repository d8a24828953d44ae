"""Benchmark of ``envmap.export``: a 6×256² 9-level chain to every format, and the error
of each texel encoding per level on a real probe.

Run::

    uv run python benchmarks/bench_export.py            # 6×256², 9 levels, median of 5
    uv run python benchmarks/bench_export.py --quick    # 6×32², 6 levels, median of 2

The chain's levels are the real probe ``tests/data/probes/dawn.exr`` resampled to the
cube (``filter='area'``) at ``256 >> m``, with Filament's roughness per level (linear
roughness for ``gltf-ibl``): export does not look at how the levels were filtered, and
building them with a prefilter would only add a constant.  Each timed call is the whole
``envmap.export`` (SH projection of level 0, encoding, container, atomic write to a
fresh folder each call: the usual case, a new file; replacing existing files costs more
on ext4, whose rename over a file flushes it first).  Target (issue 14): ≤ 0.2 s per
format beyond building the chain, judged on the median CPU time of the timed calls
(process time; the wall median is printed beside it, but on the shared 2-core machine
other jobs inflate it by 2–5×).  Baseline in the same run: ``raw`` — the chain's
levels converted to RGBA half floats and written as one file (the bytes an RGBA16F
container holds, with no header, SH or metadata): each format's time is also quoted as
a multiple of it.

Second table: per level, the relative error ``max |ΔY| / Y`` of luminance (over texels
with ``Y ≥ 1e-3`` of the level's peak) and the solid-angle weighted relative RMSE of
what ``envmap.load`` reads back from a KTX2 of each encoding
(:func:`envmap.export.level_error`), and the share of texels clipped at the encoding's
range (RGBM: 8, RGBD: 255).  Output: tables and
``<out>/bench_export.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import machine_info, machine_summary, median_time, now_iso, write_json  # noqa: E402

import envmap  # noqa: E402
from envmap.prefilter import MipChain  # noqa: E402

TARGET_S = 0.2
PROBE = Path(__file__).resolve().parent.parent / "tests" / "data" / "probes" / "dawn.exr"
JOBS = [  # (format, encoding, extra options, output name)
    ("ktx2", "rgba16f", {}, "ibl.ktx2"),
    ("ktx2", "rgba16f", {"supercompression": "zstd"}, "ibl_zstd.ktx2"),
    ("ktx2", "rgb9e5", {}, "ibl_e5.ktx2"),
    ("ktx2", "rgbm", {}, "ibl_rgbm.ktx2"),
    ("dds", "rgba16f", {}, "ibl.dds"),
    ("dds", "rgba32f", {}, "ibl32.dds"),
    ("ktx1", "rgba16f", {}, "ibl.ktx"),
    ("filament", "rgba16f", {}, "filament"),
    ("gltf-ibl", "rgbd", {}, "ibl.gltf"),
    ("threejs", "rgba16f", {}, "threejs"),
]


def chain_of(em: envmap.EnvMap, n0: int, levels: int, linear: bool) -> MipChain:
    lv = tuple(em.to("cubemap", size=max(1, n0 >> m), filter="area") for m in range(levels))
    if linear:
        r = tuple(m / (levels - 1) for m in range(levels))
    else:
        r = tuple(1 - math.sqrt(1 - m / (levels - 1)) for m in range(levels))
    return MipChain(lv, "ggx", (1.0,) * levels, (1.0,) * levels, roughness=r)


def encoding_errors(chain: MipChain, folder: Path) -> list[dict]:
    """Per encoding and level, :func:`envmap.export.level_error` of what envmap.load
    reads back from a KTX2 of that encoding (the whole file round trip)."""
    rows = []
    for enc in ("rgba16f", "rgba32f", "rgb9e5", "rgbm", "rgbd"):
        out = folder / f"err_{enc}.ktx2"
        envmap.export(chain, out, encoding=enc, force=True)
        rng = envmap.export.ENCODINGS.get(enc).range
        per = [{"level": m, **envmap.export.level_error(envmap.load(out, part=m), ref, rng)}
               for m, ref in enumerate(chain.levels)]  # fmt: skip
        rows.append({"encoding": enc, "range": rng, "levels": per})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    n0, levels = (32, 6) if a.quick else (256, 9)
    reps = a.repeats or (2 if a.quick else 5)
    em = envmap.load(PROBE)
    chains = {False: chain_of(em, n0, levels, False), True: chain_of(em, n0, levels, True)}
    info = machine_info()
    print(machine_summary(info))
    print(f"chain 6×{n0}², {levels} levels (dawn.exr, area-resampled levels), median of {reps}")
    print(f"{'format':>9s} {'encoding':>9s} {'extra':>6s} {'wall ms':>8s} {'CPU ms':>8s} "
          f"{'MiB':>7s}  × raw (wall, CPU)  target (CPU)")  # fmt: skip
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        fresh = iter(range(10**6))

        def new_dir() -> Path:
            d = folder / f"run{next(fresh)}"
            d.mkdir()
            return d

        def raw(d: Path, chain=chains[False]) -> None:
            data = b"".join(np.concatenate([lv.pixels, np.ones_like(lv.pixels[..., :1])],
                                           axis=-1).astype("<f2").tobytes()
                            for lv in chain.levels)  # fmt: skip
            (d / "raw.bin").write_bytes(data)

        def timed(fn):
            """Wall median (median_time) and the median CPU time of the same timed calls
            (process time: on a shared machine other jobs inflate wall time, not this)."""
            cpu: list[float] = []

            def one(d: Path):
                c0 = time.process_time()
                out = fn(d)
                cpu.append(time.process_time() - c0)
                return out

            t = median_time(one, repeats=reps, setup=new_dir)
            return t, float(np.median(cpu[1:]))  # cpu[0]: the warm-up call

        base, base_cpu = timed(raw)
        print(f"{'raw':>9s} {'rgba16f':>9s} {'':>6s} {base.median_ms:8.1f} {base_cpu * 1e3:8.1f}"
              f" {'':>7s}  (baseline: half floats to one file)")  # fmt: skip
        for fmt, enc, extra, name in JOBS:
            chain = chains[fmt == "gltf-ibl"]

            def job(d: Path, chain=chain, fmt=fmt, enc=enc, extra=extra, name=name):
                return envmap.export(chain, d / name, fmt, encoding=enc, **extra)

            t, cpu = timed(job)
            files = job(new_dir())
            mib = sum(Path(f).stat().st_size for f in files) / 2**20
            ok = cpu <= TARGET_S
            tag = "zstd" if extra else ""
            ratio, ratio_cpu = t.median / base.median, cpu / base_cpu
            print(f"{fmt:>9s} {enc:>9s} {tag:>6s} {t.median_ms:8.1f} {cpu * 1e3:8.1f} {mib:7.2f}"
                  f"  {ratio:5.1f}× {ratio_cpu:5.1f}×  {'PASS' if ok else 'MISS'}")  # fmt: skip
            rows.append({"format": fmt, "encoding": enc, "extra": extra, "time": t.as_dict(),
                         "cpu_s": cpu, "ratio_raw": ratio, "ratio_raw_cpu": ratio_cpu,
                         "mib": mib, "files": len(files), "pass": ok})  # fmt: skip
        errs = encoding_errors(chains[False], folder)
    print("\nencoding error per level (KTX2 → envmap.load; luminance, texels ≥ 1e-3 of peak)")
    print(f"{'encoding':>9s} " + " ".join(f"{'L' + str(m):>17s}" for m in range(levels)))
    for r in errs:
        cells = [f"{p['max_rel']:.1e}/{p['rel_rmse']:.1e}" for p in r["levels"]]
        print(f"{r['encoding']:>9s} " + " ".join(f"{c:>17s}" for c in cells))
    clip = {r["encoding"]: r["levels"][0]["clipped"] for r in errs if r["range"]}
    print("level-0 texels above the range: " + ", ".join(f"{k} {v:.2%}" for k, v in clip.items()))
    path = write_json(Path(a.out) / "bench_export.json", {
        "when": now_iso(), "machine": info, "size": n0, "levels": levels,
        "repeats": reps, "target_s": TARGET_S, "baseline_raw": base.as_dict(),
        "baseline_raw_cpu_s": base_cpu, "exports": rows,
        "results": rows, "encoding_errors": errs,
    })  # fmt: skip
    print(f"wrote {path}")
    return 0  # the verdict per format is in the table and the JSON ("pass"), not the exit code


if __name__ == "__main__":
    raise SystemExit(main())
