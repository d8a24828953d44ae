"""Bracketed exposures → HDR (envmap.capture.merge, ``envmap merge``).

Ground truth: a known HDR lat-long (the analytic probe of probes_synth times a smooth
log-normal texture, 0.02 … 84, about 12 stops) photographed through a known response
``f(x) = ((1 + k) x / (x + k))^(1/2.2)`` (a Reinhard-like shoulder, then gamma; clipped
at x = 1), 1 % multiplicative sensor noise and 8-bit quantisation, at five exposure
times two stops apart.  Radiance is recovered up to one scale, so errors are measured
after the best scale: the solid-angle weighted RMS of ``ln(E_rec) − ln(E_true) − s`` over
the texels that some bracket exposes well (all channels in codes 10–245).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy import ndimage

import probes_synth as ps
from envmap.capture.merge import MERGE_METHODS, merge_brackets, read_bracket
from envmap.cli import main
from envmap.errors import InputFileError, UsageError

TIMES = np.array([1 / 128, 1 / 32, 1 / 8, 1 / 2, 2.0])
K_SHOULDER = 0.25
GOOD = (10, 245)  # codes counted as well exposed


def known_crf(x):
    """The camera's response: relative exposure → [0, 1] (code / 255)."""
    x = np.clip(x, 0.0, 1.0)
    return ((1 + K_SHOULDER) * x / (x + K_SHOULDER)) ** (1 / 2.2)


def known_inverse_crf(codes):
    """``f⁻¹(code / 255)`` by dense inversion of the monotone :func:`known_crf`."""
    xs = np.linspace(1e-8, 1.0, 400_001)
    return np.interp(codes, 255.0 * known_crf(xs), xs)


@functools.lru_cache(maxsize=2)
def scene(size: int = 64):
    """(radiance (H, W, 3) float64, texel solid angles (H, W)) of the test scene."""
    em = ps.render(ps.DEFAULT_PROBE, "latlong", size, samples_per_axis=4)
    n = ndimage.gaussian_filter(np.random.default_rng(1).standard_normal(em.shape), 2, mode="wrap")
    tex = np.exp(0.5 * n / n.std())
    return em.pixels.astype(np.float64) * tex[..., None], em.solid_angle


def brackets(radiance, times=TIMES, seed=2, shifts=None):
    rng = np.random.default_rng(seed)
    out = []
    for k, t in enumerate(times):
        x = radiance * t * (1 + 0.01 * rng.standard_normal(radiance.shape))
        codes = np.round(255 * known_crf(x)).astype(np.uint8)
        if shifts is not None:
            codes = np.roll(codes, shift=(shifts[k][1], shifts[k][0]), axis=(0, 1))
        out.append(codes)
    return out


def well_exposed(codes):
    c = np.stack(codes)
    return ((c >= GOOD[0]) & (c <= GOOD[1])).all(axis=-1).any(axis=0)


def log_rmse(rec, truth, weights):
    """Weighted RMS of the log ratio after the best (log-mean) scale, all channels."""
    lr = np.log(np.maximum(rec.astype(np.float64), 1e-30)) - np.log(truth)
    w = np.broadcast_to(weights[..., None], lr.shape)
    s = np.sum(w * lr) / np.sum(w)
    return float(np.sqrt(np.sum(w * (lr - s) ** 2) / np.sum(w)))


def crf_log_rmse(response):
    """Per-channel RMS of ln(recovered f⁻¹) − ln(true f⁻¹) − offset over codes 10–245."""
    codes = np.arange(GOOD[0], GOOD[1] + 1)
    d = np.log(response[codes].astype(np.float64)) - np.log(known_inverse_crf(codes))[:, None]
    d -= d.mean(axis=0)
    return np.sqrt(np.mean(d * d, axis=0))


RADIANCE_METHODS = [n for n, m in MERGE_METHODS.items() if m.radiance]
# measured (64×128 scene, fixed seeds; docs/capture.md): log RMSE debevec 0.0129,
# robertson 0.0283; response log RMSE (worst channel) debevec 0.0262, robertson 0.0505.
# Bounds: 1.3× the measured values (only platform differences in OpenCV's solvers may
# move them), far below a wrong response (the gamma-2.2 inverse that ignores the
# shoulder is 0.35 off) or wrong exposure times (1.9).
LOG_RMSE_MAX = {"debevec": 0.0168, "robertson": 0.037}
CRF_RMSE_MAX = {"debevec": 0.034, "robertson": 0.066}


