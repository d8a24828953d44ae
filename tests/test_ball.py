"""Chrome-ball capture (envmap.capture.ball / views, ``envmap ball``).

Ground truth: the analytic probe of probes_synth as a lat-long.  Each view's photo is
made the way a camera sees the ball: the truth converted to ``mirror_ball`` rotated by
the view's yaw (ball frame → world is ``R_y(ψ)``, so the photo is
``convert(truth, rotation=R_y(−ψ))``), a dark "photographer" disk at the ball centre
(the camera direction, radius 0.14 of the ball ≈ 16°), the rim beyond r = 0.93 blurred
and darkened (the smear of a real ball), then placed at a known sub-pixel centre into a
larger photo with a textured background (4×4 supersampled silhouette, so the edge is
anti-aliased) and 2 % multiplicative noise.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import envmap
import probes_synth as ps
from envmap import metrics
from envmap.capture import (
    BlendWeights,
    Circle,
    camera_direction,
    crop_ball,
    find_ball,
    merge_views,
    unwrap_view,
    view_weights,
)
from envmap.capture.ball import BallNotFoundError
from envmap.cli import main
from envmap.errors import UsageError
from envmap.geometry import angle_between, rot_y

R_BALL = 90.0  # ball radius in the photos, pixels
PHOTO_WH = (320, 256)
VIEWS = [(0.0, 161.3, 131.7), (90.0, 170.6, 122.2)]  # yaw (deg), true cx, cy (pixels)
SIZE = 64  # probe height of the comparisons (lat-long 128×64)
SUN = np.array(ps.DEFAULT_PROBE.sun_dir) / np.linalg.norm(ps.DEFAULT_PROBE.sun_dir)


@functools.lru_cache(maxsize=1)
def truth_hi():
    return ps.render(ps.DEFAULT_PROBE, "latlong", 256, samples_per_axis=2)


@functools.lru_cache(maxsize=1)
def truth():
    return ps.render(ps.DEFAULT_PROBE, "latlong", SIZE, samples_per_axis=4)


def disk_r(n):
    t = (np.arange(n) + 0.5) / n
    return np.hypot((2 * t - 1)[None, :], (1 - 2 * t)[:, None])


@functools.lru_cache(maxsize=8)
def photo(yaw, cx, cy, seed=3, photographer=True, smear=True):
    import cv2

    nb = int(4 * R_BALL)  # ball rendered at 2× the photo's resolution
    ball = envmap.convert(
        truth_hi(), "mirror_ball", size=nb, filter="area", rotation=rot_y(math.radians(-yaw))
    ).pixels.astype(np.float64)
    r = disk_r(nb)
    if photographer:
        blob = np.clip((0.14 - r) / 0.02, 0, 1)[..., None]
        ball = ball * (1 - blob) + blob * np.array([0.05, 0.04, 0.035])
    if smear:
        sm = np.clip((r - 0.93) / 0.03, 0, 1)[..., None]
        blurred = cv2.GaussianBlur(ball.astype(np.float32), (0, 0), 6).astype(np.float64)
        ball = ball * (1 - sm) + sm * 0.6 * blurred
    w, h = PHOTO_WH
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    bg = (0.08 + 0.05 * np.sin(xx / 23.0) * np.cos(yy / 31.0))[..., None] * [0.9, 0.8, 0.7]
    acc = np.zeros((h, w, 3))
    cov = np.zeros((h, w, 1))
    k = 4
    src = ball.astype(np.float32)
    for sy in range(k):
        for sx in range(k):
            a = (xx + (sx + 0.5) / k - cx) / R_BALL
            b = -(yy + (sy + 0.5) / k - cy) / R_BALL
            inside = (a * a + b * b <= 1.0)[..., None]
            mx = ((a + 1) / 2 * nb - 0.5).astype(np.float32)
            my = ((1 - b) / 2 * nb - 0.5).astype(np.float32)
            acc += inside * cv2.remap(
                src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
            )
            cov += inside
    img = acc / k**2 + (1 - cov / k**2) * bg
    img *= 1 + 0.02 * np.random.default_rng(seed).standard_normal(img.shape)
    img = img.astype(np.float32)
    img.setflags(write=False)
    return img


def cone(em, centre, deg):
    return angle_between(em.directions(), centre) < math.radians(deg)


# -------------------------------------------------------------------------------------
# detection and crop
# -------------------------------------------------------------------------------------
@pytest.mark.parametrize("yaw, cx, cy", VIEWS)
def test_find_ball_subpixel(yaw, cx, cy):
    img = photo(yaw, cx, cy)
    c = find_ball(img)
    # measured: ≤ 0.054 px in centre and radius (fixed noise seed); bound 0.08 px (a
    # quarter pixel at the rim would already be ≈ 0.3° after the crop: dθ/dr =
    # 2/cos(θ/2) at r = 0.9)
    assert abs(c.cx - cx) < 0.08 and abs(c.cy - cy) < 0.08 and abs(c.r - R_BALL) < 0.08
    # the Hough circle alone is only good to about a pixel (the smeared rim fools it):
    # measured ≤ 1.13 px; bound 1.5 px
    h = find_ball(img, refine=False)
    assert abs(h.cx - cx) < 1.5 and abs(h.cy - cy) < 1.5 and abs(h.r - R_BALL) < 1.5


def test_no_ball_found():
    flat = np.random.default_rng(0).uniform(0.2, 0.21, (120, 160, 3)).astype(np.float32)
    with pytest.raises(BallNotFoundError, match="--circle"):
        find_ball(flat)


def test_crop_is_the_rendered_ball():
    # a clean photo (no photographer, no smear) cropped at the true circle is the
    # mirror-ball render it was made from (orientation, centre and scale of the crop)
    yaw, cx, cy = VIEWS[1]
    img = photo(yaw, cx, cy, photographer=False, smear=False)
    crop = crop_ball(img, Circle(cx, cy, R_BALL), size=96, r_max=0.9)
    assert crop.projection.r_max == 0.9 and crop.shape == (96, 96)
    ref = envmap.convert(
        truth_hi(), crop.projection, size=96, filter="area", rotation=rot_y(math.radians(-yaw))
    )
    world = crop.directions() @ rot_y(math.radians(yaw)).T
    away_from_sun = angle_between(world, SUN) > math.radians(6)  # its edge aliases
    w = crop.solid_angle * (crop.valid & (disk_r(96) < 0.85) & away_from_sun)
    # measured 0.0159 (2 % photo noise, two resamplings; bound 0.021); a 1.5-pixel
    # shift of the circle gives ≥ 0.097 (per channel), a mirrored crop ≥ 1.6
    assert metrics.rel_rmse(crop.pixels, ref.pixels, w).max() < 0.021
    assert np.all(crop.pixels[~crop.valid] == 0)
    shifted = crop_ball(img, Circle(cx + 1.5, cy, R_BALL), size=96, r_max=0.9)
    assert metrics.rel_rmse(shifted.pixels, ref.pixels, w).max() > 0.07
    assert metrics.rel_rmse(crop.pixels[:, ::-1], ref.pixels, w).max() > 1.0


def test_crop_rejects_balls_outside_the_photo():
    img = photo(*VIEWS[0])
    with pytest.raises(UsageError, match="outside"):
        crop_ball(img, Circle(40.0, 120.0, R_BALL))
    with pytest.raises(UsageError, match="r_max"):
        crop_ball(img, Circle(160.0, 130.0, R_BALL), r_max=1.2)


# -------------------------------------------------------------------------------------
# blend weights
# -------------------------------------------------------------------------------------
def test_view_weights_properties():
    em = truth()
    d = em.directions()
    yaws, rmax = [0.0, 90.0], [0.95, 0.95]
    w = view_weights(d, yaws, rmax)
    np.testing.assert_allclose(w.sum(axis=0), 1.0, atol=1e-12)
    for k, yaw in enumerate(yaws):
        c = camera_direction(yaw)
        # the view's own photographer and rim get no weight: the other view has them
        assert w[k][cone(em, c, 19.0)].max() == 0.0
        assert w[k][cone(em, -c, 39.0)].max() == 0.0
    # continuity: along the horizon, weights change by at most ~ the smoothstep slope
    phi = np.radians(np.arange(0.0, 360.0, 0.25))
    hz = np.stack([np.sin(phi), 0 * phi, np.cos(phi)], axis=-1)
    wh = view_weights(hz, yaws, rmax)
    assert np.abs(np.diff(wh, axis=1)).max() < 0.05
    # fallback: views 180° apart leave +Z only in view 0's camera cone and view 1's rim;
    # the photographer (undistorted) wins over the rim smear, weights still sum to 1
    wf = view_weights(np.array([[0.0, 0.0, 1.0]]), [0.0, 180.0], rmax)
    np.testing.assert_allclose(wf[:, 0], [1.0, 0.0], atol=1e-9)


def test_blend_weights_validated():
    with pytest.raises(UsageError, match="camera_cone"):
        BlendWeights(camera_cone=(40.0, 30.0))


# -------------------------------------------------------------------------------------
# two views → one probe
# -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def crops():
    return [crop_ball(photo(*v), find_ball(photo(*v)), r_max=0.95) for v in VIEWS]


def test_single_view_unwrap_orientation(crops):
    # away from the photographer and the rim, one view unwrapped with its yaw is the
    # truth (a wrong yaw sign would put view 1's content 180° off)
    t = truth()
    for (yaw, _, _), ball in zip(VIEWS, crops, strict=True):
        v = unwrap_view(ball, "latlong", SIZE, yaw)
        theta = angle_between(t.directions(), camera_direction(yaw))
        ok = (theta > math.radians(30)) & (theta < math.radians(110))
        wrong = unwrap_view(ball, "latlong", SIZE, -yaw if yaw else 180.0)
        e_ok = metrics.rel_rmse(v.pixels, t.pixels, t.solid_angle * ok).max()
        e_wrong = metrics.rel_rmse(wrong.pixels, t.pixels, t.solid_angle * ok).max()
        # measured 0.142 / 0.165 (the sun's edge through two resamplings; bound 0.21);
        # wrong yaw ≥ 0.975 (≥ 5.9×; bound 4×)
        assert e_ok < 0.21 and e_wrong > 4 * e_ok


def test_two_views_beat_each_single_view_and_remove_the_photographer(crops):
    t = truth()
    merged = merge_views(crops, [v[0] for v in VIEWS], "latlong", SIZE)
    singles = [unwrap_view(b, "latlong", SIZE, v[0]) for b, v in zip(crops, VIEWS, strict=True)]
    e_merged = metrics.rel_rmse_luminance(merged, t)
    e_single = [metrics.rel_rmse_luminance(s, t) for s in singles]
    # measured: merged 0.1425, single views 0.167 and 0.181 (ratio 0.851; e_rel on
    # luminance, the sun's edge dominates all three); away from the sun merged 0.021 vs
    # single ≥ 0.164 per channel (docs/capture.md).  Bounds ~1.25× / 0.8× those
    assert e_merged < 0.9 * min(e_single)
    assert e_merged < 0.18
    w_ns = t.solid_angle * (angle_between(t.directions(), SUN) > math.radians(6))
    assert metrics.rel_rmse(merged.pixels, t.pixels, w_ns).max() < 0.027
    assert all(metrics.rel_rmse(s.pixels, t.pixels, w_ns).min() > 0.13 for s in singles)
    for k, (yaw, _, _) in enumerate(VIEWS):
        c = camera_direction(yaw)
        for centre, deg in ((c, 20.0), (-c, 40.0)):  # photographer cone, rim cone
            w = t.solid_angle * cone(t, centre, deg)
            e_m = metrics.rel_rmse(merged.pixels, t.pixels, w).max()
            e_s = metrics.rel_rmse(singles[k].pixels, t.pixels, w).max()
            # measured in the photographer cones: merged ≤ 0.054, the view that has the
            # photographer 0.78–0.82; rim cones: merged ≤ 0.027, single view ≥ 0.70
            assert e_m < (0.068 if deg == 20.0 else 0.035), (yaw, deg, e_m)
            assert e_s > 0.55, (yaw, deg, e_s)


# -------------------------------------------------------------------------------------
# CLI
# -------------------------------------------------------------------------------------
def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def photo_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ball")
    paths = []
    for k, v in enumerate(VIEWS):
        p = d / f"view{k}.exr"
        envmap.hdr.io.write_image(str(p), photo(*v))
        paths.append(p)
    return paths


def test_cli_ball_two_views_matches_api(photo_files, crops, tmp_path, capsys):
    out = tmp_path / "probe.exr"
    argv = ["ball", *photo_files, "-o", out, "--to", "latlong", "--size", SIZE]
    code, stdout, err = run([*argv, "--yaw", 0, "--yaw", 90], capsys)
    assert code == 0, err
    assert "view0.exr: ball found at --circle" in stdout
    got = envmap.load(str(out))
    api = merge_views(crops, [0.0, 90.0], "latlong", SIZE)
    np.testing.assert_allclose(got.pixels, api.pixels, rtol=1e-6, atol=1e-7)
    # the same with the circles given (the printed ones): the same probe
    circles = [
        ln.split("--circle ")[1].split()[0] for ln in stdout.splitlines() if "--circle" in ln
    ]
    out2 = tmp_path / "probe2.exr"
    code, _, err = run(
        ["ball", *photo_files, "-o", out2, "--to", "latlong", "--size", SIZE]
        + ["--yaw", 0, "--yaw", 90, "--circle", circles[0], "--circle", circles[1]],
        capsys,
    )
    assert code == 0, err
    # the printed circles are rounded to 0.0005 px: measured e_rel 4.7e-5; bound 1e-4
    assert metrics.rel_rmse(envmap.load(str(out2)), got).max() < 1e-4


def test_cli_ball_any_projection(photo_files, tmp_path, capsys):
    out = tmp_path / "cube.exr"
    code, _, err = run(
        ["ball", photo_files[0], "-o", out, "--to", "cubemap", "--size", 16, "--layout", "hcross"],
        capsys,
    )
    assert code == 0, err
    px, _ = envmap.hdr.io.read_image(str(out))
    assert px.shape[:2] == (48, 64)


@pytest.mark.parametrize(
    "extra, exit_code, message",
    [
        ([], 2, "need one --yaw each"),
        (["--yaw", "0"], 2, "2 photos but 1 --yaw"),
        (["--yaw", "0", "--yaw", "90", "--circle", "1,2,3"], 2, "2 photos but 1 --circle"),
        (["--yaw", "0", "--yaw", "90", "--circle", "1,2", "--circle", "1,2,3"], 2, "CX,CY,R"),
        (["--yaw", "0", "--yaw", "90", "--rim-cone", "60,40"], 2, "rim_cone"),
        (["--yaw", "0", "--yaw", "90", "--r-max", "0"], 2, "r_max"),
    ],
)
def test_cli_ball_usage_errors(photo_files, tmp_path, capsys, extra, exit_code, message):
    out = tmp_path / "o.exr"
    code, _, err = run(
        ["ball", *photo_files, "-o", out, "--to", "latlong", "--size", 16, *extra], capsys
    )
    assert code == exit_code, err
    assert len(err.strip().splitlines()) == 1 and message in err and "Traceback" not in err
    assert not out.exists()


def test_cli_ball_file_errors(tmp_path, capsys):
    flat = tmp_path / "flat.exr"
    envmap.hdr.io.write_image(str(flat), np.full((100, 140, 3), 0.3, np.float32))
    out = tmp_path / "o.exr"
    code, _, err = run(["ball", flat, "-o", out, "--to", "latlong"], capsys)
    assert code == 1 and "flat.exr: no ball" in err and "--circle" in err
    code, _, err = run(["ball", tmp_path / "nope.jpg", "-o", out, "--to", "latlong"], capsys)
    assert code == 1 and "nope.jpg: no such file" in err
    assert not out.exists()


def test_end_to_end_brackets_to_probe(tmp_path, capsys):
    # each view's HDR photo → six 8-bit PNG brackets through the known response of
    # test_merge → `envmap merge` → `envmap ball` → the truth, up to one scale
    from test_merge import known_crf, write_png

    times = [1 / 256, 1 / 64, 1 / 16, 1 / 4, 1.0, 4.0]  # the sun (60) exposed at 1/256
    hdrs = []
    for k, v in enumerate(VIEWS):
        img = np.asarray(photo(*v), np.float64)
        pngs = []
        for j, t in enumerate(times):
            pngs.append(tmp_path / f"v{k}_{j}.png")
            write_png(pngs[-1], np.round(255 * known_crf(img * t)).astype(np.uint8), t)
        hdrs.append(tmp_path / f"v{k}.exr")
        code, _, err = run(["merge", *pngs, "-o", hdrs[-1]], capsys)
        assert code == 0, err
    out = tmp_path / "probe.exr"
    argv = ["ball", *hdrs, "-o", out, "--to", "latlong", "--size", SIZE, "--yaw", 0, "--yaw", 90]
    code, _, err = run(argv, capsys)
    assert code == 0, err
    t = truth()
    m = envmap.load(str(out))
    away = angle_between(t.directions(), SUN) > math.radians(6)
    w = (t.solid_angle * away)[..., None]
    scale = np.sum(w * m.pixels * t.pixels) / np.sum(w * m.pixels.astype(np.float64) ** 2)
    # measured away from the sun: 0.032 (0.021 from the exact HDR photos; the rest is
    # the recovered response); a probe with the photographer left in is ≥ 0.30
    e = metrics.rel_rmse(m.pixels * scale, t.pixels, w[..., 0])
    assert e.max() < 0.04  # measured 0.0320
