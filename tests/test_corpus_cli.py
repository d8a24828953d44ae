"""Every CLI command over every file of the bad-input corpus (``tests/bad_corpus.py``).

The outcome of each (file, command) must be one of two: a clean error (exit 1 or 2,
one ``envmap: error:`` line naming the file, nothing left in the output folder) or a
success whose result is checked.  Bad files must give the error (``info`` of a file
with NaN/Inf succeeds: it reads them to count them); odd-but-valid files the success.
The table of outcomes is printed (``pytest -s``) and shown on a failure.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from bad_corpus import build_corpus

import envmap
from envmap.cli import main
from envmap.hdr.io import read_image
from envmap.prefilter import load_mipchain_exr

#: argv of each command; OUT is replaced by the command's own empty output folder
COMMANDS = {
    "info": ["info", "IN"],
    "convert": ["convert", "IN", "OUT/o.exr", "--to", "cubemap", "--size", "4"],
    "prefilter": ["prefilter", "IN", "OUT/c.exr", "--levels", "2", "--size", "4", "--sun", "off"],
    "sh": ["sh", "IN", "--order", "2", "--json"],
    "preview": ["preview", "IN", "OUT/p.png"],
}
#: (file name, command) pairs of a bad file that succeed by design
SUCCEED_BY_DESIGN = {("nan_inf.exr", "info")}
REPAIRED = {"chunks_zeroed.exr", "chunks_past_eof.exr"}


def _verify(cmd: str, name: str, out: Path, stdout: str) -> None:
    """Check the result of a successful run."""
    if cmd == "info":
        assert stdout.splitlines()[0].endswith(name)
        # the chunk table rebuilt by OpenEXR is reported; an intact file says nothing
        assert ("repaired     chunk table" in stdout) == (name in REPAIRED), stdout
    elif cmd == "convert":
        em = envmap.load(out / "o.exr")
        assert em.projection.name == "cubemap" and em.shape[:3] == (6, 4, 4)
        assert np.all(np.isfinite(em.pixels))
    elif cmd == "prefilter":
        chain = load_mipchain_exr(out / "c.exr")
        assert [lv.size for lv in chain.levels] == [4, 2]
        assert all(np.all(np.isfinite(lv.pixels)) for lv in chain.levels)
    elif cmd == "sh":
        coeffs = np.asarray(json.loads(stdout)["coefficients"], dtype=float)
        assert coeffs.shape[0] == 9 and np.all(np.isfinite(coeffs))
    elif cmd == "preview":
        px, _ = read_image(out / "p.png")
        assert px.ndim == 3 and np.all((px >= 0) & (px <= 1))
    left = sorted(p.name for p in out.iterdir())
    assert not [n for n in left if n.startswith(".")], left  # no temporary


def _run(argv: list[str]) -> tuple[int, str, str]:
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        rc = main(argv)
    return rc, o.getvalue(), e.getvalue()


def _outcome(path: str, cmd: str, root: Path) -> str:
    """``error`` / ``ok`` when clean (checked here), else a description of what went wrong."""
    name = Path(path).name
    out = root / cmd / name
    out.mkdir(parents=True)
    argv = [path if a == "IN" else a.replace("OUT", str(out)) for a in COMMANDS[cmd]]
    try:
        rc, stdout, stderr = _run(argv)
    except BaseException as e:  # noqa: BLE001 - any escape is an outcome to report
        return f"raised {type(e).__name__}: {e}"
    if rc in (1, 2):
        lines = stderr.strip().splitlines()
        if len(lines) != 1 or not lines[0].startswith("envmap: error: "):
            return f"exit {rc} with stderr {stderr!r}"
        if "internal error" in lines[0] or name not in lines[0]:
            return f"exit {rc}: {lines[0]}"
        if list(out.iterdir()):
            return f"exit {rc} but left {sorted(p.name for p in out.iterdir())}"
        return "error"
    if rc != 0:
        return f"exit {rc}: {stderr.strip()}"
    try:
        _verify(cmd, name, out, stdout)
    except AssertionError as e:
        return f"ok but wrong result: {e}"
    return "ok"


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return build_corpus(tmp_path_factory.mktemp("cli_corpus") / "corpus")


def test_every_command_over_the_corpus(corpus, tmp_path):
    bad, valid = corpus
    table, wrong = [], []
    for path in [*sorted(bad), *valid]:
        name = Path(path).name
        row = {cmd: _outcome(path, cmd, tmp_path) for cmd in COMMANDS}
        table.append(f"{name:26s} " + " ".join(f"{row[c][:40]:9s}" for c in COMMANDS))
        for cmd, got in row.items():
            want = "ok" if path in valid or (name, cmd) in SUCCEED_BY_DESIGN else "error"
            if got != want:
                wrong.append(f"{name} / {cmd}: expected {want}, got {got}")
    print("\n" + f"{'file':26s} " + " ".join(f"{c:9s}" for c in COMMANDS))
    print("\n".join(table))
    assert not wrong, "\n".join(wrong + [""] + table)


def test_a_rebuilt_chunk_table_gives_the_intact_pixels(corpus):
    """OpenEXR's repair of zeroed / past-the-end chunk offsets recovers every pixel: the
    intact file is the ground truth (bit-exact, the pixels are stored uncompressed)."""
    _, valid = corpus
    by_name = {Path(p).name: p for p in valid}
    intact = envmap.load(by_name["chunks_intact.exr"]).pixels
    for name in sorted(REPAIRED):
        assert np.array_equal(envmap.load(by_name[name]).pixels, intact), name
