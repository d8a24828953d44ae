"""envmap's ``lh`` preset read back with cmft's own formulas (docs/conventions.md §1.3, §2.2.2).

cmft (Dario Manesku, https://github.com/dariomanesku/cmft) works in a left-handed frame.
Its formulas are written out below from its sources, not taken from envmap:

* ``src/cmft/cubemaputils.h``

  - ``latLongFromVec``: ``u = (π + atan2(x, z)) / 2π``, ``v = acos(y) / π``;
  - ``vecFromLatLong``: ``φ = 2πu``, ``θ = πv``, ``d = (−sinθ sinφ, cosθ, −sinθ cosφ)``;
  - ``s_faceUvVectors``: faces in the order +X −X +Y −Y +Z −Z (``CMFT_FACE_POS_X`` … ``_NEG_Z``),
    per face the world directions of image right (u), image down (v) and the normal;
  - ``texelCoordToVec``: ``d = normalise(u·U + v·V + N)`` for ``u, v ∈ [−1, 1]``
    ("centre addressing", as the filter calls it);
  - ``vecToTexelCoord``: the face of the largest ``|component|`` (ties: x, then y, then
    z; a non-negative component picks the positive face), then
    ``u = (U·d/max + 1)/2``, ``v = (V·d/max + 1)/2`` in ``[0, 1]``.

* ``src/cmft/image.cpp``

  - ``imageCubemapFromLatLong``: face size ``(H + 1) / 2``; face texel ``(x, y)`` at
    ``u = 2x/N − 1``, ``v = 2y/N − 1`` (its top-left corner, not its centre); the
    lat-long is read at ``(u·(W − 1), v·(H − 1))``, bilinearly, the ``+1`` neighbours
    clamped to the last column/row (no wrap);
  - ``imageLatLongFromCubemap``: a face is read at ``(u·(N − 1), v·(N − 1))`` the same
    way;
  - ``imageStripFromCubemap``: a horizontal strip holds the faces left → right in face
    order.

The change from cmft's left-handed frame to envmap's is ``z → −z`` (``M = diag(1, 1, −1)``,
world direction = ``M · d_cmft``), the same for lat-long and cube files.  From the two
lat-long formulas this is a half turn, ``M·d_cmft(u, v) = d_env(u + 1/2, v)``.

Every test writes a direction-labelled map (each texel holds its own world direction)
through ``envmap.save(..., convention="lh")`` into an EXR file and reads the file's raw
pixels back with :func:`envmap.hdr.formats.read_image` (no envmap convention applied).
"""

from __future__ import annotations

import numpy as np
import pytest

import envmap
from envmap import EnvMap, projections
from envmap.hdr.formats import read_image

H = 32  # lat-long height (W = 2H)
W = 2 * H
N = (H + 1) // 2  # cmft's cube face size for this lat-long (imageCubemapFromLatLong)
LL_TEXEL = np.pi / H  # rad, one lat-long texel
CUBE_TEXEL = np.arctan(2.0 / N)  # rad, one texel at a face centre (the largest)
FLOAT32 = 1e-6  # rad, float32 storage of unit vectors (an exact permutation)

#: cmft → envmap frame
M = np.diag([1.0, 1.0, -1.0])

#: cmft's s_faceUvVectors: per face (U: image right, V: image down, N: face normal)
CMFT_FACE_UV = np.array(
    [
        [[0, 0, -1], [0, -1, 0], [1, 0, 0]],  # +x
        [[0, 0, 1], [0, -1, 0], [-1, 0, 0]],  # -x
        [[1, 0, 0], [0, 0, 1], [0, 1, 0]],  # +y
        [[1, 0, 0], [0, 0, -1], [0, -1, 0]],  # -y
        [[1, 0, 0], [0, -1, 0], [0, 0, 1]],  # +z
        [[-1, 0, 0], [0, -1, 0], [0, 0, -1]],  # -z
    ],
    dtype=np.float64,
)


