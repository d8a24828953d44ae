"""``envmap prefilter`` from an Ultra HDR JPEG against the same pixels as a float EXR.

Issue 17 saw ``envmap prefilter`` of a 1024 × 512 Ultra HDR JPEG with ``--levels 3
--size 16`` run past 120 s where the EXR took a few seconds.  The input here is the
esplanade probe resampled to W × W/2 and saved as an Ultra HDR JPEG; the baseline of
the same run is its decoded pixels saved as a float EXR.  Each run is a whole process
(``envmap prefilter``), alternated JPEG / EXR; CPU (user + system) and wall seconds and
the child's peak RSS (``wait4``) are reported, and the JPEG / EXR ratio of the medians.

Command: ``uv run python benchmarks/bench_uhdr_prefilter.py [--width 1024] [--runs 5]
[--out bench_out]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from common import machine_info, machine_summary, now_iso, write_json

import envmap

PROBE = Path(__file__).resolve().parents[1] / "tests" / "data" / "probes" / "esplanade.exr"


def run(argv: list[str]) -> tuple[float, float, int, int]:
    """CPU seconds, wall seconds, peak RSS bytes of this child alone, exit code."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    cpu = usage.ru_utime + usage.ru_stime
    return cpu, wall, usage.ru_maxrss * 1024, os.waitstatus_to_exitcode(status)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=1024)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    em = envmap.convert(envmap.load(PROBE), "latlong", size=a.width // 2, filter="bilinear")
    jpg, exr = out / "uhdr_in.jpg", out / "uhdr_in.exr"
    envmap.save(em, jpg, dtype="half", force=True)  # Ultra HDR: SDR base + gain map
    envmap.save(envmap.load(jpg), exr, dtype="float", force=True)  # the same pixels
    rows: dict[str, list[tuple[float, float, int]]] = {"jpeg": [], "exr": []}
    for i in range(a.runs):
        for name, src in (("jpeg", jpg), ("exr", exr)):
            dst = out / f"uhdr_chain_{name}.exr"
            cmd = [sys.executable, "-m", "envmap", "prefilter", str(src), str(dst),
                   "--levels", "3", "--size", "16", "--force"]  # fmt: skip
            cpu, wall, rss, rc = run(cmd)
            if rc != 0:
                raise SystemExit(f"{' '.join(cmd)}: exit {rc}")
            rows[name].append((cpu, wall, rss))
            print(f"run {i + 1} {name:4s} cpu {cpu:6.2f} s  wall {wall:6.2f} s  "
                  f"peak RSS {rss / 2**20:6.0f} MiB", flush=True)  # fmt: skip
    med = {k: statistics.median(c for c, _, _ in v) for k, v in rows.items()}
    print(f"median CPU: jpeg {med['jpeg']:.2f} s, exr {med['exr']:.2f} s, "
          f"jpeg / exr = {med['jpeg'] / med['exr']:.2f}")  # fmt: skip
    info = machine_info()
    print(machine_summary(info))
    write_json(str(out / "bench_uhdr_prefilter.json"),
               {"machine": info, "date": now_iso(), "width": a.width, "runs": rows,
                "median_cpu": med, "ratio_jpeg_exr": med["jpeg"] / med["exr"]})  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
