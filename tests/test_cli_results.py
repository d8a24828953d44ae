"""The results of CLI commands checked against independent values (not smoke tests).

Each test runs one command on a small input whose right answer is known without envmap:
closed forms (SH coefficients and Ramamoorthi–Hanrahan irradiance of a degree-2
polynomial environment, a diffuse sphere under a constant sky), the analytic probe's
dense-quadrature flux (probes_synth), a known radiance photographed through a known
camera response, or another envmap command (batch on Dask vs one ``envmap convert`` per
file).  Directions, texel solid angles and the tone curve are written out here from the
formulas in ``docs/conventions.md`` and the papers it cites, not taken from envmap.
"""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np
import pytest

import envmap
import probes_synth as ps
from envmap.cli import main
from envmap.hdr.io import read_image


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------------------
# independent geometry (docs/conventions.md §2.1, §2.2), written out here


def latlong_dirs(u, v):
    """Lat-long (u, v) → unit directions: λ = π(1 − 2u), θ = πv."""
    lam, th = np.pi * (1 - 2 * u), np.pi * v
    return np.stack([np.sin(lam) * np.sin(th), np.cos(th), np.cos(lam) * np.sin(th)], -1)


def latlong_omega(h, w):
    """Exact texel solid angles (h, w): (2π/W)(cos(πj/H) − cos(π(j+1)/H))."""
    j = np.arange(h)
    row = (2 * np.pi / w) * (np.cos(np.pi * j / h) - np.cos(np.pi * (j + 1) / h))
    return np.repeat(row[:, None], w, axis=1)


def cube_face_dirs(n):
    """(6, n, n, 3) texel-centre directions, faces +X −X +Y −Y +Z −Z (OpenGL table)."""
    s = (np.arange(n) + 0.5) / n
    a, b = np.meshgrid(2 * s - 1, 2 * s - 1)  # a along columns (s), b along rows (t)
    one = np.ones_like(a)
    faces = [(one, -b, -a), (-one, -b, a), (a, one, b), (a, -one, -b), (a, -b, one), (-a, -b, -one)]
    d = np.stack([np.stack(f, -1) for f in faces])
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def cube_face_omega(n):
    """(n, n) exact texel solid angles of one face: corner function atan2(αβ, √(1+α²+β²))."""
    e = 2 * np.arange(n + 1) / n - 1
    a, b = np.meshgrid(e, e)
    c = np.arctan2(a * b, np.sqrt(1 + a * a + b * b))
    return c[1:, 1:] - c[1:, :-1] - c[:-1, 1:] + c[:-1, :-1]


# --------------------------------------------------------------------------------------
# sh / irradiance on a degree-2 polynomial environment

# L(d) = A + B·y + D·x + C·(3z² − 1) + E·xz + G·(x² − y²), times a per-channel scale
A, B, D, C, E, G = 2.0, 0.5, -0.3, 0.4, 0.6, 0.2
SCALE = np.array([1.0, 0.5, 2.0])
# real SH constants without Condon–Shortley phase (conventions §SH basis table)
C0 = 1 / (2 * math.sqrt(math.pi))
C1 = math.sqrt(3 / (4 * math.pi))
C2 = 0.5 * math.sqrt(15 / math.pi)
C3 = 0.25 * math.sqrt(5 / math.pi)
C4 = 0.25 * math.sqrt(15 / math.pi)


def poly(d):
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    val = A + B * y + D * x + C * (3 * z * z - 1) + E * x * z + G * (x * x - y * y)
    return val[..., None] * SCALE


def poly_sh_exact():
    """(9, 3) coefficients in k = l² + l + m order: each term is a multiple of one
    orthonormal basis function, so L_lm = (term coefficient) / (basis constant)."""
    c = np.zeros(9)
    c[0] = A / C0  # ∫ A·Y00 dω = A·C0·4π = A/C0
    c[1] = B / C1  # y  = Y1,-1 / C1
    c[3] = D / C1  # x  = Y1,1 / C1
    c[6] = C / C3  # 3z² − 1 = Y20 / C3
    c[7] = E / C2  # xz = Y21 / C2
    c[8] = G / C4  # x² − y² = Y22 / C4
    return c[:, None] * SCALE


def poly_irradiance_exact(n):
    """Ē(N) = E(N)/π by Funk–Hecke with Â = (π, 2π/3, π/4) (Ramamoorthi & Hanrahan 2001),
    band by band on the polynomial itself (no SH basis involved)."""
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    band1 = B * y + D * x
    band2 = C * (3 * z * z - 1) + E * x * z + G * (x * x - y * y)
    val = A + (2 / 3) * band1 + (1 / 4) * band2
    return val[..., None] * SCALE


