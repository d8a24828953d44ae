"""``levels="auto"`` chains (issue 13): the chain designed for a lookup tolerance.

Independent references, all written here or in ``full_res_reference``:

* Catmull–Rom reads against a quadratic in the lat-long row coordinate, computed from
  docs/conventions.md §1.2/§2.1 (``v = acos(y)/π``, row ``vH − 0.5``), which Keys'
  ``a = −1/2`` kernel reproduces exactly (bilinear does not);
* :func:`~envmap.prefilter.tiled.prefilter_tiled` against the full-resolution integral
  ``((n+1)/2π) Σ Ω L max(R·d, 0)^n`` at the target texel centres;
* lookups against that integral over the chain's residual plus each sun's lobe integral
  over its cap by a 60 × 120 midpoint rule in the cap's polar coordinates (the chain's
  own split: the sun is modelled as a uniform disk, the residual as texels — the issue's
  "measured on the residual and the sun separately").

Relative error of a lookup: ``|got − ref| / max(ref, 1e-3 × mean radiance)`` per channel,
the largest channel per direction (the floor keeps near-black values from inflating it
without hiding the dark side of a terminator).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from full_res_reference import cap_midpoint, mean_radiance, phong_reference

import envmap
import probes_synth as ps
from envmap.cli import main
from envmap.errors import UsageError
from envmap.prefilter import load_mipchain, save_mipchain, save_mipchain_exr
from envmap.prefilter.design import plan_chain
from envmap.prefilter.interp import keys_weights, sample_catmull_rom
from envmap.prefilter.tiled import prefilter_tiled
from probes_synth.scene import DaylightSky, Scene, Sun

PROBES = "tests/data/probes"
SUN_DIR = np.array([0.35, 0.6, 0.55]) / np.linalg.norm([0.35, 0.6, 0.55])


# ---- interpolation ------------------------------------------------------------------------
def test_keys_kernel_reproduces_quadratics():
    """Σ W(t − i) p(i) = p(t) for p = 1, t, t² at any offset t (Keys 1981, a = −1/2)."""
    t = np.linspace(0.0, 1.0, 17)[:, None]
    i = np.arange(-1, 3)[None, :]
    w = keys_weights(t - i)
    for p in (lambda x: np.ones_like(x), lambda x: x, lambda x: x * x):
        np.testing.assert_allclose((w * p(i + 0.0)).sum(axis=1), p(t[:, 0]), atol=1e-12)


def test_catmull_rom_reads_a_row_quadratic_exactly():
    """A lat-long whose value is a quadratic in the row index is read back exactly at
    random interior directions (§1.2: row coordinate ``acos(y)/π · H − 0.5``); bilinear
    is off by the quadratic's curvature (≥ 1e-3 here)."""
    h, w = 32, 64
    rows = np.arange(h, dtype=np.float64)
    f = lambda r: 2.0 + 0.3 * r + 0.05 * r * r  # noqa: E731
    img = np.repeat(np.repeat(f(rows)[:, None, None], w, axis=1), 3, axis=2)
    em = envmap.EnvMap(img.astype(np.float32), "latlong")
    rng = np.random.default_rng(0)
    theta = rng.uniform(3.0 / h * math.pi, (h - 3.0) / h * math.pi, 200)
    phi = rng.uniform(0, 2 * math.pi, 200)
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1)
    expect = f(theta / math.pi * h - 0.5)
    got = sample_catmull_rom(em, d)[:, 0]
    # float32 texels and coordinates: ≤ 2e-6 relative measured; bound 1e-5
    np.testing.assert_allclose(got, expect, rtol=1e-5)
    lin = envmap.sample(em, d, "bilinear")[:, 0]
    assert np.max(np.abs(lin - expect)) > 1e-3


