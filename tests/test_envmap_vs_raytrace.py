"""The course's "ray traced vs environment mapped" comparison (probes_synth.compare).

Measured at these settings (room scene, probe cube 32² with 1 sample per texel, 32²
image, 2×2 rays/pixel): r = 0.05: rel. RMSE 0.113, 0.655, 0.955, 1.363 at offsets 0,
0.25, 0.5, 1; r = 0.3 at offset 0: 0.516 (the sphere's own size is a parallax: the floor
is 1 unit away).  2×2 samples per probe texel change these by ≤ 0.015 at 3× the time."""

from __future__ import annotations

import numpy as np

from probes_synth import get_scene
from probes_synth.compare import envmap_vs_raytrace

KW = {"probe_size": 32, "image_size": 32, "pixel_samples_per_axis": 2, "samples_per_axis": 1}


def _disc_pixels(n):
    """Pixels of an ``n × n`` image wholly inside / wholly outside the sphere's image,
    from the camera of the module doc written out independently: a pinhole ``4 r`` from
    the centre, so the sphere's silhouette is the circular cone of half-angle
    ``asin(1/4)``; the image plane spans ``±tan(1.25 asin(1/4))`` in both axes, so on it
    the silhouette is a disc of radius ``tan(asin(1/4))`` about the image centre."""
    half = np.tan(1.25 * np.arcsin(0.25))
    rho = np.tan(np.arcsin(0.25))
    edges = (np.arange(n + 1) / n * 2.0 - 1.0) * half  # pixel edges on the image plane
    lo, hi = edges[:-1], edges[1:]
    near = np.where(lo > 0, lo, np.where(hi < 0, -hi, 0.0))  # nearest |x| in the pixel
    far = np.maximum(np.abs(lo), np.abs(hi))
    inside = far[:, None] ** 2 + far[None, :] ** 2 < rho**2
    outside = near[:, None] ** 2 + near[None, :] ** 2 > rho**2
    return inside, outside


def test_error_grows_with_the_offset_and_the_sphere_size():
    room = get_scene("room")
    small = envmap_vs_raytrace(room, (0.0, 0.25, 0.5, 1.0), radius=0.05, **KW)
    errs = [c.rel_rmse for c in small]
    print("\nr = 0.05:", [f"{e:.3f}" for e in errs])
    # at the probe point only texel filtering and the sun differ: measured 0.113 (fixed
    # seeds; 0.128 with 2×2 probe samples); bound 0.15 (1.3×), far below the 0.65 of
    # the smallest offset
    assert errs[0] < 0.15
    # parallax grows: measured steps ×5.8, ×1.46, ×1.43; a step must be ≥ ×1.2
    assert all(b > 1.2 * a for a, b in zip(errs, errs[1:], strict=False))
    big = envmap_vs_raytrace(room, (0.0,), radius=0.3, **KW)[0]
    assert big.rel_rmse > 3 * errs[0]  # measured 0.516 = ×4.6
    inside, outside = _disc_pixels(KW["image_size"])
    for c in (*small, big):
        # the sphere's mask is its projected disc (independent geometry above): every
        # pixel wholly inside is masked, no pixel wholly outside is
        assert np.all(c.mask[inside]) and not np.any(c.mask[outside])
        # outside it both images are the same traced background, inside they differ
        # (the traced reflection sees the room from the hit point)
        assert np.array_equal(c.traced[~c.mask], c.mapped[~c.mask])
        assert np.abs(c.traced[inside] - c.mapped[inside]).max() > 0
    assert inside.sum() > 0.4 * inside.size  # the disc covers π ρ²/4 = 49 % of the frame
