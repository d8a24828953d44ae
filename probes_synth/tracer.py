"""Vectorised numpy ray tracer for :mod:`probes_synth.scene` scenes.

Primary rays; emissive hits return their emission; a mirror reflects once (the reflected
ray is shaded like a primary one, and a mirror it hits reflects the distant environment
only); diffuse / phong / blinn_phong surfaces get direct light from the sun (directional,
shadow ray) and from emissive rects and spheres (stratified area sampling, soft
shadows), plus the ambient term ``C_A·C_D·k_A``; a miss returns
:meth:`Scene.radiance_distant`.

Light scale (CONVENTIONS §5.3): every light enters the course model through
``C_L = E⊥/π``, E⊥ its irradiance at normal incidence; so a Lambertian surface of albedo
ρ under a sun of radiance L_s and solid angle Ω has radiance ``ρ·L_s·Ω·cos θ/π``, and an
area light contributes ``dC_L = L_e cos θ_e dA/(π d²)``.

The intersection kernels (``intersect_spheres`` …) take rays ``o, d (n, 3)`` (``d`` unit)
and the packed arrays of one shape kind, test all objects of that kind at once and return
``(t (n,), normal (n, 3), k (n,))``: nearest distance (inf on a miss), the unit normal
facing the ray, and the index of the object hit (−1 on a miss).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .scene import Box, Plane, Rect, Scene, Sphere

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
TMIN = 1e-9
ROLE_CODE = {"emit": 0, "surface": 1, "mirror": 2}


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
    is hit only on its inner faces (at the exit distance)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (bmin[None] - o[:, None]) * inv[:, None]
        t2 = (bmax[None] - o[:, None]) * inv[:, None]
    tnear = np.fmax.reduce(np.fmin(t1, t2), axis=2)
    tfar = np.fmin.reduce(np.fmax(t1, t2), axis=2)
    t = np.where(inside[None] | (tnear <= tmin), tfar, tnear)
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
# packed scene
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Packed:
    """A scene's objects packed per shape kind, plus per-object material tables."""

    kinds: dict[type, tuple[I64, tuple[F64, ...]]]  # shape class → (object ids, arrays)
    windows: tuple[F64, F64, F64, F64]  # centres, normals, du, dv of window rects
    role: I64
    emission: F64
    course: F64  # (N, 10): C_D(3) C_S(3) k_A k_D k_S h
    blinn: NDArray[np.bool_]
    reflectance: F64
    textures: tuple[tuple[int, Any], ...]


def _arrays(objs: list[Any]) -> tuple[F64, ...]:
    keys = [k for k in objs[0].__dict__ if k not in ("material", "window")]
    a = {k: np.array([getattr(o, k) for o in objs], dtype=np.float64) for k in keys}
    return {
        Sphere: lambda: (a["center"], a["radius"]),
        Plane: lambda: (a["point"], a["normal"]),
        Box: lambda: (a["min"], a["max"], a["inside"].astype(bool)),
        Rect: lambda: (a["center"], a["u"], a["v"]),
    }[type(objs[0])]()


_T_FUN = {Sphere: sphere_t, Plane: plane_t, Box: box_t, Rect: rect_t}


@functools.lru_cache(maxsize=16)
def pack(scene: Scene) -> Packed:
    """Pack ``scene`` for the kernels (cached per scene value)."""
    objs = scene.objects
    n = len(objs)
    role = np.array([ROLE_CODE[o.material.role] for o in objs], dtype=np.int64)
    emission = np.zeros((n, 3))
    course = np.zeros((n, 10))
    refl = np.zeros((n, 3))
    blinn_flag = np.zeros(n, dtype=bool)
    textures = []
    groups: dict[type, list[int]] = {}
    win = [o for o in objs if isinstance(o, Rect) and o.window]
    for i, o in enumerate(objs):
        if not (isinstance(o, Rect) and o.window):
            groups.setdefault(type(o), []).append(i)
        m = o.material
        emission[i] = getattr(m, "radiance", (0, 0, 0))
        refl[i] = getattr(m, "reflectance", (0, 0, 0))
        if m.role == "surface":
            cd, cs, ka, kd, ks, h, blinn = m.course()
            course[i] = (*cd, *cs, ka, kd, ks, h)
            blinn_flag[i] = blinn
            if m.texture is not None:
                textures.append((i, m.texture))
    kinds = {
        cls: (np.array(ids, dtype=np.int64), _arrays([objs[i] for i in ids]))
        for cls, ids in groups.items()
    }
    if win:
        c = np.array([w.center for w in win], dtype=np.float64)
        u = np.array([w.u for w in win], dtype=np.float64)
        v = np.array([w.v for w in win], dtype=np.float64)
        wn, du, dv = rect_frame(c, u, v)
        windows = (c, wn, du, dv)
    else:
        windows = tuple(np.zeros((0, 3)) for _ in range(4))
    return Packed(kinds, windows, role, emission, course, blinn_flag, refl, tuple(textures))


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


