"""The CLI's process ends without the interpreter's teardown (``envmap.cli._end``):
the buffered streams must be flushed first, the exit code kept, and a process that
started others (``batch``'s workers: :mod:`multiprocessing` loaded) must exit the usual
way, which stops them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from envmap import cli


class _Stream:
    def __init__(self, fail: bool = False) -> None:
        self.flushed = 0
        self.fail = fail

    def flush(self) -> None:
        self.flushed += 1
        if self.fail:
            raise BrokenPipeError("closed")


class _Exited(Exception):
    pass


def _fake_exit(code: int) -> None:
    raise _Exited(code)


@pytest.mark.parametrize("code", [0, 1, 2])
def test_end_flushes_then_exits_without_teardown(monkeypatch, code):
    out, err = _Stream(), _Stream(fail=True)  # (a broken pipe on stderr is not fatal)
    monkeypatch.setattr(sys, "stdout", out)
    monkeypatch.setattr(sys, "stderr", err)
    monkeypatch.delitem(sys.modules, "multiprocessing", raising=False)
    monkeypatch.setattr(cli.os, "_exit", _fake_exit)
    with pytest.raises(_Exited) as e:
        cli._end(code)
    assert e.value.args == (code,)
    assert out.flushed == 1 and err.flushed == 1


def test_end_with_child_processes_exits_the_usual_way(monkeypatch):
    import multiprocessing  # noqa: F401 (loaded: batch's pool may have workers)

    monkeypatch.setattr(cli.os, "_exit", _fake_exit)
    with pytest.raises(SystemExit) as e:
        cli._end(3)
    assert e.value.code == 3


def test_end_under_a_profiler_exits_the_usual_way(monkeypatch):
    # (python -m cProfile and coverage report at exit: the usual exit runs them)
    monkeypatch.delitem(sys.modules, "multiprocessing", raising=False)
    monkeypatch.setattr(cli.os, "_exit", _fake_exit)
    monkeypatch.setattr(sys, "getprofile", lambda: object())
    with pytest.raises(SystemExit) as e:
        cli._end(0)
    assert e.value.code == 0


def test_profiled_cli_prints_its_profile(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "cProfile", "-m", "envmap", "--version"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0 and "function calls" in r.stdout, r.stdout[-500:]


def test_piped_output_is_complete(tmp_path):
    """Every line a command prints reaches a pipe (stdout is block-buffered there) and
    the codes are kept: 0, 1 for a bad file, 2 for bad usage.  (Without
    ``PYTHONUNBUFFERED``, which some environments set: unbuffered streams would pass
    without the flush before ``os._exit``.)"""
    probe = Path(__file__).parent / "data" / "probes" / "dawn.exr"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    r = subprocess.run(
        [sys.executable, "-m", "envmap", "info", str(probe), "--json"],
        capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)  # (the whole document: a cut one does not parse)
    assert report["shape"] == [256, 512] and report["projection"] == "latlong"
    r = subprocess.run(
        [sys.executable, "-m", "envmap", "info", str(tmp_path / "missing.exr")],
        capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert r.returncode == 1 and "missing.exr" in r.stderr and r.stderr.endswith("\n")
    r = subprocess.run(
        [sys.executable, "-m", "envmap", "convert"], capture_output=True, text=True,
        timeout=60, env=env,
    )  # fmt: skip
    assert r.returncode == 2 and "error" in r.stderr


@pytest.mark.parametrize(
    "argv",
    [
        ["convert", "{probe}", "{out}/c.exr", "--to", "cubemap", "--size", "16"],
        ["convert", "{probe}", "{out}/c.hdr", "--to", "angular", "--size", "16"],
        ["convert", "{probe}", "{out}/c.png", "--to", "octahedral", "--size", "16"],
        ["prefilter", "{probe}", "{out}/chain", "--lobe", "phong", "--levels", "2",
         "--size", "8"],
        ["export", "{probe}", "{out}/e.ktx2", "--size", "8", "--levels", "2"],
    ],
    ids=["exr", "hdr", "png", "chain", "ktx2"],
)  # fmt: skip
def test_files_written_by_a_process_are_whole(tmp_path, argv):
    """Every file a command writes is complete when the process ends without its
    teardown (no writer may leave bytes to a destructor run at exit): the same bytes as
    the same command in a process that exits the usual way (``multiprocessing``
    loaded: teardown, destructors and atexit handlers run)."""
    probe = Path(__file__).parent / "data" / "probes" / "dawn.exr"

    def files(folder: Path) -> dict[str, bytes]:
        return {str(f.relative_to(folder)): f.read_bytes() for f in folder.rglob("*")
                if f.is_file()}  # fmt: skip

    usual = "import multiprocessing, sys; from envmap.cli import run; sys.argv[0] = 'envmap'; run()"
    got = {}
    for name, head in (("fast", ["-m", "envmap"]), ("usual", ["-c", usual])):
        (out := tmp_path / name).mkdir()
        r = subprocess.run(
            [sys.executable, *head, *(x.format(probe=probe, out=out) for x in argv)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        got[name] = files(out)
    assert got["usual"] and got["fast"].keys() == got["usual"].keys()
    assert all(got["fast"][k] == got["usual"][k] for k in got["usual"])
