"""File formats in depth: sample types and tolerances, EXR compressions, channel
selection, multi-part and MIP-mapped EXR, metadata per format, read-only reading."""

from __future__ import annotations

import json
import os

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import pytest

import envmap
from envmap import projections
from envmap.cli import main
from envmap.envmap import EnvMap
from envmap.errors import InputFileError, UsageError
from envmap.hdr import io
from envmap.hdr.exr import EXR_COMPRESSIONS

H, W = 16, 32


def smooth(h: int = H, w: int = W, c: int = 3) -> np.ndarray:
    """Positive values 0.05 … 20 varying smoothly (HDR range, no zeros)."""
    d = projections.get("latlong").texel_dirs((h, w))[0]
    base = np.exp(1.5 * d[..., :1] + 0.8 * d[..., 1:2] - 0.5 * d[..., 2:3])
    return (base * np.linspace(1.0, 2.0, c)).astype(np.float32)


def rel_err(a: np.ndarray, b: np.ndarray, per_pixel: bool = False) -> float:
    """Largest |a − b| / |b|; ``per_pixel``: relative to the pixel's largest channel."""
    ref = np.abs(b).max(axis=-1, keepdims=True) if per_pixel else np.abs(b)
    return float(np.max(np.abs(a - b) / ref))


# -------------------------------------------------------------------------------------
# sample types: float exact, half ≤ 1e-3 relative, RGBE ≤ 1 %
# -------------------------------------------------------------------------------------
# half has an 11-bit significand: rounding ≤ 2^-11 = 4.9e-4 relative (the closed-form
# bound, asserted; measured 4.68e-4)
HALF_REL = 2**-11
# RGBE: one shared exponent, 8-bit mantissas: a step is ≤ 2^-7 = 0.78 % of the pixel's
# largest channel (closed form, asserted; measured 0.762 %; relative to a smaller
# channel it can be more: measured 1.5 % here)
RGBE_REL = 2**-7
ROUND_TRIPS = [
    ("exr", "float", 0.0),
    ("exr", "half", HALF_REL),
    ("tif", "float", 0.0),
    ("tif", "half", HALF_REL),
    ("pfm", "float", 0.0),
    ("hdr", "float", RGBE_REL),
]


@pytest.mark.parametrize(("ext", "dtype", "tol"), ROUND_TRIPS)
def test_round_trip_tolerances(tmp_path, ext, dtype, tol):
    px = smooth()
    path = tmp_path / f"a.{ext}"
    io.write_image(path, px, dtype=dtype)
    back, _ = io.read_image(path)
    assert back.dtype == np.float32 and back.shape == px.shape
    assert rel_err(back, px, per_pixel=ext == "hdr") <= tol
    if tol == 0.0:
        assert back.tobytes() == px.tobytes()


def test_rgbe_error_is_relative_to_the_largest_channel(tmp_path):
    """RGBE shares one exponent: a small channel next to a large one loses precision
    relative to itself but stays within 1 % of the pixel's largest channel."""
    px = np.array([[[100.0, 1.0, 0.5]]], np.float32).repeat(4, 0).repeat(8, 1)
    io.write_image(tmp_path / "r.hdr", px)
    back, _ = io.read_image(tmp_path / "r.hdr")
    assert np.max(np.abs(back - px)) <= RGBE_REL * 100.0


