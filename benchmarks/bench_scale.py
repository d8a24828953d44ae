"""Scale: a 16384 × 8192 float32 lat-long (1.5 GiB) → cube 6 × 2048², → mirror ball 4096²
and → a 9-level Phong chain 6 × 256² (``envmap prefilter``).

Each conversion runs as ``envmap convert`` in a child process; its wall time and peak
resident memory (``ru_maxrss`` of the child) are reported against the bound of issue 17,
3 × (input + output) bytes, and against the cost of only reading the input (``envmap
envmap.load`` of the same file in a child, the baseline of the same run; ``envmap
info`` is no baseline: its solid-angle statistics took 12 GiB at this size).  The input is a smooth
synthetic sky written once as a PFM (raw float32, read without decompression).

Command: ``uv run python benchmarks/bench_scale.py [--width 16384] [--out bench_out]``
(``--width 4096`` for a quick run; ``--cases chain`` for some of the cases).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from common import machine_info, machine_summary, now_iso, write_json


def write_input(path: str, w: int) -> int:
    """A smooth w × w/2 float32 RGB lat-long as PFM, written in row blocks; its bytes."""
    h = w // 2
    with open(path, "wb") as f:
        f.write(f"PF\n{w} {h}\n-1.0\n".encode("ascii"))
        u = np.linspace(0, 2 * np.pi, w, dtype=np.float32)
        for y0 in range(0, h, 512):  # PFM rows run bottom → top; the content is smooth
            v = np.linspace(y0, min(h, y0 + 512) - 1, min(512, h - y0), dtype=np.float32) / h
            px = np.empty((v.size, w, 3), np.float32)
            for c in range(3):
                px[..., c] = 1.0 + 0.5 * np.sin(u * (c + 1))[None, :] * np.cos(np.pi * v)[:, None]
            f.write(px.astype("<f4").tobytes())
    return w * h * 3 * 4


def run(argv: list[str]) -> tuple[float, int, int]:
    """Wall seconds, peak RSS bytes (of this child alone: ``wait4``) and exit code."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return time.perf_counter() - t0, usage.ru_maxrss * 1024, proc.returncode


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=16384)
    ap.add_argument("--out", default="bench_out")
    ap.add_argument("--cases", nargs="+", default=["load", "cube", "ball", "chain"],
                    choices=["load", "cube", "ball", "chain"])  # fmt: skip
    ap.add_argument("--threads", default="1", help="envmap --threads of the children")
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    src = os.path.join(a.out, f"scale_{a.width}.pfm")
    in_bytes = write_input(src, a.width)
    env = [sys.executable, "-m", "envmap", "--threads", a.threads]
    n_cube, n_ball = a.width // 8, a.width // 4
    cases = [
        ("read only (envmap.load)", [sys.executable, "-c", f"import envmap; envmap.load({src!r})"],
         0),
        (f"→ cubemap 6×{n_cube}²", [*env, "convert", src, os.path.join(a.out, "scale_cube.exr"),
         "--to", "cubemap", "--size", str(n_cube), "--force"], 6 * n_cube**2 * 3 * 4),
        (f"→ mirror_ball {n_ball}²", [*env, "convert", src, os.path.join(a.out, "scale_ball.exr"),
         "--to", "mirror_ball", "--size", str(n_ball), "--force"], n_ball**2 * 3 * 4),
        ("→ chain 9 levels 6×256²", [*env, "prefilter", src, os.path.join(a.out, "scale_chain"),
         "--levels", "9", "--size", "256", "--force"],
         sum(6 * (256 >> k) ** 2 for k in range(9)) * 3 * 4),
    ]  # fmt: skip
    keep = {"load": 0, "cube": 1, "ball": 2, "chain": 3}
    cases = [cases[keep[c]] for c in dict.fromkeys(a.cases)]
    rows = []
    for name, cmd, out_bytes in cases:
        dt, peak, rc = run(cmd)
        bound = 3 * (in_bytes + out_bytes)
        rows.append({"case": name, "seconds": dt, "peak_rss": peak, "exit": rc,
                     "bound_3x_in_out": bound, "input_bytes": in_bytes,
                     "output_bytes": out_bytes})  # fmt: skip
        gib = 2**30
        print(f"{name:28s} exit {rc}  {dt:7.1f} s  peak RSS {peak / gib:6.2f} GiB  "
              f"(3×(in+out) = {bound / gib:.2f} GiB)", flush=True)  # fmt: skip
    os.unlink(src)
    info = machine_info()
    print(machine_summary(info))
    load = os.getloadavg()
    print(f"load average after the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"children run with envmap --threads {a.threads}")  # fmt: skip
    write_json(os.path.join(a.out, f"bench_scale_{a.width}.json"),
               {"machine": info, "date": now_iso(), "rows": rows, "threads": a.threads,
                "load_after": load, "command": sys.argv})  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