def intersect(packed: Packed, o: F64, d: F64, tmin: float = TMIN) -> Hit:
    """Nearest hit of rays ``o, d (n, 3)`` over all objects of a packed scene."""
    n = len(o)
    best_t = np.full(n, np.inf)
    best_obj = np.full(n, -1, dtype=np.int64)
    best_cls = np.full(n, -1, dtype=np.int64)
    classes = list(packed.kinds)
    for ci, cls in enumerate(classes):
        ids, arrs = packed.kinds[cls]
        t = _T_FUN[cls](o, d, *arrs, tmin)
        if cls is Box:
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
        normal[m] = _normals(cls, p[m], arrs, local)
    return Hit(best_t, _face(normal, d), best_obj)


_NORMAL_FUN = {
    Sphere: lambda p, a, k: (p - a[0][k]) / a[1][k][:, None],
    Plane: lambda p, a, k: a[1][k],
    Box: lambda p, a, k: box_normal(p, a[0][k], a[1][k]),
    Rect: lambda p, a, k: rect_frame(*a)[0][k],
}


def _normals(cls: type, p: F64, arrs: tuple[F64, ...], k: I64) -> F64:
    """Outward (un-faced) normals at points ``p`` on objects ``k`` of one kind."""
    return _NORMAL_FUN[cls](p, arrs, k)


# ------------------------------------------------------------------------------------
# shading
# ------------------------------------------------------------------------------------
def _offset(p: F64, n: F64) -> F64:
    return p + n * (1e-7 * (1.0 + np.abs(p).max(axis=1, keepdims=True)))


def _course_terms(n, wl, e, cd, cs, kd, ks, h, blinn) -> F64:
    """Course diffuse + specular per unit ``C_L`` (§5.1), zero where ``N·L ≤ 0``."""
    cos_a = _rowdot(n, wl)
    if blinn.any() or (~blinn).any():
        r = 2.0 * cos_a[:, None] * n - wl
        hv = wl + e
        hv /= np.maximum(np.linalg.norm(hv, axis=1, keepdims=True), 1e-300)
        c = np.where(blinn, _rowdot(n, hv), _rowdot(r, e))
    spec = np.maximum(c, 0.0) ** h
    out = kd[:, None] * cd * np.maximum(cos_a, 0)[:, None] + ks[:, None] * cs * spec[:, None]
    return np.where(cos_a[:, None] > 0, out, 0.0)


def _frame(w: F64) -> tuple[F64, F64]:
    """Two unit vectors orthogonal to unit ``w (n, 3)`` (Duff et al. 2017)."""
    s = np.where(w[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (s + w[:, 2])
    b = w[:, 0] * w[:, 1] * a
    t1 = np.stack([1 + s * w[:, 0] ** 2 * a, s * b, -s * w[:, 0]], axis=1)
    t2 = np.stack([b, s + w[:, 1] ** 2 * a, -w[:, 1]], axis=1)
    return t1, t2


def _strata(rng: np.random.Generator, n: int, k: int) -> F64:
    """Jittered ``k × k`` strata in [0, 1)² for each of ``n`` points: ``(k², n, 2)``."""
    g = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), -1).reshape(-1, 1, 2)
    return (g + rng.random((k * k, n, 2))) / k


