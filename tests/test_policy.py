"""Non-finite and negative value policies (envmap.hdr.policy, load(), the CLI)."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

import envmap
from envmap import projections
from envmap.cli import main
from envmap.envmap import EnvMap
from envmap.errors import InputFileError, UsageError
from envmap.hdr.io import write_image
from envmap.hdr.policy import check_values, repair_nonfinite

H, W = 16, 32


def ramp(h: int = H, w: int = W, c: int = 3) -> np.ndarray:
    """Smooth positive pixels, different per channel."""
    d = projections.get("latlong").texel_dirs((h, w))[0]
    return np.stack([2.0 + d[..., 0], 2.0 + d[..., 1], 3.0 + d[..., 2]][:c], -1).astype(np.float32)


def brute_mean(px: np.ndarray, omega: np.ndarray, j: int, i: int, ch: int) -> float:
    """Ω-weighted mean of the finite 8-neighbours of lat-long texel (j, i): columns
    periodic, across a pole row −1 is row 0 at column i + W/2 (the pole-aware wrap rule
    of docs/conventions.md §2.1, envmap's default), each neighbour counted once."""
    h, w = omega.shape
    seen = set()
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            if dj or di:
                jj, ii = j + dj, i + di
                if jj < 0 or jj >= h:
                    jj, ii = (-1 - jj if jj < 0 else 2 * h - 1 - jj), ii + w // 2
                n = (jj, ii % w)
                if n != (j, i):
                    seen.add(n)
    num = den = 0.0
    for jj, ii in seen:
        if np.isfinite(px[jj, ii, ch]):
            num += omega[jj, ii] * float(px[jj, ii, ch])
            den += omega[jj, ii]
    return num / den


def test_error_names_count_kinds_and_first_positions(tmp_path):
    px = ramp()
    px[3, 17, 0] = np.nan
    px[3, 20, 1] = np.nan
    px[5, 1, 2] = np.inf
    px[9, 9] = -np.inf
    path = tmp_path / "in.exr"
    envmap.save(EnvMap(px, "latlong"), path)
    with pytest.raises(InputFileError) as e:
        envmap.load(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: 4 non-finite pixels")
    assert "(NaN 2, +Inf 1, -Inf 1)" in msg
    assert "first at (y=3, x=17), (y=3, x=20), (y=5, x=1), …" in msg
    assert "--nonfinite repair" in msg


def test_error_is_the_default_and_cli_exits_1(tmp_path, capsys):
    px = ramp()
    px[0, 0] = np.nan
    path = tmp_path / "nan.exr"
    envmap.save(EnvMap(px, "latlong"), path)
    assert main(["convert", str(path), str(tmp_path / "out.exr"), "--to", "cubemap"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "1 non-finite pixel (NaN 1), first at (y=0, x=0)" in err
    assert not (tmp_path / "out.exr").exists()
    # info describes such a map (default keep) instead of refusing it, unless asked to
    assert main(["info", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["nonfinite_count"] == 3  # values: 1 pixel × RGB
    assert main(["info", str(path), "--nonfinite", "error"]) == 1
    assert main(["info", str(path), "--nonfinite", "repair"]) == 0
    assert main(["info", str(path), "--nonfinite", "bogus"]) == 2


def test_repair_single_texels_is_the_weighted_neighbour_mean():
    px = ramp()
    holes = [(0, 5), (7, 0), (7, W - 1), (H - 1, 12), (8, 16)]  # pole rows, both seam sides
    for j, i in holes:
        px[j, i, (j + i) % 3] = np.nan
    em = EnvMap(px, "latlong")
    out, n = repair_nonfinite(em)
    assert n == len(holes)
    omega = em.solid_angle
    for j, i in holes:
        ch = (j + i) % 3
        # same float64 formula, float32 storage: agreement to float32 rounding
        assert out.pixels[j, i, ch] == pytest.approx(brute_mean(px, omega, j, i, ch), rel=1e-6)
        others = [c for c in range(3) if c != ch]
        assert np.array_equal(out.pixels[j, i, others], px[j, i, others])  # per channel
    mask = np.isfinite(px)
    assert np.array_equal(out.pixels[mask], px[mask])  # finite values untouched


def test_repair_crosses_the_lat_long_seam():
    """A hole at column 0 takes its left neighbours from column W−1."""
    px = np.ones((H, W, 1), np.float32)
    px[:, W - 1] = 5.0
    px[6, 0] = np.nan
    out = check_values(EnvMap(px, "latlong"), nonfinite="repair")
    om = projections.get("latlong").texel_solid_angle((H, W))[:, 0]
    want = (5 * om[5:8].sum() + om[5:8].sum() + om[5] + om[7]) / (2 * om[5:8].sum() + om[5] + om[7])
    assert out.pixels[6, 0, 0] == pytest.approx(want, rel=1e-6)
    assert out.meta["provenance"][-1].startswith("nonfinite repair: 1 texel")


def test_large_hole_is_filled_by_dilation():
    """A 6x6 hole in a constant map is filled with the constant (every mean of equal
    values); in a smooth map the fill stays within the hole's border values."""
    px = np.full((H, W, 3), 0.75, np.float32)
    px[4:10, 10:16] = np.nan
    out = check_values(EnvMap(px, "latlong"), nonfinite="repair")
    assert np.array_equal(out.pixels, np.full_like(px, 0.75))
    sm = ramp()
    border = sm[3:11, 9:17].copy()
    sm[4:10, 10:16] = np.nan
    filled = check_values(EnvMap(sm, "latlong"), nonfinite="repair").pixels[4:10, 10:16]
    lo = border.reshape(-1, 3).min(0) - 1e-6
    hi = border.reshape(-1, 3).max(0) + 1e-6
    assert np.all(filled >= lo) and np.all(filled <= hi)  # a mean never leaves the hull


def test_cube_repair_uses_the_neighbouring_face():
    """A hole on a face edge is filled from both faces: for a linear radiance
    L = 2 + d·a the fill is within one texel's variation of the true value."""
    n = 16
    shape = (6, n, n)
    d = projections.get("cubemap").texel_dirs(shape)[0]
    a = np.array([0.3, -0.5, 0.8])
    px = (2.0 + d @ a)[..., None].astype(np.float32)
    truth = px.copy()
    for f in range(6):
        px[f, 0, n // 2] = np.nan  # top edge of every face
        px[f, n - 1, n - 1] = np.nan  # a corner texel
    out = check_values(EnvMap(px, "cubemap"), nonfinite="repair")
    texel = np.arctan(2.0 / n)  # largest texel angle; |∇L| ≤ |a| per radian
    assert np.abs(out.pixels - truth).max() <= np.linalg.norm(a) * texel


def test_all_nan_channel_cannot_be_repaired():
    px = ramp()
    px[..., 1] = np.nan
    with pytest.raises(InputFileError, match="x.exr: cannot repair .* channel 1"):
        check_values(EnvMap(px, "latlong"), nonfinite="repair", where="x.exr")


def test_outside_the_disk_is_ignored():
    """Mirror-ball corners are outside the domain: NaN there is zeroed, not an error."""
    px = np.ones((16, 16, 3), np.float32)
    px[0, 0] = np.nan
    em = EnvMap(px, "mirror_ball")
    assert not em.valid[0, 0]
    out = check_values(em)
    assert out.pixels[0, 0, 0] == 0.0 and np.isfinite(out.pixels).all()


def test_negative_keep_and_clamp(caplog):
    px = ramp() - 2.5  # some negatives in channels 0 and 1
    em = EnvMap(px, "latlong")
    assert check_values(em) is em  # keep: unchanged
    om = em.solid_angle
    neg = px < 0
    flux = [float((om * np.where(neg[..., c], px[..., c], 0)).sum()) for c in range(3)]
    with caplog.at_level(logging.WARNING, logger="envmap"):
        out = check_values(em, negative="clamp", where="n.exr")
    assert out.pixels.min() == 0.0
    assert np.array_equal(out.pixels[~neg], px[~neg])
    (rec,) = [r for r in caplog.records if "negative" in r.getMessage()]
    msg = rec.getMessage()
    assert msg.startswith(f"n.exr: clamped {int(neg.sum())} negative values in ")
    assert f"{int(neg.any(-1).sum())} pixels" in msg
    for f in flux:
        assert f"{f:.6g}" in msg


def test_load_applies_the_policies_and_rejects_unknown_ones(tmp_path):
    px = ramp() - 2.5
    px[2, 3, 0] = np.nan
    path = tmp_path / "mix.exr"
    envmap.save(EnvMap(px, "latlong"), path)
    em = envmap.load(path, nonfinite="repair", negative="clamp")
    assert np.isfinite(em.pixels).all() and em.pixels.min() >= 0
    steps = em.meta["provenance"]
    assert steps[0].startswith("nonfinite repair") and steps[1].startswith("negative clamp")
    with pytest.raises(UsageError, match="non-finite policy"):
        envmap.load(path, nonfinite="ignore")
    with pytest.raises(UsageError, match="negative policy"):
        envmap.load(path, negative="abs")


def test_sample_border_file_is_checked_and_repaired_before_resampling(tmp_path):
    """An OpenEXR (sample-border) file is resampled on read: the error names the file's
    own texel, and a repaired NaN does not spread through the interpolation."""
    px = ramp()
    px[4, 6] = np.nan
    path = tmp_path / "border.exr"
    write_image(path, px, {"textureformat": "LatLong Environment", "oiio:sampleborder": 1})
    with pytest.raises(InputFileError, match=r"first at \(y=4, x=6\)"):
        envmap.load(path)
    em = envmap.load(path, nonfinite="repair")
    assert em.meta["convention"] == "openexr" and np.isfinite(em.pixels).all()


@pytest.mark.parametrize("name", projections.names())
def test_repair_in_every_projection(name):
    """20 scattered holes in L = 2 + a·d: each fill is within 3 texel sizes (√Ω) times
    |a| of the truth (measured ≤ 2.1 over the projections, the largest at lat-long
    poles and the angular map's rim); a fill from wrong, distant texels would be off by
    up to 2|a|."""
    p = projections.get(name)
    shape = p.shape(32)
    d, valid = p.texel_dirs(shape)
    a = np.array([0.3, -0.5, 0.8])
    px = (2.0 + np.nan_to_num(d) @ a)[..., None].astype(np.float32)
    truth = px.copy()
    pick = np.random.default_rng(0).choice(np.flatnonzero(valid.ravel()), 20, replace=False)
    px.reshape(-1, 1)[pick] = np.nan
    out, n = repair_nonfinite(EnvMap(px, name))
    assert n == 20 and np.isfinite(out.pixels).all()
    err = np.abs(out.pixels - truth).reshape(-1)[pick]
    size = np.sqrt(p.texel_solid_angle(shape).ravel()[pick])
    assert np.all(err <= 3 * np.linalg.norm(a) * size)
