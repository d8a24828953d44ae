"""Bad input, tried systematically: a corpus generated here (never committed) of broken,
odd and hostile files.  Each bad file gets a clear one-line error naming it (no
traceback, no "internal error"), leaves no output, and the rest of the batch continues;
the odd-but-valid ones are processed."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest
from bad_corpus import build_corpus
from bad_corpus import latlong as _latlong

import envmap
from envmap.batch import BatchSpec, run_batch
from envmap.cli import main
from envmap.hdr.io import write_image

OPTS = {"to": "cubemap", "size": 4}


def _assert_one_line_error(msg: str | None, path: str) -> None:
    assert msg, f"{path}: no error message"
    assert "\n" not in msg and "Traceback" not in msg, msg
    assert "internal error" not in msg, msg
    assert path in msg, msg


def _no_output_for(out: Path, path: str) -> None:
    stem = Path(path).stem
    left = [p.name for p in out.iterdir() if p.name.lstrip(".").startswith(stem + "_")]
    assert not left, f"{path}: output left behind: {left}"


def test_corpus_in_one_batch(tmp_path):
    bad, valid = build_corpus(tmp_path / "corpus")
    out = tmp_path / "out"
    spec = BatchSpec.create(
        "convert", [*sorted(bad), *valid], str(out), OPTS, jobs=2, max_memory="4GiB"
    )
    rep = run_batch(spec)
    assert rep.exit_code == 1
    res = {r.input: r for r in rep.results}
    wrong = [
        f"{why}: {Path(p).name} was {res[p].status}"
        for p, why in bad.items()
        if res[p].status != "failed"
    ]
    assert not wrong, "bad files accepted: " + "; ".join(wrong)
    for path in bad:
        _assert_one_line_error(res[path].error, path)
        _no_output_for(out, path)
    for path in valid:
        assert res[path].status == "ok", f"{path}: {res[path].error}"
        em = envmap.load(res[path].outputs[0])
        assert em.projection.name == "cubemap" and em.shape[:3] == (6, 4, 4)
    assert not [p for p in out.iterdir() if "tmp-" in p.name]
    assert "no such file" in res[str(tmp_path / "corpus" / "does_not_exist.exr")].error
    assert "exceeds the memory budget" in res[str(tmp_path / "corpus" / "huge_decl.pfm")].error


def test_policies_pass_through(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    nan = _latlong(8)
    nan[1, 1, 1] = np.nan
    write_image(d / "nan.exr", nan)
    write_image(d / "neg.exr", _latlong(8) - 0.5)
    out = tmp_path / "out"
    argv = [
        "batch",
        "convert",
        str(d / "*.exr"),
        "--out",
        str(out),
        "--to",
        "latlong",
        "--size",
        "8",
        "--jobs",
        "0",
        "--nonfinite",
        "repair",
        "--negative",
        "clamp",
    ]
    assert main(argv) == 0
    for name in ("nan_latlong.exr", "neg_latlong.exr"):
        px = envmap.load(out / name).pixels
        assert np.all(np.isfinite(px)) and px.min() >= 0.0  # repaired, clamped


def test_output_problems(tmp_path, monkeypatch):
    d = tmp_path / "in"
    d.mkdir()
    for i in range(2):
        write_image(d / f"p{i}.exr", _latlong(8, seed=i))
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    # output folder that cannot be created (its parent is a file): one line, exit 1
    argv = [
        "batch",
        "convert",
        str(d / "*.exr"),
        "--out",
        str(blocker / "out"),
        "--to",
        "cubemap",
        "--size",
        "4",
        "--jobs",
        "0",
    ]
    assert main(argv) == 1
    # one output name blocked by a folder: that file fails, the other is written
    out = tmp_path / "out"
    (out / "p0_cubemap.exr").mkdir(parents=True)
    rep = run_batch(BatchSpec.create("convert", [str(d / "*.exr")], str(out), OPTS, jobs=0))
    assert [r.status for r in rep.results] == ["failed", "ok"]
    assert "is a directory" in rep.results[0].error and "\n" not in rep.results[0].error

    # disk full while writing: every job fails cleanly, nothing is left behind
    import OpenEXR

    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(OpenEXR.File, "write", full)
    out2 = tmp_path / "out2"
    rep = run_batch(BatchSpec.create("convert", [str(d / "*.exr")], str(out2), OPTS, jobs=0))
    assert [r.status for r in rep.results] == ["failed", "failed"]
    for r in rep.results:
        _assert_one_line_error(r.error, r.input)
        assert "No space left on device" in r.error
    assert sorted(p.name for p in out2.iterdir()) == [".envmap-batch", "envmap_batch_report.json"]
    assert not list((out2 / ".envmap-batch" / "records").iterdir())


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads chmod 000 files")
def test_unreadable_input(tmp_path):
    p = tmp_path / "locked.exr"
    write_image(p, _latlong(8))
    p.chmod(0)
    try:
        rep = run_batch(BatchSpec.create("convert", [str(p)], str(tmp_path / "o"), OPTS, jobs=0))
        assert rep.results[0].status == "failed"
        _assert_one_line_error(rep.results[0].error, str(p))
    finally:
        p.chmod(0o644)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into chmod 555 folders")
def test_output_folder_not_writable(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    write_image(d / "p.exr", _latlong(8))
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        argv = [
            "batch",
            "convert",
            str(d / "*.exr"),
            "--out",
            str(out),
            "--to",
            "cubemap",
            "--jobs",
            "0",
        ]
        assert main(argv) == 1
        assert list(out.iterdir()) == []
    finally:
        out.chmod(0o755)
