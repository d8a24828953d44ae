"""What a cross or strip image means by default (issue 16): the faces as seen from the
centre, as the tools users exchange crosses with read and write them.

Two independent references:

* **cmft's formulas** (written out in tests/test_cmft_convention.py from its sources):
  a cmft lat-long (``vecFromLatLong``) and a cmft horizontal cross (``texelCoordToVec``
  per face, faces placed +Y above +Z; −X +Z +X −Z; −Y below, as ``imageCrossFromCubemap``
  and every cross tool places them) of the same environment must read, by default, as
  the same environment — cross and lat-long agree direction for direction.  Read with
  the literal ``gl`` convention (envmap's crosses before this issue) they do not.
* **Filament's cmgen** (Debian ``libfilament-tools``; skipped where it is not
  installed): ``cmgen --extract`` turns envmap's default cross into the same six faces
  as envmap's lat-long of the same map; the ``gl`` cross needs ``--no-mirror`` for that
  (measured 0.051 vs 1.998 on a direction-labelled map, values in [0.5, 2.5]).
"""

from __future__ import annotations

import glob
import shutil
import subprocess

import numpy as np
import pytest
from test_cmft_convention import cmft_texel_coord_to_vec, cmft_vec_from_lat_long

import envmap
from envmap import EnvMap
from envmap.hdr.formats import read_image, write_image

#: cmft's cross: face (cmft order +X −X +Y −Y +Z −Z) → cell (column, row)
CMFT_HCROSS = {0: (2, 1), 1: (0, 1), 2: (1, 0), 3: (1, 2), 4: (1, 1), 5: (3, 1)}


def _label(d: np.ndarray) -> np.ndarray:
    """A direction-labelled environment in cmft's frame (smooth: interpolation-friendly)."""
    return (1.5 + d).astype(np.float32)


def _cmft_files(tmp_path, n: int = 24, h: int = 48):
    """A cmft lat-long (2h × h) and hcross (4n × 3n) of :func:`_label`, by cmft's formulas."""
    j, i = np.mgrid[0:h, 0 : 2 * h]
    ll = _label(cmft_vec_from_lat_long((i + 0.5) / (2 * h), (j + 0.5) / h))
    cross = np.zeros((3 * n, 4 * n, 3), np.float32)
    y, x = np.mgrid[0:n, 0:n]
    uu, vv = 2 * (x + 0.5) / n - 1, 2 * (y + 0.5) / n - 1  # texel centres
    for f, (c, r) in CMFT_HCROSS.items():
        cross[r * n : (r + 1) * n, c * n : (c + 1) * n] = _label(cmft_texel_coord_to_vec(uu, vv, f))
    write_image(tmp_path / "cmft_ll.exr", ll)
    write_image(tmp_path / "cmft_cross.exr", cross)
    return tmp_path / "cmft_ll.exr", tmp_path / "cmft_cross.exr"


