"""Vectorised numpy ray tracer for :mod:`probes_synth.scene` scenes: shading.

Primary rays; emissive hits return their emission; a mirror reflects once (the reflected
ray is shaded like a primary one, and a mirror it hits reflects the distant environment
only); diffuse / phong / blinn_phong surfaces get direct light from the sun (directional,
shadow ray) and from emissive rects and spheres (stratified area sampling, soft
shadows), plus the ambient term ``C_A·C_D·k_A``; a miss returns
:meth:`Scene.radiance_distant`.

Light scale (docs/conventions.md §5.3): every light enters the course model through
``C_L = E⊥/π``, E⊥ its irradiance at normal incidence; so a Lambertian surface of albedo
ρ under a sun of radiance L_s and solid angle Ω has radiance ``ρ·L_s·Ω·cos θ/π``, and an
area light contributes ``dC_L = L_e cos θ_e dA/(π d²)``.

Ray–object intersection is :mod:`envmap.raytrace` (the kernels are re-exported here);
:func:`pack` adds this tracer's per-object material tables to the packed geometry.

Two engines (:data:`ENGINES`, ``trace(engine=…)``) run the same shading with the same
random numbers: ``numba``, the compiled per-ray kernels of :mod:`probes_synth.kernels`
(numba is imported on the first compiled trace, never by ``import probes_synth``), and
``numpy``, array passes over :mod:`envmap.raytrace` (≈ 13× slower per ray, but nothing to
load; kept as the benchmark baseline and the tests' independent implementation).  They
agree to ~1e-12 relative; the default ``auto`` (:func:`auto_engine`) takes numpy for a
small job in a process that has not loaded numba yet, numba otherwise.  Python keeps
the bookkeeping (misses and the sky, emitters, mirrors, textures, the random draws, in
the same order as before).
"""

from __future__ import annotations

import functools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from envmap.raytrace import PackedShapes, intersect, nearest_hits, orthonormal_frame, pack_shapes
from envmap.raytrace.primitives import (
    TMIN,
    Hit,
    _rowdot,
    box_normal,
    box_t,
    intersect_boxes,
    intersect_planes,
    intersect_rects,
    intersect_spheres,
    plane_t,
    rect_frame,
    rect_t,
    sphere_t,
)
from envmap.registry import Registry

from .scene import Scene, course_of, material_role

F64 = NDArray[np.float64]

__all__ = [
    "ROLE_CODE",
    "TMIN",
    "Hit",
    "Packed",
    "box_normal",
    "box_t",
    "intersect",
    "intersect_boxes",
    "intersect_planes",
    "intersect_rects",
    "intersect_spheres",
    "pack",
    "plane_t",
    "primary_hits",
    "probe_radiance",
    "rect_frame",
    "rect_t",
    "sphere_t",
    "trace",
]


ROLE_CODE = {"emit": 0, "surface": 1, "mirror": 2}
I64 = NDArray[np.int64]


@dataclass(frozen=True)
class Packed:
    """A scene's geometry packed per primitive kind plus per-object material tables
    (object ids are indices into ``scene.objects``)."""

    geometry: PackedShapes
    role: I64
    emission: F64
    course: F64  # (N, 10): C_D(3) C_S(3) k_A k_D k_S h
    blinn: NDArray[np.bool_]
    reflectance: F64
    textures: tuple[tuple[int, Any], ...]

    @property
    def role_of_hit(self) -> I64:
        """Role code per object id, and −1 for id −1 (a miss) as the last entry."""
        return np.append(self.role, -1)


