"""A closed room's edges stay dark (issue 16): the ray-traced mirror sphere of
``envmap demo`` showed a thin bright line along the room's edges.  A shading point on
the edge where two walls meet, offset along one wall's normal, still lay on the other
wall's plane; the sun's shadow ray left through that plane at a distance ≤ TMIN, which
``box_t`` counted as no hit, so the sun lit the edge through the wall.

Ground truth: a room with no window and no ambient term receives nothing from a sun
outside it — the radiance of every wall point is exactly 0.
"""

from __future__ import annotations

import numpy as np

import probes_synth as ps
from envmap.raytrace.primitives import box_t
from probes_synth.scene import Box, DaylightSky, Diffuse, Scene, Sun

SUN = (0.25, 0.45, 0.86)  # up (+y) and toward the x = −3 wall's inner side (+x)


def _closed_room() -> Scene:
    return Scene(
        sky=DaylightSky(SUN),
        sun=Sun.from_degrees(SUN, 0.27),
        objects=(Box((-3, -1, -3), (3, 2, 3), True, Diffuse((0.7, 0.65, 0.6))),),
    )


def test_rays_onto_the_wall_ceiling_edge_see_no_sun():
    # from (−1, 0, 0) along (−1, 1, s)/|·| the x = −3 and y = 2 slabs are reached at the
    # same distance (2/|dx| = 2/|dy|, dx = −dy exactly): every hit lies on the edge
    s = np.linspace(-1.5, 1.5, 41)
    d = np.stack([-np.ones_like(s), np.ones_like(s), s], axis=1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.array([-1.0, 0.0, 0.0])
    hit = ps.tracer.primary_hits(_closed_room(), np.broadcast_to(o, d.shape), d)
    p = o + hit.t[:, None] * d
    assert np.abs(p[:, :2] - (-3.0, 2.0)).max() < 1e-12  # the test reaches the edge
    lit = ps.trace(_closed_room(), o, d)
    # before the fix 41 of 41 were lit by the sun (measured max 0.086 = ρ·L_s·Ω·cos θ/π);
    # now exactly 0: no light reaches a closed room without ambient
    assert np.count_nonzero(lit) == 0, lit.max()
    # and a point away from the edge on the same wall is dark too (no false positive)
    assert np.all(ps.trace(_closed_room(), o, np.array([[-1.0, 0.2, 0.1]])) == 0)


def test_box_t_blocks_a_ray_leaving_through_the_face_its_origin_lies_on():
    bmin, bmax = np.array([[-3.0, -1.0, -3.0]]), np.array([[3.0, 2.0, 3.0]])
    inside = np.array([True])
    # on the ceiling's plane (y = 2 − 4e-15, offset 4e-7 off the x = −3 wall) going up
    o = np.array([[-3.0 + 4e-7, 2.0 - 4e-15, 0.5]])
    up = np.array([[0.25, 0.45, 0.86]]) / np.linalg.norm([0.25, 0.45, 0.86])
    assert np.isfinite(box_t(o, up, bmin, bmax, inside)).all()
    # from the middle of the room the exit distance is the nearest face's (closed form:
    # min over the axes of (bmax − 0)/d, every component of d positive), unchanged
    c = np.zeros((1, 3))
    assert box_t(c, up, bmin, bmax, inside)[0, 0] == np.min(bmax[0] / up[0])
    # an outside box seen from outside is still hit at its near face, and missed behind
    far = np.array([[-10.0, 0.0, 0.0]])
    x = np.array([[1.0, 0.0, 0.0]])
    assert box_t(far, x, bmin, bmax, np.array([False]))[0, 0] == 7.0
    assert np.isinf(box_t(far, -x, bmin, bmax, np.array([False]))[0, 0])
