"""Compiled (numba) kernels of the ray tracer: nearest hits, shadow tests, direct light.

The same operations as the numpy path of :mod:`probes_synth.tracer` and
:mod:`envmap.raytrace.primitives`, one ray at a time instead of one array pass per
primitive kind and light sample: the numpy tracer spends most of its time building
``(n, m)`` distance matrices for every shadow ray batch (≈ 10 batches per shaded ray),
here a shadow ray stops at its first occluder, and an area light's shadow rays test
only the rows that can block them from the shading point (per light and point: a row's
bounding ball against the capsule around the segment to the light's ball, a plane by
the side of the point, an inside box by whether the point lies inside it).

Layout (built by :func:`flatten` from :class:`envmap.raytrace.PackedShapes`): every
primitive is one row of ``rows (m, 24)`` float64 with its kind in ``kinds (m,)`` and
its object id in ``oids (m,)``, ordered by kind (in the packed order) and then by index
within the kind.  A ray takes the first strictly nearest row, which is the numpy path's
tie rule (``argmin`` within a kind, strict ``<`` across kinds in order).  Row fields:

* sphere: centre (0:3), radius (3), ``|c|² − r²`` (4);
* plane: point (0:3), unit normal (3:6), ``point·normal`` (6);
* box: min (0:3), max (3:6), inside flag (6);
* rect: centre (0:3), half-axes u (3:6), v (6:9), unit normal (9:12), dual axes du
  (12:15), dv (15:18), ``c·n``, ``c·du``, ``c·dv`` (18:21).

Window rects cut ``inside`` boxes (``windows (w, 13)``: centre, unit normal, du, dv,
tolerance).  Every kernel takes a ``[lo, hi)`` range of its rays, so callers split the
work over threads (the kernels release the GIL); compiled code is cached on disk
(``cache=True``): the first call in a process loads it (≈ 1.0–1.2 s CPU, after numba's
own import ≈ 0.7–1.2 s), the first ever compiles it (≈ 12–15 s CPU;
benchmarks/bench_synth.py).
The cache lives in ``NUMBA_CACHE_DIR`` when set, else next to this file
(``__pycache__``), else, when the package directory is read-only, in the user cache
dir (``$XDG_CACHE_HOME/numba``, default ``~/.cache/numba``): numba's own fallback order
(tests/test_tracer_engines.py).
This module imports numba: import it only where a trace runs (``envmap --help``,
``import envmap`` and ``envmap sh`` must not load numba).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from envmap.raytrace.primitives import EDGE_EPS, TMIN, PackedShapes, rect_frame

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

#: primitive kind → kind code of the rows
KIND_CODE = {"sphere": 0, "plane": 1, "box": 2, "rect": 3}
ROW = 24
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


def _sphere_rows(arrs: tuple[F64, ...]) -> F64:
    c, r = arrs
    out = np.zeros((len(r), ROW))
    out[:, 0:3], out[:, 3] = c, r
    out[:, 4] = np.sum(c * c, axis=1) - r * r
    return out


def _plane_rows(arrs: tuple[F64, ...]) -> F64:
    p, n = arrs
    out = np.zeros((len(p), ROW))
    out[:, 0:3], out[:, 3:6], out[:, 6] = p, n, np.sum(p * n, axis=1)
    return out


def _box_rows(arrs: tuple[F64, ...]) -> F64:
    lo, hi, inside = arrs
    out = np.zeros((len(lo), ROW))
    out[:, 0:3], out[:, 3:6], out[:, 6] = lo, hi, inside
    return out


def _rect_rows(arrs: tuple[F64, ...]) -> F64:
    c, u, v = arrs
    n, du, dv = rect_frame(c, u, v)
    out = np.zeros((len(c), ROW))
    out[:, 0:3], out[:, 3:6], out[:, 6:9] = c, u, v
    out[:, 9:12], out[:, 12:15], out[:, 15:18] = n, du, dv
    out[:, 18] = np.sum(c * n, axis=1)
    out[:, 19] = np.sum(c * du, axis=1)
    out[:, 20] = np.sum(c * dv, axis=1)
    return out


_ROWS = {"sphere": _sphere_rows, "plane": _plane_rows, "box": _box_rows, "rect": _rect_rows}


def flatten(packed: PackedShapes) -> tuple[I64, F64, I64, I64, F64, dict[str, int]]:
    """``(segs (S, 3), rows (m, 24), kinds (m,), oids (m,), windows (w, 13), first)`` of
    ``packed`` (see the module doc); the rows of one kind follow its local order, from
    row ``first[kind]``; ``segs`` holds (kind code, first row, end row) per kind."""
    rows, kinds, oids = [np.zeros((0, ROW))], [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    first = {}
    for kind, (ids, arrs) in packed.kinds.items():
        first[kind] = sum(len(k) for k in kinds)
        rows.append(_ROWS[kind](arrs))
        kinds.append(np.full(len(ids), KIND_CODE[kind], dtype=np.int64))
        oids.append(np.asarray(ids, dtype=np.int64))
    wc, wn, wdu, wdv = packed.windows
    tol = 1e-6 * (1.0 + np.abs(wc).max(axis=1, initial=0.0))
    windows = np.concatenate([wc, wn, wdu, wdv, tol[:, None]], axis=1)
    segs = np.array(
        [(KIND_CODE[k], a, a + len(packed.kinds[k][0])) for k, a in first.items()],
        dtype=np.int64,
    ).reshape(-1, 3)
    return segs, np.concatenate(rows), np.concatenate(kinds), np.concatenate(oids), windows, first


# ------------------------------------------------------------------------------------
# one ray against one primitive (the numpy kernels' formulas, same order of operations)
# ------------------------------------------------------------------------------------
@njit(**_JIT)
def _fmin(a: float, b: float) -> float:
    """``np.fmin``: the smaller, ignoring a NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a < b else b


