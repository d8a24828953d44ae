"""envmap.export / ``envmap export``: KTX2, DDS, KTX1, Filament, glTF and three.js
outputs, each read back by a reader that is not envmap's (ktx-parse under node, OIIO's
DDS and PNG readers, nvddsinfo, and container parsers written here from the specs), with
the orientation checked texel by texel in the consumer's own cube convention.

The probe is linear in the direction, ``L(d) = c + A d`` with a matrix ``A`` that has no
symmetry, so the six axes get six different colours and any face swap, flip or
transposition changes texel values (the "asymmetric marker" is the whole field).
"""

from __future__ import annotations

import base64
import json
import math
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

import envmap
from envmap.cli import main
from envmap.envmap import EnvMap
from envmap.prefilter import MipChain

ROOT = Path(__file__).resolve().parent
KTX_PARSE = ROOT / ".node" / "node_modules" / "ktx-parse" / "dist" / "ktx-parse.modern.js"
BASE = np.array([2.0, 2.0, 2.0])
A = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.3], [0.2, 0.0, 1.0]])  # rows: R, G, B


def field(d: np.ndarray) -> np.ndarray:
    """``L(d) = c + A d`` ``(..., 3)``: +X (3, 2, 2.2), −X (1, 2, 1.8), +Y (2.5, 3, 2), …"""
    return BASE + d @ A.T


def labelled_chain(n0: int = 8, levels: int = 3, lobe: str = "ggx") -> MipChain:
    """A cube chain whose every level is :func:`field` at envmap's texel centres (so the
    expected value of any consumer texel is the field at that texel's direction)."""
    lv = []
    for m in range(levels):
        em = EnvMap(np.zeros((6, max(1, n0 >> m), max(1, n0 >> m), 3), np.float32), "cubemap")
        lv.append(em.with_pixels(field(em.directions()).astype(np.float32)))
    r = [1 - math.sqrt(1 - m / (levels - 1)) for m in range(levels)]
    if lobe == "ggx":
        return MipChain(tuple(lv), "ggx", (1.0,) * levels, (1.0,) * levels, roughness=tuple(r))
    h = [2.0 ** (10 * (1 - m / (levels - 1)) + 1) for m in range(levels)]
    return MipChain(tuple(lv), lobe, tuple(h), tuple(h))


# ---- the consumers' cube rules, written out from their specifications ------------------
def gl_face_dirs(n: int) -> np.ndarray:
    """``(6, n, n, 3)`` directions of texel centres by the OpenGL 4.6 / Vulkan cube-map
    face selection table (major axis, s_c, t_c): +X (−z, −y), −X (+z, −y), +Y (+x, +z),
    −Y (+x, −z), +Z (+x, −y), −Z (−x, −y); ``s = (s_c/|m_a| + 1)/2``, row 0 at t = 0."""
    c = (np.arange(n) + 0.5) / n * 2 - 1
    a, b = np.meshgrid(c, c)  # a = 2s − 1 along columns, b = 2t − 1 along rows
    one = np.ones_like(a)
    faces = [
        (one, -b, -a), (-one, -b, a), (a, one, b), (a, -one, -b), (a, -b, one), (-a, -b, -one),
    ]  # fmt: skip
    d = np.stack([np.stack(f, axis=-1) for f in faces])
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def d3d_face_dirs_in_envmap(n: int) -> np.ndarray:
    """Direct3D 9–12 cube faces ("Cubic Environment Mapping": the same face table as
    OpenGL, v down) in D3D's left-handed world, mapped to envmap's frame by
    ``z_envmap = −z_D3D`` (docs/conventions.md §1.3.1)."""
    d = gl_face_dirs(n)
    return d * np.array([1.0, 1.0, -1.0])


def half_rel(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(x - ref) / np.abs(ref)))


# ---- KTX2 through ktx-parse -------------------------------------------------------------
def ktx_parse(path: Path) -> dict:
    node = shutil.which("node")
    if node is None or not KTX_PARSE.is_file():
        pytest.skip("node or ktx-parse absent (.ci/run installs them into tests/.node)")
    out = subprocess.run([node, str(ROOT / "ktx_parse_dump.mjs"), str(KTX_PARSE), str(path)],
                         capture_output=True, text=True, check=True, timeout=60)  # fmt: skip
    return json.loads(out.stdout)


