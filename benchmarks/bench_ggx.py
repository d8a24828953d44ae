"""GGX chains (issue 18): time *and* error against brute force, envmap methods vs cmgen.

Run::

    uv run python benchmarks/bench_ggx.py                      # 2048×1024 input, 256 → 16
    uv run python benchmarks/bench_ggx.py --width 512 --size 64 --methods auto fis

Each method runs as a whole process (``envmap prefilter IN OUT --lobe ggx --levels M
--size N0 --method X``; cmgen ``-f exr -s N0 --ibl-ld=DIR --ibl-samples=1024``, the
same level count: cmgen stops at 16²), then every filtered level (m ≥ 1) is compared
at ``--probes`` random texel centres per level with the brute-force split-sum integral
of the *full-resolution input* (:func:`envmap.prefilter.ggx.prefilter_ggx_brute_at`,
analytic normalisation: the full-resolution integral, not a resampled cube's).  Errors:
relative RMS over those texels (``rms(out − ref) / rms(ref)``, all channels) and the
largest ``|out − ref| / mean(ref)``, per level; the row's error is the worst level.

Input: the ``esplanade`` probe (``tests/data/probes``) resampled bilinearly to a
``--width × width/2`` lat-long Radiance HDR (as ``bench_process.py``); negatives
clamped in the reference as ``envmap prefilter`` clamps them.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_process import ENVMAP, bytecode_env, make_input, run_process, threads_note  # noqa: E402
from common import machine_info, machine_summary, now_iso, write_json  # noqa: E402

#: cmgen's GGX levels end at 16² (``--ibl-ld``): N0 = 256 gives 5 levels
CMGEN_MIN_SIZE = 16


def cmgen_levels(folder: Path, name: str, count: int) -> list:
    """cmgen's ``m{m}_{face}.exr`` files as cube maps (faces as stored: ``gl``)."""
    import envmap

    return [
        envmap.load(str(folder / name / f"m{m}_{{face}}.exr"), "cubemap", convention="gl")
        for m in range(count)
    ]


def level_errors(src, levels, rough, probes: int, seed: int = 1) -> list[dict]:
    """Per filtered level: relative RMS and max error vs brute at ``probes`` texels."""
    from envmap import projections
    from envmap.prefilter.ggx import prefilter_ggx_brute_at

    cube = projections.get("cubemap")
    rng = np.random.default_rng(seed)
    out = []
    for m, lv in enumerate(levels):
        if rough[m] ** 2 < 1e-6:
            continue  # level 0: the mirror image, not filtered
        dirs, _ = cube.texel_dirs(lv.shape, np.float64)
        flat = dirs.reshape(-1, 3)
        pick = rng.choice(flat.shape[0], size=min(probes, flat.shape[0]), replace=False)
        got = lv.pixels.reshape(flat.shape[0], -1)[pick, :3].astype(np.float64)
        ref = prefilter_ggx_brute_at(src, rough[m], flat[pick])[:, :3]
        rms = math.sqrt(float(np.mean((got - ref) ** 2)) / float(np.mean(ref**2)))
        worst = float(np.max(np.abs(got - ref))) / float(np.mean(ref))
        out.append({"level": m, "size": lv.shape[1], "roughness": rough[m],
                    "rel_rms": rms, "max_over_mean": worst})  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=2048)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--probes", type=int, default=256, help="texels per level vs brute")
    ap.add_argument("--methods", nargs="+", default=["auto", "fis", "cube"])
    ap.add_argument("--extra", nargs="*", default=[],
                    help="more envmap runs as NAME=OPTIONS, e.g. 'fis256=--method fis "
                    "--samples 256'")  # fmt: skip
    ap.add_argument("--out", default="bench_out/ggx.json")
    args = ap.parse_args()
    bytecode_env(Path(args.out).parent / "pycache")  # as bench_process: .pyc cached
    import envmap
    from envmap.prefilter import load_mipchain
    from envmap.prefilter.ggx import level_roughness

    count = int(math.log2(args.size // CMGEN_MIN_SIZE)) + 1
    rough = [float(level_roughness(m, count)) for m in range(count)]
    info = machine_info()
    print(f"# bench_ggx {now_iso()}; {machine_summary(info)}")
    print(f"# {args.width}×{args.width // 2} HDR → GGX {count} levels {args.size}→"
          f"{args.size >> (count - 1)}; roughness {[round(r, 4) for r in rough]}; "
          f"envmap --threads {args.threads}; errors at {args.probes} texels per level")  # fmt: skip
    runs = {m: ["--method", m] for m in args.methods}
    runs.update({k: v.split() for k, v in (e.split("=", 1) for e in args.extra)})
    rows = []
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        src_path = make_input(args.width, tmp)
        src = envmap.load(src_path, negative="clamp")
        for name, opts in runs.items():
            out = tmp / f"chain_{name}"
            cmd = [*ENVMAP, "--threads", str(args.threads), "prefilter", str(src_path),
                   str(out), "--lobe", "ggx", "--levels", str(count), "--size",
                   str(args.size), "--force", *opts]  # fmt: skip
            r = run_process(cmd, 1)
            levels = list(load_mipchain(out).levels)
            rows.append({"tool": "envmap", "run": name, **r,
                         "errors": level_errors(src, levels, rough, args.probes)})  # fmt: skip
            print(f"  envmap {name}: {r['cpu_s']:.2f} s CPU", flush=True)
        cmgen = shutil.which("cmgen")
        if cmgen:
            cdir = tmp / "cmgen"
            cmd = [cmgen, "-q", "-f", "exr", "-s", str(args.size), f"--ibl-ld={cdir}",
                   "--ibl-samples=1024", str(src_path)]  # fmt: skip
            r = run_process(cmd, 1)
            levels = cmgen_levels(cdir, src_path.stem, count)
            rows.append({"tool": "cmgen", "run": "ibl-ld 1024", **r,
                         "errors": level_errors(src, levels, rough, args.probes)})  # fmt: skip
        else:
            print("# cmgen not installed (Debian libfilament-tools): its row is skipped")
    print("| tool | run | threads | CPU s | wall s | peak RSS MB | load | worst rel. RMS "
          "| worst max/mean | rel. RMS per level |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        e = r["errors"]
        per = " / ".join(f"{x['rel_rms']:.2g}" for x in e)
        print(f"| {r['tool']} | {r['run']} | {threads_note(r['tool'], args.threads)} | "
              f"{r['cpu_s']:.2f} | {r['wall_s']:.2f} | "
              f"{r['peak_rss_mb']:.0f} | {r['load']:.1f} | "
              f"{max(x['rel_rms'] for x in e):.3g} | "
              f"{max(x['max_over_mean'] for x in e):.3g} | {per} |")  # fmt: skip
    path = write_json(Path(args.out), {"when": now_iso(), "machine": info, "args": vars(args),
                                       "roughness": rough, "rows": rows})  # fmt: skip
    print(f"# wrote {path}")


if __name__ == "__main__":
    main()