@njit(**_JIT)
def _fmax(a: float, b: float) -> float:
    """``np.fmax``: the larger, ignoring a NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a > b else b


@njit(**_JIT)
def _cut(wins, px, py, pz) -> bool:
    """Whether point ``p`` on an inside box's face lies in a window rect."""
    for w in range(wins.shape[0]):
        qx, qy, qz = px - wins[w, 0], py - wins[w, 1], pz - wins[w, 2]
        if (
            abs(qx * wins[w, 3] + qy * wins[w, 4] + qz * wins[w, 5]) <= wins[w, 12]
            and abs(qx * wins[w, 6] + qy * wins[w, 7] + qz * wins[w, 8]) <= 1
            and abs(qx * wins[w, 9] + qy * wins[w, 10] + qz * wins[w, 11]) <= 1
        ):
            return True
    return False


# The primitive tests take scalars (a row's fields as a tuple, read by the small
# ``_*_row`` functions): an array argument of a numba-inlined function with branches can
# cost an atomic incref / decref pair per call, which the reference-count pruning does
# not always remove (perf: NRT_incref / NRT_decref were 16 % of the surface kernel's
# time before); the straight-line row readers cost nothing measurable.
@njit(inline="always", **_JIT)
def _sphere_t(s, ox, oy, oz, dx, dy, dz, od, oo) -> float:
    """Distance to the sphere ``s = (c (3), |c|² − r²)`` (inf = miss): nearest root
    beyond TMIN (``primitives.sphere_t``; ``od = o·d``, ``oo = o·o``)."""
    cx, cy, cz, c4 = s
    b = od - (dx * cx + dy * cy + dz * cz)
    c = oo - 2.0 * (ox * cx + oy * cy + oz * cz) + c4
    disc = b * b - c
    if not disc >= 0:
        return np.inf
    sq = math.sqrt(disc)
    t = -b - sq
    if not t > TMIN:
        t = -b + sq
    return t if t > TMIN else np.inf


@njit(inline="always", **_JIT)
def _plane_t(p, ox, oy, oz, dx, dy, dz) -> float:
    """Distance to the two-sided plane ``p = (unit normal (3), point·normal)``
    (``primitives.plane_t``)."""
    n0, n1, n2, k = p
    den = dx * n0 + dy * n1 + dz * n2
    t = (k - (ox * n0 + oy * n1 + oz * n2)) / den
    return t if t > TMIN else np.inf


@njit(inline="always", **_JIT)
def _rect_t(r, ox, oy, oz, dx, dy, dz) -> float:
    """Distance to the two-sided parallelogram ``r = (unit normal (3), du (3), dv (3),
    c·n, c·du, c·dv)`` (``primitives.rect_t``)."""
    n0, n1, n2, u0, u1, u2, v0, v1, v2, cn, cu, cv = r
    den = dx * n0 + dy * n1 + dz * n2
    t = (cn - (ox * n0 + oy * n1 + oz * n2)) / den
    if not t > TMIN or t == np.inf:
        return np.inf
    a = (ox * u0 + oy * u1 + oz * u2) - cu + t * (dx * u0 + dy * u1 + dz * u2)
    if not abs(a) <= 1:
        return np.inf
    b = (ox * v0 + oy * v1 + oz * v2) - cv + t * (dx * v0 + dy * v1 + dz * v2)
    return t if abs(b) <= 1 else np.inf