@functools.lru_cache(maxsize=16)
def pack(scene: Scene) -> Packed:
    """Pack ``scene`` for the kernels (cached per scene value)."""
    objs = scene.objects
    n = len(objs)
    role = np.array([ROLE_CODE[material_role(o.material)] for o in objs], dtype=np.int64)
    emission = np.zeros((n, 3))
    course = np.zeros((n, 10))
    refl = np.zeros((n, 3))
    blinn_flag = np.zeros(n, dtype=bool)
    textures = []
    for i, o in enumerate(objs):
        m = o.material
        emission[i] = getattr(m, "radiance", (0, 0, 0))
        refl[i] = getattr(m, "reflectance", (0, 0, 0))
        if material_role(m) == "surface":
            cd, cs, ka, kd, ks, h, blinn = course_of(m)
            course[i] = (*cd, *cs, ka, kd, ks, h)
            blinn_flag[i] = blinn
            if m.texture is not None:
                textures.append((i, m.texture))
    return Packed(pack_shapes(objs), role, emission, course, blinn_flag, refl, tuple(textures))


def primary_hits(
    scene: Scene, origins: ArrayLike, dirs: ArrayLike, *, chunk: int = 1 << 15,
    threads: int | None = None,
) -> Hit:  # fmt: skip
    """Nearest hits of many rays (unit ``dirs (n, 3)``) with ``scene``'s objects,
    chunked over a thread pool (:func:`envmap.raytrace.nearest_hits`)."""
    return nearest_hits(pack(scene).geometry, origins, dirs, chunk=chunk, threads=threads)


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


def _strata(jitter: F64, k: int) -> F64:
    """Jittered ``k × k`` strata in [0, 1)²: ``(g + jitter) / k`` for uniform
    ``jitter (k², n, 2)``, ``g`` stratum ``s``'s cell ``(s // k, s % k)``."""
    g = np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), -1).reshape(-1, 1, 2)
    return (g + jitter) / k


def _area_lights(packed: Packed) -> list[tuple[str, int, int]]:
    """(primitive kind, local index, object id) of every emissive sphere and rect."""
    out = []
    for cls in ("sphere", "rect"):
        if cls in packed.geometry.kinds:
            ids = packed.geometry.kinds[cls][0]
            out += [(cls, j, int(i)) for j, i in enumerate(ids) if packed.role[i] == 0]
    return out


def _sample_light(cls, arrs, j, p, uv) -> tuple[F64, F64, F64]:
    """Direction ``wl``, distance and ``C_L = L_e·(pdf-weighted solid angle)/π`` factor
    (without ``L_e``) of one sample per point toward area light ``j``."""
    if cls == "sphere":
        w = arrs[0][j] - p
        dist = np.linalg.norm(w, axis=1)
        w /= dist[:, None]
        sin2 = np.minimum((arrs[1][j] / dist) ** 2, 1.0)
        cmax = np.sqrt(1.0 - sin2)
        ct = 1.0 - uv[:, 0] * (1.0 - cmax)
        st = np.sqrt(np.maximum(1.0 - ct * ct, 0.0))
        ph = 2 * math.pi * uv[:, 1]
        t1, t2 = orthonormal_frame(w)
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


def _sun_light(scene: Scene) -> tuple[F64, F64] | None:
    """The sun's unit direction and ``C_L = L_s Ω_s / π`` (None without a sun)."""
    sun = scene.sun
    if sun is None:
        return None
    c_l = np.asarray(sun.radiance, dtype=np.float64) * sun.solid_angle / math.pi
    return np.asarray(sun.direction, dtype=np.float64), c_l