@pytest.mark.parametrize("method", RADIANCE_METHODS)
def test_radiance_and_response_recovered(method):
    e, omega = scene()
    codes = brackets(e)
    good = well_exposed(codes)
    assert good.mean() > 0.99  # the five brackets cover the scene's whole range
    res = merge_brackets(codes, TIMES, method)
    assert res.radiance and res.pixels.shape == e.shape and res.pixels.dtype == np.float32
    assert np.all(np.isfinite(res.pixels)) and np.all(res.pixels > 0)
    assert log_rmse(res.pixels, e, omega * good) < LOG_RMSE_MAX[method]
    assert res.response.shape == (256, 3)
    assert np.all(crf_log_rmse(res.response) < CRF_RMSE_MAX[method])
    # the recovered response is not the naive one: the gamma-only inverse is far off
    codes_ = np.arange(GOOD[0], GOOD[1] + 1)
    naive = np.log((codes_ / 255.0) ** 2.2) - np.log(known_inverse_crf(codes_))
    assert np.sqrt(np.mean((naive - naive.mean()) ** 2)) > 2 * CRF_RMSE_MAX[method]


def test_wrong_times_give_wrong_radiance():
    # the metric can fail: exposure times reversed make the merge inconsistent
    e, omega = scene()
    codes = brackets(e)
    good = well_exposed(codes)
    res = merge_brackets(codes, TIMES[::-1], "debevec")
    assert log_rmse(res.pixels, e, omega * good) > 5 * LOG_RMSE_MAX["debevec"]


def test_mertens_is_fusion_not_radiance():
    e, _ = scene()
    res = merge_brackets(brackets(e), None, "mertens")
    assert not res.radiance and res.response is None
    assert np.all(np.isfinite(res.pixels))
    # display-referred: most values inside [0, 1], and ordered like the scene's
    # luminance (Spearman rank correlation; fusion compresses, but keeps the order)
    assert np.mean((res.pixels >= -0.05) & (res.pixels <= 1.05)) > 0.998  # measured 0.99915
    from scipy.stats import spearmanr

    y_true = e @ [0.2126, 0.7152, 0.0722]
    y_fused = res.pixels.astype(np.float64) @ [0.2126, 0.7152, 0.0722]
    assert spearmanr(y_true.ravel(), y_fused.ravel()).statistic > 0.97  # measured 0.981


def test_align_mtb_undoes_shifts():
    e, omega = scene()
    times = TIMES[1:4]  # MTB needs structure in every image: the middle three brackets
    shifts = [(3, -2), (0, 0), (-4, 1)]  # (dx, dy) applied to each bracket
    ref = merge_brackets(brackets(e, times), times, "debevec")
    moved = brackets(e, times, shifts=shifts)
    res = merge_brackets(moved, times, "debevec", align=True)
    # MTB finds the exact integer shifts back to the middle image
    assert res.shifts.tolist() == [[-3, 2], [0, 0], [4, -1]]
    # interior texels (away from the rolled-in borders) match the unshifted merge
    inner = np.zeros(e.shape[:2], bool)
    inner[6:-6, 6:-6] = True
    good = well_exposed(brackets(e, times)) & inner
    err_ref = log_rmse(ref.pixels, e, omega * good)
    err_aligned = log_rmse(res.pixels, e, omega * good)
    err_unaligned = log_rmse(merge_brackets(moved, times, "debevec").pixels, e, omega * good)
    # response refit on other samples: small change (measured 0.977×; bound 1.1×)
    assert err_aligned < 1.1 * err_ref
    assert err_unaligned > 10 * err_ref  # measured 31× (0.353 vs 0.0112)


def test_bad_arguments():
    e, _ = scene()
    codes = brackets(e)
    with pytest.raises(UsageError, match="exposure times"):
        merge_brackets(codes, TIMES[:3])
    with pytest.raises(UsageError, match="at least 2"):
        merge_brackets(codes[:1], TIMES[:1])
    with pytest.raises(UsageError, match="positive"):
        merge_brackets(codes, -TIMES)
    with pytest.raises(InputFileError, match="one size"):
        merge_brackets([codes[0], codes[1][:-1]], TIMES[:2], names=["a.png", "b.png"])
    with pytest.raises(UsageError, match="unknown merge method"):
        merge_brackets(codes, TIMES, "debevek")


# -------------------------------------------------------------------------------------
# files and the CLI
# -------------------------------------------------------------------------------------
def write_png(path, codes, exposure_time=None, fmt="uint8"):
    import OpenImageIO as oiio

    h, w, c = codes.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if exposure_time is not None:
        spec.attribute("ExposureTime", float(exposure_time))
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    out.write_image(codes)
    out.close()