@njit(inline="always", **_JIT)
def _box_t(bx, ox, oy, oz, dx, dy, dz, ix, iy, iz):
    """``(t, on_inside)``: distance to the box ``bx = (min (3), max (3), inside flag)``
    (slab method, inverse direction ``ix, iy, iz``; inf = miss) and whether it is an
    inside box's hit, which the caller cuts by the window rects (:func:`_cut`) where
    it matters.  An inside box is hit on its inner faces and blocked at once when the
    origin lies on a face plane it leaves through (``primitives.box_t``)."""
    lo0, lo1, lo2, hi0, hi1, hi2, flag = bx
    inside = flag != 0.0
    t1x, t2x = (lo0 - ox) * ix, (hi0 - ox) * ix
    t1y, t2y = (lo1 - oy) * iy, (hi1 - oy) * iy
    t1z, t2z = (lo2 - oz) * iz, (hi2 - oz) * iz
    if t1x == t1x and t2x == t2x and t1y == t1y and t2y == t2y and t1z == t1z and t2z == t2z:
        # no NaN (the usual case): np.fmin / np.fmax are min / max
        tnear = max(max(min(t1x, t2x), min(t1y, t2y)), min(t1z, t2z))
        tfar = min(min(max(t1x, t2x), max(t1y, t2y)), max(t1z, t2z))
    else:  # 0 · inf on a face plane parallel to the ray: NaN ignored like np.fmin
        tnear = _fmax(_fmax(_fmin(t1x, t2x), _fmin(t1y, t2y)), _fmin(t1z, t2z))
        tfar = _fmin(_fmin(_fmax(t1x, t2x), _fmax(t1y, t2y)), _fmax(t1z, t2z))
    t = tfar if (inside or tnear <= TMIN) else tnear
    if inside and tfar <= TMIN and tfar > -EDGE_EPS:
        t = 2.0 * TMIN
    if not (tnear <= tfar and t > TMIN):
        return np.inf, False
    return t, inside


@njit(inline="always", **_JIT)
def _row_t(rows, kinds, wins, i, ox, oy, oz, dx, dy, dz, od, oo, lim) -> float:
    """Distance along the ray to row ``i`` (inf = miss; ``od = o·d``, ``oo = o·o``),
    cut by the window rects unless ``t > lim`` (a hit farther than ``lim`` decides
    nothing: the window test is skipped and ``t`` returned as is).  Inlined into the
    shadow rays' candidate loop (measured 8–10 % faster than a call)."""
    kind = kinds[i]
    if kind == 0:
        return _sphere_t(_sphere_row(rows, i), ox, oy, oz, dx, dy, dz, od, oo)
    if kind == 1:
        return _plane_t(_plane_row(rows, i), ox, oy, oz, dx, dy, dz)
    if kind == 3:
        return _rect_t(_rect_row(rows, i), ox, oy, oz, dx, dy, dz)
    t, on_inside = _box_t(_box_row(rows, i), ox, oy, oz, dx, dy, dz, 1 / dx, 1 / dy, 1 / dz)
    if on_inside and t <= lim and wins.shape[0] and _cut(wins, ox + t * dx, oy + t * dy,
                                                         oz + t * dz):  # fmt: skip
        return np.inf
    return t


@njit(**_JIT)
def _sphere_row(rows, i):
    """Sphere row ``i`` as :func:`_sphere_t`'s tuple."""
    return rows[i, 0], rows[i, 1], rows[i, 2], rows[i, 4]


@njit(**_JIT)
def _plane_row(rows, i):
    """Plane row ``i`` as :func:`_plane_t`'s tuple."""
    return rows[i, 3], rows[i, 4], rows[i, 5], rows[i, 6]


@njit(**_JIT)
def _rect_row(rows, i):
    """Rect row ``i`` as :func:`_rect_t`'s tuple."""
    return (rows[i, 9], rows[i, 10], rows[i, 11], rows[i, 12], rows[i, 13], rows[i, 14],
            rows[i, 15], rows[i, 16], rows[i, 17], rows[i, 18], rows[i, 19],
            rows[i, 20])  # fmt: skip


@njit(**_JIT)
def _box_row(rows, i):
    """Box row ``i`` as :func:`_box_t`'s tuple."""
    return (rows[i, 0], rows[i, 1], rows[i, 2], rows[i, 3], rows[i, 4], rows[i, 5], rows[i, 6])


