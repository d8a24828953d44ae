"""Image and environment-map I/O: formats, metadata, atomic writes, errors."""

from __future__ import annotations

import dataclasses
import glob
import json
import os

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import pytest

from envmap.envmap import EnvMap
from envmap.errors import InputFileError, OutputFileError, UsageError
from envmap.hdr import io
from envmap.metrics import srgb_encode

# the real CC0 probes ship with the tests (tests/data/probes, see its README)
PROBES_DIR = os.path.join(os.path.dirname(__file__), "data", "probes")
# named, not globbed: a missing file fails its parametrised tests instead of emptying them
PROBES = [os.path.join(PROBES_DIR, f"{n}.exr") for n in ("apartment", "dawn", "esplanade")]


def test_real_probes_are_there():
    """Guard: the shipped probes are exactly these three files."""
    assert sorted(glob.glob(os.path.join(PROBES_DIR, "*.exr"))) == PROBES


# tolerances of the stored sample types
HALF_REL = 2**-11  # 11-bit mantissa: ≤ 2^-11 ≈ 4.9e-4 relative (closed form; measured 4.7e-4)
# shared exponent, 8-bit mantissas (truncated): ≤ 2^-7 of the pixel's largest channel
# (closed form; measured 7.7e-3)
RGBE_REL = 2**-7
U8_ABS = 0.0046  # half a code step (1/510) × the largest slope of the sRGB decode (≈ 2.28)
U16_ABS = 2e-5  # the same for 16 bits
JPEG_ABS = 0.04  # lossy (quality 98, 4:4:4): measured 0.031 on smooth(32, 64)


def smooth(h: int = 16, w: int = 32, c: int = 3, lo: float = 0.05, hi: float = 0.95):
    """A smooth image with values in [lo, hi] (and a different ramp per channel)."""
    y, x = np.mgrid[0:h, 0:w]
    chans = [
        (np.sin(x / w * 2 * np.pi + k) * np.cos(y / h * np.pi * (k + 1)) + 1) / 2 for k in range(c)
    ]
    return (lo + (hi - lo) * np.stack(chans, -1)).astype(np.float32)


def hdr_noise(h: int = 16, w: int = 32, c: int = 3, seed: int = 0):
    return (np.random.default_rng(seed).random((h, w, c)) * 100).astype(np.float32)


def files(d) -> list[str]:
    return sorted(os.listdir(d))


# -------------------------------------------------------------------------------------
# pixel-level round trips
# -------------------------------------------------------------------------------------
@pytest.mark.parametrize("c", [1, 2, 3, 4, 5])
def test_float_exr_exact(tmp_path, c):
    px = hdr_noise(c=c)
    io.write_image(tmp_path / "a.exr", px)
    back, _ = io.read_image(tmp_path / "a.exr")
    assert back.dtype == np.float32 and back.shape == px.shape
    assert np.array_equal(back, px)


def test_half_exr(tmp_path):
    px = hdr_noise() + 0.01
    io.write_image(tmp_path / "a.exr", px, dtype="half")
    back, _ = io.read_image(tmp_path / "a.exr")
    assert np.max(np.abs(back - px) / px) <= HALF_REL
    with OpenEXR.File(str(tmp_path / "a.exr")) as f:
        assert f.channels()["RGB"].pixels.dtype == np.float16


def test_radiance_hdr(tmp_path):
    px = hdr_noise() + 0.01
    io.write_image(tmp_path / "a.hdr", px)
    back, _ = io.read_image(tmp_path / "a.hdr")
    assert np.max(np.abs(back - px) / px.max(axis=-1, keepdims=True)) <= RGBE_REL


@pytest.mark.parametrize("c", [1, 3])
def test_pfm_exact_and_bottom_to_top(tmp_path, c):
    px = hdr_noise(5, 7, c)
    io.write_image(tmp_path / "a.pfm", px)
    back, _ = io.read_image(tmp_path / "a.pfm")
    assert np.array_equal(back, px)
    raw = (tmp_path / "a.pfm").read_bytes()
    head = f"{'PF' if c == 3 else 'Pf'}\n7 5\n-1.0\n".encode()
    assert raw.startswith(head)
    stored = np.frombuffer(raw[len(head) :], "<f4").reshape(5, 7, c)
    assert np.array_equal(stored[0], px[-1])  # the first stored row is the bottom row