def _probe_dirs() -> np.ndarray:
    d = np.random.default_rng(5).normal(size=(400, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_cmft_cross_reads_like_cmft_latlong_by_default(tmp_path):
    ll_path, cross_path = _cmft_files(tmp_path)
    d = _probe_dirs()
    ll = envmap.sample(envmap.load(ll_path), d)
    cross = envmap.sample(envmap.load(cross_path), d)
    # bilinear reads of a linear label at 24² faces / 96×48: measured max 0.035;
    # bound 0.06 (the label spans 2.0: a mirrored or turned face is off by ~1)
    assert np.abs(cross - ll).max() < 0.06
    mirrored = envmap.sample(envmap.load(cross_path, convention="gl"), d)
    assert np.abs(mirrored - ll).max() > 1.0  # the literal reading is the mirror image


def test_default_cross_is_the_lat_longs_orientation():
    """The cross's middle face is +Z with −X to its right (the lat-long's centre u = ½
    with −X at u = ¾): a direction-labelled cube placed by default shows, at the middle
    of cell (2, 1), the direction −X, and left of the middle cell's centre +x > 0."""
    n = 8
    cube = envmap.convert(EnvMap(_label(envmap.projections.get("latlong").texel_dirs(
        (32, 64))[0]), "latlong"), "cubemap", size=n, filter="bilinear")  # fmt: skip
    img = envmap.layouts.faces_to_image(cube.pixels, "hcross") - 1.5
    centre = img[n + n // 2, 2 * n + n // 2]
    assert centre[0] < -0.9  # −X right of +Z
    mid = img[n : 2 * n, n : 2 * n]
    assert mid[n // 2, n // 2, 2] > 0.9 and mid[n // 2, 0, 0] > 0  # +Z, +X on its left


cmgen = shutil.which("cmgen")


@pytest.mark.skipif(cmgen is None, reason="cmgen (libfilament-tools) not installed")
@pytest.mark.parametrize("layout", ["hcross", "vcross"])
def test_cmgen_reads_the_default_cross_like_the_latlong(layout, tmp_path):
    d = envmap.projections.get("latlong").texel_dirs((64, 128))[0]
    ll = EnvMap(_label(d), "latlong")
    cube = envmap.convert(ll, "cubemap", size=32, filter="bilinear")
    envmap.save(ll, tmp_path / "ll.exr")
    envmap.save(cube, tmp_path / "x.exr", layout=layout)
    envmap.save(cube, tmp_path / "g.exr", layout=layout, convention="gl")

    def faces(src: str, *extra: str) -> np.ndarray:
        out = tmp_path / f"{src}{len(extra)}"
        subprocess.run([cmgen, "-q", "--size=16", "-f", "exr", f"--extract={out}", *extra,
                        str(tmp_path / f"{src}.exr")], check=True, timeout=60)  # fmt: skip
        return np.stack([read_image(glob.glob(f"{out}/**/{n}.exr", recursive=True)[0])[0]
                         for n in ("px", "nx", "py", "ny", "pz", "nz")])  # fmt: skip

    ref = faces("ll")
    # cmgen's resampling of a linear label: measured 0.051 (default cross), 0.048–0.05
    # (gl cross with --no-mirror); bound 0.1, while a mirrored reading is off by 2.0
    assert np.abs(faces("x") - ref).max() < 0.1
    assert np.abs(faces("g") - ref).max() > 1.0
    assert np.abs(faces("g", "--no-mirror") - ref).max() < 0.1
    # and cmgen's face files are envmap's faces as stored (the gl view of 'faces')
    # (2 × 2 texel means of the 32² faces at cmgen's 16²: measured ≤ 0.04; bound 0.1)
    mean = cube.pixels[..., :3].reshape(6, 16, 2, 16, 2, 3).mean(axis=(2, 4))
    assert np.abs(ref[..., :3] - mean).max() < 0.1


def test_a_cross_written_before_cube_views_reads_as_literal_faces(tmp_path):
    """Files envmap wrote before this change carry convention 'envmap' and no
    ``cube_view``: their layout images hold the faces literally, so they read as ``gl``;
    files written now record ``cube_view = inside`` and read back unchanged."""
    oiio = pytest.importorskip("OpenImageIO")
    faces = np.random.default_rng(0).random((6, 4, 4, 3)).astype(np.float32)
    img = envmap.layouts.faces_to_image(faces, "hcross", view="gl")  # the old placement
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], 3, "float")
    for k, v in (("projection", "cubemap"), ("layout", "hcross"), ("convention", "envmap")):
        spec.attribute(f"envmap:{k}", v)
    out = oiio.ImageOutput.create(str(tmp_path / "old.exr"))
    out.open(str(tmp_path / "old.exr"), spec)
    out.write_image(img)
    out.close()
    np.testing.assert_array_equal(envmap.load(tmp_path / "old.exr").pixels, faces)
    envmap.save(EnvMap(faces, "cubemap"), tmp_path / "new.exr", layout="hcross")
    np.testing.assert_array_equal(envmap.load(tmp_path / "new.exr").pixels, faces)
    assert not np.array_equal(read_image(tmp_path / "new.exr")[0], img)  # not literal
