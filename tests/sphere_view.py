"""A unit sphere at the origin rendered orthographically along +Z (camera at −5 Z, image
spanning ±1): the shared test view of the shading tests, with each hit pixel's analytic
normal (the sphere's, not the renderer's)."""

from __future__ import annotations

import numpy as np

from envmap.shading import Camera, ShadingScene, Sphere, render


def orthographic_sphere(mat, n, env=None, lights=(), inside=0.999):
    """``(rendering, hit (n², ) bool, normals (m, 3))`` of the sphere with material
    ``mat`` under ``lights`` and environment ``env``; pixels count as hits where the
    ray's image-plane radius² is below ``inside`` (keeps clear of the silhouette)."""
    cam = Camera((0, 0, -5), (0, 0, 0), (0, 1, 0), n, n, "orthographic", ortho_height=2.0)
    o, _ = cam.rays()
    o = o.reshape(-1, 3)
    x, y = o[:, 0], o[:, 1]
    hit = x * x + y * y < inside
    nrm = np.stack([x, y, -np.sqrt(np.maximum(1 - x * x - y * y, 0))], axis=1)[hit]
    scene = ShadingScene(cam, (Sphere((0, 0, 0), 1, "m"),), {"m": mat}, tuple(lights), env)
    return render(scene, background=False), hit, nrm
