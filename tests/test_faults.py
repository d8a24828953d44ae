"""Writes that fail (file-size limit, full disk), temporaries, self-overwrite and the
chain folder written as a unit (issue 17).

Every writer is run under ``RLIMIT_FSIZE`` in a child process (``tests/fault_writers.py``;
a writer that deadlocks fails the test by its timeout instead of hanging pytest).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.errors import OutputFileError
from envmap.hdr import atomic
from envmap.prefilter import load_mipchain, save_mipchain, save_mipchain_exr
from envmap.prefilter.mipchain import MipChain

HERE = Path(__file__).parent
LIMIT = 64 * 1024  # every noise output of the child is ≥ 110 kB, so each must fail


@pytest.fixture(scope="module")
def writer_records(tmp_path_factory) -> dict[str, list[dict]]:
    out = tmp_path_factory.mktemp("writers")
    r = subprocess.run(
        [sys.executable, str(HERE / "fault_writers.py"), str(out), str(LIMIT)],
        capture_output=True,
        text=True,
        timeout=90,  # the deadlock of issue 17 never returned; the child takes ~4-8 s
    )
    assert r.returncode == 0, r.stderr[-2000:]
    recs: dict[str, list[dict]] = {"precheck": [], "no-precheck": []}
    for line in r.stdout.splitlines():
        rec = json.loads(line)
        recs[rec["mode"]].append(rec)
    return recs


def _check_failed_cleanly(recs: list[dict]) -> None:
    for rec in recs:
        name, msg = rec["name"], rec["message"]
        assert rec["error"] is not None, f"{name}: wrote past the file-size limit"
        # the CLI cases report through main(): exit 1 with one 'envmap: error:' line
        if name.startswith("cli_"):
            assert msg.startswith("rc 1: envmap: error: "), (name, msg)
        else:
            assert rec["error"] == "OutputFileError", (name, rec["error"], msg)
        assert "\n" not in msg.strip() and "cannot write" in msg, (name, msg)
        # within seconds (measured: ≤ 0.8 s, the CLI cases including their compute)
        assert rec["seconds"] < 10, (name, rec["seconds"])
        # nothing at the final name, no temporary (the batch record's folder may stay)
        left = [p for p in Path(rec["dir"]).rglob("*") if not p.is_dir()]
        assert left == [], (name, left)


def test_every_writer_refuses_a_write_past_the_file_size_limit(writer_records):
    recs = writer_records["precheck"]
    names = {r["name"] for r in recs}
    assert {"exr", "exr_faces", "exr_mipmap", "exr_parts", "hdr", "pfm", "tiff", "png",
            "jpeg", "jpeg_ultrahdr", "chain_exr", "chain_folder", "json", "batch_record",
            "batch_report", "cli_preview_png", "cli_preview_jpg"} <= names  # fmt: skip
    _check_failed_cleanly(recs)
    for rec in recs:  # refused up front, before anything is written
        assert "file-size limit of 65536 bytes" in rec["message"], rec


def test_write_errors_themselves_are_caught_without_the_room_check(writer_records):
    """With the check before writing disabled, each codec's own failure (EFBIG) — and
    for PNG the read-back of a file OIIO reports as written — gives the same error."""
    recs = writer_records["no-precheck"]
    assert {"exr", "png", "hdr", "json", "chain_folder", "cli_preview_png"} <= {
        r["name"] for r in recs
    }
    _check_failed_cleanly(recs)


def test_a_full_disk_refuses_the_write_before_writing(tmp_path, monkeypatch):
    em = envmap.EnvMap(np.ones((8, 16, 3), np.float32), "latlong")
    free = 10_000  # bytes "free": less than the 64 kB slack of any bound

    def statvfs(path):  # the device of tmp_path with `free` bytes available
        st = os.statvfs_result((4096, 1, 100, 0, free, 10, 0, 0, 0, 255))
        return st

    src = tmp_path / "in.exr"
    envmap.save(em, src)
    monkeypatch.setattr(os, "statvfs", statvfs)
    with pytest.raises(OutputFileError, match=r"no space left .* 10000 free"):
        envmap.save(em, tmp_path / "o.exr")
    # a chain folder: the room of its parent (the folder itself does not exist yet)
    with pytest.raises(OutputFileError, match=r"chain: cannot write: no space left"):
        save_mipchain(_chain(), tmp_path / "chain")
    # `prefilter --size`: refused before filtering (build_mipchain is never called)
    import envmap.prefilter as pf
    from envmap.cli import main

    monkeypatch.setattr(pf, "build_mipchain", lambda *a, **k: pytest.fail("filtered"))
    for out in ("c.exr", "chain"):
        argv = ["prefilter", str(src), str(tmp_path / out), "--levels", "2", "--size", "4"]
        assert main(argv) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["in.exr"]


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_temporaries_are_named_by_pid_and_stale_ones_removed(tmp_path):
    name = Path(atomic.temp_name(str(tmp_path / "out.exr"))).name
    stem, pid, rand = name.split(".")[1], name.split("-")[2], name.split("-")[3]
    assert stem == "out" and pid == str(os.getpid()) and rand.endswith(".exr"), name
    dead = _dead_pid()
    stale = tmp_path / f".out.envmap-tmp-{dead}-0123abcd.exr"
    stale_dir = tmp_path / f".chain.envmap-tmp-{dead}-89abcdef"
    live = tmp_path / f".out.envmap-tmp-{os.getpid()}-0123abcd.exr"
    foreign = [tmp_path / ".out.tmp-0123abcd.exr", tmp_path / "notes.txt",
               tmp_path / f".x.envmap-tmp-{dead}-zz.exr"]  # fmt: skip
    for p in [stale, live, *foreign]:
        p.write_bytes(b"x")
    stale_dir.mkdir()
    (stale_dir / "level_00.exr").write_bytes(b"x")
    envmap.save(envmap.EnvMap(np.ones((4, 8, 3), np.float32), "latlong"), tmp_path / "o.exr")
    left = {p.name for p in tmp_path.iterdir()}
    assert left == {"o.exr", live.name} | {p.name for p in foreign}


def _chain(value: float = 1.0, levels: int = 2) -> MipChain:
    lv = [envmap.EnvMap(np.full((6, 4 >> m, 4 >> m, 3), value, np.float32), "cubemap")
          for m in range(levels)]  # fmt: skip
    return MipChain(tuple(lv), "phong", (100.0, 10.0, 1.0)[:levels], (50.0, 5.0, 0.5)[:levels])


def test_chain_writers_refuse_to_overwrite_their_input(tmp_path):
    src = tmp_path / "in.exr"
    save_mipchain_exr(_chain(), src)
    (tmp_path / "sym.exr").symlink_to(src)
    os.link(src, tmp_path / "hard.exr")
    before = src.read_bytes()
    for inp in (src, tmp_path / "sym.exr", tmp_path / "hard.exr"):
        with pytest.raises(OutputFileError, match="refusing to overwrite the input"):
            save_mipchain_exr(_chain(2.0), src, force=True, input_paths=[inp])
    folder = tmp_path / "chain"
    save_mipchain(_chain(), folder)
    os.link(folder / "level_00.exr", tmp_path / "hl0.exr")
    for inp in (folder / "level_00.exr", tmp_path / "hl0.exr", folder):
        with pytest.raises(OutputFileError, match="refusing to replace"):
            save_mipchain(_chain(2.0), folder, force=True, input_paths=[inp])
    assert src.read_bytes() == before
    assert load_mipchain(folder).levels[0].pixels.max() == 1.0


def test_chain_folder_is_written_as_a_unit(tmp_path, monkeypatch):
    folder = tmp_path / "chain"
    save_mipchain(_chain(1.0, levels=3), folder)
    with pytest.raises(OutputFileError, match="exists"):
        save_mipchain(_chain(2.0), folder)
    # a failure after the first level leaves the old chain whole and no temporary
    import envmap.hdr.io as hio

    calls = []
    real_save = hio.save

    def failing_save(em, path, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise OutputFileError(f"{path}: cannot write: injected")
        return real_save(em, path, **kw)

    monkeypatch.setattr(envmap, "save", failing_save)
    with pytest.raises(OutputFileError, match="injected"):
        save_mipchain(_chain(2.0), folder, force=True)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chain"]
    old = load_mipchain(folder)
    assert old.num_levels == 3 and old.levels[0].pixels.max() == 1.0
    # replacing: the new chain only (its 2 levels, no level_02 of the old one)
    save_mipchain(_chain(2.0), folder, force=True)
    assert sorted(p.name for p in folder.iterdir()) == ["level_00.exr", "level_01.exr",
                                                        "manifest.json"]  # fmt: skip
    assert load_mipchain(folder).levels[1].pixels.min() == 2.0
    # a half chain of an interrupted older version (levels, no manifest) is replaced
    half = tmp_path / "half"
    half.mkdir()
    (half / "level_00.exr").write_bytes(b"partial")
    save_mipchain(_chain(), half)
    assert load_mipchain(half).num_levels == 2
    # a folder holding anything else is never replaced
    other = tmp_path / "photos"
    other.mkdir()
    (other / "holiday.jpg").write_bytes(b"x")
    with pytest.raises(OutputFileError, match="not part of this output"):
        save_mipchain(_chain(), other, force=True)
    assert [p.name for p in other.iterdir()] == ["holiday.jpg"]
    # the parent must exist (one rule with convert/preview)
    with pytest.raises(OutputFileError, match="does not exist"):
        save_mipchain(_chain(), tmp_path / "missing" / "chain")


@pytest.fixture(scope="module")
def cut_ultrahdr(tmp_path_factory) -> tuple[Path, Path]:
    """An Ultra HDR JPEG (values up to 4) and the same file cut at 95 % (the gain map,
    stored after the SDR base image, is lost; the base still decodes)."""
    d = tmp_path_factory.mktemp("uhdr")
    px = np.random.default_rng(3).random((32, 64, 3), dtype=np.float32) * 4
    whole = d / "whole.jpg"
    envmap.save(envmap.EnvMap(px, "latlong"), whole, dtype="half")
    data = whole.read_bytes()
    cut = d / "cut.jpg"
    cut.write_bytes(data[: int(len(data) * 0.95)])
    return whole, cut


def test_a_cut_gain_map_fails_unless_ldr_fallback(cut_ultrahdr, caplog):
    from envmap.errors import InputFileError
    from envmap.hdr.gainmap import announced_hdr_payload

    whole, cut = cut_ultrahdr
    assert envmap.load(whole).pixels.max() > 2  # the gain map decodes: HDR values
    assert announced_hdr_payload(str(cut)) == "an ISO 21496-1 gain map"
    with pytest.raises(InputFileError, match=r"cut\.jpg: announces an ISO 21496-1 gain map"):
        envmap.load(cut)
    with caplog.at_level("WARNING", logger="envmap"):
        base = envmap.load(cut, ldr_fallback=True)
    assert base.pixels.max() <= 1.0  # the 8-bit sRGB base only
    assert "gain map cannot be decoded" in caplog.text and "cut.jpg" in caplog.text
    # a plain JPEG announces nothing
    plain = cut.with_name("plain.jpg")
    envmap.save(envmap.EnvMap(np.full((8, 16, 3), 0.5, np.float32), "latlong"), plain)
    assert announced_hdr_payload(str(plain)) is None


def test_cli_refuses_a_cut_gain_map(cut_ultrahdr, capsys):
    from envmap.cli import main

    _, cut = cut_ultrahdr
    for cmd in (["info", str(cut)], ["sh", str(cut)]):
        assert main(cmd) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("envmap: error: ") and "gain map" in err[0]
    assert main(["info", str(cut), "--ldr-fallback"]) == 0


def test_a_huge_header_is_refused_before_reading(tmp_path, monkeypatch, capsys):
    """A 32768 × 16384 float lat-long (6 GiB of pixels) declared by a 20-byte PFM header:
    refused with the predicted memory and the way out, and envmap.load is never called.
    The convert model (READ = 3 float32 copies of the input + 48 B per output texel)
    predicts 3·2²⁹·3·4 + 48·6·64² B = 18.0 GiB for a 64² cube."""
    import envmap.cli as cli
    from envmap.cli import main

    huge = tmp_path / "huge.pfm"
    huge.write_bytes(b"PF\n32768 16384\n-1\n" + bytes(16))
    monkeypatch.setattr(cli, "_available_memory", lambda: 16 * 2**30)

    def no_read(*a, **k):
        raise AssertionError("pixels read before the memory check")

    monkeypatch.setattr(envmap, "load", no_read)
    out = tmp_path / "o.exr"
    assert main(["convert", str(huge), str(out), "--to", "cubemap", "--size", "64"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("envmap: error: ") and "\n" not in err
    assert "needs about 18 GiB for convert" in err and "budget of 16 GiB" in err, err
    assert "--max-memory" in err and not out.exists()
    # --max-memory raises (or lowers) the budget: 20 GiB lets it through to the reader
    monkeypatch.undo()
    code = main(["convert", str(huge), str(out), "--to", "cubemap", "--size", "64",
                 "--max-memory", "20GiB"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1 and "needs about" not in err and "max_pixels" in err, err


def test_prefilter_of_an_ultrahdr_jpeg_takes_the_exr_path(tmp_path):
    """Issue 17 saw `prefilter` of a 1024 × 512 Ultra HDR JPEG run past 120 s (not
    reproduced here: 1024 × 512, --levels 3 --size 16 took 8-15 s from JPEG and 4-12 s
    from EXR on a loaded 2-core box, the same methods per level; unloaded, after issue 18,
    3.0 vs 3.1 s CPU, benchmarks/bench_uhdr_prefilter.py).  What the JPEG path must
    give is the EXR path's chain: the decoded pixels written to a float EXR and filtered
    from there produce the same levels bit for bit (same float32 input, same methods)."""
    from envmap.cli import main

    px = np.random.default_rng(5).random((32, 64, 3), dtype=np.float32) * 4
    jpg, exr = tmp_path / "u.jpg", tmp_path / "u.exr"
    envmap.save(envmap.EnvMap(px, "latlong"), jpg, dtype="half")
    decoded = envmap.load(jpg)
    assert decoded.pixels.dtype == np.float32 and decoded.pixels.max() > 2  # HDR decoded
    envmap.save(decoded, exr, dtype="float")
    args = ["--levels", "3", "--size", "8", "--sun", "off"]
    assert main(["prefilter", str(jpg), str(tmp_path / "a.exr"), *args]) == 0
    assert main(["prefilter", str(exr), str(tmp_path / "b.exr"), *args]) == 0
    a, b = (envmap.prefilter.load_mipchain_exr(tmp_path / n) for n in ("a.exr", "b.exr"))
    for la, lb in zip(a.levels, b.levels, strict=True):
        assert np.array_equal(la.pixels, lb.pixels)


def test_an_unwritable_output_folder_is_an_output_error(tmp_path, capsys):
    """A folder nobody may write into (a read-only bind or mount, an immutable folder;
    here a file's path used as a folder, which fails for root too): exit 1 and one line
    naming the output, never an internal error."""
    from envmap.cli import main

    src = tmp_path / "in.exr"
    envmap.save(envmap.EnvMap(np.ones((8, 16, 3), np.float32), "latlong"), src)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for argv in (["convert", str(src), f"{blocker}/o.exr", "--to", "cubemap", "--size", "4"],
                 ["prefilter", str(src), f"{blocker}/chain", "--levels", "2", "--size", "4"],
                 ["prefilter", str(src), f"{blocker}/c.exr", "--levels", "2", "--size", "4"],
                 ["preview", str(src), f"{blocker}/p.png"]):  # fmt: skip
        assert main(argv) == 1, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("envmap: error: ") and "\n" not in err, err
        assert "internal error" not in err and str(blocker) in err, err
