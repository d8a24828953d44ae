"""Benchmark of the probes_synth ray tracer: primary hits, shaded rays/s of both
engines, numba's load and compile cost, and whole ``envmap synth`` / ``envmap demo``
processes.

Run::

    uv run python benchmarks/bench_synth.py            # full (≈ 5 min on 2 busy cores)
    uv run python benchmarks/bench_synth.py --quick    # small sizes, no cold compile
    uv run python benchmarks/bench_synth.py --baseline-rev bb9b6e9  # + that revision's
                                                       # numba engine, same run

A **shaded ray** is one camera / probe ray fully shaded: its nearest hit; on a
course-model surface the sun's shadow ray and, per area light, ``area_samples`` (4)
light samples each with its own shadow ray; on a mirror one reflected ray shaded the
same way; on a miss the sky.  Rays/s = camera rays / wall seconds (CPU seconds stated
beside them).

Rows, every engine measured in the same run, interleaved repeat by repeat (the machine
is shared: ratios matter, best of the repeats is quoted):

* in process: ``intersect`` alone (primary hit) on the 10-object scene; ``trace`` with
  ``engine="numpy"`` (the tracer before the compiled kernels, the baseline) and
  ``engine="numba"`` on 1 and on N threads, on the 10-object scene and on ``room``;
* numba's cost in a fresh process: ``import numba``, then the first trace with an empty
  on-disk cache (a temporary ``NUMBA_CACHE_DIR``: compile) and again with that cache
  warm (load);
* whole processes: ``envmap synth room OUT --to latlong --size 256`` (512 × 256, K = 4:
  16 samples per texel, plus the refinement passes) with ``PROBES_SYNTH_ENGINE=numpy``
  and ``=numba``, wall and CPU (user + sys) and the largest difference of the two images;
  ``envmap demo`` (its traced probe and mirror-sphere figure) likewise.

Target (issue 18): ≥ 1 M shaded rays/s.  Output: a table and ``<out>/bench_synth.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

from common import machine_info, machine_summary, now_iso, write_json  # noqa: E402

from probes_synth import get_scene  # noqa: E402
from probes_synth import scene as S  # noqa: E402
from probes_synth import tracer as T  # noqa: E402

TARGET = 1e6

#: a fresh process: numba's import, then the first and second trace (wall and CPU s)
_COLD = r"""
import json, time
import numpy as np
from probes_synth import get_scene, tracer as T
sc, d = get_scene("room"), np.random.default_rng(0).normal(size=(1000, 3))
out = {}
def lap(name, fn):
    w, c = time.perf_counter(), time.process_time()
    fn()
    out[name] = (time.perf_counter() - w, time.process_time() - c)
lap("import numba", lambda: __import__("numba"))
lap("first trace", lambda: T.trace(sc, np.zeros(3), d, engine="numba", threads=1))
lap("second trace", lambda: T.trace(sc, np.zeros(3), d, engine="numba", threads=1))
print(json.dumps(out))
"""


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


def _git_head() -> str:
    """The checkout's commit (``+dirty`` with uncommitted changes), for the results."""
    r = subprocess.run(["git", "describe", "--always", "--dirty=+dirty"], cwd=ROOT,
                       capture_output=True, text=True)  # fmt: skip
    return r.stdout.strip() or "unknown"


