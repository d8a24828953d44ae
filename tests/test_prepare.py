"""``envmap.sampling.prepare`` makes a conversion's maps from the grids alone (the CLI's
``convert`` runs it while the input is read): the conversion that follows must use
them and give what it gives without them, bit for bit; a wrong guess of the source
must change nothing."""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap.bench.core import clear_caches
from envmap.cli import main
from envmap.sampling import footprint, prepare


def _latlong(h: int = 512) -> envmap.EnvMap:
    rng = np.random.default_rng(5)
    px = rng.random((h, 2 * h, 3), dtype=np.float32)
    px[h // 8 : h // 8 + 3, h // 3 : h // 3 + 3] = 4e3  # a compact sun
    return envmap.EnvMap(px, "latlong")


@pytest.mark.parametrize(
    ("to", "size", "filt", "rotate"),
    [("cubemap", 64, "area", None), ("angular", 96, "area", "30,10,0"),
     ("mirror_ball", 80, "bilinear", None), ("octahedral", None, "area", None)],
)  # fmt: skip
def test_prepared_maps_are_used_and_change_nothing(monkeypatch, to, size, filt, rotate):
    em = _latlong()
    clear_caches()
    want = envmap.convert(em, to, size, filter=filt, rotation=rotate).pixels
    clear_caches()
    prepare("latlong", em.shape, to, size, filt, rotate)
    made = []
    real = footprint._plan_terms
    monkeypatch.setattr(footprint, "_plan_terms", lambda *a, **k: made.append(1) or real(*a, **k))
    got = envmap.convert(envmap.EnvMap(em.pixels, em.projection), to, size, filter=filt,
                         rotation=rotate).pixels  # fmt: skip
    assert made == []  # the plan (or the point maps) came from prepare
    assert np.array_equal(got, want)


def _cli_twice(monkeypatch, tmp_path, path, args) -> tuple[np.ndarray, np.ndarray, list]:
    """The CLI's output with the maps made ahead, and with that turned off (two
    threads: with one, nothing is made ahead)."""
    from envmap import sampling
    from envmap.cli import convert as cli_convert

    calls = []
    real = sampling.prepare
    monkeypatch.setattr(sampling, "prepare", lambda *a, **k: calls.append(a) or real(*a, **k))
    outs = []
    for ahead in (True, False):
        clear_caches()
        monkeypatch.setattr(cli_convert, "AHEAD_TEXELS", 1 if ahead else 1 << 62)
        out = tmp_path / f"out_{ahead}.exr"
        assert main(["--threads", "2", "convert", str(path), str(out), *args]) == 0
        outs.append(envmap.load(out).pixels)
    return outs[0], outs[1], calls


def test_cli_convert_with_a_wrong_guess_of_the_source(monkeypatch, tmp_path):
    # a 2:1 image that is a dual paraboloid by its metadata (written by envmap): the
    # lat-long maps made ahead are not the ones used, and the result is unchanged
    rng = np.random.default_rng(8)
    dp = envmap.EnvMap(rng.random((256, 512, 3), dtype=np.float32), "dual_paraboloid")
    path = tmp_path / "dp.exr"
    envmap.save(dp, path)
    assert envmap.load(path).projection.name == "dual_paraboloid"
    with_ahead, without, calls = _cli_twice(
        monkeypatch, tmp_path, path, ["--to", "cubemap", "--size", "48"]
    )
    assert len(calls) == 1 and calls[0][0] == "latlong"  # (the guess was made)
    assert np.array_equal(with_ahead, without)


def test_cli_convert_with_maps_made_ahead(monkeypatch, tmp_path):
    path = tmp_path / "ll.exr"
    envmap.save(_latlong(256), path)
    with_ahead, without, calls = _cli_twice(
        monkeypatch, tmp_path, path, ["--to", "angular", "--size", "96", "--rotate", "20,5,0"]
    )
    assert len(calls) == 1
    assert np.array_equal(with_ahead, without)


def test_cli_convert_one_thread_makes_nothing_ahead(monkeypatch, tmp_path):
    from envmap import sampling
    from envmap.cli import convert as cli_convert

    calls = []
    monkeypatch.setattr(sampling, "prepare", lambda *a, **k: calls.append(a))
    monkeypatch.setattr(cli_convert, "AHEAD_TEXELS", 1)
    path, out = tmp_path / "ll.exr", tmp_path / "c.exr"
    envmap.save(_latlong(64), path)
    assert main(["--threads", "1", "convert", str(path), str(out), "--to", "cubemap"]) == 0
    assert calls == []
    assert main(["--threads", "2", "convert", str(path), str(out), "--to", "cubemap",
                 "--force"]) == 0  # fmt: skip
    assert len(calls) == 1  # (the same call with two threads does)