def test_exr_uint_channels_keep_integer_values(tmp_path):
    ints = np.arange(H * W * 3, dtype=np.uint32).reshape(H, W, 3) * 1000
    with OpenEXR.File(
        {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
        {c: np.ascontiguousarray(ints[..., i]) for i, c in enumerate("RGB")},
    ) as f:
        f.write(str(tmp_path / "u.exr"))
    back, attrs = io.read_image(tmp_path / "u.exr")
    assert np.array_equal(back, ints.astype(np.float32))  # < 2^24: exact in float32
    assert attrs["_envmap_file_dtype"] == "uint"
    io.write_image(tmp_path / "w.exr", back + 0.4, dtype="uint32")  # rounds to integers
    with OpenEXR.File(str(tmp_path / "w.exr")) as f:
        stored = f.channels()["RGB"].pixels
    assert stored.dtype == np.uint32 and np.array_equal(stored, ints)


# -------------------------------------------------------------------------------------
# EXR compressions
# -------------------------------------------------------------------------------------
LOSSLESS = ("zip", "none", "rle", "zips", "piz", "zstd", "htj2k256", "htj2k32")
# lossy codecs on the smooth test image (measured with OpenEXR 3.5): pxr24 rounds float
# to 24 bits (2^-16 relative, the closed-form bound; measured 1.46e-5); b44/b44a act on
# half channels only (measured 1.46e-2, bound 1.9e-2); dwaa/dwab quantise DCT
# coefficients (measured 1.39e-2, bound 1.8e-2); lj2k was exact on this image (bound
# one half-float rounding, 2^-11, should a codec version round differently).
LOSSY = {"pxr24": ("float", 2**-16), "b44": ("half", 0.019), "b44a": ("half", 0.019)}
LOSSY.update({"dwaa": ("half", 0.018), "dwab": ("half", 0.018), "lj2k": ("half", 2**-11)})


def test_every_compression_is_listed():
    assert set(EXR_COMPRESSIONS) == set(LOSSLESS) | set(LOSSY)


@pytest.mark.parametrize("comp", EXR_COMPRESSIONS)
def test_exr_compressions(tmp_path, comp):
    px = smooth()
    path = tmp_path / f"{comp}.exr"
    dtype, tol = LOSSY.get(comp, ("float", 0.0))
    envmap.save(EnvMap(px, "latlong"), path, compression=comp, dtype=dtype)
    back = envmap.load(path)
    _, attrs = io.read_image(path)
    assert attrs["compression"] == comp
    ref = px.astype(np.float16).astype(np.float32) if dtype == "half" else px
    assert rel_err(back.pixels, ref) <= tol
    if tol == 0.0:
        assert back.pixels.tobytes() == px.tobytes()


def test_bad_compression_names(tmp_path):
    with pytest.raises(UsageError, match="exr files have no 'jpeg' compression"):
        envmap.save(EnvMap(smooth(), "latlong"), tmp_path / "a.exr", compression="jpeg")
    with pytest.raises(UsageError, match="hdr files have no 'zip' compression"):
        envmap.save(EnvMap(smooth(), "latlong"), tmp_path / "a.hdr", compression="zip")
    io.write_image(tmp_path / "t.tif", smooth(), compression="lzw")
    assert io.read_image(tmp_path / "t.tif")[1]["compression"] == "lzw"


# -------------------------------------------------------------------------------------
# channel names and selection
# -------------------------------------------------------------------------------------
def write_channels(path, chans: dict[str, np.ndarray]) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {k: np.ascontiguousarray(v) for k, v in chans.items()}) as f:
        f.write(str(path))


def planes(px: np.ndarray, names: str, prefix: str = "") -> dict[str, np.ndarray]:
    return {f"{prefix}{n}": np.ascontiguousarray(px[..., i]) for i, n in enumerate(names)}


def test_rgb_chosen_among_other_channels(tmp_path):
    px = smooth(c=4)
    write_channels(tmp_path / "z.exr", {**planes(px, "RGBA"), "Z": px[..., 0] * 7})
    em = envmap.load(tmp_path / "z.exr")
    assert em.channels == 4 and np.array_equal(em.pixels, px)  # R G B A, Z left out


def test_single_rgb_layer_is_chosen(tmp_path):
    px = smooth()
    chans = {**planes(px, "RGB", "diffuse."), "depth.Z": px[..., 0], "mask": px[..., 1]}
    write_channels(tmp_path / "l.exr", chans)
    em = envmap.load(tmp_path / "l.exr")
    assert np.array_equal(em.pixels, px)


def test_channels_option_picks_a_layer_or_names(tmp_path):
    a, b = smooth(), smooth()[..., ::-1] * 3
    write_channels(tmp_path / "two.exr", {**planes(a, "RGB", "key."), **planes(b, "RGB", "sky.")})
    with pytest.raises(InputFileError, match="cannot choose the colour channels among"):
        envmap.load(tmp_path / "two.exr")
    assert np.array_equal(envmap.load(tmp_path / "two.exr", channels="sky").pixels, b)
    got = envmap.load(tmp_path / "two.exr", channels="key.B,key.G,key.R").pixels
    assert np.array_equal(got, a[..., ::-1])
    with pytest.raises(InputFileError, match=r"no channel or layer 'fill' \(channels: "):
        envmap.load(tmp_path / "two.exr", channels="fill")
    cli = ["info", str(tmp_path / "two.exr"), "--channels", "sky", "--json"]
    assert main(cli) == 0


def test_luminance_only_file(tmp_path):
    y = smooth(c=1)
    write_channels(tmp_path / "y.exr", {"Y": y[..., 0]})
    em = envmap.load(tmp_path / "y.exr")
    assert em.channels == 1 and np.array_equal(em.pixels, y)