@pytest.fixture(scope="module")
def poly_latlong(tmp_path_factory):
    """A 64×128 lat-long of the polynomial as texel averages (8×8 solid-angle weighted
    midpoint samples per texel, computed here)."""
    h, w, k = 64, 128, 8
    sub = (np.arange(k) + 0.5) / k
    acc = np.zeros((h, w, 3))
    wsum = np.zeros((h, w, 1))
    for sy in sub:
        v = ((np.arange(h) + sy) / h)[:, None] * np.ones((1, w))
        for sx in sub:
            u = np.ones((h, 1)) * ((np.arange(w) + sx) / w)[None, :]
            wt = np.sin(np.pi * v)[..., None]
            acc += wt * poly(latlong_dirs(u, v))
            wsum += wt
    path = tmp_path_factory.mktemp("poly") / "poly.exr"
    envmap.save(envmap.EnvMap((acc / wsum).astype(np.float32), "latlong"), str(path))
    return path


def test_sh_json_matches_closed_form_coefficients(poly_latlong, capsys):
    code, out, err = run(["sh", poly_latlong, "--order", 2, "--json"], capsys)
    assert code == 0, err
    got = np.array(json.loads(out)["coefficients"])
    exact = poly_sh_exact()
    assert got.shape == (9, 3)
    # texel-centre quadrature of texel averages on 64×128: measured max |error| 2.9e-3
    # (on L20 and L22; ≤ 6e-4 on the others), 2e-4 of the largest coefficient 14.2.
    # Bound 6e-3 (2×), 30×
    # below the smallest non-zero coefficient (0.18), so a wrong sign, basis constant
    # or index fails.
    np.testing.assert_allclose(got, exact, rtol=0, atol=6e-3)
    assert np.all(np.abs(exact[exact != 0]) > 0.18)


def test_irradiance_cubemap_matches_ramamoorthi_hanrahan(poly_latlong, tmp_path, capsys):
    out = tmp_path / "irr.exr"
    n = 16
    code, _, err = run(["irradiance", poly_latlong, out, "--to", "cubemap", "--size", n], capsys)
    assert code == 0, err
    px, _ = read_image(str(out))
    assert px.shape == (n, 6 * n, 3)  # default layout hstrip, seen from the centre:
    # slots +X −X +Y −Y +Z −Z hold faces −X +X +Y −Y +Z −Z flipped left↔right
    faces = np.stack([px[:, s * n : (s + 1) * n][:, ::-1] for s in (1, 0, 2, 3, 4, 5)])
    faces = faces.astype(np.float64)
    exact = poly_irradiance_exact(cube_face_dirs(n))
    # measured max |error| 6.8e-4 (the SH projection's quadrature error, see the test
    # above, times Â_l/π ≤ 1) against values 0.74 … 4.75; bound 3e-3 (4×), while
    # skipping the convolution (Ē = L) errs by 1.39
    np.testing.assert_allclose(faces, exact, rtol=0, atol=3e-3)
    # the test can fail: the environment itself (no cosine convolution) is far off
    assert np.max(np.abs(faces - poly(cube_face_dirs(n)))) > 0.3


# --------------------------------------------------------------------------------------
# demo