class _NumpyEngine:
    """The array-pass engine: :func:`envmap.raytrace.intersect` for every ray batch
    (primary, reflected, shadow), one pass per primitive kind and light sample."""

    def __init__(self, scene: Scene, packed: Packed, threads: int) -> None:
        self.scene, self.packed = scene, packed

    def hits(self, o: F64, d: F64) -> Hit:
        return intersect(self.packed.geometry, o, d)

    def surface(self, o, d, hit, m, cd, jitter, out) -> None:
        """``out[m]``: the direct light of surface hits ``m`` (see :func:`_surface`)."""
        dm = d[m]
        p = o[m] + hit.t[m, None] * dm
        obj = hit.obj[m]
        if cd is None:
            cd = self.packed.course[obj][:, 0:3].copy()
        out[m] = self.direct(p, hit.normal[m], -dm, obj, cd, jitter)

    def direct(self, p, n, e, obj, cd, jitter) -> F64:
        """Ambient + sun + area-light radiance (``jitter (L, k², m, 2)``: uniform
        numbers for the stratified samples of the area lights of :func:`_area_lights`)."""
        scene, packed = self.scene, self.packed
        cm = packed.course[obj]
        cs, ka, kd, ks, h = cm[:, 3:6], cm[:, 6], cm[:, 7], cm[:, 8], cm[:, 9]
        blinn = packed.blinn[obj]
        out = np.asarray(scene.ambient, dtype=np.float64) * cd * ka[:, None]
        po = _offset(p, n)
        sun = _sun_light(scene)
        if sun is not None:
            wl = np.broadcast_to(sun[0], p.shape)
            lit = _rowdot(n, wl) > 0
            vis = np.zeros(len(p), dtype=bool)
            if lit.any():
                vis[lit] = ~np.isfinite(intersect(packed.geometry, po[lit], wl[lit]).t)
            terms = _course_terms(n, wl, e, cd, cs, kd, ks, h, blinn)
            out = out + np.where(vis[:, None], sun[1] * terms, 0.0)
        k = math.isqrt(jitter.shape[1])
        for (cls, j, oid), jit in zip(_area_lights(packed), jitter, strict=True):
            arrs = packed.geometry.kinds[cls][1]
            acc = np.zeros_like(p)
            st = _strata(jit, k)
            for uv in st:
                wl, dist, factor = _sample_light(cls, arrs, j, p, uv)
                ok = (factor > 0) & (_rowdot(n, wl) > 0)
                if ok.any():
                    hit = intersect(packed.geometry, po[ok], wl[ok])
                    ok[ok] = hit.obj == oid
                terms = _course_terms(n, wl, e, cd, cs, kd, ks, h, blinn)
                acc += np.where(ok[:, None], factor[:, None] * terms, 0.0)
            out = out + packed.emission[oid] * acc / len(st)
        return out


@functools.lru_cache(maxsize=16)
def _flat(scene: Scene) -> tuple[Any, ...]:
    """The compiled kernels' geometry of ``scene`` (:func:`probes_synth.kernels.flatten`)
    and the rows of its area lights (in :func:`_area_lights` order)."""
    from . import kernels

    packed = pack(scene)
    segs, rows, kinds, oids, windows, first = kernels.flatten(packed.geometry)
    lights = np.array([first[cls] + j for cls, j, _ in _area_lights(packed)], dtype=np.int64)
    emission = packed.emission[[oid for _, _, oid in _area_lights(packed)]].reshape(-1, 3)
    return segs, rows, kinds, oids, windows, lights, emission