# -------------------------------------------------------------------------------------
# multi-part and MIP-mapped files
# -------------------------------------------------------------------------------------
def test_multi_part_by_index_and_name(tmp_path):
    a, b = smooth(), smooth() * 4
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    parts = [
        OpenEXR.Part(header, planes(a, "RGB"), name="beauty"),
        OpenEXR.Part(
            {**header, "compression": OpenEXR.PIZ_COMPRESSION}, planes(b, "RGB"), name="sky"
        ),
    ]
    with OpenEXR.File(parts) as f:
        f.write(str(tmp_path / "mp.exr"))
    p = tmp_path / "mp.exr"
    assert np.array_equal(envmap.load(p).pixels, a)  # the first part by default
    assert np.array_equal(envmap.load(p, part=1).pixels, b)
    assert np.array_equal(envmap.load(p, part="sky").pixels, b)
    with pytest.raises(InputFileError, match=r"no part named 'fog' \(parts: beauty, sky\)"):
        envmap.load(p, part="fog")
    with pytest.raises(InputFileError, match="has 2 part"):
        envmap.load(p, part=5)
    assert main(["info", str(p), "--part", "sky"]) == 0


def test_maketx_latlong_environment_is_read_as_openexr(tmp_path):
    """``maketx --envlatl`` (OIIO's make_texture) writes a tiled, MIP-mapped EXR with the
    envmap attribute; envmap reads level 0 in OpenEXR's convention."""
    em = EnvMap(smooth(32, 64), "latlong")
    src = tmp_path / "src.exr"
    envmap.save(em, src, convention="openexr")  # sample-border pixels, as maketx expects
    tx = tmp_path / "env.exr"
    assert oiio.ImageBufAlgo.make_texture(oiio.MakeTxEnvLatl, str(src), str(tx)), oiio.geterror()
    inp = oiio.ImageInput.open(str(tx))
    spec = inp.spec()
    levels = 0
    while inp.seek_subimage(0, levels):
        levels += 1
    inp.close()
    assert spec.tile_width > 0 and levels > 1  # tiled and MIP-mapped
    # maketx stores no envmap metadata: read by its envmap attribute (OpenEXR's grid)
    os.remove(src)
    back = envmap.load(tx)
    assert back.meta["convention"] == "openexr"
    # maketx keeps the pixels (it averages the pole rows and the seam columns, which the
    # sample-border grid makes equal anyway); the difference is the two cubic
    # resamplings (texel centres → sample-border on write, back on read): measured 5.6e-3;
    # bound 7.5e-3 (1.3×)
    assert rel_err(back.pixels, em.pixels) <= 7.5e-3


# -------------------------------------------------------------------------------------
# metadata in every format
# -------------------------------------------------------------------------------------
ACES_AP0 = (0.7347, 0.2653, 0.0, 1.0, 0.0001, -0.077, 0.32168, 0.33767)
META = {
    "chromaticities": ACES_AP0,
    "colorspace": "aces2065_1",
    "scale": 0.25,
    "world_from_probe": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
    "provenance": ("shot", "merged"),
}


@pytest.mark.parametrize("ext", ["exr", "tif", "hdr", "pfm", "png", "jpg"])
def test_every_metadata_key_survives_every_format(tmp_path, ext):
    em = EnvMap(np.clip(smooth(16, 16), 0, 1), "octahedral", META)
    envmap.save(em, tmp_path / f"m.{ext}")
    back = envmap.load(tmp_path / f"m.{ext}")
    assert back.projection.name == "octahedral"
    for k, v in META.items():
        if k == "chromaticities":
            assert np.allclose(back.meta[k], v, atol=1e-7), k  # float32 in EXR headers
        else:
            assert back.meta[k] == em.meta[k], k


def test_exr_chromaticities_header_both_ways(tmp_path):
    """OpenEXR's own chromaticities attribute: read into meta from a foreign file,
    written back by save."""
    write_channels(tmp_path / "f.exr", planes(smooth(), "RGB"))  # then add the attribute
    px = smooth()
    header = {
        "compression": OpenEXR.ZIP_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        "chromaticities": ACES_AP0,
    }
    with OpenEXR.File(header, planes(px, "RGB")) as f:
        f.write(str(tmp_path / "f.exr"))
    em = envmap.load(tmp_path / "f.exr")
    assert np.allclose(em.meta["chromaticities"], ACES_AP0, atol=1e-7)
    envmap.save(em, tmp_path / "g.exr")
    with OpenEXR.File(str(tmp_path / "g.exr")) as f:
        h = dict(f.header())
    assert np.allclose(h["chromaticities"], ACES_AP0, atol=1e-7)
    assert np.allclose(h["envmap:chromaticities"], ACES_AP0, atol=1e-7)