def test_demo_probe_flux_and_orientation(tmp_path, capsys):
    out = tmp_path / "demo"
    code, _, err = run(["demo", "--out", out, "--size", 32, "--scene", "patches"], capsys)
    assert code == 0, err
    truth = ps.DEFAULT_PROBE.flux()  # dense (cos θ, φ) quadrature, no projection
    ll, _ = read_image(str(out / "probe_latlong.exr"))
    assert ll.shape == (32, 64, 3)
    flux_ll = np.einsum("hw,hwc->c", latlong_omega(32, 64), ll[..., :3].astype(np.float64))
    # measured relative flux error 0.8e-3 … 2.5e-3 per channel (the demo's 4×4 samples
    # per texel of a hard-edged 3° sun and 12° patches); bound 1e-2 (4×)
    np.testing.assert_allclose(flux_ll, truth, rtol=1e-2)
    cube, _ = read_image(str(out / "probe_cubemap.exr"))
    n = cube.shape[0] // 3
    assert cube.shape == (3 * n, 4 * n, 3)  # hcross
    # the cross as seen from the centre (docs/conventions.md §2.2.1): face → (col, row),
    # +X left and −X right of +Z, every face flipped left↔right
    cell = {0: (0, 1), 1: (2, 1), 2: (1, 0), 3: (1, 2), 4: (1, 1), 5: (3, 1)}
    faces = np.stack(
        [cube[r * n : (r + 1) * n, c * n : (c + 1) * n][:, ::-1] for c, r in cell.values()]
    )
    flux_cube = np.einsum("ij,fijc->c", cube_face_omega(n), faces[..., :3].astype(np.float64))
    # measured 0.2e-3 … 1.2e-3 (area-filtered resampling of the 32×64 probe onto 6×20²);
    # bound 5e-3 (4×)
    np.testing.assert_allclose(flux_cube, truth, rtol=5e-3)
    # orientation: the analytic probe's uniform 12° caps at +Z (blue), +X (red), −X
    # (green) fill the centres of the lat-long and of the matching cube faces
    h, w = ll.shape[:2]
    np.testing.assert_allclose(ll[h // 2, w // 2], (0.1, 0.1, 1.0), atol=1e-6)  # u = 0.5: +Z
    np.testing.assert_allclose(ll[h // 2, w // 4], (1.0, 0.1, 0.1), atol=1e-6)  # u = 0.25: +X
    np.testing.assert_allclose(ll[h // 2, 3 * w // 4], (0.1, 1.0, 0.1), atol=1e-6)
    m = n // 2
    # the area filter's footprint around a face centre reaches a little past the cap's
    # exact texels: measured max |error| 7.4e-3; bound 2e-2, far below the 0.9 between
    # the caps' colours (a swapped or mirrored face fails)
    np.testing.assert_allclose(faces[4, m, m], (0.1, 0.1, 1.0), atol=2e-2)
    np.testing.assert_allclose(faces[0, m, m], (1.0, 0.1, 0.1), atol=2e-2)
    np.testing.assert_allclose(faces[1, m, m], (0.1, 1.0, 0.1), atol=2e-2)
    shaded, _ = read_image(str(out / "shaded.exr"))
    assert shaded.shape[:2] == (240, 480) and np.all(np.isfinite(shaded))
    assert (out / "contact_sheet.png").stat().st_size > 0
    # the chain the demo shades with is written (issue 16: it said so and wrote none),
    # and reads back with the levels the shading used
    chain = envmap.prefilter.load_mipchain(str(out / "chain"))
    assert chain.num_levels >= 2 and chain.levels[0].projection.name == "cubemap"


# --------------------------------------------------------------------------------------
# shade --gallery


def narkowicz(x):
    """ACES filmic fit, K. Narkowicz (2016), "ACES Filmic Tone Mapping Curve"."""
    return x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)


def srgb8(x):
    """IEC 61966-2-1 transfer, 8-bit codes."""
    x = np.clip(x, 0, 1)
    e = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.round(255 * e)


def png_rgb(path):
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.dtype == np.uint8, path
    return img[..., 2::-1].astype(np.float64)


def tile_centre(img, row, col, size):
    """Mean of the 2×2 pixels at the centre of grid tile (row, col)."""
    y, x = row * size + size // 2, col * size + size // 2
    return img[y - 1 : y + 1, x - 1 : x + 1].reshape(-1, 3).mean(axis=0)


def unlabelled(img, name):
    """The figure without its label bars: 22 rows on top (the column labels) and, with
    row labels, 8 + 7 × (longest label) columns at the left; checks that they are there."""
    from envmap.shading.figures import FIGURE_LABELS

    cols, rows = FIGURE_LABELS[name]
    left = 8 + 7 * max(len(r) for r in rows) if rows else 0
    bars = np.concatenate([img[:22].reshape(-1, 3), img[:, :left].reshape(-1, 3)])
    assert bars.max() > 128 and np.median(bars) == 0  # white text on black bars
    return img[22:, left:]


def test_shade_gallery_values(tmp_path, capsys):
    from envmap.shading.figures import FIGURES

    size, sky = 16, 0.5
    env = tmp_path / "sky.exr"
    envmap.save(envmap.EnvMap(np.full((16, 32, 3), sky, np.float32), "latlong"), str(env))
    gal = tmp_path / "gallery"
    code, _, err = run(["shade", "--gallery", gal, "--size", size, "--env", env], capsys)
    assert code == 0, err
    expected = {f"{n}.png" for n in FIGURES.names()}
    expected |= {f"{n}_env.png" for n in FIGURES.names() if n != "envmap_vs_raytrace"}
    assert set(os.listdir(gal)) == expected
    c_d = np.array([0.85, 0.3, 0.2])  # the figures' diffuse colour
    # phong_grid: rows k_S = 0, 0.5, 1; columns k_D = 0, 0.5, 1.  Under a constant sky
    # L every direction sees L: diffuse k_D·C_D·Ē = k_D·C_D·L, energy-normalised
    # specular k_S·C_S·P_n = k_S·L (C_S = 1), ambient off under IBL.
    img = unlabelled(png_rgb(gal / "phong_grid_env.png"), "phong_grid")
    assert img.shape == (3 * size, 3 * size, 3)
    for r, k_s in enumerate((0.0, 0.5, 1.0)):
        for c, k_d in enumerate((0.0, 0.5, 1.0)):
            want = srgb8(narkowicz(k_d * c_d * sky + k_s * sky))
            # 8-bit codes: measured |difference| ≤ 1 code (one tile of nine: 197 vs 198,
            # rounding); bound 1.5 codes, while k_D and k_S steps of 0.5 move ≥ 10 codes
            np.testing.assert_allclose(tile_centre(img, r, c, size), want, atol=1.5)
    assert np.all(img[0, 0] == 0)  # background off: the corner between spheres is black
    # plain figure (course lighting): the k_S = k_D = 0 sphere shows only the ambient
    # term C_A·C_D·k_A = 0.2·C_D·0.5, the same at every pixel of the sphere
    plain = unlabelled(png_rgb(gal / "phong_grid.png"), "phong_grid")
    np.testing.assert_allclose(tile_centre(plain, 0, 0, size), srgb8(narkowicz(0.1 * c_d)),
                               atol=1.5)  # fmt: skip
    # … and the lit k_D = 1 sphere is brighter than that
    assert tile_centre(plain, 0, 2, size).sum() > tile_centre(plain, 0, 0, size).sum() + 30


# --------------------------------------------------------------------------------------
# merge --align


def test_merge_align_recovers_shifted_radiance(tmp_path, capsys):
    rng = np.random.default_rng(7)
    h, w = 72, 112
    # known radiance: a smooth log-normal texture with edges (structure for MTB), ~8 stops
    from scipy import ndimage

    noise = ndimage.gaussian_filter(rng.standard_normal((h, w)), 3, mode="wrap")
    logs = 0.8 * noise / noise.std()
    logs[20:40, 30:60] += 1.0  # a bright block: sharp edges
    radiance = np.exp(logs)[..., None] * np.array([1.0, 0.8, 0.6])
    times = [1 / 64, 1 / 8, 1.0]
    shifts = [(3, -2), (0, 0), (-2, 3)]  # (dx, dy) of each bracket relative to the middle

    def response(x):  # the camera: gamma 2.2 with clipping, 8-bit
        return np.round(255 * np.clip(x, 0, 1) ** (1 / 2.2)).astype(np.uint8)

    paths = []
    for k, (t, (dx, dy)) in enumerate(zip(times, shifts, strict=True)):
        codes = np.roll(response(radiance * t), shift=(dy, dx), axis=(0, 1))
        p = tmp_path / f"b{k}.png"
        assert cv2.imwrite(str(p), codes[..., ::-1])
        paths.append(p)
    tstr = ["1/64", "1/8", "1"]
    inner = np.zeros((h, w), bool)
    inner[6:-6, 6:-6] = True  # away from the rolled-in borders

    def log_rmse(path):
        rec, _ = read_image(str(path))
        lr = np.log(np.maximum(rec[..., :3].astype(np.float64), 1e-30)) - np.log(radiance)
        lr = lr[inner]
        return float(np.sqrt(np.mean((lr - lr.mean()) ** 2)))  # after the best scale

    aligned, plain = tmp_path / "aligned.exr", tmp_path / "plain.exr"
    code, _, err = run(["merge", *paths, "-o", aligned, "--times", *tstr, "--align"], capsys)
    assert code == 0, err
    code, _, err = run(["merge", *paths, "-o", plain, "--times", *tstr], capsys)
    assert code == 0, err
    e_aligned, e_plain = log_rmse(aligned), log_rmse(plain)
    # measured: aligned 0.0124, unaligned 0.32.  Bounds: aligned < 0.03 (2.4×; 8-bit
    # quantisation and the fitted response set the floor), and without --align the
    # shifted edges must cost at least 5× that bound
    assert e_aligned < 0.03
    assert e_plain > 0.15


# --------------------------------------------------------------------------------------
# batch --dask local


def test_batch_dask_local_equals_single_convert(tmp_path, capsys):
    pytest.importorskip("distributed")
    src = tmp_path / "in"
    src.mkdir()
    base = ps.render(ps.DEFAULT_PROBE, "latlong", 16, samples_per_axis=2).pixels
    for k in range(3):  # three different inputs
        envmap.save(envmap.EnvMap(base * np.float32(1 + k), "latlong"), str(src / f"p{k}.exr"))
    opts = ["--to", "cubemap", "--size", 8, "--filter", "bilinear", "--layout", "hcross"]
    code, _, err = run(["batch", "convert", str(src / "*.exr"), "--out", tmp_path / "dask",
                        "--dask", "local", "--jobs", 2, *opts], capsys)  # fmt: skip
    assert code == 0, err
    for k in range(3):
        single = tmp_path / f"single{k}.exr"
        code, _, err = run(["convert", src / f"p{k}.exr", single, *opts], capsys)
        assert code == 0, err
        a, meta_a = read_image(str(single))
        outs = [p for p in os.listdir(tmp_path / "dask") if p.startswith(f"p{k}")]
        assert len(outs) == 1, outs
        b, meta_b = read_image(str(tmp_path / "dask" / outs[0]))
        assert a.dtype == b.dtype and a.shape == b.shape == (24, 32, 3)
        assert a.tobytes() == b.tobytes()  # bit for bit
        assert meta_a.get("envmap:projection") == meta_b.get("envmap:projection")


# --------------------------------------------------------------------------------------
# bench --quick


def bench_quick(section, out):
    """``envmap bench --quick`` on one section (~5–10 s each); its JSON report."""
    code = main(["bench", "--quick", "--no-charts", "--repeats", "1", "--sections", section,
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    rec = json.loads((out / "bench.json").read_text())
    assert rec["config"]["quick"] is True and list(rec["sections"]) == [section]
    rows = rec["sections"][section]["rows"]
    assert rows
    for r in rows:
        # every timed row has its same-run baseline, and finite non-negative numbers
        assert r["baseline"] and r["baseline_s"] > 0 and r["time_s"] > 0, r
        assert math.isfinite(r["error"]) and r["error"] >= 0, r
    return rows


def test_bench_quick_conversions(tmp_path):
    conv = bench_quick("conversions", tmp_path)
    pairs = {r["pair"] for r in conv}
    assert len(pairs) == 6  # docs/benchmarks.md §1: six representative pairs
    for pair in pairs:
        by = {r["method"]: r["error"] for r in conv if r["pair"] == pair}
        assert {"nearest", "bilinear", "bicubic"} <= set(by)
        # relative RMSE against analytic texel averages: a map of zeros scores exactly
        # 1, so every filter must be strictly between 0 and 1 (measured 0.07 … 0.41)
        assert all(0 < e < 1 for e in by.values())
    # documented (§1): the area filter is what makes downsampling accurate — lat-long →
    # dual paraboloid: bilinear 0.33 vs area 0.073 measured here
    dp = {r["method"]: r["error"] for r in conv if r["pair"] == "latlong→dual_paraboloid"}
    assert min(e for m, e in dp.items() if m.startswith("area")) < 0.5 * dp["bilinear"]


def test_bench_quick_irradiance(tmp_path):
    irr = bench_quick("irradiance", tmp_path)
    # SH windows (docs/conventions.md): the nonnegative window never rings below zero,
    # and a split-out sun removes the ringing of the bright synthetic sun …
    assert all(r["neg"] >= 0 for r in irr if r["window"] == "nonnegative")
    assert all(r["neg"] >= 0 for r in irr if r["sun_extracted"] and "synthetic" in r["scene"])
    # … which is there without the split (measured neg = −0.092 at order 2)
    sun = [r for r in irr if r["scene"] == "synthetic sun 6000" and r["window"] == "none"
           and r["order"] == 2 and not r["sun_extracted"]]  # fmt: skip
    assert sun and all(r["neg"] < -0.01 for r in sun)
    # documented (docs/benchmarks.md §3): sun extraction is what fixes the sunny scene
    # (order 2: 0.083 → 0.0036 measured here; bound: at least 5× better) …
    err = {(r["scene"], r["order"], r["window"], r["sun_extracted"]): r["error"] for r in irr}
    key = ("synthetic sun 6000", 2, "none")
    assert err[(*key, True)] < 0.2 * err[(*key, False)]
    # … and windows trade ringing for blur: without sun extraction Hann is worse in
    # RMSE than no window at every scene and order (measured 3.7–15× worse; bound 1.5×)
    for (scene, order, window, sun_x), e in err.items():
        if window == "hann" and not sun_x:
            assert e > 1.5 * err[(scene, order, "none", False)], (scene, order)