def test_pfm_big_endian_from_another_writer(tmp_path):
    px = hdr_noise(3, 4)
    p = tmp_path / "be.pfm"
    p.write_bytes(b"PF\n4 3\n1.0\n" + px[::-1].astype(">f4").tobytes())
    back, _ = io.read_image(p)
    assert np.array_equal(back, px)


def test_float_tiff_exact(tmp_path):
    px = hdr_noise(c=4)
    io.write_image(tmp_path / "a.tif", px)
    back, _ = io.read_image(tmp_path / "a.tif")
    assert np.array_equal(back, px)


@pytest.mark.parametrize(("dtype", "tol"), [("uint8", U8_ABS), ("uint16", U16_ABS)])
def test_png_through_srgb(tmp_path, dtype, tol):
    px = smooth()
    io.write_image(tmp_path / "a.png", px, dtype=dtype)
    back, _ = io.read_image(tmp_path / "a.png")
    assert np.max(np.abs(back - px)) <= tol
    inp = oiio.ImageInput.open(str(tmp_path / "a.png"))
    assert str(inp.spec().format) == dtype
    inp.close()


def test_png_codes_are_srgb_encoded_and_clipped(tmp_path):
    px = np.array([[[0.5, 2.0, -1.0]]], dtype=np.float32)
    io.write_image(tmp_path / "a.png", px)
    inp = oiio.ImageInput.open(str(tmp_path / "a.png"))
    codes = inp.read_image("uint8")
    inp.close()
    assert codes.ravel().tolist() == [round(float(srgb_encode(0.5)) * 255), 255, 0]


def test_png_alpha_stays_linear(tmp_path):
    px = np.full((2, 2, 4), 0.5, dtype=np.float32)
    io.write_image(tmp_path / "a.png", px)
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # the codes as stored in the file
    inp = oiio.ImageInput.open(str(tmp_path / "a.png"), config)
    codes = inp.read_image("uint8")
    inp.close()
    assert codes[0, 0].tolist() == [188, 188, 188, 128]
    back, _ = io.read_image(tmp_path / "a.png")
    assert np.max(np.abs(back - px)) <= U8_ABS


def test_jpeg_through_srgb(tmp_path):
    px = smooth(32, 64)
    io.write_image(tmp_path / "a.jpg", px)
    back, _ = io.read_image(tmp_path / "a.jpg")
    assert np.max(np.abs(back - px)) <= JPEG_ABS


def test_format_and_dtype_validation(tmp_path):
    with pytest.raises(UsageError, match="unknown image format"):
        io.write_image(tmp_path / "a.xyz", smooth())
    with pytest.raises(UsageError, match="uint8"):
        io.write_image(tmp_path / "a.png", smooth(), dtype="half")
    with pytest.raises(UsageError, match="3 channels"):
        io.write_image(tmp_path / "a.hdr", smooth(c=4))
    with pytest.raises(UsageError, match="sample type"):
        io.write_image(tmp_path / "a.exr", smooth(), dtype="double")
    assert files(tmp_path) == []


# -------------------------------------------------------------------------------------
# atomic writes and overwrite rules
# -------------------------------------------------------------------------------------
def test_failing_oiio_write_leaves_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(oiio.ImageOutput, "write_image", lambda self, *a, **k: False)
    with pytest.raises(OutputFileError, match=r"a\.tif: cannot write") as ei:
        io.write_image(tmp_path / "a.tif", smooth())
    assert "tmp-" not in str(ei.value)
    assert files(tmp_path) == []


def test_failing_exr_write_mid_way_leaves_nothing(tmp_path, monkeypatch):
    def half_written(self, path):
        with open(path, "wb") as f:
            f.write(b"v/1\x01 partial")
        raise RuntimeError("disk full")

    monkeypatch.setattr(OpenEXR.File, "write", half_written)
    with pytest.raises(OutputFileError, match="disk full"):
        io.write_image(tmp_path / "a.exr", smooth())
    assert files(tmp_path) == []


def test_failed_face_set_writes_no_face(tmp_path, monkeypatch):
    """Six faces go in together: when the fourth fails, none of them appears."""
    fmt = io.FORMATS.get("pfm")
    calls = []

    def flaky(path, *args):
        calls.append(path)
        if len(calls) == 4:
            raise OSError("no space left on device")
        fmt.writer(path, *args)

    monkeypatch.setitem(io.FORMATS._items, "pfm", dataclasses.replace(fmt, writer=flaky))
    cube = EnvMap(hdr_noise(6 * 4, 4).reshape(6, 4, 4, 3), "cubemap")
    with pytest.raises(OutputFileError, match="no space"):
        io.save(cube, tmp_path / "sky_{face}.pfm")
    assert len(calls) == 4
    assert files(tmp_path) == []