def _clock(fn) -> tuple[float, float]:
    """(wall s, CPU s of this process, all threads) of one call."""
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def _process(cmd: list[str], env: dict[str, str]) -> tuple[float, float, int]:
    """(wall s, CPU s user + sys, exit status) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - w
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if r.returncode:
        print(r.stderr[-2000:], file=sys.stderr)
    return wall, cpu, r.returncode


def baseline_tracer(rev: str, tmp: str):
    """The ``probes_synth.tracer`` module of git revision ``rev`` (the package extracted
    with ``git archive`` into ``tmp`` and imported as ``probes_synth_<rev>``: its
    kernels compile into their own cache there), for a same-run baseline of the numba
    engine before a change."""
    import importlib
    import io
    import tarfile

    tar = subprocess.run(["git", "archive", rev, "probes_synth"], cwd=ROOT, check=True,
                         capture_output=True).stdout  # fmt: skip
    name = f"probes_synth_{rev}".replace("-", "_").replace(".", "_")
    with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
        tf.extractall(tmp, filter="data")
    os.rename(os.path.join(tmp, "probes_synth"), os.path.join(tmp, name))
    sys.path.insert(0, tmp)
    return importlib.import_module(f"{name}.tracer")


def in_process(n: int, reps: int, threads: int, base=None, rev: str = "") -> list[dict]:
    """Primary hits and shaded rays of both engines, interleaved repeat by repeat; with
    ``base`` (:func:`baseline_tracer`) also its numba engine on 1 thread."""
    d = S.normalize(np.random.default_rng(0).normal(size=(n, 3)))
    ten = ten_object_scene()
    o10 = np.array([0.0, 0.5, 0.0])
    ob = np.broadcast_to(o10, d.shape)
    geo = T.pack(ten).geometry
    n_np = max(n // 8, 1024)  # the numpy engine is slow: time an eighth of the rays
    jobs = {}
    jobs["10 objects: primary hit (intersect, 1 thread)"] = (
        lambda: [T.intersect(geo, ob[s : s + 65536], d[s : s + 65536])
                 for s in range(0, n, 65536)], n)  # fmt: skip
    for name, sc, o in (("10 objects", ten, o10), ("room", get_scene("room"), np.zeros(3))):
        jobs[f"{name}: trace, numpy engine"] = (
            lambda sc=sc, o=o: T.trace(sc, o, d[:n_np], engine="numpy"), n_np)
        if base is not None:  # the scene rebuilt from the baseline's own classes
            bsc = base_scene(base, name)
            jobs[f"{name}: trace, numba engine of git {rev}, 1 thread"] = (
                lambda bsc=bsc, o=o: base.trace(bsc, o, d, engine="numba", threads=1), n)
        for th in sorted({1, threads}):
            jobs[f"{name}: trace, numba engine, {th} thread{'s' * (th > 1)}"] = (
                lambda sc=sc, o=o, th=th: T.trace(sc, o, d, engine="numba", threads=th), n)
    for fn, _ in jobs.values():  # warm-up: kernels loaded, caches filled
        fn()
    best = {k: (np.inf, np.inf) for k in jobs}
    for _ in range(reps):
        for k, (fn, _) in jobs.items():
            w, c = _clock(fn)
            best[k] = (min(best[k][0], w), min(best[k][1], c))
    rows = []
    for k, (_, count) in jobs.items():
        w, c = best[k]
        rows.append({"job": k, "rays": count, "wall_s": w, "cpu_s": c, "rays_per_s": count / w,
                     "rays_per_cpu_s": count / c})  # fmt: skip
    by_job = {r["job"]: r for r in rows}
    for r in rows:  # same-run ratio against the numpy engine of the same scene
        scene = r["job"].split(":")[0]
        ref = by_job.get(scene + ": trace, numpy engine")
        if ref is not None and "numba" in r["job"]:
            r["speedup_vs_numpy"] = r["rays_per_s"] / ref["rays_per_s"]
            r["cpu_speedup_vs_numpy"] = r["rays_per_cpu_s"] / ref["rays_per_cpu_s"]
        old = by_job.get(f"{scene}: trace, numba engine of git {rev}, 1 thread")
        if old is not None and r["job"].endswith("numba engine, 1 thread"):
            r[f"cpu_speedup_vs_git_{rev}"] = r["rays_per_cpu_s"] / old["rays_per_cpu_s"]
            # the same radiance as before? (the same random draws: identical or rounding)
            a, b = jobs[old["job"]][0](), jobs[r["job"]][0]()
            r[f"max_rel_diff_vs_git_{rev}"] = float(
                np.max(np.abs(b - a) / np.maximum(np.abs(a), 1e-12)))
    return rows


def base_scene(base, name: str):
    """This benchmark's scene ``name`` built from the baseline package's classes (its
    tracer caches packed scenes by value and checks their types)."""
    import importlib

    pkg = base.__name__.rsplit(".", 1)[0]
    if name == "room":
        return importlib.import_module(pkg).get_scene("room")
    bs = importlib.import_module(f"{pkg}.scene")
    global S
    saved, S = S, bs
    try:
        return ten_object_scene()
    finally:
        S = saved


def compile_cost(cold: bool) -> list[dict]:
    """numba's import and first-call cost in fresh processes: an empty cache (a
    temporary ``NUMBA_CACHE_DIR``), then warm; only warm when not ``cold``."""
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        # without the cold row (--quick): the cache this process has just used, warm
        env = os.environ | {"NUMBA_CACHE_DIR": cache} if cold else dict(os.environ)
        states = ("empty cache (compile)", "warm cache (load)")[0 if cold else 1 :]
        for k, state in enumerate(states):
            r = subprocess.run([sys.executable, "-c", _COLD], env=env, cwd=ROOT, check=True,
                               capture_output=True, text=True)  # fmt: skip
            laps = json.loads(r.stdout.strip().splitlines()[-1])
            for name, (w, c) in laps.items():
                if name != "first trace" and k:
                    continue  # the same import and compiled call both times: quoted once
                label = f"{name}, {state}" if name == "first trace" else name
                rows.append({"job": f"numba {label}", "wall_s": w, "cpu_s": c})
    return rows


def processes(size: int, demo: bool, reps: int) -> list[dict]:
    """Whole ``envmap synth`` (and ``envmap demo``) processes, both engines, interleaved;
    the largest relative difference between the two engines' images."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs = {}
        for eng in ("numpy", "numba"):
            out = os.path.join(tmp, f"room_{eng}.exr")
            cmd = [sys.executable, "-m", "envmap", "synth", "room", out, "--to", "latlong",
                   "--size", str(size), "--force"]  # fmt: skip
            jobs[f"envmap synth room OUT --to latlong --size {size}, {eng} engine"] = (cmd, eng)
            if demo:
                cmd = [sys.executable, "-m", "envmap", "demo", "--out", os.path.join(tmp, eng)]
                jobs[f"envmap demo, {eng} engine"] = (cmd, eng)
        best = {}
        for _ in range(reps):
            for k, (cmd, eng) in jobs.items():
                w, c, rc = _process(cmd, os.environ | {T.ENGINE_ENV: eng})
                if rc:
                    raise SystemExit(f"{' '.join(cmd)}: exit {rc}")
                b = best.get(k, (np.inf, np.inf))
                best[k] = (min(b[0], w), min(b[1], c))
        import envmap

        a, b = (envmap.load(os.path.join(tmp, f"room_{e}.exr")).pixels for e in ("numpy", "numba"))
        diff = float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-6)))
        for k, (w, c) in best.items():
            rows.append({"job": k, "wall_s": w, "cpu_s": c})
            if "synth" in k and "numba" in k:
                rows[-1]["max_rel_diff_vs_numpy_image"] = diff
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rays", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--threads", type=int, default=None, help="threads of the numba rows")
    ap.add_argument("--out", default="bench_out")
    ap.add_argument("--baseline-rev", default=None,
                    help="also time the numba engine of this git revision (same run)")
    a = ap.parse_args(argv)
    from envmap.threads import threads as default_threads

    n = a.rays or (1 << 14 if a.quick else 1 << 18)
    reps = a.repeats or (2 if a.quick else 5)
    threads = a.threads or max(2, default_threads())
    info = machine_info()
    print(machine_summary(info))
    print(f"git {_git_head()}, {now_iso()}")
    print(f"numba rows: threads 1 and {threads}; load average {os.getloadavg()}")
    with tempfile.TemporaryDirectory() as tmp:
        base = baseline_tracer(a.baseline_rev, tmp) if a.baseline_rev else None
        rows = in_process(n, reps, threads, base, a.baseline_rev or "")
    rows += compile_cost(cold=not a.quick)
    rows += processes(8 if a.quick else 256, demo=not a.quick, reps=1 if a.quick else 2)
    print(f"{'job':64s} {'rays':>8s} {'wall s':>8s} {'CPU s':>8s} {'M rays/s':>9s} "
          f"{'/CPU s':>7s} {'vs numpy':>8s}")  # fmt: skip
    for r in rows:
        rate = f"{r['rays_per_s'] / 1e6:9.3f}" if "rays" in r else " " * 9
        per_cpu = f"{r['rays_per_cpu_s'] / 1e6:7.3f}" if "rays" in r else " " * 7
        sp = f"{r['speedup_vs_numpy']:7.1f}×" if "speedup_vs_numpy" in r else ""
        ok = ""
        if "numba" in r["job"] and "rays" in r:  # the target per wall and per CPU second
            ok = (f" wall {'PASS' if r['rays_per_s'] >= TARGET else 'MISS'},"
                  f" CPU {'PASS' if r['rays_per_cpu_s'] >= TARGET else 'MISS'}")  # fmt: skip
        print(f"{r['job']:64s} {r.get('rays', ''):>8} {r['wall_s']:8.3f} {r['cpu_s']:8.3f} "
              f"{rate} {per_cpu} {sp:>8s}{ok}")  # fmt: skip
        for key in r:
            if key.startswith("cpu_speedup_vs_git_"):
                rev = key.removeprefix("cpu_speedup_vs_git_")
                print(f"    CPU s per shaded ray: {r[key]:.2f}× fewer than git {rev}'s numba "
                      f"engine; radiance max relative difference "
                      f"{r['max_rel_diff_vs_git_' + rev]:.1e}")  # fmt: skip
        if "max_rel_diff_vs_numpy_image" in r:
            print(f"    image vs numpy engine: max relative difference "
                  f"{r['max_rel_diff_vs_numpy_image']:.2e}")  # fmt: skip
    print(f"load average at the end {os.getloadavg()}")
    out = write_json(Path(a.out) / "bench_synth.json", {
        "date": now_iso(), "machine": info, "threads": threads, "repeats": reps,
        "git": _git_head(),
        "loadavg_at_end": os.getloadavg(), "target_shaded_rays_per_s": TARGET,
        "results": rows})  # fmt: skip
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