def decode_e5b9g9r9(words: np.ndarray) -> np.ndarray:
    """Vulkan spec "Shared Exponent to RGB": ``c = m · 2^(E − 15 − 9)``."""
    e = (words >> 27).astype(np.float64)
    m = np.stack([(words >> s) & 0x1FF for s in (0, 9, 18)], axis=-1).astype(np.float64)
    return m * np.exp2(e - 24)[..., None]


def test_rgb9e5_words_match_the_extension_algorithm():
    """envmap's packer (frexp, float32) gives the same words as the algorithm of
    EXT_texture_shared_exponent written out here in float64 with log2, on random
    radiance over 10 decades and on the edge values (0, powers of two, the maximum,
    values that round up to the next exponent)."""
    from envmap.export.encodings import encode_rgb9e5

    rng = np.random.default_rng(7)
    c = (10.0 ** rng.uniform(-6, 4, (2000, 3))).astype(np.float32)
    edge = np.array([[0, 0, 0], [1, 0.5, 0.25], [2**-16, 0, 1], [65408, 1, 0],
                     [1e9, 3, 0], [511.75, 0, 0], [0.99951172, 0.1, 0]], np.float32)  # fmt: skip
    c = np.concatenate([c, edge]).astype(np.float64)
    n, b = 9, 15
    mx = np.clip(c, 0, (511 / 512) * 2.0**16).max(axis=1)
    with np.errstate(divide="ignore"):
        ep = np.maximum(-b - 1, np.floor(np.log2(mx))) + 1 + b
    ep = np.where(np.floor(mx / 2.0 ** (ep - b - n) + 0.5) == 2**n, ep + 1, ep)
    m = np.floor(np.clip(c, 0, None) / 2.0 ** (ep - b - n)[:, None] + 0.5)
    m = np.minimum(m, 511).astype(np.uint32)
    want = m[:, 0] | m[:, 1] << 9 | m[:, 2] << 18 | ep.astype(np.uint32) << 27
    got = encode_rgb9e5(c.astype(np.float32)).view("<u4")[:, 0]
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    ("encoding", "zstd", "vk", "texel", "tol"),
    [
        # half: relative rounding ≤ 2⁻¹¹ = 4.88e-4 (measured 4.8e-4 on this field)
        ("rgba16f", False, 97, 8, 2.0**-11),
        # float32 levels stored as float32: exact
        ("rgba32f", True, 109, 16, 0.0),
        # shared exponent: half a step of the largest channel, 2^(e−24)/2 ≤ 2⁻⁹ of it;
        # the smallest channel here is ≥ 0.3 of the largest → ≤ 2⁻⁹/0.3 = 6.5e-3
        # relative (measured 3.1e-3)
        ("rgb9e5", False, 123, 4, 2.0**-9 / 0.3),
    ],
)
def test_ktx2_read_by_ktx_parse(tmp_path, encoding, zstd, vk, texel, tol):
    chain = labelled_chain(8, 4)
    out = tmp_path / "ibl.ktx2"
    envmap.export(chain, out, encoding=encoding, supercompression="zstd" if zstd else "none")
    got = ktx_parse(out)
    assert (got["vkFormat"], got["pixelWidth"], got["pixelHeight"], got["faceCount"]) == (
        vk, 8, 8, 6)  # fmt: skip
    assert got["levelCount"] == 4 and got["pixelDepth"] == 0 and got["layerCount"] == 0
    assert got["supercompressionScheme"] == (2 if zstd else 0)
    dfd = got["dfd"]
    assert (dfd["colorModel"], dfd["colorPrimaries"], dfd["transferFunction"]) == (1, 1, 1)
    assert dfd["bytesPlane"][0] == (0 if zstd else texel)  # KTX2 §3.10.2
    assert sum(s["bitLength"] + 1 for s in dfd["samples"] if s["bitOffset"] != 27) in (
        texel * 8, 27)  # fmt: skip
    kv = got["keyValue"]
    assert kv["KTXorientation"].rstrip("\0") == "rd"
    assert kv["KTXwriter"].startswith("envmap")
    meta = json.loads(kv["envmap:ibl"].rstrip("\0"))
    assert meta["lobe"] == "ggx" and "(M − 1)·r(2 − r)" in meta["mapping"]
    assert meta["roughness"] == pytest.approx(chain.roughness)
    for m, level in enumerate(got["levels"]):
        n = 8 >> m
        raw = base64.b64decode(level["data"])
        if zstd:
            import zstandard

            raw = zstandard.ZstdDecompressor().decompress(raw, max_output_size=1 << 20)
        assert len(raw) == level["uncompressedByteLength"] == 6 * n * n * texel
        if encoding == "rgb9e5":
            vals = decode_e5b9g9r9(np.frombuffer(raw, "<u4").reshape(6, n, n))
        else:
            dt = "<f2" if encoding == "rgba16f" else "<f4"
            vals = np.frombuffer(raw, dt).reshape(6, n, n, 4).astype(np.float64)
            assert np.all(vals[..., 3] == 1.0)
        want = field(gl_face_dirs(n))  # the Vulkan/OpenGL cube rules
        assert half_rel(vals[..., :3], want) <= tol * 1.0001 + 1e-7


