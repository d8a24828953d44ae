"""Ray–primitive intersection (vectorised numpy): spheres, planes, boxes, parallelograms.

The kernels (``intersect_spheres`` …) take rays ``o, d (n, 3)`` (``d`` unit) and the
packed arrays of one primitive kind, test all objects of that kind at once and return
``(t (n,), normal (n, 3), k (n,))``: nearest distance (inf on a miss), the unit normal
facing the ray, and the index of the object hit (−1 on a miss).  The distance kernels
(``sphere_t`` …) return the full ``(n, m)`` distance matrices.

:func:`pack_shapes` packs any sequence of shapes per kind (:data:`PRIMITIVES`; a shape
names its kind in ``primitive`` and gives its parameters with ``primitive_params()``),
:func:`intersect` finds the nearest hit over all of them and :func:`nearest_hits` does
so for many rays over a thread pool.  Used by :mod:`envmap.shading` and by the
probes_synth ray tracer (which adds materials and shading on top).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..registry import Registry

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
TMIN = 1e-9
#: distance (scene units, unit directions) within which a ray's origin counts as on an
#: ``inside`` box's face plane (:func:`box_t`): 10× the probes_synth tracer's normal
#: offset of 1e-7·(1 + |p|) at |p| ≤ 9
EDGE_EPS = 1e-5


class Hit(NamedTuple):
    """Nearest hits: distance ``t (n,)`` (inf = miss), normal ``(n, 3)`` facing the ray,
    object index into ``scene.objects`` ``(n,)`` (−1 = miss)."""

    t: F64
    normal: F64
    obj: I64


def _rowdot(a: F64, b: F64) -> F64:
    return np.einsum("ij,ij->i", a, b)


def _face(n: F64, d: F64) -> F64:
    return np.where(_rowdot(n, d)[:, None] > 0, -n, n)


def _nearest(t: F64) -> tuple[F64, I64]:
    k = np.argmin(t, axis=1)
    tk = np.take_along_axis(t, k[:, None], axis=1)[:, 0]
    return tk, np.where(np.isfinite(tk), k, -1)


# ------------------------------------------------------------------------------------
# intersection kernels: (n, m) distance matrices, then the nearest per ray
# ------------------------------------------------------------------------------------
def sphere_t(o: F64, d: F64, centers: F64, radii: F64, tmin: float = TMIN) -> F64:
    """Distances ``(n, m)`` to ``m`` spheres (inf = miss); nearest root beyond ``tmin``."""
    b = _rowdot(o, d)[:, None] - d @ centers.T
    c = (
        _rowdot(o, o)[:, None]
        - 2.0 * (o @ centers.T)
        + (np.sum(centers * centers, axis=1) - radii * radii)
    )
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t = -b - sq
    t = np.where(t > tmin, t, -b + sq)
    return np.where((disc >= 0) & (t > tmin), t, np.inf)


def intersect_spheres(o: F64, d: F64, centers: F64, radii: F64, tmin: float = TMIN):
    """Nearest sphere hit: ``(t (n,), normal (n, 3), k (n,))``."""
    t, k = _nearest(sphere_t(o, d, centers, radii, tmin))
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    n = (p - centers[np.maximum(k, 0)]) / radii[np.maximum(k, 0)][:, None]
    return t, _face(n, d), k


def plane_t(o: F64, d: F64, points: F64, normals: F64, tmin: float = TMIN) -> F64:
    """Distances ``(n, m)`` to ``m`` two-sided planes (unit normals)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (np.sum(points * normals, axis=1) - o @ normals.T) / (d @ normals.T)
    return np.where(t > tmin, t, np.inf)


def intersect_planes(o: F64, d: F64, points: F64, normals: F64, tmin: float = TMIN):
    """Nearest plane hit: ``(t (n,), normal (n, 3), k (n,))``."""
    t, k = _nearest(plane_t(o, d, points, normals, tmin))
    return t, _face(normals[np.maximum(k, 0)], d), k


def rect_frame(center: F64, u: F64, v: F64) -> tuple[F64, F64, F64]:
    """Unit normals ``(m, 3)`` and dual axes ``du, dv (m, 3)`` of parallelograms, so
    that ``(p − c)·du = a`` and ``(p − c)·dv = b`` for ``p = c + a·u + b·v``."""
    n = np.cross(u, v)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    du = np.cross(v, n)
    du /= np.sum(u * du, axis=1, keepdims=True)
    dv = np.cross(n, u)
    dv /= np.sum(v * dv, axis=1, keepdims=True)
    return n, du, dv


def rect_t(o: F64, d: F64, center: F64, u: F64, v: F64, tmin: float = TMIN) -> F64:
    """Distances ``(n, m)`` to ``m`` two-sided parallelograms ``c + a·u + b·v``."""
    n, du, dv = rect_frame(center, u, v)
    t = plane_t(o, d, center, n, tmin)
    tf = np.where(np.isfinite(t), t, 0.0)
    a = o @ du.T - np.sum(center * du, axis=1) + tf * (d @ du.T)
    b = o @ dv.T - np.sum(center * dv, axis=1) + tf * (d @ dv.T)
    return np.where((np.abs(a) <= 1) & (np.abs(b) <= 1), t, np.inf)


