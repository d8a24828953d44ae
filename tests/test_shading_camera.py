"""Cameras: the labelled-axis convention (docs/conventions.md §1.1), projections, supersampling."""

from __future__ import annotations

import numpy as np
import pytest

from envmap.errors import UsageError
from envmap.shading import Camera
from envmap.shading.camera import downsample


def test_camera_looking_along_plus_z_has_minus_x_on_its_right():
    cam = Camera((0, 0, 0), (0, 0, 1), (0, 1, 0), 4, 2, fov_deg=90)
    f, r, u = cam.basis()
    np.testing.assert_allclose(f, [0, 0, 1])
    np.testing.assert_allclose(r, [-1, 0, 0])  # right = F × U = −X
    np.testing.assert_allclose(u, [0, 1, 0])
    o, d = cam.pixel_rays(np.array([2.0, 4.0, 2.0]), np.array([1.0, 1.0, 0.0]))
    np.testing.assert_allclose(d[0], [0, 0, 1], atol=1e-15)  # image centre → target
    # right edge centre: x_ndc = aspect = 2, tan(45°) = 1 → direction (−2, 0, 1)/√5
    np.testing.assert_allclose(d[1], np.array([-2, 0, 1]) / np.sqrt(5), atol=1e-15)
    np.testing.assert_allclose(d[2], np.array([0, 1, 1]) / np.sqrt(2), atol=1e-15)  # top


def test_orthographic_rays_are_parallel_and_span_the_view():
    cam = Camera((0, 0, -5), (0, 0, 0), (0, 1, 0), 8, 4, "orthographic", ortho_height=2.0)
    o, d = cam.rays()
    assert o.shape == (4, 8, 3)
    np.testing.assert_allclose(d, np.broadcast_to([0, 0, 1], d.shape))
    # pixel centres: x from +X (left) … −X (right) over ±2 (aspect 2), y ±1
    np.testing.assert_allclose(o[0, 0], [2 - 0.25, 1 - 0.25, -5])
    np.testing.assert_allclose(o[-1, -1], [-2 + 0.25, -1 + 0.25, -5])


def test_supersampling_grid_and_box_filter():
    cam = Camera(width=3, height=2, samples_per_axis=3)
    o, d = cam.rays()
    assert d.shape == (6, 9, 3) and cam.sample_shape == (6, 9)
    img = np.arange(6 * 9, dtype=float).reshape(6, 9, 1)
    np.testing.assert_allclose(downsample(img, 3)[0, 0, 0], img[:3, :3].mean())
    cen = Camera(width=3, height=2, samples_per_axis=1).rays()[1]
    # the sub-rays' points on the image plane (z = 1 along the forward +Z) average
    # exactly to the pixel centre's point: a regular grid centred in each pixel
    mean = downsample(d / d[..., 2:], 3)
    np.testing.assert_allclose(mean, cen / cen[..., 2:], atol=1e-14)


def test_camera_validation():
    with pytest.raises(UsageError):
        Camera((0, 0, 0), (0, 0, 0))
    with pytest.raises(UsageError):
        Camera((0, 0, 0), (0, 1, 0), (0, 1, 0))  # up parallel to the view
    with pytest.raises(UsageError, match="camera projection"):
        Camera(projection="fisheye")
    with pytest.raises(UsageError):
        Camera(samples_per_axis=0)
