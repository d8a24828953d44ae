"""Conventions presets (docs/conventions.md §1.2, §1.3, §2.2.2): round trips and each tool's
own direction formula.

Direction-labelled checks use a map whose pixel value is its own direction (``x, y, z``
in channels 0–2): after a conversion every file texel must hold the direction the other
tool assigns to that texel.  Exact permutations are compared to 1e-6 (float32 storage);
resampled conversions (sample-border grids, non-integer shifts) to a stated fraction of a
texel.
"""

from __future__ import annotations

import numpy as np
import pytest

from envmap import conventions, projections
from envmap.envmap import EnvMap
from envmap.errors import UnknownNameError, UsageError
from envmap.geometry import angle_between
from envmap.metrics import rel_rmse
from envmap.projections.cubemap import face_st_to_dir

H = 32  # lat-long height (W = 2H, a multiple of 4)
N = 16  # cube face size
EXACT = 1e-6  # float32 storage of unit directions


def direction_map(projection: str, shape: tuple[int, ...]) -> EnvMap:
    proj = projections.get(projection)
    return EnvMap(proj.texel_dirs(shape)[0], proj)


def smooth_map(projection: str, shape: tuple[int, ...]) -> EnvMap:
    """A smooth analytic environment (low-order polynomial in the direction), 3 channels."""
    d = projections.get(projection).texel_dirs(shape)[0]
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    px = np.stack([1 + 0.5 * x + 0.2 * y * z, 1 + 0.4 * y - 0.3 * x * x, 1 - 0.6 * z + 0.1 * x], -1)
    return EnvMap(px, projection)


def noise_map(projection: str, shape: tuple[int, ...], seed: int = 1) -> EnvMap:
    return EnvMap(np.random.default_rng(seed).random(shape + (3,)), projection)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def max_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Largest angle (radians) between the directions stored in ``a`` and ``b``."""
    return float(np.max(angle_between(unit(np.asarray(a, np.float64)), unit(b))))


LATLONG_SHAPE = (H, 2 * H)
CUBE_SHAPE = (6, N, N)
LL_TEXEL = np.pi / H  # angular size of one lat-long texel
CUBE_TEXEL = np.arctan(2.0 / N)  # angular size of a texel at a face centre


# -------------------------------------------------------------------------------------
# the other tools' formulas (docs/conventions.md §1.3, §2.2.2, and the sources cited there)
# -------------------------------------------------------------------------------------
def openexr_latlong_dirs(h: int, w: int) -> np.ndarray:
    """OpenEXR LatLongMap::direction at pixel (x, y): sample-border latitude/longitude."""
    x, y = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    lat = -np.pi * (y / (h - 1) - 0.5)
    lon = -2 * np.pi * (x / (w - 1) - 0.5)
    return np.stack([np.sin(lon) * np.cos(lat), np.sin(lat), np.cos(lon) * np.cos(lat)], -1)


def openexr_cube_dirs(n: int) -> np.ndarray:
    """OpenEXR CubeMap: direction of pixel (px, py) of each face's data window (faces
    stacked top → bottom), by inverting CubeMap::pixelPosition and applying
    CubeMap::direction (sample-border position in face pif / (n − 1))."""
    px, py = np.meshgrid(np.arange(n, dtype=np.float64), np.arange(n, dtype=np.float64))
    m = n - 1
    pif = [  # position in face (pif.x, pif.y) of each image pixel, per face
        (m - py, px),  # +X: pos.x = pif.y, pos.y = max − pif.x
        (m - py, m - px),  # −X: pos.x = max − pif.y, pos.y = max − pif.x
        (px, m - py),  # +Y
        (px, py),  # −Y
        (m - px, m - py),  # +Z
        (px, m - py),  # −Z
    ]
    one = np.ones_like(px)
    out = []
    for f, (a, b) in enumerate(pif):
        a, b = a / m * 2 - 1, b / m * 2 - 1
        d = [(one, a, b), (-one, a, b), (a, one, b), (a, -one, b), (a, b, one), (a, b, -one)][f]
        out.append(np.stack(d, -1))
    return unit(np.stack(out))


def mitsuba_dirs(h: int, w: int) -> np.ndarray:
    """Mitsuba 3: u = atan2(x, −z)/2π, v = acos(y)/π; columns at texel centres, rows at
    j/(H − 1)."""
    u = (np.arange(w) + 0.5) / w
    v = np.arange(h) / (h - 1)
    uu, vv = np.meshgrid(u, v)
    th = np.pi * vv
    return np.stack(
        [np.sin(2 * np.pi * uu) * np.sin(th), np.cos(th), -np.cos(2 * np.pi * uu) * np.sin(th)], -1
    )


def cmft_dirs(h: int, w: int) -> np.ndarray:
    """cmft vecFromLatLong (src/cmft/cubemaputils.h: φ = 2πu, θ = πv →
    (−sinθ sinφ, cosθ, −sinθ cosφ)) at texel centres, taken to envmap's frame with
    M = diag(1, 1, −1) (see also tests/test_cmft_convention.py)."""
    uu, vv = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    ph, th = 2 * np.pi * uu, np.pi * vv
    d = np.stack([-np.sin(th) * np.sin(ph), np.cos(th), -np.sin(th) * np.cos(ph)], -1)
    return d * np.array([1.0, 1.0, -1.0])


def blender_dirs(h: int, w: int) -> np.ndarray:
    """Blender image texel (i, j) shows envmap's direction at u_B − 0.25 (§1.3)."""
    uv = projections.get("latlong").texel_uv((h, w)).copy()
    uv[..., 0] -= 0.25
    return projections.get("latlong").uv_to_dir(uv)[0]


