"""A file's chromaticities name its colour space on read (issue 16): a Blender-style EXR
whose ``chromaticities`` attribute says Rec. 709 primaries with a D50 white is not
reported as ``lin_rec709``; the values are carried as stored and ``info`` says so.

Ground truth: the attribute written here with OpenImageIO, and the D50 white point
(0.3457, 0.3585) of CIE 15; the luminance weights are the Y row of the RGB→XYZ matrix of
those primaries, computed here by hand (SMPTE RP 177) rather than through envmap."""

from __future__ import annotations

import json

import numpy as np
import pytest

import envmap
from envmap.cli import main

D50_709 = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3457, 0.3585)


def _write(path, chroma=None):
    oiio = pytest.importorskip("OpenImageIO")
    spec = oiio.ImageSpec(16, 8, 3, "half")
    if chroma is not None:
        spec.attribute("chromaticities", oiio.TypeDesc("float[8]"), chroma)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), spec)
    px = np.zeros((8, 16, 3), np.float32)
    px[..., 1] = 1.0  # pure green: Y = the green weight
    out.write_image(px)
    out.close()


def _y_row(c) -> np.ndarray:
    """Y row of RGB→XYZ for chromaticities ``c`` (SMPTE RP 177, white Y = 1)."""
    xy = np.array(c).reshape(4, 2)
    xyz = np.column_stack([xy[:, 0] / xy[:, 1], np.ones(4), (1 - xy.sum(1)) / xy[:, 1]])
    s = np.linalg.solve(xyz[:3].T, xyz[3])
    return s  # Y of each primary's column is 1 × its scale


def test_chromaticities_name_the_space_and_are_carried(tmp_path, capsys):
    f = tmp_path / "blender.exr"
    _write(f, D50_709)
    em = envmap.load(f)
    assert em.colorspace == "custom"
    np.testing.assert_allclose(em.meta["chromaticities"], D50_709, atol=1e-6)  # float32
    np.testing.assert_array_equal(em.pixels[..., 1], 1.0)  # values as stored
    st = envmap.statistics(em, sun=False)
    # Y of pure green = the green primary's Y weight for these primaries and white
    # (measured 0.69773, the hand value; 0.71517 with a D65 white: the test tells the
    # two apart by 1.7e-2 against a 2e-4 bound, which covers the float32 chromaticities)
    assert st["luminance"]["max"] == pytest.approx(_y_row(D50_709)[1], abs=2e-4)
    assert main(["info", str(f), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["colorspace"] == "custom"
    assert info["chromaticities"][6:] == pytest.approx([0.3457, 0.3585], abs=1e-6)
    assert "dynamic_range_stops" not in info  # one name per quantity: dynamic_range.*
    assert main(["info", str(f)]) == 0
    assert "white 0.3457,0.3585: values as stored, not converted" in capsys.readouterr().out


def test_rec709_chromaticities_and_none_read_as_rec709(tmp_path):
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    _write(a, (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290))
    _write(b)
    assert envmap.load(a).colorspace == "lin_rec709"
    assert envmap.load(b).colorspace == "lin_rec709"