def test_existing_output_needs_force(tmp_path):
    p = tmp_path / "a.exr"
    io.write_image(p, smooth())
    with pytest.raises(OutputFileError, match="--force"):
        io.write_image(p, smooth() * 2)
    assert np.array_equal(io.read_image(p)[0], smooth())
    io.write_image(p, smooth() * 2, force=True)
    assert np.array_equal(io.read_image(p)[0], smooth() * 2)
    assert files(tmp_path) == ["a.exr"]


def test_never_overwrite_an_input(tmp_path):
    p = tmp_path / "in.exr"
    io.write_image(p, smooth())
    em = io.load(p, "latlong")
    with pytest.raises(OutputFileError, match="input"):
        io.save(em, p, force=True, input_paths=[p])
    os.symlink(p, tmp_path / "alias.exr")  # another name of the same file
    with pytest.raises(OutputFileError, match="input"):
        io.save(em, tmp_path / "alias.exr", force=True, input_paths=[str(p)])
    other = tmp_path / "sub" / ".." / "in.exr"
    (tmp_path / "sub").mkdir()
    with pytest.raises(OutputFileError, match="input"):
        io.save(em, other, force=True, input_paths=[p])
    assert np.array_equal(io.read_image(p)[0], smooth())


def test_missing_output_directory(tmp_path):
    with pytest.raises(OutputFileError, match="does not exist"):
        io.write_image(tmp_path / "nope" / "a.exr", smooth())


