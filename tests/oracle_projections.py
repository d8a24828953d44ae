"""An independent geometry oracle for the tests: every projection's uv ↔ direction
maps, solid-angle density and exact texel solid angles written out a second time, plainly,
from the formulas of the conventions (docs/projections.md; docs/conventions.md §1.2, §2), with
numpy only — nothing here calls envmap's geometry code.

:func:`render` renders an analytic environment (a ``probes_synth`` analytic scene, or any
function of directions) into a projection as texel averages, using the oracle's own
texel directions and densities.  Conversion tests build their expected images with it,
so a fault in an ``envmap.projections`` map cannot hide by appearing in both the code
under test and its reference; ``tests/test_oracle_projections.py`` checks the two sides
against each other.

Coordinates (§1.2): texel ``(i, j)`` has its centre at ``u = (i + ½)/W``,
``v = (j + ½)/H``; ``v`` grows downward.  The cube map is written per face as
``(f, s, t)``; for comparison with envmap its faces sit side by side in one ``uv``
square (``u = (f + s)/6``, ``v = t``), which is envmap's cube ``uv``.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * np.pi


def _f64(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _unit(d) -> np.ndarray:
    """Normalised directions; zero or non-finite ones become NaN (§0)."""
    d = _f64(d)
    n = np.sqrt(np.sum(d * d, axis=-1, keepdims=True))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = d / n
    bad = ~np.isfinite(n) | (n == 0)
    return np.where(bad, np.nan, out)


def _sign(t) -> np.ndarray:
    """σ(t): +1 for t ≥ 0 (including −0), else −1 (§0)."""
    return np.where(t >= 0, 1.0, -1.0)


def _gauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1.0) / 2.0, w / 2.0


def _centres(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel-centre ``u (h, w)``, ``v (h, w)``."""
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    return np.broadcast_to(u[None, :], (h, w)), np.broadcast_to(v[:, None], (h, w))


# -- disk helpers (mirror ball, angular map, paraboloid halves) --------------------------
# a = 2u − 1 (right), b = 1 − 2v (up) of a square region (§2 common rules)


def _disk_clip_pieces(a0: float, a1: float, b0: float, b1: float) -> list[tuple[float, float]]:
    """Sub-intervals of ``[a0, a1] ∩ [−1, 1]`` on which the chord ``[−h, h]``,
    ``h = sqrt(1 − a²)``, meets ``[b0, b1]`` in a way that does not change (split where
    ``h = |b0|`` or ``h = |b1|``)."""
    lo, hi = max(a0, -1.0), min(a1, 1.0)
    if lo >= hi:
        return []
    cuts = {lo, hi}
    for b in (b0, b1):
        if abs(b) < 1.0:
            c = math.sqrt(1.0 - b * b)
            cuts.update(x for x in (-c, c) if lo < x < hi)
    xs = sorted(cuts)
    return list(zip(xs[:-1], xs[1:], strict=True))


def _antideriv_half_chord(x: float) -> float:
    """G(x) = (x sqrt(1 − x²) + asin x)/2, an antiderivative of sqrt(1 − x²) (§2.3)."""
    return 0.5 * (x * math.sqrt(max(0.0, 1.0 - x * x)) + math.asin(min(1.0, max(-1.0, x))))


def rect_disk_area(a0: float, a1: float, b0: float, b1: float) -> float:
    """Exact area of ``[a0, a1] × [b0, b1] ∩ unit disk`` from ``G`` (§2.3)."""
    area = 0.0
    for p, q in _disk_clip_pieces(a0, a1, b0, b1):
        m = 0.5 * (p + q)
        h = math.sqrt(1.0 - m * m)
        top_is_h, bot_is_h = b1 > h, b0 < -h  # which bound clips at the midpoint
        if min(b1, h) <= max(b0, -h):
            continue  # the chord misses the rectangle on this piece
        g = _antideriv_half_chord(q) - _antideriv_half_chord(p)
        top = g if top_is_h else b1 * (q - p)  # ∫ min(b1, h) da
        bot = -g if bot_is_h else b0 * (q - p)  # ∫ max(b0, −h) da
        area += top - bot
    return area