def lh_cube_dirs(n: int) -> np.ndarray:
    """Left-handed producer: the OpenGL face table applied in a left-handed world, then
    (x, y, z) → (x, y, −z) to envmap's right-handed frame."""
    s, t = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n)
    f = np.broadcast_to(np.arange(6)[:, None, None], (6, n, n))
    d = face_st_to_dir(f, np.broadcast_to(s, f.shape), np.broadcast_to(t, f.shape))
    return d * np.array([1.0, 1.0, -1.0])


# (preset, projection, file shape, formula of the file's texel directions, tolerance)
LABELLED = [
    ("openexr", "latlong", LATLONG_SHAPE, lambda: openexr_latlong_dirs(H, 2 * H), 0.35 * LL_TEXEL),
    ("openexr", "cubemap", CUBE_SHAPE, lambda: openexr_cube_dirs(N), 0.35 * CUBE_TEXEL),
    ("mitsuba", "latlong", LATLONG_SHAPE, lambda: mitsuba_dirs(H, 2 * H), 0.35 * LL_TEXEL),
    ("blender", "latlong", LATLONG_SHAPE, lambda: blender_dirs(H, 2 * H), EXACT),
    ("lh", "latlong", LATLONG_SHAPE, lambda: cmft_dirs(H, 2 * H), EXACT),
    ("lh", "cubemap", CUBE_SHAPE, lambda: lh_cube_dirs(N), EXACT),
    (
        "envmap",
        "latlong",
        LATLONG_SHAPE,
        lambda: projections.get("latlong").texel_dirs(LATLONG_SHAPE)[0],
        0.0,
    ),
    (
        "oiio",
        "cubemap",
        CUBE_SHAPE,
        lambda: projections.get("cubemap").texel_dirs(CUBE_SHAPE)[0],
        0.0,
    ),
]


@pytest.mark.parametrize(
    ("name", "proj", "shape", "formula", "tol"), LABELLED, ids=[f"{c[0]}-{c[1]}" for c in LABELLED]
)
def test_export_matches_the_tools_formula(name, proj, shape, formula, tol):
    """from_internal: every file texel holds the direction the tool gives that texel."""
    out = conventions.get(name).from_internal(direction_map(proj, shape))
    assert out.shape == shape
    assert out.meta["convention"] == name
    assert max_angle(out.pixels, formula()) <= max(tol, EXACT)


@pytest.mark.parametrize(
    ("name", "proj", "shape", "formula", "tol"), LABELLED, ids=[f"{c[0]}-{c[1]}" for c in LABELLED]
)
def test_import_of_the_tools_file(name, proj, shape, formula, tol):
    """to_internal: a file built with the tool's own formula becomes envmap's map."""
    as_read = EnvMap(formula(), proj)
    back = conventions.get(name).to_internal(as_read)
    want = projections.get(proj).texel_dirs(shape)[0]
    # reading interpolates in image space (cubic), far below the export tolerance
    assert max_angle(back.pixels, want) <= max(tol / 3, EXACT)