def _area_lights(packed: Packed) -> list[tuple[type, int, int]]:
    """(shape class, local index, object id) of every emissive sphere and rect."""
    out = []
    for cls in (Sphere, Rect):
        if cls in packed.kinds:
            ids = packed.kinds[cls][0]
            out += [(cls, j, int(i)) for j, i in enumerate(ids) if packed.role[i] == 0]
    return out


def _sample_light(cls, arrs, j, p, uv) -> tuple[F64, F64, F64]:
    """Direction ``wl``, distance and ``C_L = L_e·(pdf-weighted solid angle)/π`` factor
    (without ``L_e``) of one sample per point toward area light ``j``."""
    if cls is Sphere:
        w = arrs[0][j] - p
        dist = np.linalg.norm(w, axis=1)
        w /= dist[:, None]
        sin2 = np.minimum((arrs[1][j] / dist) ** 2, 1.0)
        cmax = np.sqrt(1.0 - sin2)
        ct = 1.0 - uv[:, 0] * (1.0 - cmax)
        st = np.sqrt(np.maximum(1.0 - ct * ct, 0.0))
        ph = 2 * math.pi * uv[:, 1]
        t1, t2 = _frame(w)
        wl = (st * np.cos(ph))[:, None] * t1 + (st * np.sin(ph))[:, None] * t2 + ct[:, None] * w
        factor = np.where(dist > arrs[1][j], 2.0 * (1.0 - cmax), 0.0)  # Ω/π
        return wl, dist, factor
    c, u, v = arrs[0][j], arrs[1][j], arrs[2][j]
    q = c + (2 * uv[:, :1] - 1) * u + (2 * uv[:, 1:] - 1) * v
    w = q - p
    dist = np.linalg.norm(w, axis=1)
    wl = w / dist[:, None]
    nn = np.cross(u, v)
    area = 4.0 * np.linalg.norm(nn)
    cos_e = np.abs(wl @ (nn / np.linalg.norm(nn)))
    return wl, dist, cos_e * area / (math.pi * dist * dist)


def _direct(scene, packed, p, n, e, obj, rng, area_samples) -> F64:
    """Ambient + sun + area-light radiance of course-model surfaces at points ``p``."""
    cm = packed.course[obj]
    cd = cm[:, 0:3].copy()
    for i, tex in packed.textures:
        m = obj == i
        if m.any():
            cd[m] = tex(p[m])
    cs, ka, kd, ks, h = cm[:, 3:6], cm[:, 6], cm[:, 7], cm[:, 8], cm[:, 9]
    blinn = packed.blinn[obj]
    out = np.asarray(scene.ambient, dtype=np.float64) * cd * ka[:, None]
    po = _offset(p, n)
    sun = scene.sun
    if sun is not None:
        wl = np.broadcast_to(np.asarray(sun.direction, dtype=np.float64), p.shape)
        lit = _rowdot(n, wl) > 0
        vis = np.zeros(len(p), dtype=bool)
        if lit.any():
            vis[lit] = ~np.isfinite(intersect(packed, po[lit], wl[lit]).t)
        c_l = np.asarray(sun.radiance) * sun.solid_angle / math.pi
        terms = _course_terms(n, wl, e, cd, cs, kd, ks, h, blinn)
        out = out + np.where(vis[:, None], c_l * terms, 0.0)
    k = max(1, int(math.ceil(math.sqrt(area_samples))))
    for cls, j, oid in _area_lights(packed):
        arrs = packed.kinds[cls][1]
        strata = _strata(rng, len(p), k)
        acc = np.zeros_like(p)
        for uv in strata:
            wl, dist, factor = _sample_light(cls, arrs, j, p, uv)
            ok = (factor > 0) & (_rowdot(n, wl) > 0)
            if ok.any():
                hit = intersect(packed, po[ok], wl[ok])
                ok[ok] = hit.obj == oid
            terms = _course_terms(n, wl, e, cd, cs, kd, ks, h, blinn)
            acc += np.where(ok[:, None], factor[:, None] * terms, 0.0)
        out = out + packed.emission[oid] * acc / (k * k)
    return out


