"""The course's "ray traced vs environment mapped" comparison (probes_synth.compare).

Measured at these settings (room scene, probe cube 32², 32² image, 2×2 rays/pixel):
r = 0.05: rel. RMSE 0.13, 0.65, 0.95, 1.36 at offsets 0, 0.25, 0.5, 1; r = 0.3 at
offset 0: 0.52 (the sphere's own size is a parallax: the floor is 1 unit away)."""

from __future__ import annotations

import numpy as np

from probes_synth import get_scene
from probes_synth.compare import envmap_vs_raytrace

KW = {"probe_size": 32, "image_size": 32, "pixel_samples_per_axis": 2}


def test_error_grows_with_the_offset_and_the_sphere_size():
    room = get_scene("room")
    small = envmap_vs_raytrace(room, (0.0, 0.25, 0.5, 1.0), radius=0.05, **KW)
    errs = [c.rel_rmse for c in small]
    print("\nr = 0.05:", [f"{e:.3f}" for e in errs])
    assert errs[0] < 0.2  # at the probe point only texel filtering and the sun differ
    assert all(b > a for a, b in zip(errs, errs[1:], strict=False))  # parallax grows
    big = envmap_vs_raytrace(room, (0.0,), radius=0.3, **KW)[0]
    assert big.rel_rmse > 3 * errs[0]
    # outside the sphere both images are the same traced background
    c = small[2]
    assert np.array_equal(c.traced[~c.mask], c.mapped[~c.mask])
    assert c.mask.sum() > 0.3 * c.mask.size