@njit(**_JIT)
def _scan(segs, rows, wins, ox, oy, oz, dx, dy, dz, any_hit):
    """One ray against the rows in order (``segs (S, 3)``: kind, first row, end row;
    one kind per segment keeps the branch predictable): ``(t, row)`` of the nearest hit,
    the first row on ties (the numpy path's rule: ``argmin`` within a kind, strict
    ``<`` across kinds), ``(inf, −1)`` on a miss; with ``any_hit`` the first hit found
    (a sun shadow ray).  Scalar indexing only: an array view per test costs an atomic
    reference count."""
    ix, iy, iz = 1.0 / dx, 1.0 / dy, 1.0 / dz
    od = ox * dx + oy * dy + oz * dz
    oo = ox * ox + oy * oy + oz * oz
    best = np.inf
    k = -1
    for s in range(segs.shape[0]):
        kind, a, b = segs[s, 0], segs[s, 1], segs[s, 2]
        for i in range(a, b):
            if kind == 0:
                t = _sphere_t(_sphere_row(rows, i), ox, oy, oz, dx, dy, dz, od, oo)
            elif kind == 1:
                t = _plane_t(_plane_row(rows, i), ox, oy, oz, dx, dy, dz)
            elif kind == 3:
                t = _rect_t(_rect_row(rows, i), ox, oy, oz, dx, dy, dz)
            else:
                t, on_inside = _box_t(_box_row(rows, i), ox, oy, oz, dx, dy, dz, ix, iy, iz)
                if (on_inside and t < best and wins.shape[0]
                        and _cut(wins, ox + t * dx, oy + t * dy, oz + t * dz)):  # fmt: skip
                    t = np.inf
            if t < best:
                best = t
                k = i
                if any_hit:
                    return best, k
    return best, k


@njit(**_JIT)
def hits(segs, rows, kinds, oids, wins, o, d, t_out, n_out, obj_out, lo, hi) -> None:
    """Nearest hits of rays ``o, d (n, 3)`` (``d`` unit), rays ``lo … hi − 1``: distance
    ``t_out (n,)`` (inf = miss), normal ``n_out (n, 3)`` facing the ray (0 on a miss),
    object id ``obj_out (n,)`` (−1 = miss); as :func:`envmap.raytrace.intersect`."""
    for i in range(lo, hi):
        ox, oy, oz, dx, dy, dz = o[i, 0], o[i, 1], o[i, 2], d[i, 0], d[i, 1], d[i, 2]
        t, k = _scan(segs, rows, wins, ox, oy, oz, dx, dy, dz, False)
        nx = ny = nz = 0.0
        if k >= 0:
            tf = t if t < np.inf else 0.0
            px, py, pz = ox + tf * dx, oy + tf * dy, oz + tf * dz
            kind = kinds[k]
            if kind == 0:
                r = rows[k, 3]
                nx, ny, nz = (px - rows[k, 0]) / r, (py - rows[k, 1]) / r, (pz - rows[k, 2]) / r
            elif kind == 1:
                nx, ny, nz = rows[k, 3], rows[k, 4], rows[k, 5]
            elif kind == 3:
                nx, ny, nz = rows[k, 9], rows[k, 10], rows[k, 11]
            else:  # box: the face nearest to p (first of −x −y −z +x +y +z on ties)
                f = 0
                best = abs(px - rows[k, 0])
                for q in range(1, 6):
                    dq = abs((px, py, pz)[q % 3] - rows[k, q])
                    if dq < best:
                        best = dq
                        f = q
                s = -1.0 if f < 3 else 1.0
                nx = s if f % 3 == 0 else 0.0
                ny = s if f % 3 == 1 else 0.0
                nz = s if f % 3 == 2 else 0.0
            if nx * dx + ny * dy + nz * dz > 0:
                nx, ny, nz = -nx, -ny, -nz
        t_out[i] = t
        n_out[i, 0], n_out[i, 1], n_out[i, 2] = nx, ny, nz
        obj_out[i] = oids[k] if k >= 0 else -1


