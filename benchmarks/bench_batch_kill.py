"""Load: ``envmap batch`` over many small inputs, killed (kill -9) again and again.

1. A clean, uninterrupted run (``--jobs 2``) gives the reference outputs and the
   baseline time.
2. Then, into a fresh folder, ``--kills`` runs each killed with SIGKILL of the batch
   process alone (not its process group) at a random moment; after each kill the time
   until the caller's stdout/stderr reach EOF (every process holding them gone) and the
   processes of its session still alive 2 s later are recorded.
3. A last run goes to completion while one pool worker is killed mid-run.
4. Every output must be byte-identical to the clean run's, none missing or extra, and no
   temporary (``envmap-tmp``) left; the report must list every input once.

Command: ``uv run python benchmarks/bench_batch_kill.py [--inputs 200] [--kills 5]``.
Output: a table and ``<out>/bench_batch_kill.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from common import machine_info, machine_summary, now_iso, write_json

import envmap


def session_members(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid``."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(f[3]) == sid and f[0] != "Z":
                out.append(int(d.name))
    return out


def start(inputs: Path, out: Path, size: int) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "envmap",
        "batch",
        "convert",
        str(inputs / "*.exr"),
        "--out",
        str(out),
        "--jobs",
        "2",
        "--to",
        "cubemap",
        "--size",
        str(size),
    ]
    return subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def _ppid(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


def _names(out: Path) -> list[str]:
    try:
        return [n for n in os.listdir(out) if n.endswith(".exr") and not n.startswith(".")]
    except OSError:
        return []


def outputs(out: Path) -> dict[str, bytes]:
    """The finished outputs in ``out`` (none when a kill came before it was created)."""
    if not out.is_dir():
        return {}
    return {n: (out / n).read_bytes() for n in _names(out)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=200)
    ap.add_argument("--kills", type=int, default=5)
    ap.add_argument("--size", type=int, default=32, help="cube face size of the outputs")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--out", default="bench_out")
    a = ap.parse_args(argv)
    root = Path(a.out) / "batch_kill"
    shutil.rmtree(root, ignore_errors=True)
    ins = root / "in"
    ins.mkdir(parents=True)
    rng = np.random.default_rng(a.seed)
    for i in range(a.inputs):
        px = rng.random((32, 64, 3), dtype=np.float32)
        envmap.save(envmap.EnvMap(px, "latlong"), ins / f"p{i:03d}.exr")

    t0 = time.perf_counter()
    clean = start(ins, root / "clean", a.size)
    clean.communicate()
    t_clean = time.perf_counter() - t0
    assert clean.returncode == 0
    ref = outputs(root / "clean")
    print(f"clean run: {len(ref)} outputs in {t_clean:.1f} s", flush=True)

    out, pick, kills = root / "killed", random.Random(a.seed), []
    n_done = 0
    for k in range(a.kills):
        # kill when the outputs reach a random count in this run's share of the work, so
        # every kill lands mid-run and the last run still has jobs left
        share = 0.9 * a.inputs / a.kills
        target = min(a.inputs - 1, max(n_done + 1, int((k + pick.uniform(0.3, 1.0)) * share)))
        proc = start(ins, out, a.size)
        t_start = time.perf_counter()
        while proc.poll() is None and len(_names(out)) < target:
            time.sleep(0.005)
        at = time.perf_counter() - t_start
        os.kill(proc.pid, signal.SIGKILL)
        t1 = time.perf_counter()
        proc.communicate(timeout=120)
        eof = time.perf_counter() - t1
        time.sleep(2.0)
        alive = session_members(proc.pid)
        for pid in alive:  # leave the machine clean for the next try
            os.kill(pid, signal.SIGKILL)
        done = outputs(out)
        n_done = len(done)
        bad = [n for n, b in done.items() if ref.get(n) != b]
        kills.append(
            {
                "kill": k + 1,
                "at_s": at,
                "outputs": len(done),
                "not_identical": bad,
                "eof_after_kill_s": eof,
                "alive_after_2s": len(alive),
            }
        )
        print(
            f"kill {k + 1}: at {at:5.1f} s, {len(done):3d} outputs ({len(bad)} wrong), "
            f"pipes EOF {eof:.2f} s after the kill, {len(alive)} processes left",
            flush=True,
        )

    # last run: to completion, one worker killed mid-run
    t0 = time.perf_counter()
    proc = start(ins, out, a.size)
    worker_killed = None
    while proc.poll() is None and worker_killed is None:
        # workers are forked by the forkserver (a child of the batch process); the
        # forkserver and the resource tracker are children of the batch process itself
        members = session_members(proc.pid)
        workers = [p for p in members if p != proc.pid and _ppid(p) not in (proc.pid, -1, 1)]
        if workers and len(_names(out)) > n_done:  # this run has started working
            worker_killed = workers[0]
            os.kill(worker_killed, signal.SIGKILL)
        time.sleep(0.01)
    _, err = proc.communicate(timeout=600)
    t_last = time.perf_counter() - t0
    final = outputs(out)
    rep = json.loads((out / "envmap_batch_report.json").read_text())
    statuses = [f["status"] for f in rep["files"]]
    stale = [p.name for p in out.iterdir() if "envmap-tmp" in p.name or ".tmp-" in p.name]
    summary = {
        "clean_seconds": t_clean,
        "last_run_seconds": t_last,
        "last_run_exit": proc.returncode,
        "worker_killed": worker_killed is not None,
        "retry_said": b"worker process died" in err,
        "outputs": len(final),
        "identical": sum(1 for n, b in final.items() if ref.get(n) == b),
        "missing": sorted(set(ref) - set(final)),
        "extra": sorted(set(final) - set(ref)),
        "stale_temporaries": stale,
        "report_entries": len(statuses),
        "report_statuses": {s: statuses.count(s) for s in sorted(set(statuses))},
    }
    print(
        f"last run (one worker killed): exit {proc.returncode} in {t_last:.1f} s; "
        f"{summary['identical']}/{len(ref)} outputs identical, missing "
        f"{len(summary['missing'])}, extra {len(summary['extra'])}, stale "
        f"{len(stale)}; report {summary['report_statuses']}"
    )
    info = machine_info()
    print(machine_summary(info))
    write_json(
        Path(a.out) / "bench_batch_kill.json",
        {"machine": info, "date": now_iso(), "kills": kills, "summary": summary},
    )
    shutil.rmtree(root, ignore_errors=True)
    ok = (
        summary["identical"] == len(ref)
        and not summary["missing"]
        and not stale
        and all(k["alive_after_2s"] == 0 and not k["not_identical"] for k in kills)
    )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