# ---- DDS: OIIO (8-bit), nvddsinfo (header), a parser written from Microsoft's docs ------
def parse_dds(path: Path) -> dict:
    """DDS_HEADER (124 bytes after "DDS ") + DDS_HEADER_DXT10, per Microsoft's "DDS file
    layout": faces one after the other, each with its whole mip chain."""
    b = path.read_bytes()
    assert b[:4] == b"DDS "
    (size, flags, h, w, pitch, depth, mips) = struct.unpack_from("<7I", b, 4)
    fourcc = b[84:88]
    caps, caps2 = struct.unpack_from("<2I", b, 108)
    dxgi, dim, misc, arr, _ = struct.unpack_from("<5I", b, 128)
    return {"size": size, "flags": flags, "w": w, "h": h, "pitch": pitch, "mips": mips,
            "fourcc": fourcc, "caps": caps, "caps2": caps2, "dxgi": dxgi, "dim": dim,
            "misc": misc, "arr": arr, "data": b[148:]}  # fmt: skip


def test_dds_float_header_nvddsinfo_and_texels(tmp_path):
    chain = labelled_chain(8, 4, lobe="phong")
    out = tmp_path / "ibl.dds"
    envmap.export(chain, out, encoding="rgba32f")
    h = parse_dds(out)
    assert (h["size"], h["w"], h["h"], h["mips"], h["fourcc"]) == (124, 8, 8, 4, b"DX10")
    assert (h["dxgi"], h["dim"], h["misc"], h["arr"]) == (2, 3, 4, 1)
    assert h["caps2"] & 0xFE00 == 0xFE00 and h["caps"] & 0x401008 == 0x401008
    assert h["pitch"] == 8 * 16
    vals = np.frombuffer(h["data"], "<f4")
    p = 0
    dirs = [d3d_face_dirs_in_envmap(8 >> m) for m in range(4)]
    for f in range(6):
        for m in range(4):
            n = 8 >> m
            face = vals[p : p + n * n * 4].reshape(n, n, 4)
            p += n * n * 4
            # float32 of float32 levels: the D3D texel holds the field at its direction
            np.testing.assert_allclose(face[..., :3], field(dirs[m][f]), rtol=2e-7)
    assert p == vals.size
    tool = shutil.which("nvddsinfo")
    if tool is None:
        pytest.skip("nvddsinfo absent (.ci/run installs Debian's libnvtt-bin)")
    info = subprocess.run([tool, str(out)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stdout + info.stderr
    for line in ("DDSCAPS2_CUBEMAP_ALL_FACES", "Mipmap count: 4", "DXGI Format: 2",
                 "FourCC: 'DX10'", "Width: 8", "Misc flag: 4"):  # fmt: skip
        assert line in info.stdout


def test_dds_rgbm_read_by_oiio(tmp_path):
    """OIIO's DDS reader (3.2) reads the 8-bit DX10 cube: all six faces of level 0.
    Its float DXGI formats are unsupported ("Unsupported DXGI format: 10") and its cube
    mip sizes are off by one level (``DDSInput::seek_subimage`` halves ``miplevel − 1``
    times), so levels ≥ 1 are checked with the parser above."""
    oiio = pytest.importorskip("OpenImageIO")
    chain = labelled_chain(8, 4)
    out = tmp_path / "ibl.dds"
    envmap.export(chain, out, encoding="rgbm")
    inp = oiio.ImageInput.open(str(out))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    assert spec.get_string_attribute("textureformat") == "CubeFace Environment"
    assert spec.get_string_attribute("dds:CubeMapSides") == "+x -x +y -y +z -z"
    assert spec.get_int_attribute("oiio:miplevels") == 4
    px = inp.read_image(0, 0, 0, 4, "uint8")  # faces stacked top to bottom
    inp.close()
    assert px.shape == (6 * 8, 8, 4)
    q = px.reshape(6, 8, 8, 4).astype(np.float64)
    dec = q[..., :3] / 255 * q[..., 3:] / 255 * 8.0  # RGBM, range 8 (in the metadata)
    want = field(d3d_face_dirs_in_envmap(8))
    # RGBM quantisation: half an 8-bit step of rgb, M·R/255²/2 (measured max 0.97 of it)
    assert np.all(np.abs(dec - want) <= q[..., 3:] * 8.0 / 255**2 / 2 + 1e-12)
    # the other levels, through the parser written from Microsoft's layout
    raw = np.frombuffer(parse_dds(out)["data"], np.uint8)
    p = 0
    for f in range(6):
        for m in range(4):
            n = 8 >> m
            q = raw[p : p + n * n * 4].reshape(n, n, 4).astype(np.float64)
            p += n * n * 4
            dec = q[..., :3] / 255 * q[..., 3:] / 255 * 8.0
            want = field(d3d_face_dirs_in_envmap(n)[f])
            assert np.all(np.abs(dec - want) <= q[..., 3:] * 8.0 / 255**2 / 2 + 1e-12)


def test_dds_tag_names_encoding_and_lobe(tmp_path):
    """RGBM and RGBD share R8G8B8A8_UNORM: envmap's tag in ``dwReserved1`` says which
    (and the lobe and gloss), so a DDS reads back right without being told, and its
    chain has the cmft gloss exponents ``2^(s·g + b)`` again; nvddsinfo still accepts
    the header (test above)."""
    chain = labelled_chain(8, 4, lobe="phong")
    out = tmp_path / "ibl.dds"
    envmap.export(chain, out, encoding="rgbd")
    assert out.read_bytes()[32:36] == b"envm"
    back = envmap.export.read_chain(out)
    assert back.lobe == "phong" and back.material_exponents == pytest.approx(
        [2.0 ** (10 * (1 - m / 3) + 1) for m in range(4)], rel=1e-12)  # fmt: skip
    for m in range(4):  # RGBD bound of test_rgbd_and_rgbm_error_per_level
        assert half_rel(back.levels[m].pixels, chain.levels[m].pixels) < 7.0e-3
    info = envmap.export.describe_file(out)
    assert (info["encoding"], info["lobe"]) == ("rgbd", "phong") and "cmft" in info["mapping"]


# ---- round trip through envmap.load -----------------------------------------------------
@pytest.mark.parametrize(
    ("name", "encoding", "rtol"),
    [("ibl.ktx2", "rgba32f", 0.0), ("ibl.dds", "rgba16f", 2.0**-11), ("ibl.ktx", "rgb9e5", 6.6e-3)],
)
def test_load_reads_every_level_back(tmp_path, name, encoding, rtol):
    chain = labelled_chain(8, 4)
    out = tmp_path / name
    envmap.export(chain, out, encoding=encoding)
    for m in range(4):
        em = envmap.load(out, part=m)
        assert em.projection.name == "cubemap" and em.shape == (6, 8 >> m, 8 >> m)
        ref = np.asarray(chain.levels[m].pixels, dtype=np.float64)
        # rounding bounds of the encoding (see test_ktx2_read_by_ktx_parse)
        assert half_rel(em.pixels.astype(np.float64), ref) <= rtol * 1.0001 + 1e-7
    with pytest.raises(envmap.InputFileError):
        envmap.load(out, part=4)


def test_rgbd_and_rgbm_error_per_level(tmp_path):
    """LDR packings through the file and envmap.load: per-level error against the chain
    stays inside each packing's quantisation bound (module docstring of encodings)."""
    chain = labelled_chain(8, 4)
    # the field's channels lie in [0.88, 3.12]: RGBM (range 8) has M ≤ ⌈255·3.12/8⌉ = 100,
    # |error| ≤ M·8/255²/2 = 6.2e-3; RGBD has D ≥ ⌊255/3.12⌋ = 81, |error| ≤ 0.5/81 =
    # 6.2e-3; relative to the smallest channel ≤ 7.0e-3 for both.  Measured per level
    # (0 … 3): RGBM 4.1e-3 4.1e-3 4.0e-3 2.6e-3; RGBD about the same
    for enc, bound in (("rgbm", 7.0e-3), ("rgbd", 7.0e-3)):
        out = tmp_path / f"ibl_{enc}.ktx2"
        envmap.export(chain, out, encoding=enc)
        meta = envmap.export.describe_file(out)
        assert meta["range"] == {"rgbm": 8.0, "rgbd": 255.0}[enc]
        errs = [half_rel(envmap.load(out, part=m).pixels, chain.levels[m].pixels)
                for m in range(4)]  # fmt: skip
        assert max(errs) < bound and min(errs) > 0  # lossy, and bounded


def test_export_sh_against_the_closed_form():
    """The SH every target carries, against the closed form of the labelled field
    ``L = c + A d``: ``L_00 = 2√π c``, ``L_1m = √(4π/3) A_:,j`` (j = y, z, x for
    m = −1, 0, 1 in envmap's basis, §4.3), ``l = 2`` zero.  A 32² cube is projected as
    it is; a 128² one is first reduced to 6×32² by flux-preserving block means."""
    s = math.sqrt(4 * math.pi / 3)
    want = np.zeros((9, 3))
    want[0] = 2 * math.sqrt(math.pi) * BASE
    want[1:4] = (A[:, [1, 2, 0]] * s).T  # rows k = 1, 2, 3: the y, z, x columns of A
    # measured: 8.5e-9 (32², texel quadrature of a linear field, float32 texels) and
    # 3.8e-4 (128², the block means evaluated at the 32² texel centres); L_00 ≈ 7.1
    for n, tol in ((32, 1e-7), (128, 1e-3)):
        got = np.array(envmap.export.sh_json(labelled_chain(n, 2).levels[0])["coefficients"])
        assert np.max(np.abs(got - want)) < tol, n


# ---- glTF EXT_lights_image_based, KTX1 / Filament, three.js -----------------------------
def constant_chain(c: float, n0: int = 16, levels: int = 2) -> MipChain:
    lv = tuple(EnvMap(np.full((6, n0 >> m, n0 >> m, 3), c, np.float32), "cubemap")
               for m in range(levels))  # fmt: skip
    r = tuple(m / (levels - 1) for m in range(levels))
    return MipChain(lv, "ggx", (1.0,) * levels, (1.0,) * levels, roughness=r)


def test_gltf_ibl_structure_orientation_and_sh(tmp_path):
    oiio = pytest.importorskip("OpenImageIO")
    chain = labelled_chain(16, 2)
    chain = MipChain(chain.levels, "ggx", (1.0, 1.0), (1.0, 1.0), roughness=(0.0, 1.0))
    c = 1.5
    const = EnvMap(np.full((6, 4, 4, 3), c, np.float32), "cubemap")  # cube: l > 0 sums to 0
    out = tmp_path / "scene.gltf"
    files = envmap.export(chain, out, sh_source=const)
    assert len(files) == 2 * 6 + 1
    g = json.loads(out.read_text())
    light = g["extensions"]["EXT_lights_image_based"]["lights"][0]
    assert light["specularImageSize"] == 16 and len(light["specularImages"]) == 2
    # irradiance of a constant L = c: E_00 = Â_0 · L_00 = π · c · 2√π (R&H 2001), rest 0
    e = np.array(light["irradianceCoefficients"])
    assert e.shape == (9, 3)
    np.testing.assert_allclose(e[0], 2 * math.pi**1.5 * c, rtol=1e-6)
    assert np.max(np.abs(e[1:])) < 1e-6 * c
    cfg = oiio.ImageSpec()
    cfg.attribute("oiio:UnassociatedAlpha", 1)
    for m, row in enumerate(light["specularImages"]):
        n = 16 >> m
        want = field(gl_face_dirs(n))
        for f, idx in enumerate(row):
            img = oiio.ImageInput.open(str(tmp_path / g["images"][idx]["uri"]), cfg)
            q = img.read_image(0, 0, 0, 4, "uint8").astype(np.float64)
            img.close()
            dec = q[..., :3] / q[..., 3:]  # RGBD: rgb / D (both over 255)
            # RGBD: half a step of 1/D; D = ⌊255/max⌋ ≥ 72 here → ≤ 0.5/72/1 = 6.9e-3
            np.testing.assert_allclose(dec, want[f], rtol=0, atol=0.5 / q[..., 3:].min() + 1e-9)


def test_ktx1_cmgen_form_and_filament_folder(tmp_path):
    c = 0.75
    chain = labelled_chain(8, 4)
    const = EnvMap(np.full((6, 4, 4, 3), c, np.float32), "cubemap")  # cube: l > 0 sums to 0
    out = tmp_path / "ibl.ktx"
    envmap.export(chain, out, encoding="rgba16f", sh_source=const)
    b = out.read_bytes()
    assert b[:12] == b"\xabKTX 11\xbb\r\n\x1a\n"  # KTX 1.1 §2.1
    hdr = struct.unpack_from("<13I", b, 12)
    assert hdr[0] == 0x04030201
    assert hdr[1:5] == (0x140B, 2, 0x1908, 0x881A)  # HALF_FLOAT, 2, RGBA, RGBA16F
    assert hdr[6:12] == (8, 8, 0, 0, 6, 4)
    p, end = 64, 64 + hdr[12]
    kv = {}
    while p < end:
        (k,) = struct.unpack_from("<I", b, p)
        key, _, val = b[p + 4 : p + 4 + k].partition(b"\0")
        kv[key.decode()] = val.rstrip(b"\0").decode()
        p += 4 + k + (-k % 4)
    # Filament's shader SH of a constant L = c (cmgen --sh-shader): Ē = E/π = c, so the
    # first coefficient is c (its basis polynomial is 1) and the others are 0
    sh = np.array([[float(x) for x in line.split()] for line in kv["sh"].splitlines()])
    assert sh.shape == (9, 3)
    np.testing.assert_allclose(sh[0], c, rtol=1e-6)
    assert np.max(np.abs(sh[1:])) < 1e-6
    # every level: imageSize (bytes of one face) then the six faces, GL cube rules (Filament
    # samples its IBL cube at the world direction; half rounding ≤ 2⁻¹¹ relative)
    p = end
    for m in range(4):
        n = 8 >> m
        (size,) = struct.unpack_from("<I", b, p)
        assert size == n * n * 8
        lv = np.frombuffer(b, "<f2", count=6 * n * n * 4, offset=p + 4).reshape(6, n, n, 4)
        assert half_rel(lv[..., :3].astype(np.float64), field(gl_face_dirs(n))) <= 2.0**-11
        p += 4 + 6 * size  # faces of ≥ 4 bytes need no padding
    assert p == len(b)
    files = envmap.export(chain, tmp_path / "studio", format="filament", sh_source=const)
    names = sorted(os.path.basename(f) for f in files)
    assert names == ["sh.txt", "studio_ibl.ktx", "studio_skybox.ktx"]
    ibl = (tmp_path / "studio" / "studio_ibl.ktx").read_bytes()  # the same cube and SH
    assert ibl[-(len(b) - end) :] == b[end:] and kv["sh"] in ibl.decode("latin-1")
    # envmap's description rides in key envmap:ibl (Filament reads only 'sh')
    meta = json.loads(kv["envmap:ibl"])
    assert meta["format"] == "ktx1" and meta["roughness"] == pytest.approx(chain.roughness)
    sky = (tmp_path / "studio" / "studio_skybox.ktx").read_bytes()
    assert struct.unpack_from("<13I", sky, 12)[6:12] == (8, 8, 0, 0, 6, 1)  # level 0 only
    assert (tmp_path / "studio" / "sh.txt").read_text() == kv["sh"] + ("" if kv["sh"].endswith(
        "\n") else "\n")  # fmt: skip


def threejs_equirect_dirs(h: int, w: int) -> np.ndarray:
    """Directions of the texel centres of an equirect image as three.js samples it
    (``equirectUv``: ``u = atan2(z, x)/2π + 1/2``, ``v = asin(y)/π + 1/2``; RGBELoader and
    EXRLoader put the file's first row at v = 1)."""
    phi = ((np.arange(w) + 0.5) / w - 0.5) * 2 * math.pi  # atan2(z, x)
    el = (0.5 - (np.arange(h) + 0.5) / h) * math.pi  # row 0 at the top
    p, e = np.meshgrid(phi, el)
    return np.stack([np.cos(e) * np.cos(p), np.sin(e), np.cos(e) * np.sin(p)], axis=-1)


def test_threejs_orientation_every_file(tmp_path):
    """Each three.js file read the way three.js reads it shows the labelled field at the
    three.js direction: the .hdr/.exr at ``equirectUv``, the KTX2 (through ktx-parse)
    with three.js's cube lookup at ``(−x, y, z)`` (``flipEnvMap = −1`` for CubeTexture);
    and envmap.load of the KTX2 and the EXR gives envmap's orientation back."""
    oiio = pytest.importorskip("OpenImageIO")
    chain = labelled_chain(32, 2)
    envmap.export(chain, tmp_path / "env", format="threejs", encoding="rgba32f")
    d = tmp_path / "env"
    # bilinear from 32² cube texels of a field linear in d (not in texel coordinates),
    # then the file's rounding: measured max 0.0165 (hdr: RGBE, 8-bit mantissa of the
    # largest channel ≤ 3.12) and 0.0018 (exr: half); a missing quarter turn measured
    # 1.44, a mirror 2.0, so both bounds keep wide margins either way
    for name, tol in (("env.hdr", 0.03), ("env.exr", 0.005)):
        img = oiio.ImageInput.open(str(d / name))
        px = img.read_image(0, 0, 0, 3, "float").astype(np.float64)
        img.close()
        want = field(threejs_equirect_dirs(*px.shape[:2]))
        assert np.max(np.abs(px - want)) < tol, name
    got = ktx_parse(d / "env.ktx2")
    for m, level in enumerate(got["levels"]):
        n = 32 >> m
        vals = np.frombuffer(base64.b64decode(level["data"]), "<f4").reshape(6, n, n, 4)
        c = gl_face_dirs(n)  # texel directions by the GL cube rules …
        # … sampled by three.js world direction (−c_x, c_y, c_z): float32, exact
        np.testing.assert_allclose(vals[..., :3], field(c * [-1.0, 1.0, 1.0]), rtol=2e-7)
    for m in range(2):
        back = envmap.load(d / "env.ktx2", part=m).pixels
        np.testing.assert_array_equal(back, chain.levels[m].pixels)  # rgba32f: exact
    exr = envmap.load(d / "env.exr")  # the blender convention attribute turns it back
    want = field(exr.directions())
    assert exr.projection.name == "latlong" and np.max(np.abs(exr.pixels - want)) < 0.005


def test_threejs_folder(tmp_path):
    oiio = pytest.importorskip("OpenImageIO")
    c = 0.5
    const = EnvMap(np.full((6, 4, 4, 3), c, np.float32), "cubemap")  # cube: l > 0 sums to 0
    files = envmap.export(constant_chain(c, 8, 2), tmp_path / "env", format="threejs",
                          sh_source=const)  # fmt: skip
    assert sorted(os.path.basename(f) for f in files) == [
        "env.exr", "env.hdr", "env.ktx2", "env_lightprobe.json"]  # fmt: skip
    probe = json.loads((tmp_path / "env" / "env_lightprobe.json").read_text())
    sh = np.array(probe["SphericalHarmonics3"]).reshape(9, 3)
    np.testing.assert_allclose(sh[0], 2 * math.sqrt(math.pi) * c, rtol=1e-6)  # L_00 = c√(4π)
    img = oiio.ImageInput.open(str(tmp_path / "env" / "env.hdr"))  # RGBELoader's file
    s = img.spec()
    assert (s.width, s.height) == (32, 16)
    px = img.read_image(0, 0, 0, 3, "float")
    np.testing.assert_allclose(px, c, rtol=2**-8)  # RGBE: 8-bit mantissa


# ---- bad input: one line, exit 2, nothing written -----------------------------------------
@pytest.fixture
def probe_file(tmp_path):
    p = tmp_path / "probe.exr"
    d = EnvMap(np.zeros((8, 16, 3), np.float32), "latlong").directions()
    envmap.save(EnvMap(field(d).astype(np.float32), "latlong"), p)
    return p


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["out.ktx", "--encoding", "rgbd"], "cannot store encoding rgbd"),
        (["out.gltf", "--size", "24"], "power-of-two"),
        (["out.ktx", "--lobe", "phong"], "cannot name a phong chain"),
        (["out.gltf", "--irradiance", "cube"], "irradiance"),
        (["out.xyz"], "cannot tell the export format"),
    ],
)
def test_bad_usage_exit_2_nothing_written(tmp_path, probe_file, capsys, args, msg):
    before = set(os.listdir(tmp_path))
    rc = main(["export", str(probe_file), str(tmp_path / args[0]), *args[1:]])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1
    assert set(os.listdir(tmp_path)) == before


