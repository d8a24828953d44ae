"""``envmap batch``: steps against their single-file commands, the report, resumability,
the memory scheduler and the SPEC.toml front end."""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections import deque
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.batch import BatchSpec, Header, MemoryScheduler, plan_jobs, read_header, run_batch
from envmap.batch.footprint import WORKER_OVERHEAD
from envmap.batch.job import Job
from envmap.batch.spec import parse_memory
from envmap.cli import main
from envmap.errors import OutputFileError, UsageError


def make_inputs(folder: Path, n: int = 3, h: int = 16, seed: int = 0) -> list[str]:
    """``n`` random 2h × h lat-long float EXRs (distinct content)."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        px = rng.random((h, 2 * h, 3), dtype=np.float32) * 4.0
        p = folder / f"probe{i}.exr"
        envmap.save(envmap.EnvMap(px, "latlong"), p)
        paths.append(str(p))
    return paths


def report_of(out: Path) -> dict:
    return json.loads((out / "envmap_batch_report.json").read_text())


def crafted_png(path: Path, w: int, h: int) -> None:
    """A PNG whose header declares w × h RGB8 but holds almost no pixel data (the header
    is what the footprint model reads; nothing of that size is ever allocated)."""

    def chunk(t: bytes, d: bytes) -> bytes:
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    data = chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + data)


# -------------------------------------------------------------------------------------
# Steps give exactly what the single-file commands give (byte for byte)
# -------------------------------------------------------------------------------------
def test_convert_batch_matches_convert_command_and_is_resumable(tmp_path):
    ins = make_inputs(tmp_path / "in", 3)
    bad = tmp_path / "in" / "broken.exr"
    bad.write_bytes(b"not an exr at all" * 8)
    out = tmp_path / "out"
    argv = [
        "batch",
        "convert",
        str(tmp_path / "in" / "*.exr"),
        "--out",
        str(out),
        "--to",
        "cubemap",
        "--size",
        "8",
        "--jobs",
        "2",
    ]
    assert main(argv) == 1  # one bad file: exit 1, the others done
    rep = report_of(out)
    assert rep["summary"] == {"ok": 3, "skipped": 0, "failed": 1, "interrupted": 0, "total": 4}
    by_input = {f["input"]: f for f in rep["files"]}
    failed = by_input[str(bad)]
    assert failed["status"] == "failed" and failed["outputs"] == []
    assert str(bad) in failed["error"] and "\n" not in failed["error"]
    assert "Traceback" not in failed["error"] and "internal error" not in failed["error"]
    assert not list(out.glob("broken*"))
    for src in ins:  # peer: `envmap convert` on the same file
        ref = tmp_path / (Path(src).stem + "_ref.exr")
        assert main(["convert", src, str(ref), "--to", "cubemap", "--size", "8"]) == 0
        got = out / (Path(src).stem + "_cubemap.exr")
        assert by_input[src]["outputs"] == [str(got)]
        assert got.read_bytes() == ref.read_bytes()
        assert set(by_input[src]) >= {"status", "outputs", "time_s", "warnings", "error"}

    # rerun in this process (jobs 0): everything up to date is skipped, files untouched
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("*_cubemap.exr")}
    bad.unlink()
    argv0 = argv[:-1] + ["0"]
    assert main(argv0) == 0
    assert report_of(out)["summary"]["skipped"] == 3
    assert {p: p.stat().st_mtime_ns for p in out.glob("*_cubemap.exr")} == mtimes

    # new input bytes, a truncated output, other options: exactly those jobs rerun
    envmap.save(envmap.EnvMap(np.ones((16, 32, 3), np.float32), "latlong"), ins[0], force=True)
    damaged = out / "probe1_cubemap.exr"
    damaged.write_bytes(damaged.read_bytes()[:100])
    assert main(argv0) == 0
    status = {Path(f["input"]).name: f["status"] for f in report_of(out)["files"]}
    assert status == {"probe0.exr": "ok", "probe1.exr": "ok", "probe2.exr": "skipped"}
    ref = tmp_path / "probe1_ref.exr"
    assert damaged.read_bytes() == ref.read_bytes()
    assert main(argv0[:-4] + ["--size", "4", "--jobs", "0"]) == 0
    assert report_of(out)["summary"]["ok"] == 3
    assert main(argv0 + ["--force"]) == 0
    assert report_of(out)["summary"]["ok"] == 3


def test_prefilter_irradiance_preview_steps_match_the_library(tmp_path):
    from envmap.hdr.tonemap import write_preview
    from envmap.prefilter import build_mipchain, save_mipchain_exr

    (src,) = make_inputs(tmp_path / "in", 1)
    em = envmap.load(src)
    out = tmp_path / "out"
    opts = {"size": 8, "levels": 3, "method": "sh"}
    rep = run_batch(BatchSpec.create("prefilter", [src], str(out), opts, jobs=0))
    assert rep.exit_code == 0
    ref = tmp_path / "ref_mip.exr"
    save_mipchain_exr(build_mipchain(em, size=8, levels=3, method="sh"), ref)
    assert (out / "probe0_mip.exr").read_bytes() == ref.read_bytes()

    rep = run_batch(
        BatchSpec.create("prefilter", [src], str(out), {**opts, "container": "folder"}, jobs=0)
    )
    assert rep.exit_code == 0
    chain = envmap.prefilter.load_mipchain(out / "probe0_mip")
    assert [lv.size for lv in chain.levels] == [8, 4, 2]
    assert len(rep.results[0].outputs) == 4  # 3 levels + manifest.json
    assert not [p for p in out.iterdir() if "tmp-" in p.name]

    irr = tmp_path / "ref_irr.exr"
    ref_json = tmp_path / "ref_sh.json"
    assert main(["irradiance", src, str(irr), "--size", "4", "--sh-json", str(ref_json)]) == 0
    rep = run_batch(
        BatchSpec.create("irradiance", [src], str(out), {"size": 4, "sh_json": True}, jobs=0)
    )
    assert rep.exit_code == 0
    assert (out / "probe0_irradiance.exr").read_bytes() == irr.read_bytes()
    sh = json.loads((out / "probe0_irradiance_sh.json").read_text())
    # the coefficients exactly as `envmap irradiance --sh-json` writes them
    assert sh == json.loads(ref_json.read_text())
    assert sh["order"] == 2 and len(sh["coefficients"]) == 9

    prev = tmp_path / "ref.png"
    write_preview(em, prev, exposure=1.0)
    rep = run_batch(BatchSpec.create("preview", [src], str(out), {"exposure": 1}, jobs=0))
    assert rep.exit_code == 0
    assert (out / "probe0_preview.png").read_bytes() == prev.read_bytes()


def test_mip_exr_has_no_timestamp(tmp_path):
    import OpenImageIO as oiio

    (src,) = make_inputs(tmp_path / "in", 1, h=4)
    rep = run_batch(
        BatchSpec.create(
            "prefilter",
            [src],
            str(tmp_path / "o"),
            {"size": 2, "levels": 2, "method": "sh"},
            jobs=0,
        )
    )
    inp = oiio.ImageInput.open(rep.results[0].outputs[0])
    names = [a.name for a in inp.spec().extra_attribs]
    inp.close()
    assert "DateTime" not in names  # a clock in the header breaks byte-identical reruns


def test_spec_toml(tmp_path):
    make_inputs(tmp_path / "probes", 2)
    spec = tmp_path / "job.toml"
    spec.write_text(
        'step = "convert"\ninputs = ["probes/*.exr"]\nout = "cubes"\njobs = 0\n'
        'max_memory = "2GiB"\n[read]\nfrom = "latlong"\n[options]\nto = "octahedral"\nsize = 8\n'
    )
    assert main(["batch", str(spec)]) == 0
    rep = report_of(tmp_path / "cubes")
    assert rep["max_memory"] == 2 * 2**30 and rep["read"] == {"source": "latlong"}
    assert sorted(p.name for p in (tmp_path / "cubes").glob("*.exr")) == [
        "probe0_octahedral.exr",
        "probe1_octahedral.exr",
    ]
    spec.write_text('step = "convert"\ninputs = ["probes/*.exr"]\nout = "c"\n[options]\nlobe = 1\n')
    assert main(["batch", str(spec)]) == 2  # an option convert does not have
    spec.write_text('step = "convert"\ninputs = []\nout = "c"\ncolour = 1\n')
    assert main(["batch", str(spec)]) == 2


def test_usage_errors(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    make_inputs(a, 1)
    make_inputs(b, 1)
    with pytest.raises(UsageError, match="would both write probe0_cubemap.exr"):
        plan_jobs(
            BatchSpec.create(
                "convert",
                [str(a / "*.exr"), str(b / "*.exr")],
                str(tmp_path / "o"),
                {"to": "cubemap"},
            )
        )
    with pytest.raises(UsageError, match="required"):
        BatchSpec.create("convert", [str(a / "*.exr")], str(tmp_path / "o"))
    with pytest.raises(UsageError, match="did you mean"):
        BatchSpec.create("prefiltre", [str(a / "*.exr")], str(tmp_path / "o"))
    with pytest.raises(UsageError, match="no input files"):
        BatchSpec.create("preview", [str(tmp_path / "none*.exr")], str(tmp_path / "o"))
    assert main(["batch", "convert", str(a / "*.exr"), "--out", str(tmp_path / "o")]) == 2
    assert parse_memory("8GiB") == 8 * 2**30 and parse_memory("500MB") == 500 * 10**6
    with pytest.raises(UsageError):
        parse_memory("lots")


def test_lock_and_stale_temporaries(tmp_path):
    from envmap.batch.manifest import lock

    ins = make_inputs(tmp_path / "in", 1)
    out = tmp_path / "out"
    out.mkdir()
    stale = out / ".probe0_cubemap.tmp-0123abcd.exr"  # what a kill -9 mid-write leaves
    stale.write_bytes(b"half a file")
    spec = BatchSpec.create("convert", ins, str(out), {"to": "cubemap", "size": 4}, jobs=0)
    with lock(str(out)), pytest.raises(OutputFileError, match="another envmap batch"):
        run_batch(spec)
    assert run_batch(spec).exit_code == 0
    assert not stale.exists()


# -------------------------------------------------------------------------------------
# Memory budget: footprints from headers, the scheduler's admissions
# -------------------------------------------------------------------------------------
def test_footprint_from_header_only(tmp_path):
    big = tmp_path / "big.png"
    crafted_png(big, 16384, 8192)
    assert big.stat().st_size < 200  # nothing of 16k × 8k exists anywhere
    assert read_header(str(big)) == Header(16384, 8192, 3, 1)
    pfm = tmp_path / "huge.pfm"
    pfm.write_bytes(b"PF\n1000000 1000000\n-1\n" + bytes(12))
    assert read_header(str(pfm)) == Header(10**6, 10**6, 3, 4)
    # max_pixels keeps the reader from allocating the crafted 16k × 8k image for real
    spec = BatchSpec.create(
        "convert",
        [str(big), str(pfm)],
        str(tmp_path / "o"),
        {"to": "cubemap"},
        {"max_pixels": 2**20},
        jobs=0,
        max_memory="16GiB",
    )
    j_big, j_huge = plan_jobs(spec)
    # the 16k × 8k float32 read alone is 16384·8192·3·4 B = 1.5 GiB; the model adds the
    # decoding copies and the remap working set: a few GiB, below 10⁶² texels' TB
    assert 1.5 * 2**30 < j_big.footprint < 16 * 2**30
    assert j_huge.footprint > 10**12 * 12
    rep = run_batch(spec)  # the 10⁶ × 10⁶ file is refused before reading any pixel
    huge = rep.results[1]
    assert huge.status == "failed" and "exceeds the memory budget 16 GiB" in huge.error
    assert rep.results[0].status == "failed" and "max_pixels" in rep.results[0].error


def _simulate(footprints, budget, max_jobs, durations):
    """Drive a MemoryScheduler with fake jobs; returns (start order, peak bytes, peak n)."""
    sched = MemoryScheduler(budget, max_jobs, overhead=WORKER_OVERHEAD)
    jobs = [
        Job(i, f"in{i}", f"o{i}", "convert", {}, {}, "k", False, fp)
        for i, fp in enumerate(footprints)
    ]
    pending, running, t, order = deque(jobs), {}, 0.0, []
    peak_b = peak_n = 0
    while pending or running:
        for j in sched.admit(pending):
            running[j.index] = t + durations[j.index]
            order.append(j.index)
        peak_b, peak_n = max(peak_b, sched.used), max(peak_n, len(running))
        t = min(running.values())
        for i in [i for i, end in running.items() if end == t]:
            del running[i]
            sched.release(jobs[i])
    return order, peak_b, peak_n


def test_scheduler_bounds_memory_with_two_workers():
    spec_fp = envmap.batch.STEPS.get("convert").footprint
    big = spec_fp(Header(16384, 8192, 3, 4), {"to": "cubemap", "size": None})
    small = spec_fp(Header(1024, 512, 3, 2), {"to": "cubemap", "size": None})
    budget = int(1.5 * (big + WORKER_OVERHEAD))  # room for one 16k × 8k job, not two
    fps = [big, small, big, small, small, big]
    order, peak, n = _simulate(fps, budget, 2, [5.0, 1.0, 5.0, 1.0, 1.0, 5.0])
    assert order == list(range(6))  # FIFO: a large job is never starved
    assert peak <= budget and n <= 2
    # without the budget two workers would hold two 16k × 8k jobs at once
    _, peak_free, _ = _simulate(fps, 10**15, 2, [5.0, 1.0, 5.0, 1.0, 1.0, 5.0])
    assert peak_free >= 2 * big
    sched = MemoryScheduler(budget, 2)
    assert sched.refuses(budget) and not sched.refuses(big)
    # small jobs run side by side up to the job limit
    _, _, n_small = _simulate([small] * 6, budget, 2, [1.0] * 6)
    assert n_small == 2


def test_a_dying_worker_does_not_lose_jobs(tmp_path, caplog):
    """SIGKILL one pool worker mid-batch (as a crashing decoder or the OOM killer would):
    the jobs in flight are retried, every input still ends ok with the right bytes."""
    import multiprocessing
    import signal
    import threading
    import time

    ins = make_inputs(tmp_path / "in", 10, h=64)
    opts = {"to": "cubemap", "size": 32, "filter": "area"}
    ref = run_batch(BatchSpec.create("convert", ins, str(tmp_path / "ref"), opts, jobs=0))
    out = tmp_path / "out"
    box = {}
    t = threading.Thread(
        target=lambda: box.setdefault(
            "rep", run_batch(BatchSpec.create("convert", ins, str(out), opts, jobs=2))
        )
    )
    before = {p.pid for p in multiprocessing.active_children()}
    t.start()
    records, killed = out / ".envmap-batch" / "records", None
    deadline = time.monotonic() + 60
    while killed is None and t.is_alive() and time.monotonic() < deadline:
        workers = [p for p in multiprocessing.active_children() if p.pid not in before]
        if workers and records.is_dir() and any(records.iterdir()):
            killed = workers[0].pid
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.002)
    with caplog.at_level("WARNING", logger="envmap"):
        t.join(timeout=120)
    assert killed is not None, "the batch ended before a worker could be killed"
    assert "a worker process died" in caplog.text and "retrying" in caplog.text  # said
    rep = box["rep"]
    statuses = [r.status for r in rep.results]
    # a job the killed worker had finished (outputs and record written) but not yet
    # reported is found complete on retry and reported up to date ("skipped"); at most
    # the 2 jobs in flight can be in that state, every other one is "ok"
    assert set(statuses) <= {"ok", "skipped"} and statuses.count("skipped") <= 2, statuses
    for r, r0 in zip(rep.results, ref.results, strict=True):
        assert Path(r.outputs[0]).read_bytes() == Path(r0.outputs[0]).read_bytes()


def test_prefilter_step_carries_the_sun_option(tmp_path):
    """``sun = "auto"`` reaches build_mipchain: on a probe with a compact 2° sun at
    1000 × the sky the batch chain stores one sun, the same as the library's chain (its
    direction within 1e-12 of it), and its residual levels equal the library's byte for
    byte; the default ``off`` stores none."""
    import probes_synth as ps
    from envmap.prefilter import build_mipchain, load_mipchain

    sun_dir = np.array([0.3, 0.6, 0.74])
    sun_dir /= np.linalg.norm(sun_dir)
    scene = ps.Scene(sky=ps.scene.ConstantSky((1.0, 1.0, 1.0)),
                     sun=ps.Sun.from_degrees(tuple(sun_dir), 2.0, (1000.0,) * 3))  # fmt: skip
    src = str(tmp_path / "sunny.exr")
    envmap.save(ps.render_probe(scene, "latlong", 32, samples_per_axis=2), src)
    out = tmp_path / "out"
    opts = {"size": 8, "levels": 3, "container": "folder", "sun": "auto"}
    assert run_batch(BatchSpec.create("prefilter", [src], str(out), opts, jobs=0)).exit_code == 0
    got = load_mipchain(out / "sunny_mip")
    ref = build_mipchain(envmap.load(src), size=8, levels=3, sun="auto")
    assert len(got.suns) == len(ref.suns) == 1
    assert np.allclose(got.suns[0].direction, ref.suns[0].direction, atol=1e-12)
    for a, b in zip(got.levels, ref.levels, strict=True):
        assert np.array_equal(a.pixels, b.pixels)
    off = tmp_path / "off"
    opts_off = {k: v for k, v in opts.items() if k != "sun"}
    rep = run_batch(BatchSpec.create("prefilter", [src], str(off), opts_off, jobs=0))
    assert rep.exit_code == 0
    assert load_mipchain(off / "sunny_mip").suns == ()


def test_folders_matching_the_inputs_are_named_not_dropped(tmp_path, caplog):
    from envmap.batch.spec import expand_inputs

    ins = make_inputs(tmp_path / "in", 2, h=8)
    (tmp_path / "in" / "sub.exr").mkdir()
    with caplog.at_level("WARNING", logger="envmap"):
        got = expand_inputs([str(tmp_path / "in" / "*.exr")])
    assert got == sorted(ins)
    assert "leaving out 1 folder(s)" in caplog.text and "sub.exr" in caplog.text
    # a folder named without a wildcard is kept: its job fails as "not a regular file"
    sub = str(tmp_path / "in" / "sub.exr")
    assert expand_inputs([sub]) == [sub]
    rep = run_batch(BatchSpec.create("convert", [sub], str(tmp_path / "o"), {"to": "cubemap"},
                                     jobs=0))  # fmt: skip
    assert rep.results[0].status == "failed" and "not a regular file" in rep.results[0].error