# ------------------------------------------------------------------------------------
# direct light of course-model surfaces (tracer._NumpyEngine.direct, per hit)
# ------------------------------------------------------------------------------------
@njit(**_JIT)
def _bounds(rows, kinds, lights):
    """Bounds for the shadow-ray cull (:func:`_cull_lists`): per row ``(centre (3),
    radius)`` of a ball around it and its cull rule (0 ball, 1 plane, 2 inside box); per
    light the centre and half extents of its axis-aligned box; and a margin far above
    rounding."""
    nr = rows.shape[0]
    rb = np.zeros((nr, 4))
    rule = np.zeros(nr, dtype=np.int64)
    big = 0.0
    for r in range(nr):
        kd = kinds[r]
        if kd == 0:
            rb[r, 0], rb[r, 1], rb[r, 2], rb[r, 3] = rows[r, 0], rows[r, 1], rows[r, 2], rows[r, 3]
        elif kd == 3:
            nu = math.sqrt(rows[r, 3] ** 2 + rows[r, 4] ** 2 + rows[r, 5] ** 2)
            nv = math.sqrt(rows[r, 6] ** 2 + rows[r, 7] ** 2 + rows[r, 8] ** 2)
            rb[r, 0], rb[r, 1], rb[r, 2], rb[r, 3] = rows[r, 0], rows[r, 1], rows[r, 2], nu + nv
        elif kd == 2 and rows[r, 6] != 0.0:
            rule[r] = 2
        elif kd == 2:
            for a in range(3):
                rb[r, a] = 0.5 * (rows[r, a] + rows[r, 3 + a])
            rb[r, 3] = 0.5 * math.sqrt(
                (rows[r, 3] - rows[r, 0]) ** 2 + (rows[r, 4] - rows[r, 1]) ** 2
                + (rows[r, 5] - rows[r, 2]) ** 2
            )  # fmt: skip
        else:
            rule[r] = 1
        for a in range(6 if kd == 2 else 3):
            big = max(big, abs(rows[r, a]))
        big = max(big, abs(rb[r, 3]))
    lb = np.zeros((lights.shape[0], 7))
    for li in range(lights.shape[0]):
        j = lights[li]
        for a in range(3):
            lb[li, a] = rows[j, a]
            if kinds[j] == 0:
                lb[li, 3 + a] = rows[j, 3]
            else:
                lb[li, 3 + a] = abs(rows[j, 3 + a]) + abs(rows[j, 6 + a])
        lb[li, 6] = math.sqrt(lb[li, 3] ** 2 + lb[li, 4] ** 2 + lb[li, 5] ** 2)
    return rb, rule, lb, 1e-6 * (1.0 + big)


#: cull-list entry codes (:func:`_cull_lists`): a ball tested against the capsule; a
#: plane left out when the point lies on the light's side (>, <); an inside box left
#: out when the point lies inside it; a row that is always tested
BALL, PLANE_POS, PLANE_NEG, INSIDE_BOX, ALWAYS = 0, 1, 2, 3, 4


@njit(**_JIT)
def _cull_lists(rows, kinds, lights):
    """Per light ``li`` the rows other than its own that may block its shadow rays, as
    ``(code, row, params (4,))`` entries ``[0, count[li])`` of ``code (L, m)``, ``row
    (L, m)``, ``par (L, m, 4)``: what :func:`surface` tests per shading point, with the
    light's part of every rule (:func:`_bounds`) evaluated once.  A ball: its centre and
    its radius + the light's ball radius + the margin; a plane: its unit normal and
    ``point·normal``, coded by the side the light's box lies strictly on (a plane
    through the light's box: ``ALWAYS``); an inside box that holds the light's box by
    the margin: ``INSIDE_BOX`` (else ``ALWAYS``).  Entries are grouped by code."""
    rb, rule, lb, margin = _bounds(rows, kinds, lights)
    nl, nr = lights.shape[0], rows.shape[0]
    code = np.zeros((nl, nr), dtype=np.int64)
    row = np.zeros((nl, nr), dtype=np.int64)
    par = np.zeros((nl, nr, 4))
    count = np.zeros(nl, dtype=np.int64)
    lc = np.zeros((nl, 4))
    for li in range(nl):
        j = lights[li]
        cx, cy, cz, rl = lb[li, 0], lb[li, 1], lb[li, 2], lb[li, 6]
        lc[li, 0], lc[li, 1], lc[li, 2] = cx, cy, cz
        for want in range(5):  # grouped by code: one branch per group
            for r in range(nr):
                if r == j:
                    continue
                ru = rule[r]
                if ru == 0:
                    c = BALL
                elif ru == 1:
                    sl = cx * rows[r, 3] + cy * rows[r, 4] + cz * rows[r, 5] - rows[r, 6]
                    sp = (abs(rows[r, 3]) * lb[li, 3] + abs(rows[r, 4]) * lb[li, 4]
                          + abs(rows[r, 5]) * lb[li, 5] + margin)  # fmt: skip
                    c = PLANE_POS if sl - sp > 0 else (PLANE_NEG if sl + sp < 0 else ALWAYS)
                else:
                    c = INSIDE_BOX
                    for ax in range(3):
                        lo, hi = rows[r, ax], rows[r, 3 + ax]
                        ca, ea = lb[li, ax], lb[li, 3 + ax] + margin
                        if not (lo < ca - ea and ca + ea < hi):
                            c = ALWAYS
                if c != want:
                    continue
                n = count[li]
                code[li, n], row[li, n] = c, r
                if c == BALL:
                    par[li, n, 0], par[li, n, 1], par[li, n, 2] = rb[r, 0], rb[r, 1], rb[r, 2]
                    par[li, n, 3] = rb[r, 3] + rl + margin
                elif c == PLANE_POS or c == PLANE_NEG:
                    par[li, n, 0], par[li, n, 1], par[li, n, 2] = rows[r, 3], rows[r, 4], rows[r, 5]
                    par[li, n, 3] = rows[r, 6]
                count[li] = n + 1
    return code, row, par, count, lc


