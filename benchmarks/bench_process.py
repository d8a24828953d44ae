"""Whole-process benchmark (issue 18): each ``envmap`` command as a user runs it — start-up
+ read + work + write — next to Filament's ``cmgen`` (when installed) and the
``cv2.remap`` floor, with in-process first-call conversions and a source-size sweep.

Run::

    uv run python benchmarks/bench_process.py                  # 2048×1024 input, all rows
    uv run python benchmarks/bench_process.py --quick          # 512×256, no sweep (smoke)
    uv run python benchmarks/bench_process.py --parts sweep --big   # sweep 16² … 16384²
    uv run python benchmarks/bench_process.py --parts startup       # best of 10 of each --help
    uv run python benchmarks/bench_process.py --parts process --jobs convert  # convert rows

It prints ONE table at the end (``| where | job | tool | threads | wall | CPU | RSS |
load | × baseline |``): the process rows (envmap, cmgen, and a ``cv2`` floor process
that reads the same HDR with ``cv2.imread``, remaps it to the cube with maps built in
numpy and writes the faces with ``cv2.imwrite``) and the in-process rows (envmap's first
and second ``convert`` call, ``cv2.remap`` alone on the same maps).  Each row's ratio is
to the baseline of the same job in the same run: cmgen where it has the job, else the
cv2 floor; in process, ``cv2.remap``.  Then the source-size sweep as its own table.

Input: the real ``esplanade`` probe (``tests/data/probes``) resampled bilinearly to a
``--width × width/2`` lat-long Radiance HDR (what users have); the cube-source row
reads the same probe converted to 6×256² first.  Every process row runs ``--repeat``
times (median reported) and records wall time, CPU seconds (user + sys of the child,
``os.wait4``), peak RSS (``ru_maxrss``) and the 1-minute load average just before it.
envmap gets ``--threads`` (default 1 on a 2-core machine with another job: the free
cores, as the CLI would choose); cmgen uses its own job system (all cores).

cmgen rows (Debian ``libfilament-tools``): ``--sh=3`` (order 2, 9 coefficients per
channel), ``--ibl-irradiance`` (irradiance cube, ``-s 256``), ``--ibl-ld`` (GGX, 1024
samples, 256² → 16²) and ``--extract`` of the resampled cube; skipped — and said so —
when ``cmgen`` is not on ``PATH``.  Threads per row: envmap ``--threads N`` (BLAS,
OpenCV and envmap's pools at N), the cv2 floor ``cv2.setNumThreads(N)`` and
``OPENBLAS_NUM_THREADS=N``, cmgen its own job system on every core (no option).

In-process rows (``envmap.convert``, fresh caches each time: remap maps, texel tables,
atlas plans; one process for all): first call and second call against ``cv2.remap`` on
the same maps, for lat-long ↔ cube, lat-long → mirror ball / angular and back.

Sweep (``--sweep W ...``, default 16 64 256 1024 4096; ``--big`` adds 8192 and 16384,
minutes and ~5 GB): process CPU seconds and peak RSS of ``convert`` (→ cube
``min(256, W/8)``), a 4-level ``prefilter`` chain and ``sh --order 2`` from a W×W/2
lat-long HDR, as a table and a log–log chart (matplotlib, PNG next to the JSON).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common import machine_info, machine_summary, now_iso, write_json  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT / "tests" / "data" / "probes" / "esplanade.exr"
ENVMAP = [sys.executable, "-m", "envmap"]


#: importing every envmap module once (children run with this bytecode cache)
_WARM = ("import importlib, pkgutil, envmap, probes_synth\n"
         "for pkg in (envmap, probes_synth):\n"
         "    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
         "        try:\n"
         "            importlib.import_module(m.name)\n"
         "        except Exception:\n"
         "            pass\n")  # fmt: skip


def bytecode_env(folder: Path) -> None:
    """The children's environment: compiled bytecode cached under ``folder``
    (``PYTHONPYCACHEPREFIX``), as an installed package has it.  Where
    ``PYTHONDONTWRITEBYTECODE`` is set (this project's VM) and the virtual environment
    holds no ``.pyc`` (uv's default), every start would compile numpy's and envmap's
    sources again (≈ 0.3 s CPU of a process's start-up here).  One warm-up process
    imports every envmap and probes_synth module, filling the cache.  Sets this
    process's environment, which every child inherits."""
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    os.environ["PYTHONPYCACHEPREFIX"] = str(folder.resolve())
    subprocess.run([sys.executable, "-c", _WARM], cwd=ROOT, check=False,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip


def run_process(cmd: list[str], repeat: int) -> dict:
    """Median wall / CPU / peak RSS of ``cmd`` over ``repeat`` runs (output discarded;
    one run when the first takes over 10 s).  Through GNU ``/usr/bin/time`` where it
    exists: a child forked from this Python process would count this process's pages
    in its own ``ru_maxrss`` until it execs."""
    walls, cpus, rss = [], [], []
    load = os.getloadavg()[0]
    gnu_time = shutil.which("time", path="/usr/bin")
    for _ in range(repeat):
        full = [gnu_time, "-f", "@@ %e %U %S %M", *cmd] if gnu_time else cmd
        t0 = time.perf_counter()
        p = subprocess.run(full, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr[-500:]}")
        tail = [ln for ln in p.stderr.splitlines() if ln.startswith("@@ ")]
        if tail:
            e, u, sy, m = tail[-1].split()[1:]
            walls.append(float(e) if wall > 0 else wall)
            cpus.append(float(u) + float(sy))
            rss.append(float(m) / 1024)
        else:  # no GNU time: the children's rusage (RSS overstated, see above)
            walls.append(wall)
            ru = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(ru.ru_utime + ru.ru_stime - sum(cpus))
            rss.append(ru.ru_maxrss / 1024)
        if wall > 10.0:
            break
    return {"cmd": " ".join(cmd), "wall_s": statistics.median(walls),
            "cpu_s": statistics.median(cpus), "peak_rss_mb": max(rss), "load": load,
            "runs": len(walls)}  # fmt: skip


def cv2_floor(src: str, out_dir: str, size: int, threads: int) -> None:
    """The floor of ``convert → cube``: read the lat-long HDR with ``cv2.imread``, build
    the 6 faces' bilinear maps in numpy (+Y up, +Z forward, faces +X −X +Y −Y +Z −Z),
    ``cv2.remap`` each, write each with ``cv2.imwrite`` (Radiance HDR)."""
    os.environ["OPENBLAS_NUM_THREADS"] = str(threads)
    import cv2
    import numpy as np

    cv2.setNumThreads(threads)
    img = cv2.imread(src, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"{src}: cv2 cannot read it")
    h, w = img.shape[:2]
    t = (np.arange(size, dtype=np.float32) + 0.5) * (2.0 / size) - 1.0
    a, b = np.meshgrid(t, -t)  # a: right, b: up on the face
    one = np.ones_like(a)
    faces = [(one, b, -a), (-one, b, a), (a, one, -b), (a, -one, b), (a, b, one), (-a, b, -one)]
    for i, (x, y, z) in enumerate(faces):
        lon = np.arctan2(x, z)
        lat = np.arctan2(y, np.hypot(x, z))
        mx = ((lon / (2 * np.pi) + 0.5) * w - 0.5).astype(np.float32)
        my = ((0.5 - lat / np.pi) * h - 0.5).astype(np.float32)
        face = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        if not cv2.imwrite(str(Path(out_dir) / f"face{i}.hdr"), face):
            raise SystemExit(f"{out_dir}: cv2 cannot write face {i}")


def threads_note(tool: str, threads: int) -> str:
    """The thread settings of a row, as recorded in the table."""
    if tool == "envmap":
        return f"--threads {threads} (BLAS, OpenCV, pools)"
    if tool == "cv2":
        return f"cv2.setNumThreads({threads}), OpenBLAS {threads}"
    if tool == "cmgen":
        return f"own job system, all {os.cpu_count()} cores"
    return "1 (interpreter)"


def make_input(width: int, folder: Path) -> Path:
    import envmap

    path = folder / f"probe{width}.hdr"
    if not path.exists():
        em = envmap.load(PROBE).to("latlong", size=width // 2, filter="bilinear")
        envmap.save(em, path)
    return path


def process_rows(src: Path, cube: Path, tmp: Path, args: argparse.Namespace) -> list[dict]:
    th = ["--threads", str(args.threads)]
    out = tmp / "out"
    jobs: list[tuple[str, str, list[str]]] = [
        ("--help", "envmap", [*ENVMAP, "--help"]),
        ("prefilter --help", "envmap", [*ENVMAP, "prefilter", "--help"]),
        ("import envmap", "python", [sys.executable, "-c", "import envmap"]),
        ("python -c pass (floor of every start)", "python", [sys.executable, "-c", "pass"]),
        ("import numpy", "python", [sys.executable, "-c", "import numpy"]),
        ("SH order 2", "envmap", [*ENVMAP, *th, "sh", str(src), "--order", "2", "--json"]),
        ("irradiance cube 6×256²", "envmap",
         [*ENVMAP, *th, "irradiance", str(src), f"{out}_irr.exr", "--to", "cubemap",
          "--size", "256", "--force"]),
        ("convert → cube 6×256² (bilinear)", "envmap",
         [*ENVMAP, *th, "convert", str(src), f"{out}_c.exr", "--to", "cubemap", "--size",
          "256", "--filter", "bilinear", "--force"]),
        ("convert → cube 6×256² (bilinear)", "cv2",
         [sys.executable, __file__, "--cv2-floor", str(src), str(tmp), "256",
          str(args.threads)]),
        ("convert → cube 6×256² (area)", "envmap",
         [*ENVMAP, *th, "convert", str(src), f"{out}_ca.exr", "--to", "cubemap", "--size",
          "256", "--filter", "area", "--force"]),
        ("Phong chain 9 levels 6×256², from the cube", "envmap",
         [*ENVMAP, *th, "prefilter", str(cube), f"{out}_pc", "--lobe", "phong", "--levels",
          "9", "--size", "256", "--force"]),
        ("Phong chain 9 levels 6×256², from the lat-long", "envmap",
         [*ENVMAP, *th, "prefilter", str(src), f"{out}_pl", "--lobe", "phong", "--levels",
          "9", "--size", "256", "--force"]),
        ("GGX 5 levels 256→16 (auto)", "envmap",
         [*ENVMAP, *th, "prefilter", str(src), f"{out}_ga", "--lobe", "ggx", "--levels", "5",
          "--size", "256", "--force"]),
        ("GGX 5 levels 256→16 (fis)", "envmap",
         [*ENVMAP, *th, "prefilter", str(src), f"{out}_gf", "--lobe", "ggx", "--levels", "5",
          "--size", "256", "--method", "fis", "--force"]),
    ]  # fmt: skip
    cmgen = shutil.which("cmgen")
    if cmgen:
        jobs += [
            ("SH order 2", "cmgen", [cmgen, "-q", "--sh=3", f"--sh-output={out}_sh.txt", str(src)]),
            ("irradiance cube 6×256²", "cmgen",
             [cmgen, "-q", "-s", "256", f"--ibl-irradiance={tmp}", str(src)]),
            ("GGX 5 levels 256→16 (fis)", "cmgen",
             [cmgen, "-q", "-s", "256", f"--ibl-ld={tmp}", "--ibl-samples=1024", str(src)]),
            ("convert → cube 6×256² (bilinear)", "cmgen",
             [cmgen, "-q", "-s", "256", f"--extract={tmp}", str(src)]),
        ]  # fmt: skip
    else:
        print("# cmgen not installed (Debian libfilament-tools): its rows are skipped")
    rows = []
    for job, tool, cmd in jobs:
        if args.quick and ("chain" in job or "GGX" in job):
            continue
        if args.jobs and not any(k in job for k in args.jobs):
            continue
        r = run_process(cmd, args.repeat)
        r.update(job=job, tool=tool, where="process", threads=threads_note(tool, args.threads))
        rows.append(r)
        print(f"  {tool:7s} {job:48s} {r['wall_s']:7.2f} s wall {r['cpu_s']:7.2f} s CPU "
              f"{r['peak_rss_mb']:6.0f} MB  load {r['load']:.1f}", flush=True)  # fmt: skip
    return rows


def startup_rows(repeat: int = 10) -> list[dict]:
    """Best-of-``repeat`` wall time of ``python -c pass``, ``import numpy``, ``import
    envmap``, ``envmap --help`` and every ``envmap CMD --help``, each run ``repeat``
    times in a row, with its ratio to ``python -c pass`` (the floor of any start)."""
    from envmap.cli import COMMANDS

    cmds = {"python -c pass": [sys.executable, "-c", "pass"],
            "import numpy": [sys.executable, "-c", "import numpy"],
            "import envmap": [sys.executable, "-c", "import envmap"],
            "envmap --help": [*ENVMAP, "--help"]}  # fmt: skip
    cmds.update({f"envmap {c} --help": [*ENVMAP, c, "--help"] for c in COMMANDS.names()})
    rows = []
    for name, cmd in cmds.items():
        load = os.getloadavg()[0]
        walls = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
            walls.append(time.perf_counter() - t0)
        rows.append({"job": name, "best_wall_s": min(walls), "load": load})
    floor = rows[0]["best_wall_s"]
    for r in rows:
        r["over_pass"] = r["best_wall_s"] / floor
        print(f"  {r['job']:28s} best of {repeat} {r['best_wall_s'] * 1e3:6.0f} ms wall "
              f"{r['over_pass']:5.2f}× python -c pass  load {r['load']:.1f}")  # fmt: skip
    return rows


def in_process_rows(width: int) -> list[dict]:
    """First / second ``envmap.convert`` call vs ``cv2.remap`` on the same maps."""
    import cv2

    import envmap
    from envmap.bench.core import clear_caches
    from envmap.sampling.atlas import remap
    from envmap.sampling.footprint import source_atlas
    from envmap.sampling.maps import point_maps

    base = envmap.load(PROBE)
    pairs = [("latlong", width // 2, "cubemap", width // 4),
             ("cubemap", width // 4, "latlong", width // 2),
             ("latlong", width // 2, "mirror_ball", width // 2),
             ("mirror_ball", width // 2, "latlong", width // 2),
             ("latlong", width // 2, "angular", width // 2),
             ("angular", width // 2, "latlong", width // 2)]  # fmt: skip
    rows = []
    for sp, ss, dp, ds in pairs:
        src = base.to(sp, size=ss, filter="bilinear")
        for filt in ("bilinear", "area"):
            clear_caches()
            src = envmap.EnvMap(src.pixels, src.projection, src.meta)  # no derived caches
            t0 = time.perf_counter()
            envmap.convert(src, dp, size=ds, filter=filt)
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            envmap.convert(src, dp, size=ds, filter=filt)
            second = time.perf_counter() - t0
            proj = envmap.projections.get(dp)
            xy = point_maps(src.projection, src.shape, proj, proj.shape(ds), None,
                            envmap.sampling.filters.get("bilinear"))  # fmt: skip
            atlas = source_atlas(src, 1)
            times = []
            for _ in range(5):
                t0 = time.perf_counter()
                remap(atlas, xy, cv2.INTER_LINEAR)
                times.append(time.perf_counter() - t0)
            floor = statistics.median(times)
            rows.append({"pair": f"{sp} {list(src.shape)} → {dp} {ds}", "filter": filt,
                         "load": os.getloadavg()[0],
                         "first_s": first, "second_s": second, "remap_s": floor,
                         "first_over_remap": first / floor,
                         "second_over_remap": second / floor})  # fmt: skip
            r = rows[-1]
            print(f"  {r['pair']:44s} {filt:8s} 1st {first * 1e3:8.1f} ms "
                  f"({r['first_over_remap']:6.1f}× remap)  2nd {second * 1e3:7.1f} ms "
                  f"({r['second_over_remap']:5.2f}×)  remap {floor * 1e3:6.1f} ms")  # fmt: skip
    return rows


def sweep_rows(widths: list[int], tmp: Path, args: argparse.Namespace) -> list[dict]:
    th = ["--threads", str(args.threads)]
    rows = []
    for w in widths:
        src = make_input(w, tmp)
        size = max(8, min(256, w // 8))
        jobs = {
            "convert": [*ENVMAP, *th, "convert", str(src), str(tmp / "s.exr"), "--to",
                        "cubemap", "--size", str(size), "--force"],
            "prefilter": [*ENVMAP, *th, "prefilter", str(src), str(tmp / "sc"), "--levels",
                          "4", "--size", str(size), "--force"],
            "sh": [*ENVMAP, *th, "sh", str(src), "--order", "2", "--json"],
        }  # fmt: skip
        for job, cmd in jobs.items():
            r = run_process(cmd, 1)
            r.update(job=job, width=w, texels=w * w // 2, target=size,
                     threads=threads_note("envmap", args.threads))  # fmt: skip
            rows.append(r)
            print(f"  sweep {job:9s} {w:6d}×{w // 2:<6d} → {size:4d}: {r['cpu_s']:7.2f} s CPU "
                  f"{r['peak_rss_mb']:6.0f} MB", flush=True)  # fmt: skip
    return rows


def one_table(procs: list[dict], inproc: list[dict], threads: int) -> list[str]:
    """Every process and in-process row as one Markdown table; an envmap row's ratio is
    to the same job's baselines of this run (process: CPU seconds of cmgen and of the cv2
    floor, where they have the job; in process: ``cv2.remap`` on the same maps)."""
    lines = ["| where | job | tool | threads | wall s | CPU s | peak RSS MB | load 1 min "
             "| × baseline (same run) |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    def group(r: dict) -> str:  # the GGX rows of every method share cmgen's baseline
        return "GGX" if r["job"].startswith("GGX") else r["job"]

    for r in procs:
        base = {x["tool"]: x for x in procs if group(x) == group(r) and x["tool"] != r["tool"]}
        ratio = "—"
        if r["tool"] == "envmap" and base:
            ratio = ", ".join(f"{r['cpu_s'] / base[t]['cpu_s']:.2f}× {t}"
                              for t in ("cmgen", "cv2") if t in base) + " (CPU)"  # fmt: skip
        lines.append(f"| process | {r['job']} | {r['tool']} | {r['threads']} | "
                     f"{r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['peak_rss_mb']:.0f} | "
                     f"{r['load']:.1f} | {ratio} |")  # fmt: skip
    note = threads_note("envmap", threads)
    for r in inproc:
        job = f"convert {r['pair']} {r['filter']}"
        for tool, key, ratio in (("envmap 1st call", "first_s", "first_over_remap"),
                                 ("envmap 2nd call", "second_s", "second_over_remap"),
                                 ("cv2.remap", "remap_s", None)):  # fmt: skip
            rat = f"{r[ratio]:.2f}× remap" if ratio else "1 (floor)"
            lines.append(f"| in process | {job} | {tool} | {note} | {r[key]:.3f} | — | — | "
                         f"{r['load']:.1f} | {rat} |")  # fmt: skip
    return lines


def sweep_table(rows: list[dict]) -> list[str]:
    """The sweep as ``source | convert | prefilter | sh`` (CPU s / peak RSS MB)."""
    jobs = ("convert", "prefilter", "sh")
    lines = ["| source (lat-long) | → cube | " + " | ".join(f"{j} CPU s / RSS" for j in jobs)
             + " |", "|---|---|" + "---|" * len(jobs)]  # fmt: skip
    for w in sorted({r["width"] for r in rows}):
        by = {r["job"]: r for r in rows if r["width"] == w}
        cells = [f"{by[j]['cpu_s']:.2f} s / {by[j]['peak_rss_mb']:.0f} MB" if j in by else "—"
                 for j in jobs]  # fmt: skip
        target = next(iter(by.values()))["target"]
        lines.append(f"| {w}×{w // 2} | 6×{target}² | " + " | ".join(cells) + " |")
    return lines


def chart(rows: list[dict], path: Path) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(6, 4))
    for job in ("convert", "prefilter", "sh"):
        pts = [(r["texels"], r["cpu_s"]) for r in rows if r["job"] == job]
        if pts:
            ax.loglog(*zip(*pts, strict=True), "o-", label=f"envmap {job}")
    ax.set_xlabel("source texels (lat-long)")
    ax.set_ylabel("process CPU s (user + sys)")
    ax.set_title("whole-process cost vs source size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=2048)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--sweep", type=int, nargs="*", default=[16, 64, 256, 1024, 4096])
    ap.add_argument("--big", action="store_true",
                    help="add 8192 and 16384 to the sweep (minutes, ~5 GB)")  # fmt: skip
    ap.add_argument("--quick", action="store_true", help="512×256, one run, no chains/sweep")
    ap.add_argument("--cv2-floor", nargs=4, metavar=("SRC", "DIR", "SIZE", "THREADS"),
                    help=argparse.SUPPRESS)  # the cv2 floor process row (internal)
    ap.add_argument("--parts", nargs="+", default=["startup", "process", "inproc", "sweep"],
                    choices=["startup", "process", "inproc", "sweep"],
                    help="sections to run (startup: best of 10 of every --help)")  # fmt: skip
    ap.add_argument("--jobs", nargs="+", default=None, metavar="WORD",
                    help="process rows whose job contains one of these words (e.g. convert)")
    ap.add_argument("--out", default="bench_out/process")
    ap.add_argument("--no-bytecode-cache", action="store_true",
                    help="run the children in this environment as it is (see bytecode_env)")
    args = ap.parse_args()
    if args.cv2_floor:
        src, folder, size, threads = args.cv2_floor
        return cv2_floor(src, folder, int(size), int(threads))
    if args.quick:
        args.width, args.repeat, args.sweep = 512, 1, []
    if args.big:
        args.sweep = sorted(set(args.sweep) | {8192, 16384})
    info = machine_info()
    print(f"# bench_process {now_iso()}; {machine_summary(info)}")
    print(f"# envmap --threads {args.threads}; OPENBLAS/OpenCV set by it per command")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.no_bytecode_cache:
        bytecode_env(out / "pycache")
        print(f"# children: bytecode cached in {out / 'pycache'} (PYTHONPYCACHEPREFIX; "
              "PYTHONDONTWRITEBYTECODE unset), warmed by importing every module once")
    else:
        print(f"# children: environment as is (PYTHONDONTWRITEBYTECODE="
              f"{os.environ.get('PYTHONDONTWRITEBYTECODE')})")
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        src = make_input(args.width, tmp)
        import envmap

        cube = tmp / "cube256.exr"
        envmap.save(envmap.load(src).to("cubemap", size=256, filter="area"), cube)
        starts = []
        if "startup" in args.parts:
            print("## start-up: best of 10 wall, ratio to python -c pass")
            starts = startup_rows()
        print(f"## processes ({args.width}×{args.width // 2} HDR, median of {args.repeat})")
        print(f"# load average {os.getloadavg()}")
        procs = process_rows(src, cube, tmp, args) if "process" in args.parts else []
        inproc = []
        if "inproc" in args.parts:
            print("## in process: envmap.convert first / second call vs cv2.remap")
            from envmap.threads import limit_threads

            with limit_threads(args.threads):  # BLAS, OpenCV and envmap's pools
                inproc = in_process_rows(args.width)
        sweep = []
        if args.sweep and "sweep" in args.parts:
            print("## sweep: process CPU vs source size")
            sweep = sweep_rows(args.sweep, tmp, args)
    print(f"## one table ({args.width}×{args.width // 2} HDR; load average at the end "
          f"{os.getloadavg()})")  # fmt: skip
    print("\n".join(one_table(procs, inproc, args.threads)))
    if sweep:
        print("## sweep: process CPU s / peak RSS vs source size")
        print("\n".join(sweep_table(sweep)))
    png = chart(sweep, out / "process_sweep.png") if sweep else None
    name = "process" if len(args.parts) == 4 else "_".join(args.parts)
    path = write_json(out / f"{name}.json", {"when": now_iso(), "machine": info,
                                             "args": vars(args), "startup": starts,
                                             "processes": procs,
                                             "in_process": inproc, "sweep": sweep,
                                             "chart": str(png) if png else None})  # fmt: skip
    print(f"# wrote {path}" + (f" and {png}" if png else ""))


if __name__ == "__main__":
    main()
