"""Ray casting shared by :mod:`envmap.shading` and the probes_synth ray tracer.

* :mod:`~envmap.raytrace.primitives`: ray–sphere/plane/box/parallelogram kernels, shapes
  packed per kind (:func:`pack_shapes`), nearest hits (:func:`intersect`,
  :func:`nearest_hits`);
* :mod:`~envmap.raytrace.bvh`: triangle meshes, a BVH built and traversed in numpy
  (:func:`build_bvh`, :func:`intersect_mesh`, brute force :func:`intersect_brute`);
* :mod:`~envmap.raytrace.frames`: orthonormal frames (:func:`orthonormal_frame`).

Geometry only: no materials, lights or radiance (those are the callers').
"""

from __future__ import annotations

from .bvh import BVH, MeshHit, build_bvh, intersect_brute, intersect_mesh
from .frames import orthonormal_frame
from .primitives import (
    PRIMITIVES,
    TMIN,
    Hit,
    PackedShapes,
    Primitive,
    intersect,
    nearest_hits,
    pack_shapes,
)

__all__ = [
    "BVH",
    "PRIMITIVES",
    "TMIN",
    "Hit",
    "MeshHit",
    "PackedShapes",
    "Primitive",
    "build_bvh",
    "intersect",
    "intersect_brute",
    "intersect_mesh",
    "nearest_hits",
    "orthonormal_frame",
    "pack_shapes",
]