def rect_disk_integral(f, a0: float, a1: float, b0: float, b1: float, n: int = 24) -> float:
    """∫∫ f(a, b) da db over ``[a0, a1] × [b0, b1] ∩ unit disk``: Gauss–Legendre in
    ``φ = asin a`` (so the chord ``h = cos φ`` is smooth) on each piece of
    :func:`_disk_clip_pieces`, and in ``b`` between the clipped bounds."""
    x, w = _gauss(n)
    total = 0.0
    for p, q in _disk_clip_pieces(a0, a1, b0, b1):
        f0, f1 = math.asin(p), math.asin(q)
        phi = f0 + (f1 - f0) * x
        a, da = np.sin(phi), np.cos(phi) * (f1 - f0) * w  # da = cos φ dφ
        h = np.cos(phi)
        lo, hi = np.maximum(b0, -h), np.minimum(b1, h)
        span = np.maximum(hi - lo, 0.0)
        b = lo[:, None] + span[:, None] * x[None, :]
        vals = f(np.broadcast_to(a[:, None], b.shape), b)
        total += float(np.sum(da[:, None] * span[:, None] * w[None, :] * vals))
    return total


def _disk_edges(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel edges of an ``n × n`` disk image: ``a`` left → right, ``b`` top → bottom."""
    e = np.arange(n + 1) * (2.0 / n) - 1.0
    return e, -e


def _disk_solid_angles(n: int, interior, rim) -> np.ndarray:
    """Texel solid angles ``(n, n)`` of a disk image: ``interior(a0, a1, b0, b1)``
    (vectorised) for texels wholly inside the disk, ``rim(a0, a1, b0, b1)`` (scalars)
    for those the rim crosses, 0 outside."""
    ea, eb = _disk_edges(n)
    a0 = np.broadcast_to(ea[:-1][None, :], (n, n))
    a1 = np.broadcast_to(ea[1:][None, :], (n, n))
    b1 = np.broadcast_to(eb[:-1][:, None], (n, n))  # top edge of row j
    b0 = np.broadcast_to(eb[1:][:, None], (n, n))
    far = np.maximum(a0**2, a1**2) + np.maximum(b0**2, b1**2)
    near = np.where(a0 * a1 <= 0, 0.0, np.minimum(a0**2, a1**2)) + np.where(
        b0 * b1 <= 0, 0.0, np.minimum(b0**2, b1**2)
    )
    inside = far <= 1.0
    om = np.where(inside, interior(a0, a1, b0, b1), 0.0)
    for j, i in zip(*np.nonzero(~inside & (near < 1.0)), strict=True):
        om[j, i] = rim(float(a0[j, i]), float(a1[j, i]), float(b0[j, i]), float(b1[j, i]))
    return om


def _ab(uv) -> tuple[np.ndarray, np.ndarray]:
    uv = _f64(uv)
    return 2.0 * uv[..., 0] - 1.0, 1.0 - 2.0 * uv[..., 1]


def _uv(a, b) -> np.ndarray:
    return np.stack([(1.0 + a) / 2.0, (1.0 - b) / 2.0], axis=-1)


# -- projections ------------------------------------------------------------------------


class Oracle2D:
    """A projection of one ``H × W`` image: subclasses give ``shape``, ``uv_to_dir``,
    ``dir_to_uv``, ``density`` (dω/(du dv)) and ``solid_angle``."""

    name = ""

    def shape(self, size: int) -> tuple[int, ...]:
        return (size, size)

    def samples(self, shape, ox: float, oy: float) -> tuple[np.ndarray, np.ndarray]:
        """Directions ``shape + (3,)`` and densities ``shape`` at the offset
        ``(ox, oy)`` (texel units, in [−½, ½]) from every texel centre."""
        h, w = shape
        u, v = _centres(h, w)
        uv = np.stack([u + ox / w, v + oy / h], axis=-1)
        d, valid = self.uv_to_dir(uv)
        return d, np.where(valid, self.density(uv), 0.0)

    def valid(self, shape) -> np.ndarray:
        """Texels whose centre lies in the mapped domain."""
        u, v = _centres(*shape)
        return self.uv_to_dir(np.stack([u, v], axis=-1))[1]


class LatLong(Oracle2D):
    """§2.1: ``λ = π(1 − 2u)``, ``θ = πv``, ``d = (sin λ sin θ, cos θ, cos λ sin θ)``."""

    name = "latlong"

    def shape(self, size):
        return (size, 2 * size)

    def uv_to_dir(self, uv):
        uv = _f64(uv)
        lam = np.pi * (1.0 - 2.0 * uv[..., 0])
        th = np.pi * uv[..., 1]
        d = np.stack([np.sin(lam) * np.sin(th), np.cos(th), np.cos(lam) * np.sin(th)], axis=-1)
        return d, (uv[..., 1] >= 0) & (uv[..., 1] <= 1)

    def dir_to_uv(self, d):
        d = _unit(d)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        u = 0.5 - np.arctan2(x, z) / TWO_PI
        u = u - np.floor(u)
        u = np.where((x == 0) & (z == 0), 0.5, u)  # the poles: u = 0.5 explicitly
        v = np.arctan2(np.sqrt(x * x + z * z), y) / np.pi
        return np.stack([u, v], axis=-1)

    def density(self, uv):
        return 2.0 * np.pi**2 * np.sin(np.pi * _f64(uv)[..., 1])

    def solid_angle(self, shape):
        h, w = shape
        c = np.cos(np.pi * np.arange(h + 1) / h)
        row = (TWO_PI / w) * (c[:-1] - c[1:])
        return np.broadcast_to(row[:, None], (h, w)).copy()


# (sc, tc) of each face as (component, sign) pairs, and its major axis (§2.2, the OpenGL
# selection table); faces in the order +X, −X, +Y, −Y, +Z, −Z
CUBE_TABLE = (
    ((2, -1.0), (1, -1.0), 0),  # +X: sc = −z, tc = −y, ma = |x|
    ((2, +1.0), (1, -1.0), 0),  # −X: sc = +z, tc = −y
    ((0, +1.0), (2, +1.0), 1),  # +Y: sc = +x, tc = +z
    ((0, +1.0), (2, -1.0), 1),  # −Y: sc = +x, tc = −z
    ((0, +1.0), (1, -1.0), 2),  # +Z: sc = +x, tc = −y
    ((0, -1.0), (1, -1.0), 2),  # −Z: sc = −x, tc = −y
)


def _cube_face_dir(f: int, al, be) -> np.ndarray:
    """(f, s, t) → direction (before normalising), with ``α = 2s − 1``, ``β = 2t − 1``:
    +X (1, −β, −α); −X (−1, −β, α); +Y (α, 1, β); −Y (α, −1, −β); +Z (α, −β, 1);
    −Z (−α, −β, −1) (§2.2)."""
    one = np.ones_like(al)
    rows = {
        0: (one, -be, -al),
        1: (-one, -be, al),
        2: (al, one, be),
        3: (al, -one, -be),
        4: (al, -be, one),
        5: (-al, -be, -one),
    }
    return np.stack(rows[f], axis=-1)


class CubeMap:
    """§2.2: six faces ``N × N`` (+X, −X, +Y, −Y, +Z, −Z), the OpenGL face table on
    world directions; ``s`` right, ``t`` down in each face."""

    name = "cubemap"

    def shape(self, size):
        return (6, size, size)

    def face_st_to_dir(self, f, s, t) -> np.ndarray:
        f = np.asarray(f)
        al, be = 2.0 * _f64(s) - 1.0, 2.0 * _f64(t) - 1.0
        f, al, be = np.broadcast_arrays(f, al, be)
        d = np.zeros(al.shape + (3,))
        for k in range(6):
            m = f == k
            d[m] = _cube_face_dir(k, al[m], be[m])
        return _unit(d)

    def dir_to_face_st(self, d):
        d = _unit(d)
        ax = np.abs(d)
        # major axis, exact ties X before Y before Z; the sign (≥ 0: +) picks the face
        major = np.where(
            (ax[..., 0] >= ax[..., 1]) & (ax[..., 0] >= ax[..., 2]),
            0,
            np.where(ax[..., 1] >= ax[..., 2], 1, 2),
        )
        comp = np.take_along_axis(d, major[..., None], axis=-1)[..., 0]
        f = 2 * major + (comp < 0)
        s = np.full(f.shape, np.nan)
        t = np.full(f.shape, np.nan)
        for k, ((ci, cs), (ti, ts), mi) in enumerate(CUBE_TABLE):
            m = f == k
            ma = np.abs(d[m][:, mi])
            s[m] = (cs * d[m][:, ci] / ma + 1.0) / 2.0
            t[m] = (ts * d[m][:, ti] / ma + 1.0) / 2.0
        return f, s, t

    # envmap's cube uv: the faces side by side, u = (f + s)/6, v = t
    def uv_to_dir(self, uv):
        uv = _f64(uv)
        f = np.clip(np.floor(6.0 * uv[..., 0]), 0, 5)
        d = self.face_st_to_dir(f.astype(int), 6.0 * uv[..., 0] - f, uv[..., 1])
        ok = (uv[..., 0] >= 0) & (uv[..., 0] <= 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= 1)
        return d, ok

    def dir_to_uv(self, d):
        f, s, t = self.dir_to_face_st(d)
        return np.stack([(f + s) / 6.0, t], axis=-1)

    def density(self, uv):
        """dω/(du dv) in the side-by-side uv: dα dβ = 4 ds dt = 24 du dv."""
        uv = _f64(uv)
        s = 6.0 * uv[..., 0] - np.clip(np.floor(6.0 * uv[..., 0]), 0, 5)
        al, be = 2.0 * s - 1.0, 2.0 * uv[..., 1] - 1.0
        return 24.0 / (1.0 + al * al + be * be) ** 1.5

    def samples(self, shape, ox, oy):
        n = shape[1]
        c = (np.arange(n) + 0.5) / n
        s = np.broadcast_to((c + ox / n)[None, None, :], shape)
        t = np.broadcast_to((c + oy / n)[None, :, None], shape)
        f = np.broadcast_to(np.arange(6)[:, None, None], shape)
        al, be = 2.0 * s - 1.0, 2.0 * t - 1.0
        return self.face_st_to_dir(f, s, t), 4.0 / (1.0 + al * al + be * be) ** 1.5

    def valid(self, shape):
        return np.ones(shape, dtype=bool)

    def solid_angle(self, shape):
        n = shape[1]
        e = 2.0 * np.arange(n + 1) / n - 1.0

        def corner(al, be):  # A(α, β) = atan2(αβ, sqrt(1 + α² + β²))
            return np.arctan2(al * be, np.sqrt(1.0 + al * al + be * be))

        al0, al1 = e[None, :-1], e[None, 1:]  # along i (columns)
        be0, be1 = e[:-1, None], e[1:, None]  # along j (rows)
        om = corner(al1, be1) - corner(al0, be1) - corner(al1, be0) + corner(al0, be0)
        return np.broadcast_to(om, shape).copy()


class MirrorBall(Oracle2D):
    """§2.3: ``d = (2a sqrt(1 − r²), 2b sqrt(1 − r²), 1 − 2r²)``; ``r = sin(θ/2)``."""

    name = "mirror_ball"

    def uv_to_dir(self, uv):
        a, b = _ab(uv)
        r2 = a * a + b * b
        root = np.sqrt(np.clip(1.0 - r2, 0.0, None))
        return np.stack([2 * a * root, 2 * b * root, 1.0 - 2.0 * r2], axis=-1), r2 <= 1.0

    def dir_to_uv(self, d):
        d = _unit(d)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        rho = np.sqrt(x * x + y * y)
        r = np.sin(np.arctan2(rho, z) / 2.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            a, b = r * x / rho, r * y / rho
        # on the axis: the centre for +F, (1, 0) (azimuth 0) for −F
        a = np.where(rho == 0, np.where(z > 0, 0.0, 1.0), a)
        b = np.where(rho == 0, 0.0, b)
        return _uv(a, b)

    def density(self, uv):
        a, b = _ab(uv)
        return np.where(a * a + b * b <= 1.0, 16.0, 0.0)

    def solid_angle(self, shape):
        n = shape[0]
        return _disk_solid_angles(
            n,
            lambda a0, a1, b0, b1: 4.0 * (a1 - a0) * (b1 - b0),  # dω = 4 da db
            lambda a0, a1, b0, b1: 4.0 * rect_disk_area(a0, a1, b0, b1),
        )


def _angular_density_ab(a, b):
    """dω/(da db) = π sin(π r)/r (→ π² at r = 0) (§2.4)."""
    r = np.sqrt(a * a + b * b)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(r > 0, np.pi * np.sin(np.pi * r) / r, np.pi**2)
    return k


class Angular(Oracle2D):
    """§2.4: ``θ = π r``, ``d = ((a/r) sin θ, (b/r) sin θ, cos θ)``."""

    name = "angular"

    def uv_to_dir(self, uv):
        a, b = _ab(uv)
        r = np.sqrt(a * a + b * b)
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.where(r > 0, np.sin(np.pi * r) / r, np.pi)  # sin(πr)/r → π at r = 0
        return np.stack([a * k, b * k, np.cos(np.pi * r)], axis=-1), r <= 1.0

    def dir_to_uv(self, d):
        d = _unit(d)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        rho = np.sqrt(x * x + y * y)
        r = np.arctan2(rho, z) / np.pi
        with np.errstate(invalid="ignore", divide="ignore"):
            a, b = r * x / rho, r * y / rho
        a = np.where(rho == 0, np.where(z > 0, 0.0, 1.0), a)
        b = np.where(rho == 0, 0.0, b)
        return _uv(a, b)

    def density(self, uv):
        a, b = _ab(uv)
        return np.where(a * a + b * b <= 1.0, 4.0 * _angular_density_ab(a, b), 0.0)

    def solid_angle(self, shape):
        x, w = _gauss(12)  # 12 × 12 Gauss–Legendre on interior texels

        def interior(a0, a1, b0, b1):
            a = a0[..., None, None] + (a1 - a0)[..., None, None] * x[:, None]
            b = b0[..., None, None] + (b1 - b0)[..., None, None] * x[None, :]
            k = _angular_density_ab(a, b) * w[:, None] * w[None, :]
            return np.sum(k, axis=(-2, -1)) * (a1 - a0) * (b1 - b0)

        return _disk_solid_angles(
            shape[0],
            interior,
            lambda a0, a1, b0, b1: rect_disk_integral(_angular_density_ab, a0, a1, b0, b1),
        )


class DualParaboloid(Oracle2D):
    """§2.5: left half the front hemisphere (z ≥ 0), right half the back (z < 0);
    ``u' = 2u`` or ``2u − 1``, ``a = 2u' − 1``, ``b = 1 − 2v``."""

    name = "dual_paraboloid"

    def shape(self, size):
        return (size, 2 * size)

    @staticmethod
    def _local(uv):
        uv = _f64(uv)
        back = uv[..., 0] >= 0.5
        up = np.where(back, 2.0 * uv[..., 0] - 1.0, 2.0 * uv[..., 0])
        return back, 2.0 * up - 1.0, 1.0 - 2.0 * uv[..., 1]

    def uv_to_dir(self, uv):
        back, a, b = self._local(uv)
        r2 = a * a + b * b
        s = np.where(back, -1.0, 1.0)
        d = np.stack([s * 2 * a, 2 * b, s * (1.0 - r2)], axis=-1) / (1.0 + r2)[..., None]
        return d, r2 <= 1.0

    def dir_to_uv(self, d):
        d = _unit(d)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        front = z >= 0
        with np.errstate(invalid="ignore", divide="ignore"):  # the unused half at z = ±1
            a = np.where(front, x / (1.0 + z), -x / (1.0 - z))
            b = np.where(front, y / (1.0 + z), y / (1.0 - z))
        up = (1.0 + a) / 2.0
        return np.stack([np.where(front, up / 2.0, (up + 1.0) / 2.0), (1.0 - b) / 2.0], -1)

    def density(self, uv):
        """dω = 4/(1 + r²)² da db and da db = 8 du dv (a = 4u − 1 or 4u − 3)."""
        _, a, b = self._local(uv)
        r2 = a * a + b * b
        return np.where(r2 <= 1.0, 32.0 / (1.0 + r2) ** 2, 0.0)

    def solid_angle(self, shape):
        def q(x, y):  # the closed-form corner function Q of §2.5
            sx, sy = np.sqrt(1.0 + x * x), np.sqrt(1.0 + y * y)
            return 2.0 * (x / sx * np.arctan(y / sx) + y / sy * np.arctan(x / sy))

        half = _disk_solid_angles(
            shape[0],
            lambda a0, a1, b0, b1: q(a1, b1) - q(a0, b1) - q(a1, b0) + q(a0, b0),
            lambda a0, a1, b0, b1: rect_disk_integral(
                lambda a, b: 4.0 / (1.0 + a * a + b * b) ** 2, a0, a1, b0, b1
            ),
        )
        # the back half mirrors a (a_back = −a_front at the same texel offset in its
        # half), and dω is even in a: both halves have the same texel solid angles
        return np.concatenate([half, half], axis=1)


class Octahedral(Oracle2D):
    """§2.6: ``p = 2u − 1`` (→ +X), ``q = 2v − 1`` (→ +Z), the octahedron's pole +Y."""

    name = "octahedral"

    @staticmethod
    def _octa_point(p, q) -> np.ndarray:
        """The octahedron point ``P(p, q)`` (|P|₁ = 1)."""
        h = 1.0 - np.abs(p) - np.abs(q)
        up = h >= 0
        px = np.where(up, p, (1.0 - np.abs(q)) * _sign(p))
        pz = np.where(up, q, (1.0 - np.abs(p)) * _sign(q))
        return np.stack([px, h, pz], axis=-1)

    def uv_to_dir(self, uv):
        uv = _f64(uv)
        pt = self._octa_point(2.0 * uv[..., 0] - 1.0, 2.0 * uv[..., 1] - 1.0)
        ok = (uv[..., 0] >= 0) & (uv[..., 0] <= 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= 1)
        return _unit(pt), ok

    def dir_to_uv(self, d):
        d = _unit(d)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        ell = np.abs(x) + np.abs(y) + np.abs(z)
        p1, q1 = x / ell, z / ell
        p = np.where(y >= 0, p1, (1.0 - np.abs(q1)) * _sign(p1))
        q = np.where(y >= 0, q1, (1.0 - np.abs(p1)) * _sign(q1))
        return np.stack([(p + 1.0) / 2.0, (q + 1.0) / 2.0], axis=-1)

    def density(self, uv):
        """dω = dp dq/|P|³ = 4 du dv/|P|³."""
        uv = _f64(uv)
        pt = self._octa_point(2.0 * uv[..., 0] - 1.0, 2.0 * uv[..., 1] - 1.0)
        return 4.0 / np.sum(pt * pt, axis=-1) ** 1.5

    def solid_angle(self, shape):
        """Each texel split along its diagonal parallel to its quadrant's diamond edge
        (direction (1, −σ(p)σ(q))); each triangle lies in one octahedron face, whose
        planar-triangle solid angle is exact (van Oosterom–Strackee)."""
        n = shape[0]
        e = 2.0 * np.arange(n + 1) / n - 1.0
        p0, q0 = np.meshgrid(e[:-1], e[:-1])  # [j, i]: p from column i, q from row j
        p1, q1 = np.meshgrid(e[1:], e[1:])
        pc, qc = (p0 + p1) / 2, (q0 + q1) / 2
        c00, c10 = self._octa_point(p0, q0), self._octa_point(p1, q0)
        c01, c11 = self._octa_point(p0, q1), self._octa_point(p1, q1)
        # diagonal direction (1, −1) when σ(p)σ(q) = +1: it joins (p0, q1) and (p1, q0)
        anti = (_sign(pc) * _sign(qc))[..., None] > 0
        tri = (
            (c00, c10, c01, c11, c01, c10),  # split by (p0, q1)–(p1, q0)
            (c00, c10, c11, c00, c11, c01),  # split by (p0, q0)–(p1, q1)
        )
        om = np.zeros((n, n))
        for k, (a1, b1, cc1, a2, b2, cc2) in enumerate(tri):
            m = anti[..., 0] if k == 0 else ~anti[..., 0]
            om = om + np.where(m, _tri_solid_angle(a1, b1, cc1) + _tri_solid_angle(a2, b2, cc2), 0)
        return om


def _tri_solid_angle(a, b, c) -> np.ndarray:
    """Solid angle of the planar triangle ABC seen from the origin:
    ``2 atan2(|A·(B×C)|, |A||B||C| + (A·B)|C| + (A·C)|B| + (B·C)|A|)``."""
    la, lb, lc = (np.sqrt(np.sum(x * x, axis=-1)) for x in (a, b, c))
    num = np.abs(np.sum(a * np.cross(b, c), axis=-1))
    den = (
        la * lb * lc
        + np.sum(a * b, axis=-1) * lc
        + np.sum(a * c, axis=-1) * lb
        + np.sum(b * c, axis=-1) * la
    )
    return 2.0 * np.arctan2(num, den)


#: the oracle of every projection, by envmap's registry name
ORACLES = {
    o.name: o
    for o in (LatLong(), CubeMap(), MirrorBall(), Angular(), DualParaboloid(), Octahedral())
}


def render(fn, projection: str, size: int, samples_per_axis: int = 8, rotation=None):
    """Texel averages of the radiance ``fn`` in ``projection`` at ``size``, from the
    oracle's geometry: ``samples_per_axis²`` regular samples per texel, each weighted by the
    oracle's density dω/(du dv), so a texel holds ``(1/Ω) ∫_texel L dω`` up to the
    sampling error; texels whose centre is outside the domain are 0.

    Parameters
    ----------
    fn : probes_synth analytic scene or callable
        Radiance at unit directions ``(..., 3)`` → ``(..., C)``, evaluated through
        :func:`probes_synth.analytic.radiance`.
    projection : str
        envmap registry name (a key of :data:`ORACLES`).
    size : int
        Height in texels, as :func:`envmap.convert`.
    samples_per_axis : int
        Samples per texel axis.
    rotation : (3, 3) array, optional
        Content rotation Q: the map holds ``fn(Q⁻¹ d)``.

    Returns
    -------
    EnvMap
        The texel averages (the container only: no envmap geometry was used).
    """
    from envmap import EnvMap
    from probes_synth.analytic import radiance

    o = ORACLES[projection]
    shape = o.shape(int(size))
    offs = (np.arange(samples_per_axis) + 0.5) / samples_per_axis - 0.5
    acc = 0.0
    wsum = np.zeros(shape)
    for oy in offs:
        for ox in offs:
            d, w = o.samples(shape, ox, oy)
            if rotation is not None:
                d = d @ _f64(rotation)  # rows: Qᵀ d = Q⁻¹ d
            acc = acc + radiance(fn, d) * w[..., None]
            wsum = wsum + w
    with np.errstate(invalid="ignore", divide="ignore"):
        px = np.where(wsum[..., None] > 0, acc / wsum[..., None], 0.0)
    px = np.where(o.valid(shape)[..., None], px, 0.0)
    return EnvMap(px.astype(np.float32), projection, {"provenance": ("oracle render",)})