@njit(inline="always", **_JIT)
def _course(nx, ny, nz, lx, ly, lz, ex, ey, ez, cd0, cd1, cd2, mat):
    """Course diffuse + specular per unit ``C_L`` (§5.1), per channel; 0 where
    ``N·L ≤ 0``.  ``mat``: the material's ``(k_D, k_S, C_S (3), h, blinn)``, scalars
    (an array argument of an inlined function costs a reference count per call)."""
    cos_a = nx * lx + ny * ly + nz * lz
    if not cos_a > 0:
        return 0.0, 0.0, 0.0
    kd, ks, cs0, cs1, cs2, h, blinn = mat
    if ks != 0.0:
        if blinn:
            hx, hy, hz = lx + ex, ly + ey, lz + ez
            hn = max(math.sqrt(hx * hx + hy * hy + hz * hz), 1e-300)
            c = nx * (hx / hn) + ny * (hy / hn) + nz * (hz / hn)
        else:
            rx = 2.0 * cos_a * nx - lx
            ry = 2.0 * cos_a * ny - ly
            rz = 2.0 * cos_a * nz - lz
            c = rx * ex + ry * ey + rz * ez
        spec = max(c, 0.0) ** h
        return (kd * cd0 * cos_a + ks * cs0 * spec,
                kd * cd1 * cos_a + ks * cs1 * spec,
                kd * cd2 * cos_a + ks * cs2 * spec)  # fmt: skip
    # k_S = 0 (diffuse): the specular term adds exactly 0
    return kd * cd0 * cos_a, kd * cd1 * cos_a, kd * cd2 * cos_a