def test_bad_chromaticities_metadata(tmp_path):
    io.write_image(tmp_path / "b.exr", smooth(), {"envmap:chromaticities": (0.1, 0.2)})
    with pytest.raises(InputFileError, match="chromaticities need 8 finite numbers"):
        envmap.load(tmp_path / "b.exr")


# -------------------------------------------------------------------------------------
# reading never changes a file; sizes are checked before allocating
# -------------------------------------------------------------------------------------
@pytest.mark.parametrize("ext", ["exr", "tif", "hdr", "pfm", "png", "jpg"])
def test_reading_leaves_the_file_untouched(tmp_path, ext):
    path = tmp_path / f"r.{ext}"
    written = envmap.save(EnvMap(np.clip(smooth(), 0, 1), "latlong"), path)
    past = 1_000_000_000  # set an old mtime: any write would move it
    before = {}
    for w in written:
        os.utime(w, (past, past))
        with open(w, "rb") as f:
            before[w] = (f.read(), os.stat(w).st_mtime_ns)
    envmap.load(path)
    io.read_image(path)
    main(["info", str(path)])
    for w in written:
        with open(w, "rb") as f:
            assert (f.read(), os.stat(w).st_mtime_ns) == before[w], w
    assert sorted(os.listdir(tmp_path)) == sorted(os.path.basename(w) for w in written)


def test_absurd_header_is_refused_before_reading_pixels(tmp_path, monkeypatch):
    """An EXR whose header declares 20000 x 20000 pixels (data window patched, no such
    data) is refused from the header alone, in one line naming the file; a plausible
    header over ``max_pixels`` is refused by envmap's own check."""
    io.write_image(tmp_path / "s.exr", smooth())
    raw = bytearray((tmp_path / "s.exr").read_bytes())
    key = b"dataWindow\x00box2i\x00"
    at = raw.index(key) + len(key) + 4  # after the attribute's size field
    raw[at : at + 16] = np.array([0, 0, 19_999, 19_999], "<i4").tobytes()
    (tmp_path / "big.exr").write_bytes(bytes(raw))

    def no_pixels(*a, **k):
        raise AssertionError("pixels were read")

    monkeypatch.setattr("envmap.hdr.codecs._read_channels", no_pixels)
    with pytest.raises(InputFileError) as e:
        envmap.load(tmp_path / "big.exr")
    assert str(e.value).startswith(f"{tmp_path / 'big.exr'}: ") and "\n" not in str(e.value)
    assert main(["info", str(tmp_path / "big.exr")]) == 1
    with pytest.raises(InputFileError, match="a 32x16 image has 512 pixels, more than max_pix"):
        envmap.load(tmp_path / "s.exr", max_pixels=511)


def test_sidecar_is_json_with_every_key(tmp_path):
    envmap.save(EnvMap(smooth(), "latlong", META), tmp_path / "s.hdr")
    side = json.loads((tmp_path / "s.hdr.envmap.json").read_text())["envmap"]
    assert set(side) >= {"projection", "convention", "colorspace", "chromaticities", "scale"}


# -------------------------------------------------------------------------------------
# Ultra HDR (gain-map JPEG): this OIIO build links libultrahdr (2.0.2)
# -------------------------------------------------------------------------------------
def test_ultrahdr_jpeg_round_trip(tmp_path):
    """``dtype='half'`` writes an Ultra HDR JPEG (SDR base + gain map); OIIO decodes it
    back to linear HDR.  The 8-bit base and the low-resolution 8-bit gain map limit the
    accuracy (measured: median 0.9 %, 99th percentile 6.0 % relative for values ≥ 0.05 on
    this image); the values above 1 (up to 8) survive, which no SDR JPEG could hold."""
    h, w = 64, 128
    yy = np.linspace(0, 1, h)[:, None, None]
    xx = np.linspace(0, 1, w)[None, :, None]
    px = np.concatenate([8 * yy + 0 * xx, 4 * yy + xx, 2 * yy + 0.5 * xx], -1) + 0.05
    px = px.astype(np.float32)
    path = tmp_path / "u.jpg"
    envmap.save(EnvMap(px, "latlong"), path, dtype="half")
    back = envmap.load(path)
    assert back.channels == 3 and back.pixels.max() > 7.5
    r = np.abs(back.pixels - px) / px
    assert np.median(r) <= 0.02 and np.percentile(r, 99) <= 0.08
    assert envmap.load(path).meta["file_dtype"] == "half"  # OIIO reports the HDR rendition