def test_levels_auto_and_chain_options(tmp_path, probe_file, capsys):
    """``--levels auto`` (face sizes by the lobe, not halving) cannot be a texture's mip
    chain: one line and exit 2 before anything is written.  A chain with size=/levels=
    (which build chains) is refused, not silently kept."""
    rc = main(["export", str(probe_file), str(tmp_path / "a.ktx2"), "--levels", "auto"])
    err = capsys.readouterr().err
    assert rc == 2 and "do not halve" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "a.ktx2").exists()
    with pytest.raises(envmap.UsageError, match="build a chain from a map"):
        envmap.export(labelled_chain(8, 2), tmp_path / "b.ktx2", size=4)
    assert not (tmp_path / "b.ktx2").exists()


def test_cli_reports_ldr_error_per_level(tmp_path, probe_file, capsys):
    """The RGBM error is printed per level and stored in the KTX2 (``envmap info``); the
    bound is RGBM's quantisation on this field (see test_rgbd_and_rgbm_error_per_level)."""
    out = tmp_path / "ldr.ktx2"
    rc = main(["export", str(probe_file), str(out), "--encoding", "rgbm", "--size", "8",
               "--levels", "3"])  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0 and "rgbm (range 8) luminance error per level" in text
    per = text.split("rel. RMSE: ")[1].split(";")[0].split()
    assert len(per) == 3 and all(0 < float(x) < 7.0e-3 for x in per)
    meta = envmap.export.describe_file(out)
    # the printed values have two significant digits: ≤ 5 % apart from the stored ones
    want = [float(x) for x in per]
    assert [r["rel_rmse"] for r in meta["encoding_error"]] == pytest.approx(want, rel=0.05)
    assert main(["info", str(out)]) == 0
    assert "rel. RMSE per level" in capsys.readouterr().out


