"""``envmap convert`` shows a read / convert / write progress bar for large inputs
(issue 17, scale: a 16384 × 8192 lat-long takes about a minute), never changes the
output for it, and stays silent for small inputs."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import envmap
from envmap.cli import convert as cli_convert
from envmap.cli import main


@pytest.fixture
def probe(tmp_path):
    px = np.random.default_rng(11).random((32, 64, 3), dtype=np.float32) * 4
    src = tmp_path / "in.exr"
    envmap.save(envmap.EnvMap(px, "latlong"), src, dtype="float")
    return src


def test_the_bar_is_drawn_when_forced_and_the_output_is_unchanged(probe, monkeypatch, capsys):
    outs = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("ENVMAP_PROGRESS", flag)
        out = probe.with_name(f"cube_{flag}.exr")
        assert main(["convert", str(probe), str(out), "--to", "cubemap", "--size", "8"]) == 0
        outs[flag] = (out.read_bytes(), capsys.readouterr())
    on, off = outs["1"], outs["0"]
    # the bar is on stderr (stdout, the one result line, is the same with and without it)
    assert "read" in on[1].err and "/3" in on[1].err and "step" in on[1].err, on[1].err
    assert off[1].err == "" and on[1].out.replace("cube_1", "cube_0") == off[1].out
    assert on[0] == off[0]  # the same file, byte for byte
    a, b = (envmap.load(probe.with_name(f"cube_{f}.exr")) for f in ("1", "0"))
    assert np.array_equal(a.pixels, b.pixels)


def test_unforced_the_bar_is_for_large_inputs_on_a_terminal(tmp_path, probe, monkeypatch):
    import envmap.progress as prog

    monkeypatch.delenv("ENVMAP_PROGRESS", raising=False)
    assert not cli_convert._show_progress(str(probe))  # not a terminal (pytest captures)
    monkeypatch.setattr(prog, "progress_enabled", lambda stream=None: True)  # a terminal
    assert not cli_convert._show_progress(str(probe))  # 64 × 32: too small for a bar
    # a 4096 × 2048 header (the threshold; only the header is read) gets the bar, one
    # texel fewer does not
    for w, h, want in ((4096, 2048, True), (4095, 2048, False)):
        big = tmp_path / f"big_{w}.pfm"
        big.write_bytes(f"PF\n{w} {h}\n-1\n".encode() + bytes(16))
        assert cli_convert._show_progress(str(big)) is want, (w, h)
    monkeypatch.setenv("ENVMAP_PROGRESS", "0")  # the variable wins over the terminal
    assert not cli_convert._show_progress(str(tmp_path / "big_4096.pfm"))


def test_a_small_convert_does_not_import_the_bar(probe):
    """No bar, no cost: tqdm (~0.1 s to import) stays unloaded for a small input."""
    out = probe.with_name("c.exr")
    code = ("import sys; from envmap.cli import main; "
            f"main(['convert', {str(probe)!r}, {str(out)!r}, '--to', 'cubemap', '--size', '4']); "
            "print('tqdm' in sys.modules)")  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "ENVMAP_PROGRESS"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and out.exists(), r.stderr
    assert r.stdout.strip().splitlines()[-1] == "False", r.stdout