# -------------------------------------------------------------------------------------
# which convention a file is read in: envmap metadata > OpenEXR attribute > shape
# -------------------------------------------------------------------------------------
def test_envmap_metadata_wins_over_the_openexr_attribute(tmp_path):
    px = smooth()
    attrs = {
        "textureformat": "LatLong Environment",  # OpenEXR's envmap attribute
        "oiio:sampleborder": 1,
        "envmap:projection": "latlong",
        "envmap:convention": "envmap",
    }
    io.write_image(tmp_path / "both.exr", px, attrs)
    with OpenEXR.File(str(tmp_path / "both.exr")) as f:
        assert f.header()["envmap"] == OpenEXR.ENVMAP_LATLONG
    em = envmap.load(tmp_path / "both.exr")
    assert em.meta["convention"] == "envmap" and np.array_equal(em.pixels, px)  # no resampling
    del attrs["envmap:convention"], attrs["envmap:projection"]
    io.write_image(tmp_path / "exr_only.exr", px, attrs)
    assert envmap.load(tmp_path / "exr_only.exr").meta["convention"] == "openexr"
    io.write_image(tmp_path / "plain.exr", px)
    assert envmap.load(tmp_path / "plain.exr").meta["convention"] == "envmap"


def test_default_write_is_envmap_convention_without_the_openexr_attribute(tmp_path):
    em = EnvMap(smooth(), "latlong")
    envmap.save(em, tmp_path / "d.exr")
    with OpenEXR.File(str(tmp_path / "d.exr")) as f:
        h = dict(f.header())
    assert "envmap" not in h and h["envmap:convention"] == "envmap"
    assert "oiio:sampleborder" not in h
    assert np.array_equal(io.read_image(tmp_path / "d.exr")[0], em.pixels)  # texel centres


def test_radiance_file_without_its_magic_is_refused(tmp_path):
    """OIIO 3.2 reads an RGBE file whose ``#?RADIANCE`` line is damaged; envmap checks
    the ``#?`` itself (reported by the bad-input corpus, tests/test_bad_input.py)."""
    envmap.save(EnvMap(smooth(), "latlong"), tmp_path / "ok.hdr")
    raw = (tmp_path / "ok.hdr").read_bytes()
    assert raw.startswith(b"#?RADIANCE")
    (tmp_path / "bad.hdr").write_bytes(b"XXXX" + raw[4:])
    with pytest.raises(InputFileError, match="bad.hdr: not a Radiance RGBE file"):
        envmap.load(tmp_path / "bad.hdr")


def test_write_parts_round_trip(tmp_path):
    from envmap.hdr.multipart import write_parts

    a, b = smooth(), smooth(8, 16) * 3  # parts may differ in size
    meta = {"envmap:projection": "latlong", "envmap:scale": 2.0}
    write_parts(tmp_path / "p.exr", {"key": (a, meta), "fill": (b, None)}, dtype="half")
    with OpenEXR.File(str(tmp_path / "p.exr")) as f:
        assert [p.name() for p in f.parts] == ["key", "fill"]
    key = envmap.load(tmp_path / "p.exr", part="key")
    assert key.meta["scale"] == 2.0 and rel_err(key.pixels, a) <= HALF_REL
    assert rel_err(envmap.load(tmp_path / "p.exr", part=1).pixels, b) <= HALF_REL
    with pytest.raises(envmap.OutputFileError, match="exists"):
        write_parts(tmp_path / "p.exr", {"x": (a, None)})
    with pytest.raises(UsageError, match="one or more parts"):
        write_parts(tmp_path / "q.exr", {})


def test_mipmapped_cube_and_refusals(tmp_path):
    n = 8
    cube = EnvMap(smooth(6 * n, n).reshape(6, n, n, 3), "cubemap", {"provenance": ("c",)})
    envmap.save(cube, tmp_path / "c.exr", mipmap=True)
    back = envmap.load(tmp_path / "c.exr")
    assert back.pixels.tobytes() == cube.pixels.tobytes()  # level 0, float: bit-exact
    assert back.meta["provenance"] == ("c",) and back.meta["layout"] == "hstrip"
    assert io.read_image(tmp_path / "c.exr")[1]["textureformat"] == "Plain Texture"
    with pytest.raises(UsageError, match="mipmap=True writes tiled, MIP-mapped EXR"):
        envmap.save(cube, tmp_path / "c.hdr", mipmap=True)
    assert sorted(os.listdir(tmp_path)) == ["c.exr"]  # no temporary file left
