"""Spatial (cut-off cone, sparse) Phong prefiltering vs brute force for narrow lobes.

Run::

    uv run python benchmarks/bench_spatial.py            # n = 256, 2048; median of 5
    uv run python benchmarks/bench_spatial.py --quick    # n = 2048 only, median of 3

Source: the analytic probe (``probes_synth.DEFAULT_PROBE``) rendered into a 6×64² cube
(4² samples per texel); target 6×24² faces, cut-off ε = 1e-4 (the settings of
``tests/test_prefilter_spatial.py``).  Per Phong exponent n, in one run:

* **brute** (the baseline): ``prefilter_brute`` of the source ``spatial_source`` gives
  for n — every source texel weighed for every target texel;
* **spatial, 1st call**: ``prefilter_spatial`` with its kernel cache cleared first
  (kernel construction included);
* **spatial, cached**: the same call again (kernel reused, one sparse product);

times as medians, each also as a ratio to the brute median of the same run, and the
spatial map's solid-angle weighted relative RMSE of luminance against brute (docs/conventions.md
§6.1; bounded by the cut-off, ≤ ε^((n+1)/n), see the test).  The claim this records
(moved here from the test suite, where a timing cannot be asserted reliably): for narrow
lobes the spatial filter is much faster than brute at the same accuracy.

Output: a Markdown table on stdout and ``<out>/bench_spatial.json`` (machine info, every
run time).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import (  # noqa: E402
    command_line,
    machine_info,
    machine_summary,
    median_time,
    now_iso,
    write_json,
)

import probes_synth as ps  # noqa: E402
from envmap.metrics import rel_rmse_luminance  # noqa: E402
from envmap.prefilter import prefilter_brute  # noqa: E402
from envmap.prefilter import spatial as spm  # noqa: E402
from envmap.prefilter.spatial import prefilter_spatial, spatial_source  # noqa: E402

EPS = 1e-4
SOURCE = 64
TARGET = 24


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="n = 2048 only, median of 3")
    ap.add_argument("--repeats", type=int, default=None, help="timed runs (default 5)")
    ap.add_argument("--out", default="bench_out", help="output folder (default bench_out)")
    a = ap.parse_args(argv)
    reps = a.repeats or (3 if a.quick else 5)
    if reps < 1:
        ap.error("--repeats must be ≥ 1")
    exponents = (2048.0,) if a.quick else (256.0, 2048.0)
    info = machine_info()
    print(f"# spatial vs brute Phong prefilter (6×{SOURCE}² → 6×{TARGET}², ε = {EPS:g})")
    print(machine_summary(info))
    probe = ps.render(ps.DEFAULT_PROBE, "cubemap", SOURCE, samples_per_axis=4)
    print(
        "| n | source | brute ms | spatial 1st ms | 1st / brute | spatial cached ms "
        "| cached / brute | e_rel vs brute |"
    )
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for n in exponents:
        src = spatial_source(probe, n)
        brute = median_time(
            lambda s=src, n=n: prefilter_brute(s, n, "cubemap", TARGET),
            repeats=reps,
            warmup=0,
            budget_s=30.0,
        )
        first = median_time(  # setup's return value (None) is passed as the first arg
            lambda _, n=n: prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS),
            repeats=reps,
            warmup=0,
            setup=spm.clear_cache,
        )
        cached = median_time(
            lambda n=n: prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS), repeats=reps
        )
        err = rel_rmse_luminance(
            prefilter_spatial(probe, n, "cubemap", TARGET, eps=EPS),
            prefilter_brute(src, n, "cubemap", TARGET),
        )
        row = {
            "n": n,
            "source_shape": list(src.shape),
            "target_size": TARGET,
            "eps": EPS,
            "brute": brute.as_dict(),
            "spatial_first": first.as_dict(),
            "spatial_cached": cached.as_dict(),
            "ratio_first_to_brute": first.median / brute.median,
            "ratio_cached_to_brute": cached.median / brute.median,
            "e_rel_vs_brute": err,
        }
        rows.append(row)
        print(
            f"| {n:g} | 6×{src.shape[1]}² | {brute.median_ms:.1f} | {first.median_ms:.1f} "
            f"| {row['ratio_first_to_brute']:.3f} | {cached.median_ms:.2f} "
            f"| {row['ratio_cached_to_brute']:.4f} | {err:.2e} |"
        )
    path = write_json(
        Path(a.out) / "bench_spatial.json",
        {
            "benchmark": "spatial_vs_brute",
            "date": now_iso(),
            "command_line": command_line(),
            "args": vars(a),
            "machine": info,
            "results": rows,
        },
    )
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