# ---- the exact cut-off filter of auto chains --------------------------------------------
@pytest.mark.parametrize("n, size", [(3.0, 8), (300.0, 24)])
def test_tiled_filter_is_the_full_resolution_integral(n, size):
    """From a lat-long (no resampling) to cube texel centres: within the float32
    kernel's n·6e-8 and the 1e-6 cut-off of the brute-force sum."""
    em = envmap.load(f"{PROBES}/dawn.exr").to("latlong", size=64, filter="area")
    em = em.with_pixels(np.maximum(em.pixels, 0.0))
    lv = prefilter_tiled(em, n, "cubemap", size)
    d = lv.directions().reshape(-1, 3)
    ref = phong_reference(em, d, n)
    err = np.abs(lv.pixels.reshape(-1, 3) - ref) / np.maximum(ref, 1e-3 * mean_radiance(em))
    print(f"\ntiled n={n:g}: max rel {err.max():.2e}")
    # measured 1.2e-6 (n = 3), 1.1e-5 (n = 300); bound 5e-5 (float32 kernel: 300·6e-8)
    assert err.max() <= 5e-5


# ---- the design -----------------------------------------------------------------------------
def test_plan_chain_meets_its_tolerance_and_grows_as_it_shrinks():
    prev = None
    for tol in (1e-1, 1e-2, 1e-3):
        d = plan_chain("phong", tol, source_texels=6 * 64 * 64)
        assert d.predicted_error <= tol
        assert d.material_exponents[0] == pytest.approx(2048.0)
        assert d.material_exponents[-1] == pytest.approx(1.0)
        ratios = np.array(d.material_exponents[:-1]) / np.array(d.material_exponents[1:])
        np.testing.assert_allclose(ratios, d.ratio, rtol=1e-9)
        if prev is not None:
            assert d.memory_bytes > prev.memory_bytes and len(d.sizes) >= len(prev.sizes)
        prev = d
    with pytest.raises(UsageError, match="tolerance"):
        plan_chain("phong", 0.0, source_texels=100)
    with pytest.raises(UsageError, match="ggx"):
        plan_chain("ggx", 1e-2, source_texels=100)


# ---- lookups against the full-resolution integral -------------------------------------------
def _cap_integral(dirs, s, omega, n, n_t=60):
    """∫_cap ((n+1)/2π) max(R·ω, 0)^n dω by the cap midpoint rule
    (:func:`full_res_reference.cap_midpoint`, 60 × 120 points), vectorised over the
    directions ``dirs (K, 3)`` with one exponent each."""
    pts, w = cap_midpoint(s, omega, n_t)
    out = np.empty(len(dirs))
    for i in range(0, len(dirs), 200):
        c = np.maximum(dirs[i : i + 200] @ pts.T, 0.0)
        nn = n[i : i + 200, None]
        out[i : i + 200] = ((nn + 1) / (2 * math.pi) * c**nn) @ w
    return out


def _probe(name):
    em = envmap.load(f"{PROBES}/{name}.exr").to("latlong", size=32, filter="area")
    return em.with_pixels(np.maximum(em.pixels, 0.0))  # DWAB ringing below 0


def _sun1000():
    sky = DaylightSky(tuple(SUN_DIR))
    mean = mean_radiance(ps.render_probe(Scene(sky=sky), "latlong", 16, samples_per_axis=2))
    scene = Scene(sky=sky, sun=Sun.from_degrees(tuple(SUN_DIR), 3.0, tuple(1000.0 * mean)))
    return ps.render_probe(scene, "latlong", 32, samples_per_axis=2)


def _cube(name):
    """A 6 × 128² cube: its levels by the ``cube`` method, the wide ones from reduced
    sources (:mod:`envmap.prefilter.reduced`)."""
    em = envmap.load(f"{PROBES}/{name}.exr").to("cubemap", size=128, filter="area")
    return em.with_pixels(np.maximum(em.pixels, 0.0))


MAPS = {
    "sky_sun": lambda: ps.render_probe(ps.get_scene("sky_sun"), "latlong", 32, samples_per_axis=2),
    "sun1000": _sun1000,
    "dawn": lambda: _probe("dawn"),
    "esplanade": lambda: _probe("esplanade"),
    "apartment": lambda: _probe("apartment"),
    "esplanade_cube": lambda: _cube("esplanade"),
}