@njit(**_JIT)
def surface(
    segs, rows, kinds, wins, o, d, t, nrm, obj, idx, cd, course, blinn, ambient,
    sun, lights, emission, jitter, out, lo, hi,
) -> None:  # fmt: skip
    """Ambient + sun + area-light radiance of the course-model surface hits
    ``idx[lo:hi]`` of rays ``o, d (n, 3)``, written to ``out[idx] (n, 3)``.

    Parameters
    ----------
    o, d : (n, 3) float64
        The rays (``d`` unit); ``t (n,)``, ``nrm (n, 3)``, ``obj (n,)``: their hits
        (:func:`hits`): point ``o + t d``, unit normal facing the viewer, object id (a
        row of ``course (N, 10)``: C_D C_S k_A k_D k_S h; ``blinn (N,)``).
    idx : (m,) int64
        The rays that hit a course-model surface.
    cd : (m, 3) or (0, 3) float64
        Diffuse colour per hit (textures applied), or empty: ``C_D`` of the material.
    ambient : (3,) float64
        ``C_A``.
    sun : (7,) float64
        ``[on, direction (3), C_L (3)]``, ``C_L = L_s Ω_s / π``.
    lights : (L,) int64
        Row of each area light (a sphere or a rect); ``emission (L, 3)`` its radiance.
    jitter : (L, k², m, 2) float64
        Uniform numbers in [0, 1) per light, stratum and hit: stratum ``s`` samples
        at ``((s // k, s % k) + jitter) / k`` (``tracer._strata``).
    """
    kk = jitter.shape[1]
    k = round(math.sqrt(kk))
    kf = float(k)
    # each stratum's cell (s // k, s % k) as floats, once (not two integer divisions per
    # sample; the same values, no measurable change in time)
    cell = np.empty((kk, 2))
    for s in range(kk):
        cell[s, 0], cell[s, 1] = s // k, s % k
    c_sun = sun[4:7].copy()
    tex = cd.shape[0] > 0
    # per rect light: unit normal u × v / |u × v| and area 4 |u × v|
    rn = np.zeros((lights.shape[0], 4))
    for li in range(lights.shape[0]):
        j = lights[li]
        if kinds[j] != 3:
            continue
        cx = rows[j, 4] * rows[j, 8] - rows[j, 5] * rows[j, 7]
        cy = rows[j, 5] * rows[j, 6] - rows[j, 3] * rows[j, 8]
        cz = rows[j, 3] * rows[j, 7] - rows[j, 4] * rows[j, 6]
        cn = math.sqrt(cx * cx + cy * cy + cz * cz)
        rn[li, 0], rn[li, 1], rn[li, 2], rn[li, 3] = cx / cn, cy / cn, cz / cn, 4.0 * cn
    code, row, par, count, lc = _cull_lists(rows, kinds, lights)
    cand = np.empty(rows.shape[0], dtype=np.int64)
    for q in range(lo, hi):
        i = idx[q]
        ti = t[i]
        px, py, pz = o[i, 0] + ti * d[i, 0], o[i, 1] + ti * d[i, 1], o[i, 2] + ti * d[i, 2]
        nx, ny, nz = nrm[i, 0], nrm[i, 1], nrm[i, 2]
        ex, ey, ez = -d[i, 0], -d[i, 1], -d[i, 2]
        m = obj[i]
        if tex:
            cd0, cd1, cd2 = cd[q, 0], cd[q, 1], cd[q, 2]
        else:
            cd0, cd1, cd2 = course[m, 0], course[m, 1], course[m, 2]
        ka = course[m, 6]
        mat = (course[m, 7], course[m, 8], course[m, 3], course[m, 4], course[m, 5],
               course[m, 9], blinn[m])  # fmt: skip
        v0 = ambient[0] * cd0 * ka
        v1 = ambient[1] * cd1 * ka
        v2 = ambient[2] * cd2 * ka
        # offset off the surface (tracer._offset)
        eps = 1e-7 * (1.0 + max(abs(px), abs(py), abs(pz)))
        qx, qy, qz = px + nx * eps, py + ny * eps, pz + nz * eps
        oo = qx * qx + qy * qy + qz * qz
        if sun[0] != 0.0:
            lx, ly, lz = sun[1], sun[2], sun[3]
            if (
                nx * lx + ny * ly + nz * lz > 0
                and _scan(segs, rows, wins, qx, qy, qz, lx, ly, lz, True)[1] < 0
            ):
                c0, c1, c2 = _course(nx, ny, nz, lx, ly, lz, ex, ey, ez, cd0, cd1, cd2, mat)
                v0 += c_sun[0] * c0
                v1 += c_sun[1] * c1
                v2 += c_sun[2] * c2
        for li in range(lights.shape[0]):
            j = lights[li]
            sphere = kinds[j] == 0
            # the rows that may block a shadow ray from q into the light (conservative,
            # so the visibility is that of testing every row): of the light's cull list
            # (_cull_lists) a ball is left out when it lies farther than its radius +
            # the light's ball radius from the segment q → light centre (then no segment
            # from q into the light's ball meets it); a plane when q lies strictly on the
            # light's side; an inside box when q lies inside it.  Branch-free appends.
            sx, sy, sz = lc[li, 0] - qx, lc[li, 1] - qy, lc[li, 2] - qz
            ss = sx * sx + sy * sy + sz * sz
            inv = 1.0 / ss if ss > 0 else 0.0  # rounding far below the balls' margin
            nc = 0
            for c in range(count[li]):
                cc, r = code[li, c], row[li, c]
                if cc == BALL:
                    wx, wy, wz = par[li, c, 0] - qx, par[li, c, 1] - qy, par[li, c, 2] - qz
                    u = min(max((wx * sx + wy * sy + wz * sz) * inv, 0.0), 1.0)
                    fx, fy, fz = wx - u * sx, wy - u * sy, wz - u * sz
                    keep = not (fx * fx + fy * fy + fz * fz > par[li, c, 3] * par[li, c, 3])
                elif cc == PLANE_POS or cc == PLANE_NEG:  # plane_t's numerator: q's side
                    num = par[li, c, 3] - (qx * par[li, c, 0] + qy * par[li, c, 1]
                                           + qz * par[li, c, 2])  # fmt: skip
                    keep = not (num < 0) if cc == PLANE_POS else not (num > 0)
                elif cc == INSIDE_BOX:
                    keep = not (rows[r, 0] < qx < rows[r, 3] and rows[r, 1] < qy < rows[r, 4]
                                and rows[r, 2] < qz < rows[r, 5])  # fmt: skip
                else:
                    keep = True
                cand[nc] = r
                nc += keep
            a0 = a1 = a2 = 0.0
            if sphere:  # uniform in the cone it subtends: cone and frame once per point
                sph = _sphere_row(rows, j)
                rad = rows[j, 3]
                wx, wy, wz = rows[j, 0] - px, rows[j, 1] - py, rows[j, 2] - pz
                dist = math.sqrt(wx * wx + wy * wy + wz * wz)
                wx, wy, wz = wx / dist, wy / dist, wz / dist
                sin2 = min((rad / dist) ** 2, 1.0)
                cmax = math.sqrt(1.0 - sin2)
                factor = 2.0 * (1.0 - cmax) if dist > rad else 0.0  # Ω/π
                if not factor > 0:
                    continue  # inside the light: every sample is dropped (adds 0)
                # orthonormal frame about w (envmap.raytrace.orthonormal_frame)
                sg = 1.0 if wz >= 0 else -1.0
                fa = -1.0 / (sg + wz)
                fb = wx * wy * fa
                t1x, t1y, t1z = 1.0 + sg * wx**2 * fa, sg * fb, -sg * wx
                t2x, t2y, t2z = fb, sg + wy**2 * fa, -wy
            else:  # rect: uniform in area
                rct = _rect_row(rows, j)
            for s in range(kk):
                u0 = (cell[s, 0] + jitter[li, s, q, 0]) / kf
                u1 = (cell[s, 1] + jitter[li, s, q, 1]) / kf
                if sphere:
                    ct = 1.0 - u0 * (1.0 - cmax)
                    st = math.sqrt(max(1.0 - ct * ct, 0.0))
                    ph = 2 * math.pi * u1
                    cp, sp = st * math.cos(ph), st * math.sin(ph)
                    lx = cp * t1x + sp * t2x + ct * wx
                    ly = cp * t1y + sp * t2y + ct * wy
                    lz = cp * t1z + sp * t2z + ct * wz
                else:
                    fu, fv = 2 * u0 - 1, 2 * u1 - 1
                    gx = rows[j, 0] + fu * rows[j, 3] + fv * rows[j, 6] - px
                    gy = rows[j, 1] + fu * rows[j, 4] + fv * rows[j, 7] - py
                    gz = rows[j, 2] + fu * rows[j, 5] + fv * rows[j, 8] - pz
                    dist = math.sqrt(gx * gx + gy * gy + gz * gz)
                    lx, ly, lz = gx / dist, gy / dist, gz / dist
                    cos_e = abs(lx * rn[li, 0] + ly * rn[li, 1] + lz * rn[li, 2])
                    factor = cos_e * rn[li, 3] / (math.pi * dist * dist)
                    if not factor > 0:
                        continue
                if not nx * lx + ny * ly + nz * lz > 0:
                    continue
                # the shadow ray: its nearest hit must be the light (row j at tj) with
                # _scan's tie rule: no earlier row at t ≤ tj, no later row at t < tj;
                # only the candidates can block it, the first blocker decides
                od = qx * lx + qy * ly + qz * lz
                if sphere:
                    tj = _sphere_t(sph, qx, qy, qz, lx, ly, lz, od, oo)
                else:
                    tj = _rect_t(rct, qx, qy, qz, lx, ly, lz)
                if not tj < np.inf:
                    continue
                seen = True
                for c in range(nc):
                    r = cand[c]
                    tr = _row_t(rows, kinds, wins, r, qx, qy, qz, lx, ly, lz, od, oo, tj)
                    if tr < tj or (tr == tj and r < j):
                        seen = False
                        break
                if not seen:
                    continue
                c0, c1, c2 = _course(nx, ny, nz, lx, ly, lz, ex, ey, ez, cd0, cd1, cd2, mat)
                a0 += factor * c0
                a1 += factor * c1
                a2 += factor * c2
            v0 += emission[li, 0] * a0 / kk
            v1 += emission[li, 1] * a1 / kk
            v2 += emission[li, 2] * a2 / kk
        out[i, 0], out[i, 1], out[i, 2] = v0, v1, v2