# -------------------------------------------------------------------------------------
# cmft's formulas (float64 here; cmft uses float32)
# -------------------------------------------------------------------------------------
def cmft_lat_long_from_vec(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``latLongFromVec``: lat-long ``(u, v)`` in [0, 1] of cmft directions ``(..., 3)``."""
    u = (np.pi + np.arctan2(d[..., 0], d[..., 2])) / (2 * np.pi)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / np.pi
    return u, v


def cmft_vec_from_lat_long(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``vecFromLatLong``: cmft direction ``(..., 3)`` of lat-long ``(u, v)``."""
    phi, theta = 2 * np.pi * u, np.pi * v
    return np.stack([-np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)


def cmft_texel_coord_to_vec(uu: np.ndarray, vv: np.ndarray, face: int) -> np.ndarray:
    """``texelCoordToVec``: cmft direction of face coordinates ``uu, vv ∈ [−1, 1]``."""
    b = CMFT_FACE_UV[face]
    d = uu[..., None] * b[0] + vv[..., None] * b[1] + b[2]
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def cmft_vec_to_texel_coord(d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``vecToTexelCoord``: (u, v) in [0, 1] and face index of cmft directions ``(n, 3)``."""
    a = np.abs(d)
    mx = a.max(axis=-1)
    axis = np.where(mx == a[:, 0], 0, np.where(mx == a[:, 1], 1, 2))  # ties: x, y, z
    comp = d[np.arange(len(d)), axis]
    face = 2 * axis + (comp < 0)
    fv = d / mx[:, None]
    u = (np.sum(CMFT_FACE_UV[face, 0] * fv, -1) + 1) / 2
    v = (np.sum(CMFT_FACE_UV[face, 1] * fv, -1) + 1) / 2
    return u, v, face


def cmft_bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """cmft's bilinear read of ``img (h, w, C)`` at pixel coordinates ``x, y ≥ 0``:
    ``x0 = ⌊x⌋``, ``x1 = min(x0 + 1, w − 1)`` (same for y), weights ``x − x0``."""
    h, w = img.shape[:2]
    x0 = np.floor(x).astype(np.int64)
    y0 = np.floor(y).astype(np.int64)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    tx = (x - x0)[..., None]
    ty = (y - y0)[..., None]
    img = img.astype(np.float64)
    return (
        img[y0, x0] * (1 - tx) * (1 - ty)
        + img[y0, x1] * tx * (1 - ty)
        + img[y1, x0] * (1 - tx) * ty
        + img[y1, x1] * tx * ty
    )


def cmft_read_latlong(img: np.ndarray, d_cmft: np.ndarray) -> np.ndarray:
    """The value cmft reads for directions ``d_cmft (n, 3)`` in a lat-long, as
    ``imageCubemapFromLatLong`` does."""
    h, w = img.shape[:2]
    u, v = cmft_lat_long_from_vec(d_cmft)
    return cmft_bilinear(img, u * (w - 1), v * (h - 1))


def cmft_read_cube(faces: np.ndarray, d_cmft: np.ndarray) -> np.ndarray:
    """The value cmft reads for directions ``d_cmft (n, 3)`` in a cube ``(6, n, n, C)``,
    as ``imageLatLongFromCubemap`` does."""
    n = faces.shape[1]
    u, v, face = cmft_vec_to_texel_coord(d_cmft)
    out = np.empty((len(d_cmft), faces.shape[-1]))
    for f in range(6):
        sel = face == f
        out[sel] = cmft_bilinear(faces[f], u[sel] * (n - 1), v[sel] * (n - 1))
    return out


def cmft_cubemap_from_latlong(img: np.ndarray) -> np.ndarray:
    """``imageCubemapFromLatLong`` (bilinear): faces ``(6, N, N, C)`` in cmft's order."""
    h = img.shape[0]
    n = (h + 1) // 2
    x, y = np.meshgrid(np.arange(n, dtype=np.float64), np.arange(n, dtype=np.float64))
    faces = []
    for f in range(6):
        d = cmft_texel_coord_to_vec(2 * x / n - 1, 2 * y / n - 1, f)
        faces.append(cmft_read_latlong(img, d.reshape(-1, 3)).reshape(n, n, -1))
    return np.stack(faces)


# -------------------------------------------------------------------------------------
# helpers
# -------------------------------------------------------------------------------------
def unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between the directions ``a`` and ``b`` (any lengths)."""
    a, b = unit(a), unit(b)
    c = np.cross(a, b)
    return np.arctan2(np.linalg.norm(c, axis=-1), np.sum(a * b, axis=-1))


def labelled(projection: str, size: int) -> EnvMap:
    """A map whose texels hold their own (envmap, world) direction."""
    proj = projections.get(projection)
    return EnvMap(proj.texel_dirs(proj.shape(size))[0], proj)


def written_latlong(tmp_path) -> np.ndarray:
    """Raw pixels ``(H, W, 3)`` of the direction-labelled lat-long written as ``lh``."""
    path = tmp_path / "ll.exr"
    envmap.save(labelled("latlong", H), path, convention="lh")
    px, _ = read_image(path)
    assert px.shape == (H, W, 3)
    return px


def written_cube(tmp_path, n: int = N) -> np.ndarray:
    """Raw faces ``(6, n, n, 3)`` of the direction-labelled cube written as ``lh``
    (an hstrip, cut here into faces in file order)."""
    path = tmp_path / "cube.exr"
    envmap.save(labelled("cubemap", n), path, convention="lh", layout="hstrip")
    px, _ = read_image(path)
    assert px.shape == (n, 6 * n, 3)
    return np.stack([px[:, f * n : (f + 1) * n] for f in range(6)])


#: world directions probed: the six axes, then random ones (deterministic)
AXES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)
RANDOM = unit(np.random.default_rng(7).normal(size=(500, 3)))
PROBES = np.concatenate([AXES, RANDOM])


# -------------------------------------------------------------------------------------
# the derivation itself
# -------------------------------------------------------------------------------------
def test_the_frame_change_of_cmfts_latlong_is_a_half_turn():
    """``M·vecFromLatLong(u, v)`` equals envmap's direction at ``u + 1/2`` (§2.1 formula
    ``λ = π(1 − 2u)``, ``d = (sin λ sin θ, cos θ, cos λ sin θ)``, written out here)."""
    u, v = np.meshgrid(np.linspace(0, 1, 37), np.linspace(0.01, 0.99, 19))
    d_world = cmft_vec_from_lat_long(u, v) @ M.T
    lam, th = np.pi * (1 - 2 * (u + 0.5)), np.pi * v
    d_env = np.stack([np.sin(lam) * np.sin(th), np.cos(th), np.cos(lam) * np.sin(th)], -1)
    assert np.max(np.abs(d_world - d_env)) < 1e-12
    # and latLongFromVec inverts vecFromLatLong (cmft's two formulas agree)
    uc, vc = cmft_lat_long_from_vec(cmft_vec_from_lat_long(u[:, 1:-1], v[:, 1:-1]))
    assert np.max(np.abs(uc - u[:, 1:-1])) < 1e-12 and np.max(np.abs(vc - v[:, 1:-1])) < 1e-12


# -------------------------------------------------------------------------------------
# (a) the files read with cmft's formulas
# -------------------------------------------------------------------------------------
def test_latlong_texels_hold_the_direction_cmft_gives_them(tmp_path):
    """Texel centre ``((i + 0.5)/W, (j + 0.5)/H)`` of the ``lh`` file, mapped by
    ``vecFromLatLong`` and ``M``, is the direction stored there (an exact column roll,
    so to float32 precision).  The old quarter turn failed this by 90°."""
    px = written_latlong(tmp_path)
    u, v = np.meshgrid((np.arange(W) + 0.5) / W, (np.arange(H) + 0.5) / H)
    want = cmft_vec_from_lat_long(u, v) @ M.T
    assert np.max(angles(px, want)) <= FLOAT32


def test_cube_texels_hold_the_direction_cmft_gives_them(tmp_path):
    """Face texel centre ``u = 2(x + 0.5)/N − 1`` of the ``lh`` cube file, mapped by
    ``texelCoordToVec`` and ``M``, is the direction stored there (exact permutation)."""
    faces = written_cube(tmp_path)
    c = 2 * (np.arange(N) + 0.5) / N - 1
    uu, vv = np.meshgrid(c, c)
    for f in range(6):
        want = cmft_texel_coord_to_vec(uu, vv, f) @ M.T
        assert np.max(angles(faces[f], want)) <= FLOAT32, f"face {f}"


def test_cmft_reads_every_direction_from_the_latlong_file(tmp_path):
    """cmft's lookup (``latLongFromVec``, then ``u·(W−1)``, ``v·(H−1)``, bilinear) of the
    world direction ``D`` (``M·D`` in cmft's frame) returns ``D``, for the six axes and
    500 random directions.

    cmft's ``u·(W − 1)``, ``v·(H − 1)`` addressing puts its columns and rows up to half a
    texel away from envmap's texel centres (together at most 0.5·√2 = 0.71 texel):
    measured max 0.50 LL_TEXEL (2.8°, at the poles), 95th percentile 0.45, median 0.31;
    the axes 0–0.5.  Bound 0.75 texel (the geometric limit plus float32), median 0.4
    (margin 30 %).  The old quarter turn gave 87–93° on ±X and ±Z (median 76°)."""
    px = written_latlong(tmp_path)
    got = cmft_read_latlong(px, PROBES @ M.T)
    err = angles(got, PROBES) / LL_TEXEL
    assert np.max(err[:6]) <= 0.75, err[:6]
    assert np.max(err) <= 0.75
    assert np.median(err) <= 0.4


def test_cmft_reads_every_direction_from_the_cube_file(tmp_path):
    """cmft's cube lookup (``vecToTexelCoord``, ``u·(N − 1)``, bilinear inside the face)
    of ``M·D`` returns ``D``.  The ``N − 1`` addressing is off by up to half a texel at
    the face edges (none at the face centres, i.e. the six axes: measured 0): measured
    max 0.27 CUBE_TEXEL, median 0.24.  Bound max 0.35, median 0.3 (margin ≈ 25 %)."""
    faces = written_cube(tmp_path)
    got = cmft_read_cube(faces, PROBES @ M.T)
    err = angles(got, PROBES) / CUBE_TEXEL
    assert np.max(err[:6]) <= FLOAT32 / CUBE_TEXEL, err[:6]
    assert np.max(err) <= 0.35
    assert np.median(err) <= 0.3


# -------------------------------------------------------------------------------------
# (b) the two presets agree through cmft's own lat-long → cube conversion
# -------------------------------------------------------------------------------------
def test_cmfts_cube_of_the_latlong_file_is_envmaps_lh_cube(tmp_path):
    """cmft's ``imageCubemapFromLatLong`` of envmap's ``lh`` lat-long, face by face,
    against envmap's ``lh`` cube of the same map: the same direction in every texel,
    up to cmft's half-texel addressing (corner-addressed face texels, ``W − 1`` /
    ``H − 1`` lat-long columns/rows).  Measured per face max 0.60–1.05 CUBE_TEXEL (the
    largest on ±Y and −Z), mean 0.41–0.65.  Bound: max 1.3 texel, mean 0.8 (margin
    ≈ 25 %).  The old quarter turn gave per-face medians of 53–85° (max 72–96°)."""
    cube_from_cmft = cmft_cubemap_from_latlong(written_latlong(tmp_path))
    ours = written_cube(tmp_path, N)
    assert cube_from_cmft.shape == ours.shape
    for f in range(6):
        err = angles(cube_from_cmft[f], ours[f]) / CUBE_TEXEL
        assert np.max(err) <= 1.3, (f, np.max(err))
        assert np.mean(err) <= 0.8, (f, np.mean(err))


def test_with_texel_centres_the_cmft_conversion_is_exact_to_interpolation(tmp_path):
    """The same conversion with texel-centre addressing on both sides (face texel at
    ``2(x + 0.5)/N − 1``, lat-long column at ``uW − 0.5``, wrapping): what remains is
    bilinear interpolation of directions, ≪ a texel — so the residual above is cmft's
    addressing, not the orientation.  Measured max 0.0050 CUBE_TEXEL (0.035°) per face;
    bound 0.01 (margin 2×, second-order interpolation error)."""
    ll = written_latlong(tmp_path).astype(np.float64)
    wrapped = np.concatenate([ll[:, -1:], ll, ll[:, :1]], axis=1)  # columns −1 … W
    c = 2 * (np.arange(N) + 0.5) / N - 1
    uu, vv = np.meshgrid(c, c)
    ours = written_cube(tmp_path, N)
    for f in range(6):
        d = cmft_texel_coord_to_vec(uu, vv, f).reshape(-1, 3)
        u, v = cmft_lat_long_from_vec(d)
        x = u * W - 0.5 + 1  # +1: the wrapped copy of column W − 1 in front
        y = np.clip(v * H - 0.5, 0, H - 1)
        got = cmft_bilinear(wrapped, x, y).reshape(N, N, 3)
        err = angles(got, ours[f]) / CUBE_TEXEL
        assert np.max(err) <= 0.01, (f, np.max(err))


@pytest.mark.parametrize("u_shift", [-0.25, 0.25])
def test_a_quarter_turn_would_be_caught(tmp_path, u_shift):
    """The check above is not vacuous: the lat-long written with a quarter turn (the
    old preset, or its opposite) is ≥ 45° off cmft's cube on the side faces."""
    from envmap.conventions import LatLongRule

    wrong = LatLongRule(u_shift=u_shift).from_internal(labelled("latlong", H))
    cube_from_cmft = cmft_cubemap_from_latlong(np.asarray(wrong))
    ours = written_cube(tmp_path, N)
    for f in (0, 1, 4, 5):  # ±X, ±Z
        assert np.median(angles(cube_from_cmft[f], ours[f])) >= np.radians(45)
