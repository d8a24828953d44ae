"""Ray traced vs environment mapped: a mirror sphere in a scene with near geometry.

The course's comparison (environment mapping assumes the environment is at infinity):
a mirror sphere of radius ``radius`` is placed at ``probe + offset · axis``; each camera
pixel that hits it is shaded twice —

* **ray traced**: the reflected ray is traced through the real scene from the hit point
  (:func:`probes_synth.trace`), so near walls and objects appear where they really are;
* **environment mapped**: the reflected direction looks up a probe rendered at the
  probe point (:func:`probes_synth.render_probe`, then :func:`envmap.sample`), which is
  exact only for a sphere at the probe point and a distant environment.

The difference grows with the offset (parallax) and with the sphere's size relative to
the distance of the surrounding geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import envmap
from envmap import projections

from .probe import render_probe
from .scene import Scene
from .tracer import auto_engine, trace

_Y = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class Comparison:
    """One offset: ``traced``, ``mapped`` images ``(H, W, 3)``, the sphere mask and the
    relative RMSE of luminance over the sphere's pixels that face the camera (normal
    within 60° of the view direction)."""

    offset: float
    traced: NDArray[np.float64]
    mapped: NDArray[np.float64]
    mask: NDArray[np.bool_]
    rel_rmse: float


def _camera_rays(centre: NDArray, radius: float, n: int, k: int) -> tuple[NDArray, NDArray]:
    """Pinhole camera ``4 r`` in front of the sphere along −Z, looking at it along +Z
    (image right = −X, up = +Y); ``k × k`` sub-pixel rays per pixel, ``(n, n, k², 3)``."""
    eye = centre - np.array([0.0, 0.0, 4.0 * radius])
    half = np.tan(1.25 * np.arcsin(0.25))  # the sphere fills ~80 % of the frame
    sub = (np.arange(k) + 0.5) / k
    px = (np.arange(n)[:, None] + sub[None, :]).ravel() / n * 2.0 - 1.0  # (n·k,)
    xx, yy = np.meshgrid(-half * px, -half * px)  # columns: right = −X; rows: down = −Y
    d = np.stack([xx, yy, np.ones_like(xx)], axis=-1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    # (n·k, n·k, 3) → (n, n, k·k, 3): the sub-rays of each pixel together
    d = d.reshape(n, k, n, k, 3).transpose(0, 2, 1, 3, 4).reshape(n, n, k * k, 3)
    return np.broadcast_to(eye, d.shape), d


def envmap_vs_raytrace(
    scene: Scene,
    offsets: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0),
    *,
    radius: float = 0.3,
    axis: tuple[float, float, float] = (-1.0, 0.0, 0.0),
    probe: tuple[float, float, float] = (0.0, 0.0, 0.0),
    probe_projection: str = "cubemap",
    probe_size: int = 64,
    image_size: int = 64,
    pixel_samples_per_axis: int = 3,
    samples_per_axis: int = 2,
    seed: int = 0,
    engine: str = "auto",
) -> list[Comparison]:
    """Mirror sphere at ``probe + offset · axis`` for each offset; see the module doc.

    Returns one :class:`Comparison` per offset.  The probe is rendered once (at
    ``probe``, ``probe_projection``/``probe_size``, ``samples_per_axis²`` samples per texel);
    both images average ``pixel_samples_per_axis²`` sub-pixel rays, so hard edges are
    filtered alike and the difference measures the distant-environment assumption, not aliasing.
    ``engine`` (:func:`probes_synth.tracer.trace`): ``auto`` decides once for the probe
    and every image from their total ray count.
    """
    p0 = np.asarray(probe, dtype=np.float64)
    ax = np.asarray(axis, dtype=np.float64)
    ax /= np.linalg.norm(ax)
    if engine == "auto":
        # the probe (first pass + ≤ 10 % of texels at 16× the samples) and, per offset,
        # the camera rays and at most as many reflected rays
        n_probe = projections.get(probe_projection).shape(probe_size)
        rays = np.prod(n_probe) * samples_per_axis**2 * 2.6
        rays += len(offsets) * 2 * (image_size * pixel_samples_per_axis) ** 2
        engine = auto_engine(int(rays))
    env = render_probe(scene, probe_projection, probe_size, position=p0,
                      samples_per_axis=samples_per_axis, seed=seed, engine=engine)  # fmt: skip
    out = []
    for off in offsets:
        c = p0 + off * ax
        o4, d4 = _camera_rays(c, radius, image_size, pixel_samples_per_axis)
        o, d = o4.reshape(-1, 3), d4.reshape(-1, 3)
        # ray–sphere (closed form), nearest root in front of the camera
        oc = o - c
        b = np.sum(oc * d, axis=-1)
        disc = b * b - (np.sum(oc * oc, axis=-1) - radius * radius)
        hit = disc > 0
        t = -b - np.sqrt(np.where(hit, disc, 0.0))
        hit &= t > 0
        base = trace(scene, o, d, rng=seed, engine=engine)  # what the camera sees around the sphere
        traced = base.copy()
        mapped = base.copy()
        facing = np.zeros_like(hit)
        if np.any(hit):
            p = o[hit] + t[hit, None] * d[hit]
            n = (p - c) / radius
            r = d[hit] - 2.0 * np.sum(d[hit] * n, axis=-1, keepdims=True) * n
            traced[hit] = trace(scene, p + 1e-7 * n, r, rng=seed, engine=engine)
            mapped[hit] = envmap.sample(env, r, filter="bilinear")
            # compare where the sphere faces the camera (normal within 60° of the view);
            # near the silhouette a pixel spans a huge solid angle of reflections
            facing[hit] = -np.sum(d[hit] * n, axis=-1) > 0.5
        shape = (image_size, image_size, pixel_samples_per_axis**2)
        traced = traced.reshape(shape + (3,)).mean(axis=2)
        mapped = mapped.reshape(shape + (3,)).mean(axis=2)
        whole = facing.reshape(shape).all(axis=2)  # pixels entirely on the facing part
        ya, yb = mapped[whole] @ _Y, traced[whole] @ _Y
        err = float(np.sqrt(np.sum((ya - yb) ** 2) / max(np.sum(yb**2), 1e-300)))
        out.append(Comparison(float(off), traced, mapped, hit.reshape(shape).any(axis=2), err))
    return out