def intersect_rects(o: F64, d: F64, center: F64, u: F64, v: F64, tmin: float = TMIN):
    """Nearest parallelogram hit: ``(t (n,), normal (n, 3), k (n,))``."""
    t, k = _nearest(rect_t(o, d, center, u, v, tmin))
    n, _, _ = rect_frame(center, u, v)
    return t, _face(n[np.maximum(k, 0)], d), k


def box_t(
    o: F64, d: F64, bmin: F64, bmax: F64, inside: NDArray[np.bool_], tmin: float = TMIN
) -> F64:
    """Distances ``(n, m)`` to ``m`` axis-aligned boxes (slab method); an ``inside`` box
    is hit only on its inner faces (at the exit distance).

    A ray that starts on an ``inside`` box's boundary (within :data:`EDGE_EPS` of a
    face plane) and leaves through that face is blocked at once (distance ``2·tmin``):
    a shading point on one wall, offset along that wall's normal only, still lies on an
    adjacent wall's plane at the edge where they meet, and its exit distance there is
    ≤ ``tmin`` — counting that as no hit let the sun's shadow ray out of a closed room
    and drew a bright line along the room's edges in a traced mirror sphere (issue 16).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (bmin[None] - o[:, None]) * inv[:, None]
        t2 = (bmax[None] - o[:, None]) * inv[:, None]
    tnear = np.fmax.reduce(np.fmin(t1, t2), axis=2)
    tfar = np.fmin.reduce(np.fmax(t1, t2), axis=2)
    inner = inside[None]
    t = np.where(inner | (tnear <= tmin), tfar, tnear)
    t = np.where(inner & (tfar <= tmin) & (tfar > -EDGE_EPS), 2.0 * tmin, t)
    return np.where((tnear <= tfar) & (t > tmin), t, np.inf)


def box_normal(p: F64, bmin: F64, bmax: F64) -> F64:
    """Axis normals ``(n, 3)`` of the faces nearest to points ``p`` on boxes (per row)."""
    dist = np.concatenate([np.abs(p - bmin), np.abs(p - bmax)], axis=1)
    f = np.argmin(dist, axis=1)
    n = np.zeros_like(p)
    n[np.arange(len(p)), f % 3] = np.where(f < 3, -1.0, 1.0)
    return n


def intersect_boxes(o: F64, d: F64, bmin: F64, bmax: F64, inside, tmin: float = TMIN):
    """Nearest box hit: ``(t (n,), normal (n, 3), k (n,))``."""
    t, k = _nearest(box_t(o, d, bmin, bmax, np.asarray(inside, dtype=bool), tmin))
    kk = np.maximum(k, 0)
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    return t, _face(box_normal(p, bmin[kk], bmax[kk]), d), k


# ------------------------------------------------------------------------------------
# primitive kinds and packed shapes
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Primitive:
    """A primitive kind: the dtypes of its parameters (one array per parameter, one
    row per object), its distance kernel ``distances(o, d, *arrays, tmin) -> (n, m)``
    and its outward normals ``normals(p (k, 3), arrays, idx (k,)) -> (k, 3)``."""

    dtypes: tuple[type, ...]
    distances: Callable[..., F64]
    normals: Callable[[F64, tuple[F64, ...], I64], F64]


#: primitive kind → :class:`Primitive`; parameters in ``primitive_params()`` order
PRIMITIVES: Registry[Primitive] = Registry("primitive")
PRIMITIVES.add(  # (center (3,), radius)
    "sphere", Primitive((np.float64, np.float64), sphere_t,
                        lambda p, a, k: (p - a[0][k]) / a[1][k][:, None]),
)  # fmt: skip
PRIMITIVES.add(  # (point (3,), unit normal (3,))
    "plane", Primitive((np.float64, np.float64), plane_t, lambda p, a, k: a[1][k])
)
PRIMITIVES.add(  # (min (3,), max (3,), inside)
    "box", Primitive((np.float64, np.float64, np.bool_), box_t,
                     lambda p, a, k: box_normal(p, a[0][k], a[1][k])),
)  # fmt: skip
PRIMITIVES.add(  # (center (3,), half-axis u (3,), half-axis v (3,))
    "rect", Primitive((np.float64, np.float64, np.float64), rect_t,
                      lambda p, a, k: rect_frame(*a)[0][k]),
)  # fmt: skip


@dataclass(frozen=True)
class PackedShapes:
    """Shapes packed per primitive kind for the kernels.

    ``kinds``: kind → (indices into the packed sequence ``(m,)``, parameter arrays), in
    order of first appearance (ties between kinds go to the earlier one);
    ``windows``: centres, unit normals and dual axes ``du, dv`` ``(w, 3)`` of the window
    rects (shapes with ``window`` true), which cut the inner faces of ``inside`` boxes.
    """

    kinds: dict[str, tuple[I64, tuple[F64, ...]]]
    windows: tuple[F64, F64, F64, F64]


def pack_shapes(shapes: Sequence[Any]) -> PackedShapes:
    """Pack ``shapes`` (each with ``primitive``, ``primitive_params()`` and optionally
    ``window``) per kind; indices in the result refer to positions in ``shapes``."""
    groups: dict[str, list[int]] = {}
    win = [o for o in shapes if getattr(o, "window", False)]
    for i, o in enumerate(shapes):
        if not getattr(o, "window", False):
            groups.setdefault(o.primitive, []).append(i)
    kinds = {}
    for kind, ids in groups.items():
        params = [shapes[i].primitive_params() for i in ids]
        dtypes = PRIMITIVES.get(kind).dtypes
        arrs = tuple(
            np.array([q[j] for q in params], dtype=np.float64).astype(dt, copy=False)
            for j, dt in enumerate(dtypes)
        )
        kinds[kind] = (np.array(ids, dtype=np.int64), arrs)
    if win:
        c, u, v = (np.array([w.primitive_params()[j] for w in win], dtype=np.float64)
                   for j in range(3))  # fmt: skip
        wn, du, dv = rect_frame(c, u, v)
        windows = (c, wn, du, dv)
    else:
        windows = tuple(np.zeros((0, 3)) for _ in range(4))
    return PackedShapes(kinds, windows)


def _cut_windows(t: F64, o: F64, d: F64, inside: NDArray[np.bool_], windows) -> F64:
    """Set to inf the inner-face box hits that fall inside a window rect."""
    wc, wn, du, dv = windows
    if len(wc) == 0 or not inside.any():
        return t
    t = t.copy()
    for j in np.flatnonzero(inside):
        tj = t[:, j]
        fin = np.isfinite(tj)
        p = o[fin] + tj[fin, None] * d[fin]
        cut = np.zeros(len(p), dtype=bool)
        for c, n, a_, b_ in zip(wc, wn, du, dv, strict=True):
            q = p - c
            tol = 1e-6 * (1.0 + np.abs(c).max())
            cut |= (np.abs(q @ n) <= tol) & (np.abs(q @ a_) <= 1) & (np.abs(q @ b_) <= 1)
        idx = np.flatnonzero(fin)[cut]
        t[idx, j] = np.inf
    return t


def intersect(packed: PackedShapes, o: F64, d: F64, tmin: float = TMIN) -> Hit:
    """Nearest hit of rays ``o, d (n, 3)`` (``d`` unit) over all packed shapes; the
    object index is the position in the packed sequence."""
    n = len(o)
    best_t = np.full(n, np.inf)
    best_obj = np.full(n, -1, dtype=np.int64)
    best_cls = np.full(n, -1, dtype=np.int64)
    classes = list(packed.kinds)
    for ci, cls in enumerate(classes):
        ids, arrs = packed.kinds[cls]
        t = PRIMITIVES.get(cls).distances(o, d, *arrs, tmin)
        if cls == "box":
            t = _cut_windows(t, o, d, arrs[2], packed.windows)
        tk, k = _nearest(t)
        better = tk < best_t
        best_t = np.where(better, tk, best_t)
        best_obj = np.where(better, ids[np.maximum(k, 0)], best_obj)
        best_cls = np.where(better, ci, best_cls)
    normal = np.zeros((n, 3))
    p = o + np.where(np.isfinite(best_t), best_t, 0.0)[:, None] * d
    for ci, cls in enumerate(classes):
        m = best_cls == ci
        if not m.any():
            continue
        ids, arrs = packed.kinds[cls]
        local = np.searchsorted(ids, best_obj[m])
        normal[m] = PRIMITIVES.get(cls).normals(p[m], arrs, local)
    return Hit(best_t, _face(normal, d), best_obj)


def nearest_hits(
    packed: PackedShapes, origins: ArrayLike, dirs: ArrayLike, *, chunk: int = 1 << 15,
    threads: int | None = None,
) -> Hit:  # fmt: skip
    """Nearest hits of many rays (unit ``dirs (n, 3)``; ``origins`` broadcast), chunked
    over a thread pool (numpy releases the GIL; ``threads`` None = one per usable
    core)."""
    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
    n = len(d)
    t, nrm, obj = np.empty(n), np.empty((n, 3)), np.empty(n, dtype=np.int64)

    def work(s: int) -> None:
        h = intersect(packed, o[s : s + chunk], d[s : s + chunk])
        t[s : s + chunk], nrm[s : s + chunk], obj[s : s + chunk] = h

    with ThreadPoolExecutor(max(1, threads or usable_cores())) as ex:
        list(ex.map(work, range(0, n, chunk)))
    return Hit(t, nrm, obj)


def usable_cores() -> int:
    """CPU cores this process may run on (the default thread-pool size)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
