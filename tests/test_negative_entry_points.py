"""The negative-value policy where prefiltering and shading take a map (issue 16):
``envmap.prefilter``, ``envmap prefilter`` and ``envmap shade`` / ``prepare_environment``
clamp by default (count and flux in the warning), ``keep`` is one option away."""

from __future__ import annotations

import logging
import re

import numpy as np

import envmap
from envmap.cli import main
from envmap.envmap import EnvMap
from envmap.shading import prepare_environment

H, W = 16, 32


def ringing_probe() -> np.ndarray:
    """A lat-long probe: constant sky 1 with a bright 2×2 sun whose 8-neighbour ring is
    negative (the DWAB ringing of the pmndrs esplanade, in miniature), plus a negative
    polar cap (rows 0–2) wide enough to survive the level-0 lobe under ``keep``."""
    px = np.ones((H, W, 3), np.float32)
    px[:3] = -3.0  # cap
    px[6:10, 10:14] = -0.5  # ring
    px[7:9, 11:13] = 400.0  # sun
    return px


def latlong_omega() -> np.ndarray:
    """Closed-form lat-long texel solid angle: (2π/W)(cos θ_j − cos θ_{j+1}), θ_j = πj/H."""
    th = np.pi * np.arange(H + 1) / H
    row = (2 * np.pi / W) * (np.cos(th[:-1]) - np.cos(th[1:]))
    return np.repeat(row[:, None], W, axis=1)


def expected_removed(px: np.ndarray) -> tuple[int, np.ndarray]:
    neg = px < 0
    flux = np.einsum("hw,hwc->c", latlong_omega(), np.where(neg, px, 0.0).astype(np.float64))
    return int(neg.sum()), flux


def _warned(caplog) -> str:
    msgs = [r.getMessage() for r in caplog.records if "negative" in r.getMessage()]
    assert len(msgs) == 1, msgs
    return msgs[0]


def _check_warning(msg: str, px: np.ndarray) -> None:
    n, flux = expected_removed(px)
    assert f"clamped {n} negative values" in msg
    got = [float(x) for x in re.search(r"channel: ([-\d.e, ]+)\)", msg).group(1).split(",")]
    # printed with 6 significant digits: relative 1e-5 covers the rounding
    np.testing.assert_allclose(got, flux, rtol=1e-5)


def test_api_prefilter_clamps_by_default(caplog):
    px = ringing_probe()
    em = EnvMap(px, "latlong")
    with caplog.at_level(logging.WARNING):
        chain = envmap.prefilter(em, "phong", levels=2, size=4, sun="off")
    _check_warning(_warned(caplog), px)
    assert min(float(lv.pixels.min()) for lv in chain.levels) >= 0.0
    # keep: the ring reaches the chain (the test can fail: the input has real negatives)
    kept = envmap.prefilter(em, "phong", levels=2, size=4, sun="off", negative="keep")
    assert min(float(lv.pixels.min()) for lv in kept.levels) < 0.0


def test_cli_prefilter_clamps_by_default_and_keep_is_one_flag_away(tmp_path, caplog):
    src = tmp_path / "ring.exr"
    envmap.save(EnvMap(ringing_probe(), "latlong"), src)
    out = tmp_path / "chain"
    common = ["prefilter", str(src), "--size", "4", "--levels", "2", "--sun", "off"]
    with caplog.at_level(logging.WARNING):
        assert main([*common, str(out)]) == 0
    _check_warning(_warned(caplog), ringing_probe())
    lv = envmap.load(out / "level_00.exr", "cubemap")
    assert float(lv.pixels.min()) >= 0.0
    assert main([*common, str(tmp_path / "kept"), "--negative", "keep"]) == 0
    assert float(envmap.load(tmp_path / "kept" / "level_00.exr", "cubemap").pixels.min()) < 0


def test_shading_environment_clamps_and_shade_accepts_negative(tmp_path, caplog):
    px = ringing_probe()
    with caplog.at_level(logging.WARNING):
        env = prepare_environment(EnvMap(px, "latlong"), chain_size=4, split_sun=False)
    _check_warning(_warned(caplog), px)
    assert min(float(lv.pixels.min()) for lv in env.chain.levels) >= 0.0
    assert float(env.radiance.pixels.min()) >= 0.0
    kept = prepare_environment(EnvMap(px, "latlong"), chain_size=4, split_sun=False,
                               negative="keep")  # fmt: skip
    assert min(float(lv.pixels.min()) for lv in kept.chain.levels) < 0.0
    src = tmp_path / "ring.exr"
    envmap.save(EnvMap(px, "latlong"), src)
    fig = ["shade", "--figure", "phong_grid", "--env", str(src), "--size", "8"]
    assert main([*fig, "-o", str(tmp_path / "c.exr")]) == 0
    assert main([*fig, "-o", str(tmp_path / "k.exr"), "--negative", "keep"]) == 0
    assert float(envmap.hdr.io.read_image(tmp_path / "c.exr")[0].min()) >= 0.0
    assert float(envmap.hdr.io.read_image(tmp_path / "k.exr")[0].min()) < 0.0
    assert main([*fig, "-o", str(tmp_path / "x.exr"), "--negative", "nope"]) == 2