def _shade(scene, packed, o, d, rng, depth, area_samples) -> F64:
    hit = intersect(packed, o, d)
    out = np.zeros_like(o)
    miss = hit.obj < 0
    if miss.any():
        out[miss] = scene.radiance_distant(d[miss])
    role = np.append(packed.role, -1)[hit.obj]  # obj −1 (miss) → role −1
    p = o + np.where(miss, 0.0, hit.t)[:, None] * d
    m = role == ROLE_CODE["emit"]
    out[m] = packed.emission[hit.obj[m]]
    m = role == ROLE_CODE["surface"]
    if m.any():
        out[m] = _direct(scene, packed, p[m], hit.normal[m], -d[m], hit.obj[m], rng,
                         area_samples)  # fmt: skip
    m = role == ROLE_CODE["mirror"]
    if m.any():
        nn, dd = hit.normal[m], d[m]
        r = dd - 2.0 * _rowdot(dd, nn)[:, None] * nn
        if depth > 0:
            val = _shade(scene, packed, _offset(p[m], nn), r, rng, depth - 1, area_samples)
        else:
            val = scene.radiance_distant(r)
        out[m] = packed.reflectance[hit.obj[m]] * val
    return out


def trace(
    scene: Scene,
    origins: ArrayLike,
    dirs: ArrayLike,
    *,
    rng: np.random.Generator | int | None = None,
    area_samples: int = 4,
    mirror_depth: int = 1,
    chunk: int = 1 << 16,
) -> F64:
    """Radiance ``(n, 3)`` float64 arriving at ``origins`` from directions ``dirs``.

    Parameters
    ----------
    scene : Scene
    origins, dirs : (n, 3) array_like
        Ray origins (scene units) and directions (normalised here; a zero or
        non-finite direction gives radiance 0). ``origins`` may broadcast.
    rng : Generator or int, optional
        Source of the light-sample jitter; an int is a seed, None means seed 0, so the
        result is deterministic by default.
    area_samples : int
        Samples per area light and shading point (rounded up to a square, stratified).
    mirror_depth : int
        Mirror bounces traced through the scene; deeper mirrors see the distant
        environment only.
    chunk : int
        Rays per batch (bounds memory).
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng or 0)
    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
    good = np.all(np.isfinite(d), axis=1) & np.all(np.isfinite(o), axis=1)
    packed = pack(scene)
    out = np.zeros(d.shape)
    idx = np.flatnonzero(good)
    for s in range(0, len(idx), chunk):
        sel = idx[s : s + chunk]
        out[sel] = _shade(scene, packed, o[sel], d[sel], rng, mirror_depth, area_samples)
    return out


def probe_radiance(scene: Scene, position: ArrayLike = (0.0, 0.0, 0.0), **kw: Any):
    """A callable ``fn(d (..., 3)) -> (..., 3)``: radiance arriving at ``position``,
    for :func:`probes_synth.analytic.render` (keyword arguments go to :func:`trace`;
    pass a ``Generator`` as ``rng`` so successive calls draw fresh jitter)."""
    pos = np.asarray(position, dtype=np.float64)
    rng = kw.pop("rng", None)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng or 0)

    def fn(d: ArrayLike) -> F64:
        d = np.asarray(d, dtype=np.float64)
        return trace(scene, pos, d.reshape(-1, 3), rng=gen, **kw).reshape(d.shape)

    return fn


def primary_hits(
    scene: Scene, origins: ArrayLike, dirs: ArrayLike, *, chunk: int = 1 << 15,
    threads: int | None = None,
) -> Hit:  # fmt: skip
    """Nearest hits of many rays (unit ``dirs (n, 3)``), chunked over a thread pool
    (numpy releases the GIL; ``threads`` None = one per usable core)."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
    packed = pack(scene)
    n = len(d)
    t, nrm, obj = np.empty(n), np.empty((n, 3)), np.empty(n, dtype=np.int64)

    def work(s: int) -> None:
        h = intersect(packed, o[s : s + chunk], d[s : s + chunk])
        t[s : s + chunk], nrm[s : s + chunk], obj[s : s + chunk] = h

    workers = threads or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    with ThreadPoolExecutor(max(1, workers)) as ex:
        list(ex.map(work, range(0, n, chunk)))
    return Hit(t, nrm, obj)
