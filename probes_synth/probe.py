"""Probes rendered from a point of a scene directly into any envmap projection.

Every texel holds the **texel average** of the radiance arriving at ``position``:
``K × K`` (``samples_per_axis = K``) jittered-stratified samples over the texel's
footprint in (u, v) (one uniform sample per stratum, from a seeded generator: same
seed, same image), each traced through the scene (:func:`probes_synth.tracer.trace`)
and weighted by the projection's solid-angle density, so the value is
``(1/Ω) ∫_texel L dω`` up to the sampling error.

Small bright emitters are not left to chance.  The **sun disk** seen directly is not
sampled at all: the cap is covered by 65,536 equal-area points, each unoccluded point
carries ``L_sun Ω_sun / n`` into the texel it falls in, so the sun's flux in the map is
exact (the split between the texels it straddles is good to ~1e-5).  **Spherical and
other emitters** take the "enough samples" route: texels whose samples disagree strongly
or that sit next to a strong step (silhouettes) are re-rendered with ``(refine · K)²``
samples; with the defaults (K = 4, refine 4: 256 samples) a spherical emitter's flux is
right to ≤ 1e-3 (measured ≤ 6e-4 in ``tests/test_render_probe.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from envmap import EnvMap, projections
from envmap.projections.base import Projection

from .scene import Scene


def _texel_radius(proj: Projection, shape: tuple[int, ...], uv: NDArray, d: NDArray) -> NDArray:
    """Angle (rad) from each texel centre to the farthest of its four corners."""
    gh, gw = proj.uv_grid_shape(shape)
    r = np.zeros(uv.shape[0])
    for sx in (-0.5, 0.5):
        for sy in (-0.5, 0.5):
            c, _ = proj.uv_to_dir(uv + np.array([sx / gw, sy / gh]))
            cos = np.clip(np.sum(c * d, axis=-1), -1.0, 1.0)
            r = np.maximum(r, np.arccos(cos))
    return r


_Y = np.array([0.2126, 0.7152, 0.0722])


def _average(scene, proj, uv0, gh, gw, k, origin, seed, area_samples, engine) -> tuple:
    """Density-weighted average of ``k × k`` traced samples per texel ``uv0 (m, 2)``,
    and the smallest / largest sample luminance of each texel."""
    from .tracer import trace

    rng = np.random.default_rng([seed, k, uv0.shape[0]])
    acc = np.zeros((uv0.shape[0], 3))
    wsum = np.zeros(uv0.shape[0])
    lo = np.full(uv0.shape[0], np.inf)
    hi = np.full(uv0.shape[0], -np.inf)
    sample = 0
    for a in range(k):
        for b in range(k):
            # jittered stratification: one uniform sample in each of the k × k strata
            jit = rng.random((uv0.shape[0], 2))
            ox = (a + jit[:, 0]) / k - 0.5
            oy = (b + jit[:, 1]) / k - 0.5
            uv = uv0 + np.stack([ox / gw, oy / gh], axis=-1)
            d, valid = proj.uv_to_dir(uv)
            w = np.where(valid, proj.uv_density(uv), 0.0)
            o = np.broadcast_to(origin, d.shape)
            vals = trace(scene, o, d, rng=seed * 1_000_003 + sample, area_samples=area_samples,
                         engine=engine)  # fmt: skip
            if scene.sun is not None:
                # the sun disk seen directly is added exactly by _splat_sun, not sampled
                sun_l = np.asarray(scene.sun.radiance, dtype=np.float64)
                cos_r = np.cos(scene.sun.radius)
                seen = (d @ np.asarray(scene.sun.direction, float) >= cos_r) & np.all(
                    vals == sun_l, axis=-1
                )
                if np.any(seen):
                    vals[seen] = scene.sky(d[seen])
            acc += vals * w[:, None]
            wsum += w
            y = np.where(w > 0, vals @ _Y, np.nan)
            lo = np.fmin(lo, y)
            hi = np.fmax(hi, y)
            sample += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(wsum[:, None] > 0, acc / wsum[:, None], 0.0), lo, hi


def _flat_texel(proj: Projection, shape: tuple[int, ...], uv: NDArray) -> NDArray[np.int64]:
    """Flat index (C order of the pixel array) of the texel containing ``uv``."""
    gh, gw = proj.uv_grid_shape(shape)
    i = np.clip(np.floor(uv[:, 0] * gw), 0, gw - 1).astype(np.int64)
    j = np.clip(np.floor(uv[:, 1] * gh), 0, gh - 1).astype(np.int64)
    if len(shape) == 3:  # faces side by side in uv (cube hstrip): face-major pixels
        n = shape[-1]
        return (i // n) * n * n + j * n + (i % n)
    return j * gw + i


def _splat_sun(scene: Scene, proj: Projection, shape, origin: NDArray, n_cap: int) -> NDArray:
    """Radiance ``(texels, 3)`` the sun disk adds to each texel: the cap is covered by
    ``n_cap`` equal-area points, each unoccluded point carries ``L_sun Ω_sun / n_cap``
    into the texel it falls in (divided by that texel's solid angle).  The total is
    exact up to visibility; the split between texels is good to ~1/n_cap."""
    from envmap.raytrace import intersect

    from .reference import cap_points
    from .tracer import pack

    sun = scene.sun
    d = cap_points(sun.direction, sun.radius, n_cap)
    if scene.objects:
        hit = intersect(pack(scene).geometry, np.broadcast_to(origin, d.shape).copy(), d)
        d = d[hit.obj < 0]
    out = np.zeros((int(np.prod(shape)), 3))
    if d.shape[0]:
        idx = _flat_texel(proj, shape, proj.dir_to_uv(d))
        np.add.at(out, idx, 1.0)
        om = proj.texel_solid_angle(shape).ravel()
        flux = np.asarray(sun.radiance, float) * sun.solid_angle / n_cap
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.where(om[:, None] > 0, out * flux / om[:, None], 0.0)
    return out


def render_probe(
    scene: Scene,
    to: str | Projection,
    size: int,
    position: ArrayLike = (0.0, 0.0, 0.0),
    samples_per_axis: int = 4,
    *,
    refine: int = 4,
    seed: int = 0,
    area_samples: int = 4,
    refine_fraction: float = 0.1,
    sun_points: int = 1 << 16,
    engine: str = "auto",
) -> EnvMap:
    """Render the radiance arriving at ``position`` into projection ``to`` at ``size``.

    Parameters
    ----------
    scene : Scene
    to : str or Projection
        Target projection.
    size : int
        Height in texels, as :func:`envmap.convert`.
    position : (3,) array_like
        Probe point in world units (the scene's frame: +Y up, F = +Z).
    samples_per_axis : int
        ``K``: jittered-stratified samples per texel axis, ``K²`` per texel in total.
    refine : int
        Texels overlapping the sun disk, and the ``refine_fraction`` of texels whose
        samples disagree most (relative luminance range > 0.5), are redone with
        ``(refine · K)²`` samples.
    seed : int
        Seed of the area-light sampling inside the tracer: same seed, same image.
    area_samples : int
        Shadow/light samples per area light in the tracer.
    sun_points : int
        Equal-area points covering the sun disk, which is added exactly rather than
        sampled (see :func:`_splat_sun`).
    engine : str
        Tracer engine (:func:`probes_synth.tracer.trace`); ``auto`` decides once for the
        whole render from its ray count (first pass plus the largest refinement), so
        its many trace calls all run on one engine.

    Returns
    -------
    EnvMap
        Texel averages, float32; invalid texels 0; ``meta`` records the scene
        position and sampling in ``provenance``.
    """
    proj = projections.get(to)
    k = int(samples_per_axis)  # K per axis, K² per texel
    shape = proj.check_shape(proj.shape(int(size)))
    gh, gw = proj.uv_grid_shape(shape)
    uv0 = proj.texel_uv(shape).reshape(-1, 2)
    valid = proj.valid_mask(shape).ravel()
    origin = np.asarray(position, dtype=np.float64).reshape(3)
    if engine == "auto":
        from .tracer import auto_engine

        rays = int(valid.sum()) * k * k * (1.0 + (refine_fraction * refine**2 if refine > 1 else 0))
        engine = auto_engine(int(rays))
    px, lo, hi = _average(scene, proj, uv0, gh, gw, k, origin, seed, area_samples, engine)

    if refine > 1:
        dirs = proj.texel_dirs(shape)[0].reshape(-1, 3)
        redo = np.zeros(uv0.shape[0], dtype=bool)
        if scene.sun is not None:
            rad = _texel_radius(proj, shape, uv0, dirs)
            cos = np.clip(dirs @ np.asarray(scene.sun.direction, float), -1.0, 1.0)
            redo |= np.arccos(cos) <= scene.sun.radius + rad
        # strongly varying texels: the spread of their own first-pass samples
        with np.errstate(invalid="ignore", divide="ignore"):
            spread = (hi - lo) / np.maximum(np.abs(px @ _Y), 1e-12)
        spread = np.nan_to_num(spread, nan=0.0)
        # … and texels next to a strong step (an edge may miss all of a texel's samples)
        y = (px @ _Y).reshape(shape)
        step = np.zeros(shape, dtype=bool)
        for ax in (-1, -2):
            for sh in (1, -1):
                nb = np.roll(y, sh, axis=ax)
                step |= np.abs(y - nb) > 0.5 * np.maximum(np.abs(y), np.abs(nb))
        spread = np.where(step.ravel(), np.maximum(spread, 0.51), spread)
        cand = np.flatnonzero((spread > 0.5) & valid)
        if cand.size > refine_fraction * valid.sum():
            cand = cand[np.argsort(-spread[cand])[: int(refine_fraction * valid.sum())]]
        redo[cand] = True
        redo &= valid
        if np.any(redo):
            px[redo] = _average(
                scene, proj, uv0[redo], gh, gw, k * int(refine), origin, seed + 1, area_samples,
                engine,
            )[0]
    if scene.sun is not None:
        px = px + _splat_sun(scene, proj, shape, origin, sun_points)
    px = np.where(valid[:, None], px, 0.0)
    step = (
        f"render_probe at {tuple(float(x) for x in origin)} samples={k}x{k} "
        f"refine={refine} seed={seed}"
    )
    return EnvMap(px.reshape(shape + (3,)), proj, {"provenance": (step,)})
