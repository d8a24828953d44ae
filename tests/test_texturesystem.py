"""Files envmap writes are looked up correctly by OpenImageIO's TextureSystem.

A direction-labelled map (radiance ``L(d) = 1.5 + d``, linear in the direction) is
written by envmap and looked up with ``oiio.TextureSystem().environment(...)`` at many
random directions; the colours returned must be the analytic radiance.

OIIO's ``environment()`` only implements lat-long lookups (``environment.cpp`` sets
``envlayout = LayoutLatLong`` for every file; measured with OIIO 3.2: a cube-face EXR
is looked up as if it were a lat-long), so cube maps are checked against OpenEXR's
``CubeMap`` formulas in tests/test_conventions.py instead (docs/io.md).
"""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

import envmap
from envmap import projections
from envmap.envmap import EnvMap
from envmap.hdr.io import read_image, write_image

H = 64


def label(d: np.ndarray) -> np.ndarray:
    return (1.5 + d).astype(np.float32)


def labelled_latlong() -> EnvMap:
    return EnvMap(label(projections.get("latlong").texel_dirs((H, 2 * H))[0]), "latlong")


def random_dirs(n: int = 1500, seed: int = 0) -> np.ndarray:
    d = np.random.default_rng(seed).standard_normal((n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def lookup(path, dirs: np.ndarray) -> np.ndarray:
    ts = oiio.TextureSystem()
    ts.attribute("automip", 0)  # the file as written, no MIP levels made up
    opt = oiio.TextureOpt()
    opt.interpmode = oiio.InterpMode.Bilinear
    zero = (0.0, 0.0, 0.0)  # no footprint: a bilinear lookup of level 0
    out = np.array([ts.environment(str(path), opt, tuple(v), zero, zero, 3) for v in dirs])
    assert not ts.has_error(), ts.geterror()
    return out


# Bilinear interpolation of a field linear in d has error ≤ h²/8 · Σ|∂²L| ≈ 1e-3 for
# texel spacing h = π/63 rad (measured max 9.7e-4, openexr grid; 5.9e-4 texel
# centres).  Within a texel of the poles the grid interpolates chords of the pole cap
# (measured 4.6e-3).  Bounds 1.3× those.  A wrong pixel grid (sample-border read as
# texel centres) errs by half a texel · |∇L| = 2.5e-2, a mirrored or rotated map by up
# to 2.
AWAY_FROM_POLES_TOL = 1.25e-3
EVERYWHERE_TOL = 6e-3


@pytest.mark.parametrize("convention", ["openexr", "envmap", "oiio"])
def test_latlong_written_by_envmap_is_looked_up_right(tmp_path, convention):
    path = tmp_path / f"{convention}.exr"
    envmap.save(labelled_latlong(), path, convention=convention)
    attrs = read_image(path)[1]
    assert attrs["oiio:updirection"] == "y"
    if convention == "openexr":  # OpenEXR's envmap attribute and sample-border grid
        assert attrs["textureformat"] == "LatLong Environment"
        assert attrs["oiio:sampleborder"] == 1
    else:
        assert "textureformat" not in attrs
    d = random_dirs()
    err = np.abs(lookup(path, d) - label(d)).max(axis=1)
    assert err[np.abs(d[:, 1]) < 0.99].max() <= AWAY_FROM_POLES_TOL
    assert err.max() <= EVERYWHERE_TOL


def test_wrong_grid_is_detected(tmp_path):
    """The tolerance above rejects the openexr file's pixels without their attributes
    (read by OIIO as texel centres): the test would catch a grid mismatch."""
    good = tmp_path / "good.exr"
    envmap.save(labelled_latlong(), good, convention="openexr")
    bad = tmp_path / "bad.exr"
    write_image(bad, read_image(good)[0], {"oiio:updirection": "y"})
    d = random_dirs(400)
    err = np.abs(lookup(bad, d) - label(d)).max(axis=1)
    assert err[np.abs(d[:, 1]) < 0.99].max() > 5 * AWAY_FROM_POLES_TOL


def test_envmap_reads_back_what_oiio_sees(tmp_path):
    """envmap.load of the openexr file agrees with OIIO's lookups at the texel centres
    envmap uses (both interpolate the same sample-border grid)."""
    path = tmp_path / "ll.exr"
    envmap.save(labelled_latlong(), path, convention="openexr")
    back = envmap.load(path)
    assert back.meta["convention"] == "openexr"
    dirs = back.directions()[::7, ::11].reshape(-1, 3)
    ours = back.pixels[::7, ::11].reshape(-1, 3)
    keep = np.abs(dirs[:, 1]) < 0.99
    # envmap reads with cubic (Keys) interpolation, OIIO with bilinear: measured 4.1e-4
    # apart; bound 6e-4
    assert np.abs(ours[keep] - lookup(path, dirs[keep])).max() <= 6e-4


@pytest.mark.parametrize("convention", ["openexr", "envmap"])
def test_mipmapped_file_for_texture_systems(tmp_path, convention):
    """``save(..., mipmap=True)`` writes a tiled, MIP-mapped EXR (OIIO make_texture):
    level 0 reads back as the plain file does, and filtered lookups from the coarser
    levels still see the map the right way round."""
    em = labelled_latlong()
    plain, mip = tmp_path / "plain.exr", tmp_path / "mip.exr"
    envmap.save(em, plain, convention=convention)
    envmap.save(em, mip, convention=convention, mipmap=True)
    inp = oiio.ImageInput.open(str(mip))
    spec = inp.spec()
    levels = 0
    while inp.seek_subimage(0, levels):
        levels += 1
    inp.close()
    assert spec.tile_width > 0 and levels == 8  # 128x64 … 1x1
    a, b = envmap.load(plain), envmap.load(mip)
    assert b.meta["convention"] == convention
    # envmap's grid: the same pixels; OpenEXR's: maketx averages the seam columns and
    # pole rows of the sample-border grid (equal up to the resampling: measured 9.5e-7
    # with OIIO 3.2; bound 1e-5, as maketx's averaging may round differently elsewhere)
    assert np.abs(a.pixels - b.pixels).max() <= (0.0 if convention == "envmap" else 1e-5)
    d = random_dirs(300, seed=4)
    ts = oiio.TextureSystem()
    opt = oiio.TextureOpt()
    step = 4 * np.pi / H  # a footprint of about 4 texels: MIP level ≈ 2
    got = []
    for v in d:
        t = np.cross(v, [0.3, 0.9, 0.1])
        t = step * t / np.linalg.norm(t)
        s = step * np.cross(v, t) / np.linalg.norm(np.cross(v, t))
        got.append(ts.environment(str(mip), opt, tuple(v), tuple(t), tuple(s), 3))
    # a filter over L = 1.5 + d returns about 1.5 + k d with k slightly below 1 (the
    # mean of d over the footprint: OIIO's filter and the MIP box filter); fit k, then
    # the residual must be small: a mirrored or turned level would give k ≈ 0 or < 0
    g = np.array(got) - 1.5
    k = float(np.sum(g * d) / np.sum(d * d))
    resid = np.abs(g - k * d)[np.abs(d[:, 1]) < 0.95].max()
    # measured at this footprint: k = 0.992 / 0.990, residual 5.2e-3 with texel centres,
    # 6.5e-2 with OpenEXR's sample-border grid, largest at the seam (−Z): in the
    # box-filtered levels of a sample-border image the first and last columns no longer
    # hold the same longitude, which OIIO's shared-border wrap assumes (docs/io.md:
    # prefer texel centres for MIP-mapped maps).  Bounds 1.3× the residuals
    tol = {"envmap": 0.007, "openexr": 0.085}[convention]
    assert 0.98 <= k <= 1.0 and resid <= tol
