"""An interrupted batch (SIGKILL of its whole process group, or Ctrl-C) leaves no partial
or corrupt output, and the next run finishes the job with outputs identical to a clean
run's."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.batch import BatchSpec, run_batch

N_INPUTS = 16
OPTS = ["--to", "cubemap", "--size", "32", "--filter", "area"]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """Inputs and the outputs of a clean (uninterrupted, in-process) run."""
    root = tmp_path_factory.mktemp("kill")
    rng = np.random.default_rng(7)
    ins = []
    for i in range(N_INPUTS):
        p = root / "in" / f"p{i:02d}.exr"
        p.parent.mkdir(exist_ok=True)
        envmap.save(envmap.EnvMap(rng.random((128, 256, 3), dtype=np.float32), "latlong"), p)
        ins.append(str(p))
    clean = root / "clean"
    spec = BatchSpec.create(
        "convert", ins, str(clean), {"to": "cubemap", "size": 32, "filter": "area"}, jobs=0
    )
    assert run_batch(spec).exit_code == 0
    ref = {p.name: p.read_bytes() for p in clean.glob("*_cubemap.exr")}
    assert len(ref) == N_INPUTS
    return root, ins, ref


def _start(out: Path, root: Path) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "envmap",
        "batch",
        "convert",
        str(root / "in" / "*.exr"),
        "--out",
        str(out),
        "--jobs",
        "2",
        *OPTS,
    ]
    return subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def _wait_for_first_record(proc: subprocess.Popen, out: Path, timeout: float = 60.0) -> None:
    records = out / ".envmap-batch" / "records"
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if records.is_dir() and any(not p.name.startswith(".") for p in records.iterdir()):
            return  # a finished record, not only its temporary file
        if proc.poll() is not None:
            pytest.fail(f"batch ended before it could be interrupted: {proc.stderr.read()!r}")
        time.sleep(0.005)
    pytest.fail("no job finished within the timeout")


def _check_absent_or_identical(out: Path, ref: dict[str, bytes]) -> int:
    """Every visible file is a complete, correct output; returns how many exist."""
    visible = [p for p in out.iterdir() if not p.name.startswith(".")]
    for p in visible:
        assert p.name in ref, f"unexpected file {p.name}"
        assert p.read_bytes() == ref[p.name], f"{p.name} is partial or corrupt"
    return len(visible)


def _rerun_inline(out: Path, root: Path, ref: dict[str, bytes]) -> None:
    """Run the batch again in-process (same options, same manifest key): it finishes
    the job with outputs identical to the clean run's and leaves no temporary."""
    spec = BatchSpec.create(
        "convert",
        [str(root / "in" / "*.exr")],
        str(out),
        {"to": "cubemap", "size": "32", "filter": "area"},
        jobs=0,
    )
    assert run_batch(spec).exit_code == 0
    for name, data in ref.items():
        assert (out / name).read_bytes() == data
    assert not [p for p in out.iterdir() if "tmp-" in p.name]  # temporaries cleaned


def test_sigkill_mid_run_then_resume(corpus, tmp_path):
    root, _, ref = corpus
    out = tmp_path / "out"
    proc = _start(out, root)
    _wait_for_first_record(proc, out)
    os.killpg(proc.pid, signal.SIGKILL)  # parent and workers at once, like a power loss
    proc.wait(timeout=30)
    assert not (out / "envmap_batch_report.json").exists()  # killed before the end
    n = _check_absent_or_identical(out, ref)
    assert 1 <= n < N_INPUTS, f"{n} outputs: the kill did not land mid-run"

    # the next run (here in-process: same options, same manifest key) finishes the job
    _rerun_inline(out, root, ref)
    rep = json.loads((out / "envmap_batch_report.json").read_text())
    status = [f["status"] for f in rep["files"]]
    assert status.count("skipped") >= 1 and status.count("ok") >= 1  # it resumed


def test_ctrl_c_reports_interrupted(corpus, tmp_path):
    root, _, ref = corpus
    out = tmp_path / "out"
    proc = _start(out, root)
    _wait_for_first_record(proc, out)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C goes to the terminal's process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert b"Traceback" not in err
    rep = json.loads((out / "envmap_batch_report.json").read_text())
    assert rep["summary"]["interrupted"] >= 1
    for p in out.glob("*_cubemap.exr"):
        assert p.read_bytes() == ref[p.name]


def _session_members(sid: int) -> list[int]:
    """Live (non-zombie) processes of session ``sid`` (from /proc)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # fields: state, ppid, pgrp, session
            pids.append(int(d.name))
    return pids


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_killing_the_parent_ends_workers_and_helpers(corpus, tmp_path):
    """kill -9 of the batch process alone (not its group): the forkserver, the resource
    tracker and the workers exit too, so the caller's pipes reach EOF, and a rerun is
    neither locked nor slowed."""
    root, _, ref = corpus
    out = tmp_path / "out"
    proc = _start(out, root)
    try:
        _wait_for_first_record(proc, out)
        os.kill(proc.pid, signal.SIGKILL)
        # EOF on stdout/stderr = every process holding them is gone; measured ~0.1 s
        # after the kill (workers watch the parent's pidfd), 20 s allows for a loaded box
        proc.communicate(timeout=20)
        t0 = time.monotonic()
        while _session_members(proc.pid) and time.monotonic() - t0 < 20:
            time.sleep(0.05)
        assert _session_members(proc.pid) == []
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    # the rerun takes the lock at once and finishes the job
    _rerun_inline(out, root, ref)