# -------------------------------------------------------------------------------------
# bad inputs
# -------------------------------------------------------------------------------------
def _bad_files(tmp_path):
    io.write_image(tmp_path / "good.exr", hdr_noise(64, 128))
    data = (tmp_path / "good.exr").read_bytes()
    (tmp_path / "truncated.exr").write_bytes(data[: len(data) // 2])
    (tmp_path / "empty.exr").write_bytes(b"")
    (tmp_path / "garbage.exr").write_bytes(b"this is not an image\n" * 20)
    (tmp_path / "garbage.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    io.write_image(tmp_path / "good.pfm", hdr_noise(64, 128))
    data = (tmp_path / "good.pfm").read_bytes()
    (tmp_path / "truncated.pfm").write_bytes(data[: len(data) // 2])
    return [
        "missing.exr",
        "truncated.exr",
        "empty.exr",
        "garbage.exr",
        "garbage.png",
        "truncated.pfm",
    ]


def test_bad_inputs_give_one_line_input_file_errors(tmp_path):
    for name in _bad_files(tmp_path):
        for fn in (io.read_image, io.load):
            with pytest.raises(InputFileError) as ei:
                fn(tmp_path / name)
            msg = str(ei.value)
            assert name in msg and "\n" not in msg, msg


def test_square_image_needs_a_projection(tmp_path):
    io.write_image(tmp_path / "ball.exr", smooth(16, 16))
    with pytest.raises(UsageError, match="--from") as ei:
        io.load(tmp_path / "ball.exr")
    for name in ("mirror_ball", "angular", "octahedral"):
        assert name in str(ei.value)
    assert io.load(tmp_path / "ball.exr", "mirror_ball").projection.name == "mirror_ball"


def test_wrong_aspect_for_the_stated_projection(tmp_path):
    io.write_image(tmp_path / "ll.exr", smooth(16, 32))
    with pytest.raises(InputFileError, match="ll.exr.*mirror_ball"):
        io.load(tmp_path / "ll.exr", "mirror_ball")
    with pytest.raises(InputFileError, match="ll.exr"):
        io.load(tmp_path / "ll.exr", "cubemap", layout="hcross")
    with pytest.raises(InputFileError, match="not a cube layout"):
        io.load(tmp_path / "ll.exr", "cubemap")


def test_max_pixels_refused_before_reading(tmp_path, monkeypatch):
    io.write_image(tmp_path / "a.exr", smooth(16, 32))

    def no_pixels(*a, **k):
        raise AssertionError("pixels were read")

    monkeypatch.setattr(oiio.ImageInput, "read_image", no_pixels)
    with pytest.raises(InputFileError, match="max_pixels"):
        io.load(tmp_path / "a.exr", max_pixels=16 * 32 - 1)
    # a PFM header that declares 10^10 pixels over a few bytes: refused, not truncated
    (tmp_path / "huge.pfm").write_bytes(b"PF\n100000 100000\n-1.0\n" + b"\0" * 12)
    with pytest.raises(InputFileError, match="max_pixels"):
        io.read_image(tmp_path / "huge.pfm")


def test_unknown_load_option():
    with pytest.raises(UsageError, match="projeciton"):
        io.load("x.exr", projeciton="latlong")


# -------------------------------------------------------------------------------------
# projection inference, metadata, layouts
# -------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", PROBES, ids=[os.path.basename(p) for p in PROBES])
def test_real_probes_load_as_latlong(path):
    em = io.load(path)
    assert em.projection.name == "latlong"
    assert em.shape == (256, 512) and em.channels == 3
    assert em.meta["convention"] == "envmap" and em.meta["source"] == path
    assert np.all(np.isfinite(em.pixels))


def test_shape_rules(tmp_path):
    cases = {
        "ll.exr": ((16, 32), "latlong", None),
        "hc.exr": ((24, 32), "cubemap", "hcross"),
        "vc.exr": ((32, 24), "cubemap", "vcross"),
        "hs.exr": ((8, 48), "cubemap", "hstrip"),
        "vs.exr": ((48, 8), "cubemap", "vstrip"),
    }
    for name, (shape, proj, layout) in cases.items():
        io.write_image(tmp_path / name, smooth(*shape))
        em = io.load(tmp_path / name)
        assert em.projection.name == proj, name
        assert em.meta.get("layout") == layout, name
    io.write_image(tmp_path / "odd.exr", smooth(10, 33))
    with pytest.raises(UsageError, match="cannot infer"):
        io.load(tmp_path / "odd.exr")


def test_stated_projection_beats_the_shape_rule(tmp_path):
    """2:1 is lat-long by shape, but also the dual paraboloid's shape."""
    io.write_image(tmp_path / "dp.exr", smooth(16, 32))
    assert io.load(tmp_path / "dp.exr").projection.name == "latlong"
    em = io.load(tmp_path / "dp.exr", "dual_paraboloid")
    assert em.projection.name == "dual_paraboloid"
    io.save(em, tmp_path / "dp2.exr")
    assert io.load(tmp_path / "dp2.exr").projection.name == "dual_paraboloid"  # metadata


META = {
    "world_from_probe": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
    "provenance": ("made", "rotated"),
    "colorspace": "lin_rec709",
    "scale": 2.5,
}
FORMATS = [
    ("exr", 0.0),
    ("tif", 0.0),
    ("pfm", 0.0),
    ("hdr", RGBE_REL),
    ("png", U8_ABS),
    ("jpg", JPEG_ABS),
]


@pytest.mark.parametrize(("ext", "tol"), FORMATS)
def test_metadata_round_trip(tmp_path, ext, tol):
    em = EnvMap(smooth(16, 16), "octahedral", META)  # square: needs the metadata back
    written = io.save(em, tmp_path / f"o.{ext}")
    back = io.load(tmp_path / f"o.{ext}")
    assert back.projection.name == "octahedral"
    for k in META:
        assert back.meta[k] == em.meta[k], k
    assert np.max(np.abs(back.pixels - em.pixels)) <= tol
    sidecar = tmp_path / f"o.{ext}.envmap.json"
    assert (str(sidecar) in written) == (ext in ("pfm", "hdr", "png", "jpg"))
    if sidecar.exists():
        assert json.loads(sidecar.read_text())["envmap"]["projection"] == "octahedral"
    assert sorted(os.path.basename(w) for w in written) == files(tmp_path)


def test_exr_attributes_written(tmp_path):
    em = EnvMap(smooth(16, 32), "latlong", META)
    io.save(em, tmp_path / "a.exr")
    with OpenEXR.File(str(tmp_path / "a.exr")) as f:
        h = dict(f.header())
    assert h["envmap:projection"] == "latlong"
    assert h["envmap:convention"] == "envmap"
    assert h["oiio:updirection"] == "y"
    assert np.allclose(h["envmap:world_from_probe"], META["world_from_probe"].ravel())
    assert json.loads(h["envmap:provenance"]) == ["made", "rotated"]
    assert "envmap" not in h  # the OpenEXR envmap attribute belongs to convention openexr


@pytest.mark.parametrize("ext", ["exr", "hdr", "pfm", "png", "tif"])
@pytest.mark.parametrize("layout", ["hstrip", "vstrip", "hcross", "vcross"])
def test_cube_layouts_in_every_format(tmp_path, ext, layout):
    n = 4
    cube = EnvMap(smooth(6 * n, n).reshape(6, n, n, 3), "cubemap")
    io.save(cube, tmp_path / f"c.{ext}", layout=layout)
    img, _ = io.read_image(tmp_path / f"c.{ext}")
    rows, cols = {"hstrip": (1, 6), "vstrip": (6, 1), "hcross": (3, 4), "vcross": (4, 3)}[layout]
    assert img.shape[:2] == (rows * n, cols * n)
    back = io.load(tmp_path / f"c.{ext}")
    assert back.meta["layout"] == layout
    tol = {"exr": 0, "pfm": 0, "tif": 0, "hdr": 0.004, "png": U8_ABS}[ext]
    assert np.max(np.abs(back.pixels - cube.pixels)) <= tol


def test_hstrip_is_exactly_the_faces(tmp_path):
    n = 8
    faces = hdr_noise(6 * n, n).reshape(6, n, n, 3)
    io.save(EnvMap(faces, "cubemap"), tmp_path / "s.exr")  # hstrip is the default
    img, _ = io.read_image(tmp_path / "s.exr")
    assert img.shape == (n, 6 * n, 3)
    # the view from the centre (docs/conventions.md §2.2.1): slots +X −X +Y −Y +Z −Z hold
    # faces −X +X +Y −Y +Z −Z, each flipped left↔right
    for slot, f in enumerate((1, 0, 2, 3, 4, 5)):
        assert np.array_equal(img[:, slot * n : (slot + 1) * n], faces[f][:, ::-1])
    io.save(EnvMap(faces, "cubemap"), tmp_path / "g.exr", convention="gl")  # literal
    img, _ = io.read_image(tmp_path / "g.exr")
    for f in range(6):
        assert np.array_equal(img[:, f * n : (f + 1) * n], faces[f])
    assert np.array_equal(io.load(tmp_path / "g.exr").pixels, faces)  # its metadata says gl


def test_faces_pattern(tmp_path):
    n = 4
    cube = EnvMap(hdr_noise(6 * n, n).reshape(6, n, n, 3), "cubemap", {"provenance": ["x"]})
    written = io.save(cube, tmp_path / "sky_{face}.exr")
    assert sorted(os.path.basename(w) for w in written) == sorted(
        f"sky_{f}.exr" for f in ("px", "nx", "py", "ny", "pz", "nz")
    )
    back = io.load(tmp_path / "sky_{face}.exr")
    assert back.meta["layout"] == "faces" and back.meta["provenance"] == ("x",)
    assert np.array_equal(back.pixels, cube.pixels)
    # inside view: file nz is face −Z flipped left↔right, file px face −X flipped
    assert np.array_equal(io.read_image(tmp_path / "sky_nz.exr")[0], cube.pixels[5][:, ::-1])
    assert np.array_equal(io.read_image(tmp_path / "sky_px.exr")[0], cube.pixels[1][:, ::-1])
    os.remove(tmp_path / "sky_py.exr")
    with pytest.raises(InputFileError, match="sky_py.exr"):
        io.load(tmp_path / "sky_{face}.exr")
    with pytest.raises(UsageError, match="face"):
        io.save(cube, tmp_path / "one.exr", layout="faces")
    with pytest.raises(UsageError, match="layout"):
        io.save(EnvMap(smooth(), "latlong"), tmp_path / "ll.exr", layout="hcross")


def test_bad_sidecar(tmp_path):
    io.write_image(tmp_path / "a.hdr", smooth(16, 32))
    (tmp_path / "a.hdr.envmap.json").write_text("{not json")
    with pytest.raises(InputFileError, match="a.hdr.envmap.json"):
        io.load(tmp_path / "a.hdr")


# -------------------------------------------------------------------------------------
# conventions at I/O time
# -------------------------------------------------------------------------------------
def test_save_openexr_writes_the_envmap_attribute(tmp_path):
    em = EnvMap(smooth(16, 32), "latlong")
    io.save(em, tmp_path / "ll.exr", convention="openexr")
    cube = EnvMap(smooth(6 * 4, 4).reshape(6, 4, 4, 3), "cubemap")
    io.save(cube, tmp_path / "cube.exr", convention="openexr")
    with OpenEXR.File(str(tmp_path / "ll.exr")) as f:
        assert f.header()["envmap"] == OpenEXR.ENVMAP_LATLONG
    with OpenEXR.File(str(tmp_path / "cube.exr")) as f:
        assert f.header()["envmap"] == OpenEXR.ENVMAP_CUBE
        assert f.header()["dataWindow"][1].tolist() == [3, 23]  # N × 6N, faces stacked
    assert io.load(tmp_path / "cube.exr").meta["convention"] == "openexr"
    with pytest.raises(UsageError, match="vstrip"):
        io.save(cube, tmp_path / "x.exr", convention="openexr", layout="hcross")


def _write_foreign_exr(path, pixels, **header):
    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage, **header}
    with OpenEXR.File(hdr, {"RGB": np.ascontiguousarray(pixels, dtype=np.float32)}) as f:
        f.write(str(path))


def test_file_with_the_envmap_attribute_is_read_as_openexr(tmp_path):
    """No envmap metadata, but OpenEXR's envmap attribute: sample-border lat-long."""
    from test_conventions import openexr_cube_dirs, openexr_latlong_dirs

    h = 16
    _write_foreign_exr(
        tmp_path / "ll.exr", openexr_latlong_dirs(h, 2 * h), envmap=OpenEXR.ENVMAP_LATLONG
    )
    em = io.load(tmp_path / "ll.exr")
    assert em.projection.name == "latlong" and em.meta["convention"] == "openexr"
    want = em.directions()
    cos = np.sum(em.pixels * want, -1) / np.linalg.norm(em.pixels, axis=-1)
    # texel is 11.25°; measured 0.017° (float32 pixels: acos resolution ~0.02°)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.05
    # the same pixels without the attribute are taken as texel-centre envmap pixels
    _write_foreign_exr(tmp_path / "plain.exr", openexr_latlong_dirs(h, 2 * h))
    assert io.load(tmp_path / "plain.exr").meta["convention"] == "envmap"

    n = 8
    _write_foreign_exr(
        tmp_path / "cube.exr", openexr_cube_dirs(n).reshape(6 * n, n, 3), envmap=OpenEXR.ENVMAP_CUBE
    )
    cube = io.load(tmp_path / "cube.exr")
    assert cube.projection.name == "cubemap" and cube.meta["layout"] == "vstrip"
    cos = np.sum(cube.pixels * cube.directions(), -1) / np.linalg.norm(cube.pixels, axis=-1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.25  # measured 0.184°


def test_sampleborder_attribute_is_honoured(tmp_path):
    from test_conventions import openexr_latlong_dirs

    h = 16
    _write_foreign_exr(
        tmp_path / "sb.exr", openexr_latlong_dirs(h, 2 * h), **{"oiio:sampleborder": 1}
    )
    em = io.load(tmp_path / "sb.exr")
    assert em.meta["convention"] == "oiio"
    cos = np.sum(em.pixels * em.directions(), -1) / np.linalg.norm(em.pixels, axis=-1)
    # measured 0.017° (float32 acos resolution)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.05
    # envmap's own metadata wins over the file's attributes
    assert io.load(tmp_path / "sb.exr", convention="envmap").meta["convention"] == "envmap"


@pytest.mark.parametrize("convention", ["blender", "lh", "mitsuba", "openexr"])
def test_convention_round_trip_through_a_file(tmp_path, convention):
    from test_conventions import RESAMPLED_MAX, smooth_map

    em = smooth_map("latlong", (32, 64)).with_meta(provenance=["p"])
    io.save(em, tmp_path / "a.exr", convention=convention)
    back = io.load(tmp_path / "a.exr")  # the convention comes back from the metadata
    assert back.meta["convention"] == convention
    tol = 0.0 if convention in ("blender", "lh") else RESAMPLED_MAX
    assert np.max(np.abs(back.pixels - em.pixels)) <= tol


def test_z_up_latlong_is_refused_unless_a_convention_is_stated(tmp_path):
    _write_foreign_exr(tmp_path / "z.exr", smooth(16, 32), **{"oiio:updirection": "z"})
    with pytest.raises(InputFileError, match="updirection=z"):
        io.load(tmp_path / "z.exr")
    assert io.load(tmp_path / "z.exr", convention="envmap").shape == (16, 32)
