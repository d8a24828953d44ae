"""The renderer: primary rays → hits → course shading under local lights and IBL.

For every camera ray (``K × K`` per pixel, ``K = samples_per_axis``, :mod:`camera`) the
nearest hit is found (:mod:`raycast`); its surface gives the normal, ``(u, v)`` and
tangents; the material's texture sets ``C_D`` (level of detail from the screen-space
``(u, v)`` differences of neighbouring rays), a height map bends the normal
(Blinn 1978: the normal of ``p + F(u, v) N``, ``N' = (p_u + F_u N) × (p_v + F_v N)``),
and the terms are

* ``ambient``: ``Σ C_A · k_A C_D`` over ambient lights;
* ``diffuse`` / ``specular``: the course terms summed over the samples of every local
  light, each multiplied by its shadow-ray visibility;
* ``ibl_diffuse`` / ``ibl_specular``: §5.3 (:mod:`ibl`), plus the environment's
  extracted sun as a shadowed directional light.

Rays that miss see the environment (``background``) when enabled.  Each term can be
switched off (``terms``); each is also returned as a layer.  Pixels are the box average
of their rays.  All vectors are world-frame, shading is two-sided (normals face the eye).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from .camera import Camera, downsample
from .lights import AmbientLight
from .materials import Material, _rowdot, course_terms, gather
from .raycast import Geometry
from .textures import SurfacePoints

F64 = NDArray[np.float64]
#: the shading terms, in the order they are reported and written as layers
TERMS = ("ambient", "diffuse", "specular", "ibl_diffuse", "ibl_specular")
SHADOW_EPS = 1e-6  # relative offset of shadow-ray origins (scene scale ~ 1)


@dataclass(frozen=True)
class ShadingScene:
    """Camera, shapes (each naming a material), materials by name, lights and an
    optional :class:`~envmap.shading.ibl.Environment`."""

    camera: Camera
    shapes: tuple[Any, ...] = ()
    materials: Mapping[str, Material] = field(default_factory=dict)
    lights: tuple[Any, ...] = ()
    environment: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "shapes", tuple(self.shapes))
        object.__setattr__(self, "lights", tuple(self.lights))
        mats = dict(self.materials)
        mats.setdefault("default", Material())
        for i, s in enumerate(self.shapes):
            if s.material not in mats:
                raise UsageError(
                    f"objects[{i}]: unknown material {s.material!r} (defined: "
                    f"{', '.join(sorted(mats))})"
                )
        object.__setattr__(self, "materials", mats)


@dataclass(frozen=True)
class Rendering:
    """``image (H, W, 3)`` float32 (the sum of the enabled terms and the background);
    ``layers``: each term, ``background`` and ``coverage`` (fraction of rays hitting
    an object, ``(H, W, 1)``)."""

    image: NDArray[np.float32]
    layers: Mapping[str, NDArray[np.float32]]


def _check_terms(terms: Iterable[str] | None) -> frozenset[str]:
    if terms is None:
        return frozenset(TERMS)
    t = frozenset(terms)
    bad = sorted(t - set(TERMS))
    if bad:
        raise UsageError(f"unknown shading term(s) {bad} (valid: {', '.join(TERMS)})")
    return t


def _footprint(uv: F64, shape_id: NDArray, grid: tuple[int, int]) -> F64:
    """Screen-space footprint ``(n,)`` in ``(u, v)`` units: the larger of the ``(u, v)``
    steps to the horizontal and vertical neighbour ray on the same shape (differences
    wrapped to (−½, ½] so the sphere's u seam does not look like a huge step)."""
    hs, ws = grid
    u = uv.reshape(hs, ws, 2)
    s = shape_id.reshape(hs, ws)
    out = np.zeros((hs, ws))
    for axis in (0, 1):
        fwd = np.diff(u, axis=axis)
        fwd = fwd - np.round(fwd)
        same = np.diff(s, axis=axis) == 0
        step = np.where(same, np.linalg.norm(fwd, axis=-1), 0.0)
        # each ray takes the step to its forward neighbour, the last one the backward
        pad = [(0, 0), (0, 0)]
        pad[axis] = (0, 1)
        a = np.pad(step, pad, mode="edge")
        pad[axis] = (1, 0)
        b = np.pad(step, pad, mode="edge")
        out = np.maximum(out, np.maximum(a, b))
    return out.reshape(-1)


def _present(ids: NDArray) -> NDArray:
    """The distinct values of ``ids (m,)`` (ints ≥ 0), ascending, like ``np.unique``
    but by counting (no sort)."""
    return np.flatnonzero(np.bincount(ids)) if ids.size else ids


def _bump(mat: Material, uv: F64, n: F64, dpdu: F64, dpdv: F64) -> F64:
    fu, fv = mat.bump.gradient(uv)
    nb = np.cross(dpdu + fu[:, None] * n, dpdv + fv[:, None] * n)
    nb /= np.maximum(np.linalg.norm(nb, axis=1, keepdims=True), 1e-300)
    return nb * np.where(np.sum(nb * n, axis=1, keepdims=True) < 0, -1.0, 1.0)


def _surfaces(scene: ShadingScene, hit, p: F64, d: F64, grid) -> tuple[F64, F64, NDArray]:
    """Shading normals ``(m, 3)`` facing the eye, diffuse colours ``(m, 3)`` and the
    material index ``(m,)`` of the hit rays."""
    m = len(p)
    n = np.zeros((m, 3))
    uv = np.zeros((m, 2))
    tu = np.zeros((m, 3))
    tv = np.zeros((m, 3))
    for i in _present(hit.shape):
        sel = hit.shape == i
        shape = scene.shapes[int(i)]
        mat = scene.materials[shape.material]
        if mat.texture is None and mat.bump is None:  # no (u, v) needed
            n[sel] = shape.normals_at(p[sel], hit.tri[sel], hit.bary[sel])
            continue
        s = shape.surface(p[sel], hit.tri[sel], hit.bary[sel])
        n[sel], uv[sel], tu[sel], tv[sel] = s
    n *= np.where(_rowdot(n, d) > 0, -1.0, 1.0)[:, None]
    names = list(scene.materials)
    mat_of_shape = np.array([names.index(s.material) for s in scene.shapes], dtype=np.int64)
    mi = mat_of_shape[hit.shape]
    c_d = np.zeros((m, 3))
    fp = None
    for k in _present(mi):
        mat = scene.materials[names[int(k)]]
        sel = mi == k
        if mat.texture is not None:
            if fp is None:
                fp = grid(uv)
            c_d[sel] = mat.texture(SurfacePoints(p[sel], uv[sel], fp[sel]))[:, :3]
        else:
            c_d[sel] = mat.C_D
        if mat.bump is not None:
            n[sel] = _bump(mat, uv[sel], n[sel], tu[sel], tv[sel])
    return n, c_d, mi


def _light_terms(geo: Geometry, lights, p, ng, n, e, mat, shadows: bool, threads=None):
    diff = np.zeros((len(p), 3))
    spec = np.zeros((len(p), 3))
    for light in lights:
        for smp in light.sample(p):
            c_l = smp.c_l
            cos_a = _rowdot(n, smp.L)
            if shadows and getattr(light, "shadows", True):
                # only samples that can light the point (N·L > 0, C_L > 0) need a ray
                need = np.flatnonzero((cos_a > 0) & _any_positive(c_l))
                pn, ngn, ln = p[need], ng[need], smp.L[need]
                side = np.where(_rowdot(ngn, ln) >= 0, SHADOW_EPS, -SHADOW_EPS)
                scale = 1.0 + _abs_max(pn)  # relative offset: |p|∞ + 1
                o = pn + (side * scale)[:, None] * ngn
                blocked = np.zeros(len(p), dtype=bool)
                tmax = smp.dist[need] * (1.0 - 1e-7) - SHADOW_EPS * scale
                blocked[need] = geo.occluded(o, ln, tmax, threads)
                if np.any(blocked):
                    c_l = np.where(blocked[:, None], 0.0, c_l)
            dd, ss = course_terms(n, smp.L, e, c_l, mat, cos_a)
            diff += dd
            spec += ss
    return diff, spec


def _sun_visible(geo: Geometry, sun, p: F64, ng: F64, threads=None) -> F64:
    """``(m,)`` 1 where ``sun``'s direction is unoccluded from ``p`` (geometric normals
    ``ng``), else 0 — the shadow test of :func:`_light_terms` for the chain's sun."""
    smp = sun.sample(p)[0]
    side = np.where(_rowdot(ng, smp.L) >= 0, SHADOW_EPS, -SHADOW_EPS)
    scale = 1.0 + _abs_max(p)
    o = p + (side * scale)[:, None] * ng
    tmax = smp.dist * (1.0 - 1e-7) - SHADOW_EPS * scale
    return (~geo.occluded(o, smp.L, tmax, threads)).astype(np.float64)


def _any_positive(c: F64) -> NDArray[np.bool_]:
    """``any(c > 0, axis=1)`` for ``(m, 3)`` (component-wise: ~3× faster)."""
    return (c[:, 0] > 0) | (c[:, 1] > 0) | (c[:, 2] > 0)


def _abs_max(p: F64) -> F64:
    """``max |p_i|`` over the 3 components of ``p (m, 3)``."""
    return np.maximum(np.maximum(np.abs(p[:, 0]), np.abs(p[:, 1])), np.abs(p[:, 2]))


def _workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1


def _shade(scene, geo, on, shadows, idx, p, n, e, ng, mat, layers, threads=None) -> None:
    """Shade the hit rays ``idx`` (points ``p``, normals ``n``, eye vectors ``e``,
    geometric normals ``ng``, materials ``mat``) into ``layers`` (disjoint rows);
    ``threads`` for the shadow rays (None: one per core)."""
    env = scene.environment
    locals_ = [lt for lt in scene.lights if not isinstance(lt, AmbientLight)]
    if "ambient" in on:
        c_a = sum((np.asarray(lt.color) for lt in scene.lights if isinstance(lt, AmbientLight)),
                  np.zeros(3))  # fmt: skip
        layers["ambient"][idx] = mat.ka_cd * c_a
    if on & {"diffuse", "specular"} and locals_:
        dd, ss = _light_terms(geo, locals_, p, ng, n, e, mat, shadows, threads)
        layers["diffuse"][idx], layers["specular"][idx] = dd, ss
    if env is not None and on & {"ibl_diffuse", "ibl_specular"}:
        ed = env.diffuse(n)
        if ed is not None:
            layers["ibl_diffuse"][idx] = mat.kd_cd * ed
        gl = np.flatnonzero(mat.glossy)  # only glossy points look up
        if gl.size:
            ng_, e_ = n[gl], e[gl]
            sun = env.sun_light()
            vis = None  # the chain's sun highlight is shadowed like the light was
            if sun is not None and env.sun_in_chain and shadows and sun.shadows:
                vis = _sun_visible(geo, sun, p[gl], ng[gl], threads)
            for name, sel in mat.subset(gl).by_model():  # each model its own integral
                vs = None if vis is None else vis[sel]
                es = env.model_specular(name, ng_[sel], e_[sel], mat.h[gl][sel], vs)
                if es is not None:
                    spec_w = mat.ks_cs[gl][sel] * mat.ibl_factor[gl][sel, None]
                    layers["ibl_specular"][idx[gl][sel]] = spec_w * es
        sun = env.sun_light()
        if sun is not None:
            dd, ss = _light_terms(geo, [sun], p, ng, n, e, mat, shadows, threads)
            layers["ibl_diffuse"][idx] += dd
            if not env.sun_in_chain:  # else the chain holds the sun's specular (ibl.py)
                layers["ibl_specular"][idx] += ss


def render(
    scene: ShadingScene,
    *,
    terms: Iterable[str] | None = None,
    background: bool = True,
    shadows: bool = True,
) -> Rendering:
    """Render ``scene``; see the module doc.

    Parameters
    ----------
    scene : ShadingScene
    terms : iterable of str, optional
        Terms to include (default all of :data:`TERMS`).
    background : bool
        Show the environment where rays miss every object.
    shadows : bool
        Cast shadow rays (else every light sample is visible).

    Returns
    -------
    Rendering
    """
    on = _check_terms(terms)
    cam = scene.camera
    grid = cam.sample_shape
    o, d = cam.rays()
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    nray = len(d)
    geo = Geometry(scene.shapes)
    hit = geo.hit(o, d)
    got = hit.shape >= 0
    layers = {k: np.zeros((nray, 3)) for k in (*TERMS, "background")}
    env = scene.environment
    if background and env is not None and np.any(~got):
        layers["background"][~got] = env.background(d[~got])
    if np.any(got):
        idx = np.flatnonzero(got)
        dh = d[idx]  # the hit rays' directions, gathered once
        p = o[idx] + hit.t[idx, None] * dh
        sub = hit._replace(**{k: getattr(hit, k)[idx] for k in hit._fields})

        def footprint(uv_hit: F64) -> F64:
            full = np.zeros((nray, 2))
            full[idx] = uv_hit
            sid = np.where(got, hit.shape, -1)
            return _footprint(full, sid, grid)[idx]

        n, c_d, mi = _surfaces(scene, sub, p, dh, footprint)
        mat = gather(list(scene.materials.values()), mi, c_d)
        n_parts = max(1, min(_workers(), len(idx) // 4096))
        cuts = [len(idx) * i // n_parts for i in range(n_parts + 1)]
        parts = [slice(cuts[i], cuts[i + 1]) for i in range(n_parts)]  # views, not copies

        def work(part: slice) -> None:
            # the parts already run on every core: their shadow rays use one thread each
            _shade(scene, geo, on, shadows, idx[part], p[part], n[part], -dh[part],
                   sub.ng[part], mat.subset(part), layers, 1 if n_parts > 1 else None)  # fmt: skip

        with ThreadPoolExecutor(len(parts)) as ex:
            list(ex.map(work, parts))
    for k in TERMS:
        if k not in on:
            layers[k][:] = 0.0
    beauty = sum(layers[k] for k in (*TERMS, "background"))
    hs, ws = grid

    def img(a: F64) -> NDArray[np.float32]:
        return downsample(a.reshape(hs, ws, -1), cam.samples_per_axis).astype(np.float32)

    out = {k: img(v) for k, v in layers.items()}
    out["coverage"] = img(got.astype(np.float64)[:, None])
    return Rendering(img(beauty), out)