def test_openexr_cube_faces_are_non_mirrored_views():
    """§2.2.2: in OpenEXR's +Z face the image right is −X and up is +Y (view from the
    centre facing +Z, docs/conventions.md §1.1); envmap's own +Z face is mirrored."""
    d = openexr_cube_dirs(N)[4]
    assert d[N // 2, -1, 0] < -0.6 and d[0, N // 2, 1] > 0.6
    ours = projections.get("cubemap").texel_dirs(CUBE_SHAPE)[0][4]
    assert ours[N // 2, -1, 0] > 0.6  # envmap +Z: right is +X (mirror image)


def test_blender_axes():
    """Blender image: envmap's +Z at u_B = 0.75, +X at u_B = 0.5 (u_B = u + 0.25)."""
    out = conventions.get("blender").from_internal(direction_map("latlong", LATLONG_SHAPE))
    row = out.pixels[H // 2]
    assert (np.argmax(row[:, 2]) + 0.5) / (2 * H) == pytest.approx(0.75, abs=1 / H)
    assert (np.argmax(row[:, 0]) + 0.5) / (2 * H) == pytest.approx(0.5, abs=1 / H)


# -------------------------------------------------------------------------------------
# round trips over the registry
# -------------------------------------------------------------------------------------
CASES = [
    (name, proj)
    for name in conventions.names()
    for proj in ("latlong", "cubemap")
    if conventions.get(name).applies_to(proj)
]
SHAPES = {"latlong": LATLONG_SHAPE, "cubemap": CUBE_SHAPE}
#: resampled round trip of smooth_map (bilinear lookup out, cubic interpolation back):
#: measured max 1.59e-3 (lat-long rows next to the poles, cube corners), rel. RMSE
#: 5.3e-4 (deterministic); bounds 1.3× those
RESAMPLED_MAX = 2.1e-3
RESAMPLED_RMSE = 7e-4


@pytest.mark.parametrize(("name", "proj"), CASES, ids=[f"{a}-{b}" for a, b in CASES])
def test_round_trip(name, proj):
    conv = conventions.get(name)
    if conv.exact(proj, SHAPES[proj]):
        em = noise_map(proj, SHAPES[proj])
        assert np.array_equal(conv.to_internal(conv.from_internal(em)).pixels, em.pixels)
        assert np.array_equal(conv.from_internal(conv.to_internal(em)).pixels, em.pixels)
    else:
        em = smooth_map(proj, SHAPES[proj])
        back = conv.to_internal(conv.from_internal(em))
        assert np.max(np.abs(back.pixels - em.pixels)) <= RESAMPLED_MAX
        assert np.all(rel_rmse(back, em) <= RESAMPLED_RMSE)


def test_exactness_table():
    assert conventions.get("envmap").exact("mirror_ball", (8, 8))
    assert conventions.get("lh").exact("cubemap", CUBE_SHAPE)
    assert conventions.get("lh").exact("latlong", (9, 18))  # half turn: 9 columns
    assert not conventions.get("lh").exact("latlong", (9, 17))
    assert conventions.get("blender").exact("latlong", (8, 16))
    assert not conventions.get("blender").exact("latlong", (9, 18))  # 18/4 columns
    assert not conventions.get("openexr").exact("cubemap", CUBE_SHAPE)
    assert not conventions.get("mitsuba").exact("latlong", LATLONG_SHAPE)


def test_non_integer_shift_uses_a_lookup():
    """An odd lat-long width: the half turn is a lookup (not a roll) and still matches
    cmft's formula within a fraction of a texel."""
    h, w = 9, 17
    out = conventions.get("lh").from_internal(direction_map("latlong", (h, w)))
    assert max_angle(out.pixels, cmft_dirs(h, w)) <= 0.35 * np.pi / h
    back = conventions.get("lh").to_internal(EnvMap(cmft_dirs(h, w), "latlong"))
    want = projections.get("latlong").texel_dirs((h, w))[0]
    assert max_angle(back.pixels, want) <= 0.35 * np.pi / h


def test_exact_shift_is_a_permutation():
    em = noise_map("latlong", LATLONG_SHAPE)
    out = conventions.get("blender").from_internal(em).pixels
    assert np.array_equal(out, np.roll(em.pixels, H // 2, axis=1))


def test_oiio_honours_sampleborder():
    conv = conventions.get("oiio")
    assert conv.for_file({}) is conv
    border = conv.for_file({"oiio:sampleborder": 1})
    assert not border.exact("latlong", LATLONG_SHAPE)
    back = border.to_internal(EnvMap(openexr_latlong_dirs(H, 2 * H), "latlong"))
    want = projections.get("latlong").texel_dirs(LATLONG_SHAPE)[0]
    assert max_angle(back.pixels, want) <= 0.15 * LL_TEXEL


def test_detect():
    border = {"oiio:sampleborder": 1}  # OIIO adds it for OpenEXR's envmap attribute
    assert conventions.detect({"textureformat": "LatLong Environment", **border}) == "openexr"
    assert conventions.detect({"textureformat": "CubeFace Environment", **border}) == "openexr"
    assert conventions.detect({"textureformat": "LatLong Environment"}) == "envmap"  # maketx tif
    assert conventions.detect({"oiio:sampleborder": 1}) == "oiio"
    assert conventions.detect({"textureformat": "Plain Texture"}) == "envmap"


def test_openexr_attributes():
    conv = conventions.get("openexr")
    assert conv.attributes("latlong")["textureformat"] == "LatLong Environment"
    assert conv.attributes("cubemap")["textureformat"] == "CubeFace Environment"
    assert conv.attributes("cubemap")["oiio:sampleborder"] == 1
    assert conv.cube_layout() == "vstrip"


def test_unknown_and_inapplicable():
    with pytest.raises(UnknownNameError, match="openexr"):
        conventions.get("openexrr")
    with pytest.raises(UsageError, match="latlong"):
        conventions.get("openexr").to_internal(noise_map("mirror_ball", (8, 8)))


def test_interp_axis_is_exact_on_cubics_and_at_nodes():
    a = np.arange(10.0)[:, None] ** 2
    x = np.array([0.0, 2.5, 4.0, 7.25])
    out = conventions.interp_axis(a, x, axis=0)[:, 0]
    assert out[0] == 0 and out[2] == 16
    assert out[1] == pytest.approx(6.25, abs=1e-5)  # Keys cubic reproduces quadratics
    assert out[3] == pytest.approx(7.25**2, abs=1e-4)


# -------------------------------------------------------------------------------------
# the renderers' own lookups, emulated from their source (docs/io.md)
# -------------------------------------------------------------------------------------
def mitsuba_eval(img: np.ndarray, d: np.ndarray, to_world: np.ndarray) -> np.ndarray:
    """Mitsuba 3 ``envmap`` emitter radiance for world directions ``d`` (n, 3): from
    ``src/emitters/envmap.cpp`` — ``v = to_world⁻¹ d``, ``u = atan2(v_x, −v_z)/2π``,
    ``v = acos(v_y)/π``; the bitmap gets one extra column (a copy of the first); then
    ``uv.x −= 0.5/W``, wrap, ``uv *= res − 1``, bilinear."""
    h, w = img.shape[:2]
    data = np.concatenate([img, img[:, :1]], axis=1).astype(np.float64)
    v = d @ np.linalg.inv(to_world).T
    uv = np.stack(
        [np.arctan2(v[:, 0], -v[:, 2]) / (2 * np.pi), np.arccos(np.clip(v[:, 1], -1, 1)) / np.pi],
        -1,
    )
    uv[:, 0] -= 0.5 / w
    uv -= np.floor(uv)
    uv *= np.array([w, h - 1], dtype=np.float64)  # res − 1 = (W + 1 − 1, H − 1)
    pos = np.minimum(np.floor(uv).astype(int), np.array([w - 1, h - 2]))
    w1 = uv - pos
    w0 = 1 - w1
    x, y = pos[:, 0], pos[:, 1]
    v0 = w0[:, :1] * data[y, x] + w1[:, :1] * data[y, x + 1]
    v1 = w0[:, :1] * data[y + 1, x] + w1[:, :1] * data[y + 1, x + 1]
    return w0[:, 1:] * v0 + w1[:, 1:] * v1


def test_mitsuba_emitter_sees_the_map_written_with_the_mitsuba_preset():
    """A smooth map written with the ``mitsuba`` preset and looked up as Mitsuba's
    emitter does (to_world = the map's world_from_probe Q) gives the analytic radiance
    ``L_world(d) = L(Q⁻¹ d)``; the default (texel-centre) file is off by half a row."""
    h = 64
    q = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # R_y(90°)
    em = smooth_map("latlong", (h, 2 * h))

    def truth(d: np.ndarray) -> np.ndarray:
        x, y, z = (d @ q).T  # Q⁻¹ d = Qᵀ d, row vectors
        return np.stack(
            [1 + 0.5 * x + 0.2 * y * z, 1 + 0.4 * y - 0.3 * x * x, 1 - 0.6 * z + 0.1 * x], -1
        )

    d = unit(np.random.default_rng(3).standard_normal((3000, 3)))
    file_px = conventions.get("mitsuba").from_internal(em).pixels
    err = np.abs(mitsuba_eval(file_px, d, q) - truth(d)).max()
    # bilinear on a quadratic field, h = π/63: ≤ h²/8 · |L''| ≈ 1e-3 (the closed-form
    # bound, asserted; measured 5.9e-4)
    assert err <= 1e-3
    wrong = np.abs(mitsuba_eval(em.pixels, d, q) - truth(d)).max()
    assert wrong > 10 * err  # texel-centre rows read as j/(H−1): measured 1.4e-2
    unrotated = np.abs(mitsuba_eval(file_px, d, np.eye(3)) - truth(d)).max()
    assert unrotated > 0.5  # to_world must be Q itself (measured 0.86 without it)