@pytest.mark.parametrize("name", list(MAPS))
def test_auto_chain_lookups_meet_the_tolerance(name):
    """2000 random directions × material exponents log-uniform in [1, 2048] (so mostly
    between levels), T = 1e-2: max ≤ 1e-2 and median ≤ 1e-3 (the issue's targets), and
    the design's own prediction is an upper bound of what is measured."""
    em = MAPS[name]()
    chain = envmap.prefilter(em, "phong", levels="auto", tolerance=1e-2)
    rng = np.random.default_rng(11)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    h = np.exp(rng.uniform(0.0, math.log(2048.0), 2000))
    from envmap.prefilter.mipchain import SUN_MODES

    _, residual = SUN_MODES.get("auto")(em)
    ref = phong_reference(residual, d, h)
    for s in chain.suns:
        ref += _cap_integral(d, np.asarray(s.direction), s.solid_angle, h)[:, None] * s.radiance
    got = chain.lookup(d, h).astype(np.float64)
    err = (np.abs(got - ref) / np.maximum(ref, 1e-3 * mean_radiance(em))).max(axis=1)
    pred = chain.design["predicted_error"]
    print(f"\n{name}: {chain.num_levels} levels, {len(chain.suns)} suns, max {err.max():.2e}, "
          f"median {np.median(err):.2e}, predicted {pred:.2e}")  # fmt: skip
    assert err.max() <= 1e-2
    assert np.median(err) <= 1e-3
    # the model's constants were measured on other maps (design.py): a 1.5× margin
    assert err.max() <= 1.5 * pred


def test_fixed_chain_is_unchanged_by_default():
    """The cmft-compatible preset keeps its bilinear reads, two-level blend, §3.5 ladder
    and halving sizes (its per-texel accuracy is pinned by test_chain_fullres)."""
    em = _probe("dawn")
    chain = envmap.prefilter(em, "phong", levels=4, size=16)
    assert (chain.interpolation, chain.blend, chain.design) == ("bilinear", "linear", None)
    assert [lv.size for lv in chain.levels] == [16, 8, 4, 2]
    assert chain.material_exponents[0] == pytest.approx(2.0**11)


# ---- files and CLI ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_auto_chain():
    em = _probe("apartment")
    return em, envmap.prefilter(em, "phong", levels="auto", tolerance=0.1)


def test_auto_chain_round_trips_through_its_folder(small_auto_chain, tmp_path):
    em, chain = small_auto_chain
    save_mipchain(chain, tmp_path / "c")
    back = load_mipchain(tmp_path / "c")
    assert (back.interpolation, back.blend) == ("catmull_rom", "cubic")
    assert back.design == chain.design
    d = np.array([[0.3, 0.5, 0.81], [-0.7, 0.1, 0.7]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    np.testing.assert_array_equal(back.lookup(d, [3.0, 700.0]), chain.lookup(d, [3.0, 700.0]))
    with pytest.raises(UsageError, match="halve"):
        save_mipchain_exr(chain, tmp_path / "c.exr")


def test_cli_prefilter_levels_auto_and_info(tmp_path, capsys):
    src = tmp_path / "in.exr"
    envmap.save(_probe("apartment"), src)
    out = tmp_path / "chain"
    assert main(["prefilter", str(src), str(out), "--levels", "auto", "--tolerance", "0.1"]) == 0
    man = json.loads((out / "manifest.json").read_text())
    assert man["design"]["tolerance"] == 0.1 and man["interpolation"] == "catmull_rom"
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "predicted lookup error" in text and "catmull_rom" in text


@pytest.mark.parametrize(
    "args, words",
    [
        (["--levels", "many"], "--levels must be"),
        (["--levels", "auto", "--tolerance", "2"], "--tolerance must be"),
        (["--tolerance", "0.01"], "needs --levels auto"),
        (["--levels", "0"], "--levels must be"),
    ],
)
def test_cli_prefilter_bad_levels_and_tolerance(tmp_path, capsys, args, words):
    src = tmp_path / "in.exr"
    envmap.save(_probe("apartment"), src)
    out = tmp_path / "chain"
    assert main(["prefilter", str(src), str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and err[0].startswith("envmap: error:")
    assert not out.exists()