class _CompiledEngine:
    """The numba engine (:mod:`probes_synth.kernels`): one ray at a time, shadow rays
    stop at their first occluder; batches split over ``threads`` (the kernels release
    the GIL).  Same operations and the same random numbers as :class:`_NumpyEngine`."""

    #: rays below which a batch runs on the calling thread (a pool round trip costs more)
    MIN_SPLIT = 4096

    def __init__(self, scene: Scene, packed: Packed, threads: int) -> None:
        from . import kernels

        self.k = kernels
        self.scene, self.packed, self.threads = scene, packed, threads
        self.geo = _flat(scene)
        self.pool = ThreadPoolExecutor(threads) if threads > 1 else None
        sun = _sun_light(scene)
        self.sun = np.zeros(7) if sun is None else np.concatenate([[1.0], *sun])

    def _run(self, fn: Any, n: int, *args: Any) -> None:
        if self.pool is None or n < self.MIN_SPLIT:
            fn(*args, 0, n)
            return
        b = [n * i // self.threads for i in range(self.threads + 1)]
        list(self.pool.map(lambda i: fn(*args, b[i], b[i + 1]), range(self.threads)))

    def hits(self, o: F64, d: F64) -> Hit:
        segs, rows, kinds, oids, windows = self.geo[:5]
        n = len(o)
        t, nrm, obj = np.empty(n), np.empty((n, 3)), np.empty(n, dtype=np.int64)
        self._run(self.k.hits, n, segs, rows, kinds, oids, windows, o, d, t, nrm, obj)
        return Hit(t, nrm, obj)

    def surface(self, o, d, hit, m, cd, jitter, out) -> None:
        """``out[m]``: the direct light of surface hits ``m`` (see :func:`_surface`),
        one fused kernel (:func:`probes_synth.kernels.surface`): no gathered copies."""
        segs, rows, kinds, _, windows, lights, emission = self.geo
        packed = self.packed
        cd = np.zeros((0, 3)) if cd is None else np.ascontiguousarray(cd)
        args = (segs, rows, kinds, windows, o, d, hit.t, hit.normal, hit.obj, m, cd,
                packed.course, packed.blinn, np.asarray(self.scene.ambient, dtype=np.float64),
                self.sun, lights, emission, jitter, out)  # fmt: skip
        self._run(self.k.surface, len(m), *args)

    def close(self) -> None:
        global _COMPILED_LOADED
        _COMPILED_LOADED = True
        if self.pool is not None:
            self.pool.shutdown()


#: tracer engines: ``numba`` (compiled kernels, the default) and ``numpy`` (array
#: passes; the baseline of benchmarks/bench_synth.py)
ENGINES: Registry[type] = Registry("tracer engine")
ENGINES.add("numba", _CompiledEngine)
ENGINES.add("numpy", _NumpyEngine)


def _surface(packed, o, d, hit, m, rng, area_samples, engine, out) -> None:
    """``out[m]``: ambient + sun + area-light radiance of the course-model surface hits
    ``m`` (indices into the rays ``o, d`` and their ``hit``)."""
    cd = None
    if packed.textures:
        obj = hit.obj[m]
        p = o[m] + hit.t[m, None] * d[m]
        cd = packed.course[obj][:, 0:3].copy()
        for i, tex in packed.textures:
            sel = obj == i
            if sel.any():
                cd[sel] = tex(p[sel])
    k = max(1, int(math.ceil(math.sqrt(area_samples))))
    # one draw per light, in light order (the stream of one (k², n, 2) draw per light)
    jitter = rng.random((len(_area_lights(packed)), k * k, len(m), 2))
    engine.surface(o, d, hit, m, cd, jitter, out)


def _shade(scene, packed, o, d, rng, depth, area_samples, engine) -> F64:
    o, d = np.ascontiguousarray(o), np.ascontiguousarray(d)
    hit = engine.hits(o, d)
    out = np.empty_like(o)
    role = packed.role_of_hit[hit.obj]  # obj −1 (miss) → role −1
    miss = np.flatnonzero(role < 0)
    if miss.size:
        out[miss] = scene.radiance_distant(d[miss])
    m = np.flatnonzero(role == ROLE_CODE["emit"])
    out[m] = packed.emission[hit.obj[m]]
    m = np.flatnonzero(role == ROLE_CODE["surface"])
    if m.size:
        _surface(packed, o, d, hit, m, rng, area_samples, engine, out)
    m = np.flatnonzero(role == ROLE_CODE["mirror"])
    if m.size:
        nn, dd = hit.normal[m], d[m]
        p = o[m] + hit.t[m, None] * dd
        r = dd - 2.0 * _rowdot(dd, nn)[:, None] * nn
        if depth > 0:
            val = _shade(scene, packed, _offset(p, nn), r, rng, depth - 1, area_samples,
                         engine)  # fmt: skip
        else:
            val = scene.radiance_distant(r)
        out[m] = packed.reflectance[hit.obj[m]] * val
    return out


#: rays from which ``engine="auto"`` picks the compiled engine in a process that has not
#: run it yet.  Loading numba and the cached kernels costs ≈ 1.7–2.2 s CPU once (import
#: 0.7–1.2 s, first kernel call 1.0–1.2 s; a first call ever, with an empty cache,
#: compiles for ≈ 12–15 s), and the numba engine saves ≈ 4.5–9 µs CPU per ray of a shaded
#: scene (numpy engine 5–10 µs per ray, numba 0.4–0.7 µs; benchmarks/bench_synth.py,
#: BENCHMARKS.md), so it pays from ≈ 200–500 k rays on
AUTO_RAYS = 1 << 18
#: ``PROBES_SYNTH_ENGINE=numba|numpy`` in the environment overrides ``engine="auto"``
#: (the benchmark's per-process baseline)
ENGINE_ENV = "PROBES_SYNTH_ENGINE"
_COMPILED_LOADED = False


def auto_engine(rays: int) -> str:
    """The engine ``engine="auto"`` uses for ``rays`` rays: :data:`ENGINE_ENV` if set,
    else ``numba`` once it has run in this process or for ≥ :data:`AUTO_RAYS` rays,
    else ``numpy`` (same results to ~1e-12 either way).  Callers that trace many
    batches (:func:`probes_synth.render_probe`) decide once from their total."""
    forced = os.environ.get(ENGINE_ENV, "").strip()
    if forced:
        ENGINES.get(forced)  # an unknown name: the registry's error, naming the choices
        return forced
    return "numba" if _COMPILED_LOADED or rays >= AUTO_RAYS else "numpy"


def trace(
    scene: Scene,
    origins: ArrayLike,
    dirs: ArrayLike,
    *,
    rng: np.random.Generator | int | None = None,
    area_samples: int = 4,
    mirror_depth: int = 1,
    chunk: int = 1 << 16,
    engine: str = "auto",
    threads: int | None = None,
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
    engine : str
        ``numba`` (compiled kernels, :mod:`probes_synth.kernels`), ``numpy`` (array
        passes, ≈ 13× slower per ray but nothing to load) or ``auto``
        (:func:`auto_engine` of this call's ray count); all draw the same random
        numbers and agree to rounding.
    threads : int, optional
        Threads of the ``numba`` engine (default :func:`envmap.threads.threads`: the
        CLI's ``--threads``, else the usable cores).
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng or 0)
    d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    o0 = np.asarray(origins, dtype=np.float64)
    o = np.broadcast_to(o0, d.shape)
    # |d| and the finiteness tests component by component: the same values as
    # np.linalg.norm(d, axis=1) (x² + y² + z² in that order) in a sixth of the time of
    # reductions over a length-3 axis; the normalised components are NaN or |·| ≤ 1, so
    # their sum is finite iff each is, and an origin is tested once, not per ray
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    norm = np.sqrt(x * x + y * y + z * z)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = d / norm[:, None]
        good = np.isfinite(d[:, 0] + d[:, 1] + d[:, 2]) & np.isfinite(o0).all(axis=-1)
    packed = pack(scene)
    out = np.zeros(d.shape)
    idx = np.flatnonzero(good)
    make = ENGINES.get(auto_engine(len(idx)) if engine == "auto" else engine)
    if not idx.size:
        return out
    from envmap.threads import threads as default_threads

    eng = make(scene, packed, max(1, int(threads or default_threads())))
    every = len(idx) == len(d)  # all rays valid: slices, no gathered copies
    try:
        for s in range(0, len(idx), chunk):
            sel = slice(s, s + chunk) if every else idx[s : s + chunk]
            out[sel] = _shade(scene, packed, o[sel], d[sel], rng, mirror_depth, area_samples,
                              eng)  # fmt: skip
    finally:
        getattr(eng, "close", lambda: None)()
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