@pytest.fixture
def bracket_files(tmp_path):
    e, _ = scene()
    codes = brackets(e)
    paths = []
    for k, (c, t) in enumerate(zip(codes, TIMES, strict=True)):
        p = tmp_path / f"b{k}.png"
        write_png(p, c, t)
        paths.append(p)
    return paths, codes


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_read_bracket_raw_codes_and_exif(bracket_files, tmp_path):
    paths, codes = bracket_files
    b = read_bracket(paths[1])
    assert b.codes.dtype == np.uint8 and np.array_equal(b.codes, codes[1])  # no decoding
    assert b.exposure_time == pytest.approx(TIMES[1], rel=1e-6)
    grey = tmp_path / "grey.png"
    write_png(grey, codes[0][..., :1])
    g = read_bracket(grey)
    assert g.exposure_time is None and np.array_equal(g.codes, np.repeat(codes[0][..., :1], 3, -1))
    with pytest.raises(InputFileError, match="8-bit"):
        f16 = tmp_path / "w.png"
        write_png(f16, codes[0].astype(np.uint16) * 257, fmt="uint16")
        read_bracket(f16)
    with pytest.raises(InputFileError, match="no such file"):
        read_bracket(tmp_path / "nope.png")


def test_cli_merge_uses_exif_and_matches_api(bracket_files, tmp_path, capsys):
    import envmap

    paths, codes = bracket_files
    out = tmp_path / "hdr.exr"
    csv = tmp_path / "crf.csv"
    code, stdout, err = run(["merge", *paths, "-o", out, "--response", csv], capsys)
    assert code == 0, err
    assert "debevec merge of 5 exposures" in stdout
    px, _ = envmap.hdr.io.read_image(str(out))
    api = merge_brackets(codes, TIMES, "debevec")
    np.testing.assert_allclose(px, api.pixels, rtol=1e-6)  # same times read from EXIF
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert rows.shape == (256, 4)
    np.testing.assert_allclose(rows[:, 1:], api.response, rtol=1e-6)
    # --times as fractions overrides EXIF (scaled times: same shape, scaled radiance)
    out2 = tmp_path / "hdr2.exr"
    times = ["1/256", "1/64", "1/16", "1/4", "1"]
    code, _, err = run(["merge", *paths, "-o", out2, "--times", *times], capsys)
    assert code == 0, err
    px2, _ = envmap.hdr.io.read_image(str(out2))
    np.testing.assert_allclose(px2, 2.0 * px, rtol=1e-4)


@pytest.mark.parametrize(
    "extra, exit_code, message",
    [
        (["--times", "1", "2"], 2, "5 images but 2 --times"),
        (["--times", "1", "2", "x", "4", "8"], 2, "not a time"),
        (["--method", "debevek"], 2, "did you mean 'debevec'"),
        (["--method", "mertens", "--response", "r.csv"], 2, "no camera response"),
    ],
)
def test_cli_merge_usage_errors(bracket_files, tmp_path, capsys, extra, exit_code, message):
    paths, _ = bracket_files
    out = tmp_path / "o.exr"
    extra = [str(tmp_path / x) if x.endswith(".csv") else x for x in extra]
    code, _, err = run(["merge", *paths, "-o", out, *extra], capsys)
    assert code == exit_code
    assert len(err.strip().splitlines()) == 1 and message in err and "Traceback" not in err
    assert not out.exists()


def test_cli_merge_file_errors(bracket_files, tmp_path, capsys):
    paths, codes = bracket_files
    out = tmp_path / "o.exr"
    noexif = tmp_path / "noexif.png"
    write_png(noexif, codes[0])
    code, _, err = run(["merge", noexif, paths[1], "-o", out], capsys)
    assert code == 2 and "noexif.png: no EXIF ExposureTime" in err and "--times" in err
    small = tmp_path / "small.png"
    write_png(small, codes[2][:-2], TIMES[2])
    code, _, err = run(["merge", paths[0], small, "-o", out], capsys)
    assert code == 1 and "small.png" in err and "one size" in err
    code, _, err = run(["merge", paths[0], tmp_path / "missing.png", "-o", out], capsys)
    assert code == 1 and "missing.png: no such file" in err
    code, _, err = run(["merge", paths[0], "-o", out], capsys)
    assert code == 2 and "at least 2" in err
    assert not out.exists()
    # an existing output is kept without --force, an input is never overwritten
    out.write_bytes(b"keep")
    code, _, err = run(["merge", *paths, "-o", out], capsys)
    assert code == 1 and "--force" in err and out.read_bytes() == b"keep"
    code, _, err = run(["merge", *paths, "-o", paths[0], "--force"], capsys)
    assert code == 1 and "input" in err