@pytest.mark.parametrize("name", ["a.ktx2", "a.dds", "a.ktx"])
def test_damaged_files_are_one_line_input_errors(tmp_path, name):
    """Truncated files and size fields pointing past the end: InputFileError (exit 1 in
    the CLI), never a traceback, from envmap.load and from read_chain."""
    p = tmp_path / name
    envmap.export(labelled_chain(8, 3), p)
    good = p.read_bytes()
    damaged = [good[: len(good) // 2], good[:100]]
    big = bytearray(good)
    # KTX2: level 0's byteLength; DDS: the mip count; KTX1: level 0's imageSize
    at = {"a.ktx2": 80 + 8, "a.dds": 28, "a.ktx": 64 + struct.unpack_from("<I", good, 60)[0]}
    struct.pack_into("<I", big, at[name], 10**9)
    damaged.append(bytes(big))
    for data in damaged:
        p.write_bytes(data)
        for read in (envmap.load, envmap.export.read_chain):
            with pytest.raises(envmap.InputFileError):
                read(p)


def test_never_overwrites_the_input(tmp_path, capsys):
    out = tmp_path / "a.ktx2"
    envmap.export(labelled_chain(8, 2), out)
    before = out.read_bytes()
    rc = main(["export", str(out), str(out), "--force", "--encoding", "rgba32f"])
    err = capsys.readouterr().err
    assert rc == 1 and "refusing to overwrite the input" in err and out.read_bytes() == before


def test_chain_with_a_lobe_the_format_cannot_name(tmp_path):
    with pytest.raises(envmap.UsageError, match="cannot name a phong chain"):
        envmap.export(labelled_chain(8, 2, lobe="phong"), tmp_path / "x.ktx")
    with pytest.raises(envmap.UsageError, match="roughness m/"):  # Filament mapping ≠ linear
        envmap.export(labelled_chain(16, 3), tmp_path / "x.gltf")
    assert os.listdir(tmp_path) == []


def test_cli_export_probe_and_info(tmp_path, probe_file, capsys):
    out = tmp_path / "probe.ktx2"
    rc = main(["export", str(probe_file), str(out), "--size", "4", "--levels", "2",
               "--lobe", "phong", "--irradiance", "cube"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    assert (tmp_path / "probe_irradiance.ktx2").is_file()
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "OpenGL/Vulkan cube-map rules" in text and "cmft gloss" in text
    assert "lobe           phong" in text
