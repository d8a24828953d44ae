"""Benchmark of ``envmap.convert``: speed against a bare ``cv2.remap``, and accuracy
against the analytic probe.

Run::

    uv run python benchmarks/bench_convert.py            # full size (≈ 2 min on 2 cores)
    uv run python benchmarks/bench_convert.py --quick    # 4× smaller, 3 repeats (smoke test)
    uv run python benchmarks/bench_convert.py --out DIR --repeats 9

Jobs (RGB float32): lat-long 2048×1024 → cube 6×512², cube 6×512² → lat-long 2048×1024
(the way back), mirror ball 1024² → lat-long 2048×1024; each with every filter of
``envmap.FILTERS``.  For each job × filter:

* **second call** — median wall time of the whole ``envmap.convert`` call with the
  coordinate maps and the source atlas already cached (same EnvMap, same shapes);
* **first call** — median wall time with everything cleared before each timed call:
  ``MAP_CACHE``, every ``functools.lru_cache`` of the ``envmap`` modules (texel
  directions / uv / solid angles, atlas plans) and the per-map atlas (a fresh
  ``EnvMap`` around the same pixels each time);
* **remap** — the floor: ``cv2.remap(atlas, xy, None, flag)`` alone on the same
  precomputed maps and atlas, with the filter's interpolation flag.  ``area`` (k×k
  supersampling over a mip pyramid) has no single-remap equivalent: its ratios are
  quoted against the *bilinear* remap of the same job (marked ``*``);
* ratios second/remap and first/remap with the targets of the issue (bilinear second
  call ≤ 1.5× remap, first call ≤ 4× remap); PASS/MISS is printed for every row
  (for the other filters for information) and never fails the script;
* accuracy — ``e_rel`` (docs/conventions.md §6 solid-angle weighted relative RMSE of
  luminance) and the largest per-channel flux error of the result against the
  analytic probe rendered directly into the target grid as texel averages
  (``--ref-samples-per-axis``² samples per texel; the source is rendered the same way at
  ``--src-samples-per-axis``).  Each reference is rendered once and reused.  Note that the sun is a
  hard-edged 3° disk of radiance 60: texel averages with few samples per texel are
  themselves a few per cent off in ``e_rel`` (2² vs 6² samples per texel ≈ 2.5–3 % at full size),
  so ``e_rel`` here contains the references' own sampling error.

Very slow first calls (``area``) stop after ``--first-budget`` seconds of timed runs
(at least one run); such rows show ``(n=…)``.

Optionally times ``py360convert.e2c`` (if importable; it is not a dependency — try
``uv run --with py360convert python benchmarks/bench_convert.py``) on the lat-long →
cube job as an external baseline, as a second call (its own ``lru_cache`` of
coordinates warm) and a first call (those caches cleared).

Output: a table on stdout and ``<out>/bench_convert.json`` (machine info, date,
command line, every measurement with all run times).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (  # noqa: E402
    command_line,
    machine_info,
    machine_summary,
    median_time,
    now_iso,
    write_json,
)

import envmap  # noqa: E402
import probes_synth  # noqa: E402
from envmap.metrics import flux_error, rel_rmse_luminance  # noqa: E402
from envmap.sampling import filters as filters_mod  # noqa: E402
from envmap.sampling.footprint import source_atlas  # noqa: E402
from envmap.sampling.maps import MAP_CACHE, point_maps  # noqa: E402

TARGET_SECOND = 1.5  # × remap, bilinear second call
TARGET_FIRST = 4.0  # × remap, bilinear first call


@dataclass(frozen=True)
class Job:
    name: str
    src: str
    src_size: int
    dst: str
    dst_size: int

    def describe(self) -> str:
        def dims(proj: str, size: int) -> str:
            shape = envmap.projections.get(proj).shape(size)
            if len(shape) == 3:
                return f"{proj} {shape[0]}×{shape[1]}²"
            return f"{proj} {shape[1]}×{shape[0]}"

        return f"{dims(self.src, self.src_size)} → {dims(self.dst, self.dst_size)}"


def jobs(scale: int) -> list[Job]:
    """The benchmark jobs; ``scale`` divides every size (4 for ``--quick``)."""
    return [
        Job("latlong→cube", "latlong", 1024 // scale, "cubemap", 512 // scale),
        Job("cube→latlong", "cubemap", 512 // scale, "latlong", 1024 // scale),
        # a 1024² ball holds ≈ π·512² texels, resampled to the standard 2:1 lat-long of
        # the other jobs (its pole rows then oversample the ball, the usual use case)
        Job("mirror_ball→latlong", "mirror_ball", 1024 // scale, "latlong", 1024 // scale),
    ]


# ------------------------------------------------------------------------------------
# caches
# ------------------------------------------------------------------------------------
def lru_caches(package: str) -> list[Any]:
    """Every ``functools.lru_cache`` wrapper at module or class level in the loaded
    modules of ``package`` (for envmap: texel tables, solid angles, atlas plans …)."""
    found: list[Any] = []

    def add(obj: Any) -> None:
        if callable(getattr(obj, "cache_clear", None)) and hasattr(obj, "cache_info"):
            if not any(obj is f for f in found):
                found.append(obj)

    for name, mod in list(sys.modules.items()):
        if mod is None or not (name == package or name.startswith(package + ".")):
            continue
        for obj in list(vars(mod).values()):
            add(obj)
            if isinstance(obj, type) and obj.__module__ == name:
                for attr in vars(obj).values():
                    add(getattr(attr, "__func__", attr))
    return found


def clear_caches() -> None:
    """Forget every cached map, table and plan (a "first call" state)."""
    MAP_CACHE.clear()
    from envmap.projections import base
    from envmap.sampling import atlas

    named = [base._texel_dirs_cached, base._texel_uv_cached, atlas.atlas_plan]
    named += [getattr(base, "_solid_angle_cached", None)]
    for fn in named + lru_caches("envmap"):
        if fn is not None:
            fn.cache_clear()


# ------------------------------------------------------------------------------------
# measurements
# ------------------------------------------------------------------------------------
class References:
    """Analytic probe renders, each (projection, size, samples per axis) rendered once."""

    def __init__(self) -> None:
        self._d: dict[tuple[str, int, int], envmap.EnvMap] = {}
        self.seconds: dict[str, float] = {}

    def get(self, proj: str, size: int, samples_per_axis: int) -> envmap.EnvMap:
        key = (proj, size, samples_per_axis)
        if key not in self._d:
            t0 = time.perf_counter()
            self._d[key] = probes_synth.render(
                probes_synth.DEFAULT_PROBE, proj, size, samples_per_axis=samples_per_axis
            )
            self.seconds[f"{proj}/{size}/k{samples_per_axis}"] = time.perf_counter() - t0
        return self._d[key]

    def prefetch(self, keys: list[tuple[str, int, int]]) -> float:
        """Render ``keys`` concurrently (numpy releases the GIL; done before any timing).
        Returns the wall time."""
        t0 = time.perf_counter()
        todo = list(dict.fromkeys(k for k in keys if k not in self._d))
        with ThreadPoolExecutor(max_workers=max(1, min(len(todo), os.cpu_count() or 1))) as ex:
            list(ex.map(lambda k: self.get(*k), todo))
        return time.perf_counter() - t0


def measure(job: Job, filt_name: str, refs: References, args: argparse.Namespace) -> dict:
    src = refs.get(job.src, job.src_size, args.src_samples_per_axis)
    ref = refs.get(job.dst, job.dst_size, args.ref_samples_per_axis)
    filt = filters_mod.get(filt_name)
    dst_proj = envmap.projections.get(job.dst)
    dst_shape = dst_proj.shape(job.dst_size)

    def convert(em: envmap.EnvMap) -> envmap.EnvMap:
        return envmap.convert(em, job.dst, job.dst_size, filter=filt_name)

    # second call: same EnvMap, maps + atlas cached by the warm-up
    clear_caches()
    em = envmap.EnvMap(src.pixels, src.projection)
    second = median_time(lambda: convert(em), args.repeats, warmup=1)
    out = convert(em)

    # the floor: cv2.remap alone on the same maps and atlas
    base = filters_mod.get("bilinear") if filt.footprint else filt
    xy = point_maps(em.projection, em.shape, dst_proj, dst_shape, None, base)
    atlas = source_atlas(em, base.pad)
    xy_c = np.ascontiguousarray(xy, dtype=np.float32)

    def bare() -> np.ndarray:
        return cv2.remap(
            atlas, xy_c, None, base.interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )

    remap_t = median_time(bare, args.repeats, warmup=1)
    same = None
    if not filt.footprint:  # the baseline must be the same work as the convert call
        same = bool(np.array_equal(bare().reshape(out.pixels.shape), out.pixels))

    # first call: everything cleared, fresh EnvMap (drops its atlas cache)
    def fresh() -> envmap.EnvMap:
        clear_caches()
        return envmap.EnvMap(src.pixels, src.projection)

    first = median_time(convert, args.repeats, warmup=0, setup=fresh, budget_s=args.first_budget)

    # first call with new maps only: the remap maps and the source atlas are computed,
    # the per-shape tables (texel directions, solid angles, atlas plans) are warm — a
    # batch converting many probes of one size pays this per probe for new shapes
    def fresh_maps() -> envmap.EnvMap:
        from envmap.sampling import MAP_CACHE

        MAP_CACHE.clear()
        return envmap.EnvMap(src.pixels, src.projection)

    convert(fresh_maps())  # warm the tables
    first_maps = median_time(
        convert, args.repeats, warmup=0, setup=fresh_maps, budget_s=args.first_budget
    )

    e_rel = rel_rmse_luminance(out, ref)
    ferr = flux_error(out, ref)
    r2 = second.median / remap_t.median
    r1 = first.median / remap_t.median
    return {
        "job": job.name,
        "job_description": job.describe(),
        "src": {"projection": job.src, "size": job.src_size, "shape": list(src.shape)},
        "dst": {"projection": job.dst, "size": job.dst_size, "shape": list(dst_shape)},
        "filter": filt_name,
        "provenance": out.meta["provenance"][-1],
        "second_call": second.as_dict(),
        "first_call": first.as_dict(),
        "first_call_maps_only": first_maps.as_dict(),
        "ratio_first_maps_remap": first_maps.median / remap_t.median,
        "remap": remap_t.as_dict(),
        "remap_filter": base.name,
        "remap_matches_convert": same,
        "ratio_second_remap": r2,
        "ratio_first_remap": r1,
        "target_second": TARGET_SECOND,
        "target_first": TARGET_FIRST,
        "pass_second": bool(r2 <= TARGET_SECOND),
        "pass_first": bool(r1 <= TARGET_FIRST),
        "target_applies": filt_name == "bilinear",
        "e_rel_luminance": e_rel,
        "flux_error": [float(x) for x in ferr],
        "flux_error_max": float(np.max(ferr)),
    }


def py360_baseline(job: Job, refs: References, args: argparse.Namespace) -> dict:
    """``py360convert.e2c`` on the lat-long → cube job, if the package is importable.

    py360convert ≥ 1.0 caches its coordinate grids (``lru_cache``) and remaps with
    OpenCV's fixed-point maps when cv2 is importable, so it is timed both ways: a
    second call (cached) and a first call (its caches cleared before each run).
    """
    try:
        import py360convert
    except ImportError:
        return {
            "available": False,
            "note": "py360convert not importable — external baseline skipped "
            "(try: uv run --with py360convert python benchmarks/bench_convert.py)",
        }
    src = refs.get(job.src, job.src_size, args.src_samples_per_axis)
    img = np.ascontiguousarray(src.pixels)
    caches = lru_caches("py360convert")
    res: dict[str, Any] = {
        "available": True,
        "version": getattr(py360convert, "__version__", None),
        "job": job.name,
        "face_w": job.dst_size,
        "lru_caches_cleared_for_first_call": [getattr(f, "__qualname__", repr(f)) for f in caches],
        "modes": {},
    }

    def clear() -> None:
        for f in caches:
            f.cache_clear()

    for mode in ("nearest", "bilinear", "bicubic"):

        def run(_: Any = None, mode: str = mode) -> Any:
            return py360convert.e2c(img, face_w=job.dst_size, mode=mode, cube_format="dice")

        try:
            run()
        except Exception as exc:  # noqa: BLE001 - mode unsupported by this version
            res["modes"][mode] = {"error": f"{type(exc).__name__}: {exc}"}
            continue
        second = median_time(run, args.repeats, warmup=1)
        first = median_time(run, args.repeats, warmup=0, setup=clear, budget_s=args.first_budget)
        res["modes"][mode] = {"second_call": second.as_dict(), "first_call": first.as_dict()}
    return res


# ------------------------------------------------------------------------------------
# report
# ------------------------------------------------------------------------------------
def _ms(t: dict) -> str:
    s = f"{t['median_ms']:.1f}" if t["median_ms"] < 1000 else f"{t['median_ms']:.0f}"
    return s + (f" (n={t['runs']})" if t["truncated_by_budget"] else "")


def print_table(rows: list[dict]) -> None:
    head = (
        "job",
        "filter",
        "2nd call ms",
        "1st call ms",
        "1st (maps) ms",
        "remap ms",
        "2nd/remap",
        "1st/remap",
        "1st(maps)/remap",
        f"2nd≤{TARGET_SECOND:g}×",
        f"1st≤{TARGET_FIRST:g}×",
        "e_rel",
        "flux err",
    )
    lines = [head, tuple("---" for _ in head)]
    for r in rows:
        star = "*" if r["remap_filter"] != r["filter"] else ""
        tag = "" if r["target_applies"] else " (info)"
        lines.append(
            (
                r["job"],
                r["filter"],
                _ms(r["second_call"]),
                _ms(r["first_call"]),
                _ms(r["first_call_maps_only"]),
                _ms(r["remap"]) + star,
                f"{r['ratio_second_remap']:.2f}",
                f"{r['ratio_first_remap']:.2f}",
                f"{r['ratio_first_maps_remap']:.2f}",
                ("PASS" if r["pass_second"] else "MISS") + tag,
                ("PASS" if r["pass_first"] else "MISS") + tag,
                f"{r['e_rel_luminance']:.4f}",
                f"{r['flux_error_max']:.2e}",
            )
        )
    widths = [max(len(str(x[i])) for x in lines) for i in range(len(head))]
    for x in lines:
        print("| " + " | ".join(str(v).ljust(w) for v, w in zip(x, widths, strict=True)) + " |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--quick", action="store_true", help="4× smaller sizes and 3 repeats (smoke test)"
    )
    ap.add_argument("--out", default="bench_out", help="output folder (default bench_out)")
    ap.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="timed runs per measurement after a warm-up (default 7; 3 with --quick)",
    )
    ap.add_argument(
        "--filters",
        default=",".join(envmap.FILTERS.names()),
        help="comma-separated filters (default: all)",
    )
    ap.add_argument(
        "--src-samples-per-axis",
        type=int,
        default=2,
        help="samples per texel axis of the rendered sources (default 2)",
    )
    ap.add_argument(
        "--ref-samples-per-axis",
        type=int,
        default=3,
        help="samples per texel axis of the ground-truth targets (default 3)",
    )
    ap.add_argument(
        "--first-budget",
        type=float,
        default=8.0,
        help="stop a first-call measurement after this many seconds of timed "
        "runs (≥ 1 run; default 8)",
    )
    args = ap.parse_args(argv)
    if args.repeats is None:
        args.repeats = 3 if args.quick else 7
    if args.repeats < 1:
        ap.error("--repeats must be ≥ 1")
    filt_names = [envmap.FILTERS.canonical(f) for f in args.filters.split(",") if f.strip()]

    t_start = time.perf_counter()
    info = machine_info()
    print("# envmap.convert benchmark" + (" (--quick: sizes / 4)" if args.quick else ""))
    print(machine_summary(info))
    print(
        f"{args.repeats} timed runs per measurement after 1 warm-up (medians); first calls "
        f"stop after {args.first_budget:g} s of runs (n shown then)."
    )
    print(
        f"Targets (issue): bilinear second call ≤ {TARGET_SECOND:g}× remap, first call "
        f"≤ {TARGET_FIRST:g}× remap; other filters checked against the same for "
        "information (a MISS never fails this script)."
    )
    print(
        "remap = cv2.remap alone on the same maps + atlas with the filter's flag; "
        "* = area has no single-remap equivalent, quoted against the bilinear remap."
    )
    print(
        f"e_rel / flux err vs the analytic probe rendered into the target "
        f"({args.ref_samples_per_axis}² samples per texel; sources rendered at "
        f"{args.src_samples_per_axis}²)."
    )

    refs = References()
    all_jobs = jobs(4 if args.quick else 1)
    keys = [(j.src, j.src_size, args.src_samples_per_axis) for j in all_jobs]
    keys += [(j.dst, j.dst_size, args.ref_samples_per_axis) for j in all_jobs]
    t_refs = refs.prefetch(keys)
    print(f"(ground-truth renders: {t_refs:.1f} s)\n")
    rows = []
    for job in all_jobs:
        for f in filt_names:
            r = measure(job, f, refs, args)
            rows.append(r)
            if r["remap_matches_convert"] is False:
                print(
                    f"warning: {job.name}/{f}: convert output differs from the bare remap",
                    file=sys.stderr,
                )
    print_table(rows)

    py360 = py360_baseline(all_jobs[0], refs, args)
    print()
    if not py360["available"]:
        print(f"note: {py360['note']}")
    else:
        envmap_rows = {r["filter"]: r for r in rows if r["job"] == all_jobs[0].name}
        print(
            f"External baseline: py360convert {py360['version']} e2c (cube_format='dice'), "
            f"{all_jobs[0].describe()}; ratios against envmap's remap of the same filter"
        )
        for mode, t in py360["modes"].items():
            if "error" in t:
                print(f"  {mode}: not supported ({t['error']})")
                continue
            r = envmap_rows.get(mode)
            s2, s1 = t["second_call"], t["first_call"]
            line = f"  {mode:8s}: second {_ms(s2)} ms, first {_ms(s1)} ms"
            if r is not None:
                rm = r["remap"]["median_ms"]
                line += (
                    f" ({s2['median_ms'] / rm:.2f}× / {s1['median_ms'] / rm:.2f}× remap) — envmap "
                    f"second {r['second_call']['median_ms']:.1f} ms, first "
                    f"{r['first_call']['median_ms']:.1f} ms, remap {rm:.1f} ms"
                )
            print(line)

    total = time.perf_counter() - t_start
    record = {
        "benchmark": "convert",
        "date": now_iso(),
        "command_line": command_line(),
        "args": vars(args),
        "machine": info,
        "targets": {
            "bilinear_second_over_remap": TARGET_SECOND,
            "bilinear_first_over_remap": TARGET_FIRST,
        },
        "notes": [
            "times are wall-clock medians (ms) of whole envmap.convert calls",
            "first call: MAP_CACHE, envmap lru caches and the per-EnvMap atlas cleared "
            "before each timed run",
            "remap: cv2.remap alone on the same float32 maps and padded atlas; for 'area' "
            "the bilinear remap of the same job",
            "e_rel: solid-angle weighted relative RMSE of luminance vs the analytic probe "
            "rendered into the target as texel averages",
        ],
        "reference_render_seconds": refs.seconds,
        "reference_render_wall_seconds": t_refs,
        "results": rows,
        "py360convert": py360,
        "total_seconds": total,
    }
    path = write_json(Path(args.out) / "bench_convert.json", record)
    print(f"\nwrote {path} ({total:.0f} s total)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
