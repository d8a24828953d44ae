"""Shapes of a shading scene and the ray caster over them.

Spheres, planes and boxes are intersected by the kernels of
:mod:`envmap.raytrace.primitives` (the same code the probes_synth ray tracer uses): each
names its kind in ``primitive`` and gives ``primitive_params()`` for
:func:`envmap.raytrace.pack_shapes`.  Triangle meshes use the BVH of
:mod:`envmap.raytrace.bvh`; meshes are loaded from OBJ/PLY with trimesh (the optional
``mesh`` extra, imported lazily).

Each shape gives, at hit points, the outward normal, texture coordinates ``(u, v)`` and
the tangents ``∂p/∂u, ∂p/∂v`` (for bump mapping):

* sphere: ``u = 0.5 + atan2(x, z)/(2π)``, ``v = acos(y)/π`` of the unit offset from the
  centre (``v = 0`` at the top, +Y);
* plane: coordinates along two tangents (Duff et al. 2017 frame of the normal) divided
  by ``uv_scale``;
* box: on each face the two other axes, scaled to [0, 1] over the box;
* mesh: interpolated vertex normals (smooth shading) and UVs (trimesh ``visual.uv``;
  without UVs the sphere mapping of the direction from the mesh's centroid).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..errors import InputFileError, UsageError
from ..raytrace import build_bvh, orthonormal_frame
from ..raytrace.primitives import box_normal
from ..registry import Registry

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
Vec3 = tuple[float, float, float]

#: shape name → class (scene files: ``shape = "sphere"`` …)
SHAPES: Registry[type] = Registry("shape")


class Surface(NamedTuple):
    """Surface attributes at hit points: outward ``normal (m, 3)`` (smooth for meshes),
    ``uv (m, 2)``, tangents ``dpdu, dpdv (m, 3)``."""

    normal: F64
    uv: F64
    dpdu: F64
    dpdv: F64


@SHAPES.register("sphere")
@dataclass(frozen=True)
class Sphere:
    """Sphere of ``radius`` about ``center`` with material ``material`` (a name)."""

    center: Vec3 = (0.0, 0.0, 0.0)
    radius: float = 1.0
    material: str = "default"

    primitive = "sphere"  # ray casting: envmap.raytrace.PRIMITIVES

    def primitive_params(self) -> tuple[Any, ...]:
        return tuple(self.center), float(self.radius)

    def normals_at(self, p: F64, tri: I64, b: F64) -> F64:
        """Outward unit normals ``(m, 3)`` only (no texture coordinates)."""
        return (p - np.asarray(self.center, float)) / self.radius

    def surface(self, p: F64, tri: I64, b: F64) -> Surface:
        c = np.asarray(self.center, float)
        q = (p - c) / self.radius
        phi = np.arctan2(q[:, 0], q[:, 2])
        theta = np.arccos(np.clip(q[:, 1], -1.0, 1.0))
        uv = np.stack([0.5 + phi / (2 * np.pi), theta / np.pi], axis=-1)
        st, ct = np.sin(theta), np.cos(theta)
        sp, cp = np.sin(phi), np.cos(phi)
        r = self.radius
        dpdu = 2 * np.pi * r * np.stack([st * cp, np.zeros_like(st), -st * sp], axis=-1)
        dpdv = np.pi * r * np.stack([ct * sp, -st, ct * cp], axis=-1)
        return Surface(q, uv, dpdu, dpdv)


@SHAPES.register("plane")
@dataclass(frozen=True)
class Plane:
    """Infinite plane through ``point`` with ``normal``; ``uv_scale`` scene units per
    unit of ``u`` and ``v``."""

    point: Vec3 = (0.0, 0.0, 0.0)
    normal: Vec3 = (0.0, 1.0, 0.0)
    uv_scale: float = 1.0
    material: str = "default"

    primitive = "plane"

    def primitive_params(self) -> tuple[Any, ...]:
        n = np.asarray(self.normal, dtype=np.float64)
        return tuple(self.point), n / float(np.linalg.norm(n))

    def normals_at(self, p: F64, tri: I64, b: F64) -> F64:
        n = np.asarray(self.normal, float)
        return np.broadcast_to(n / np.linalg.norm(n), p.shape)

    def surface(self, p: F64, tri: I64, b: F64) -> Surface:
        n = np.asarray(self.normal, float)
        n = n / np.linalg.norm(n)
        t1, t2 = orthonormal_frame(n[None])
        q = p - np.asarray(self.point, float)
        uv = np.stack([q @ t1[0], q @ t2[0]], axis=-1) / self.uv_scale
        m = len(p)
        return Surface(
            np.broadcast_to(n, (m, 3)),
            uv,
            np.broadcast_to(t1[0] * self.uv_scale, (m, 3)),
            np.broadcast_to(t2[0] * self.uv_scale, (m, 3)),
        )


@SHAPES.register("box")
@dataclass(frozen=True)
class Box:
    """Axis-aligned box from ``min`` to ``max``."""

    min: Vec3 = (-1.0, -1.0, -1.0)
    max: Vec3 = (1.0, 1.0, 1.0)
    material: str = "default"

    primitive = "box"

    def primitive_params(self) -> tuple[Any, ...]:
        return tuple(self.min), tuple(self.max), False

    def normals_at(self, p: F64, tri: I64, b: F64) -> F64:
        return self.surface(p, tri, b).normal

    def surface(self, p: F64, tri: I64, b: F64) -> Surface:
        lo, hi = np.asarray(self.min, float), np.asarray(self.max, float)
        m = len(p)
        n = box_normal(p, np.broadcast_to(lo, (m, 3)), np.broadcast_to(hi, (m, 3)))
        a = np.argmax(np.abs(n), axis=1)
        ua, va = (a + 1) % 3, (a + 2) % 3
        rows = np.arange(m)
        size = hi - lo
        uv = np.stack(
            [(p[rows, ua] - lo[ua]) / size[ua], (p[rows, va] - lo[va]) / size[va]], axis=-1
        )
        dpdu = np.zeros((m, 3))
        dpdv = np.zeros((m, 3))
        dpdu[rows, ua] = size[ua]
        dpdv[rows, va] = size[va]
        return Surface(n, uv, dpdu, dpdv)


@functools.lru_cache(maxsize=8)
def _load_trimesh(path: str) -> tuple[F64, I64, F64, F64 | None]:
    """(vertices, faces, vertex normals, uv or None) of an OBJ/PLY file."""
    try:
        import trimesh
    except ImportError:
        raise UsageError(
            "triangle meshes need trimesh: install the optional extra (pip install 'envmap[mesh]')"
        ) from None
    try:
        m = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # noqa: BLE001 - any parse failure is a bad input file
        raise InputFileError(f"{path}: cannot read the mesh: {' '.join(str(e).split())}") from e
    if not hasattr(m, "faces") or len(m.faces) == 0:
        raise InputFileError(f"{path}: no triangles in the mesh")
    uv = getattr(getattr(m, "visual", None), "uv", None)
    uv = None if uv is None or len(uv) != len(m.vertices) else np.asarray(uv, float)
    return (np.asarray(m.vertices, float), np.asarray(m.faces, np.int64),
            np.asarray(m.vertex_normals, float), uv)  # fmt: skip


@SHAPES.register("mesh")
@dataclass(frozen=True)
class Mesh:
    """A triangle mesh: from ``path`` (OBJ/PLY, trimesh) or from ``vertices``/``faces``
    arrays; placed by ``scale`` then ``translate``.  Vertex normals: trimesh's
    (area-weighted), or computed the same way for arrays."""

    path: str = ""
    translate: Vec3 = (0.0, 0.0, 0.0)
    scale: float = 1.0
    material: str = "default"
    vertices: Any = field(default=None, repr=False, compare=False)
    faces: Any = field(default=None, repr=False, compare=False)
    uv: Any = field(default=None, repr=False, compare=False)
    normals: Any = field(default=None, repr=False, compare=False)
    bvh: Any = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.vertices is None:
            if not self.path:
                raise UsageError("mesh needs 'path' (an OBJ or PLY file)")
            v, f, vn, uv = _load_trimesh(str(self.path))
        else:
            v = np.asarray(self.vertices, float)
            f = np.asarray(self.faces, np.int64)
            vn, uv = self.normals, self.uv
            if vn is None:
                fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
                vn = np.zeros_like(v)
                for k in range(3):
                    np.add.at(vn, f[:, k], fn)
                vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
        v = v * float(self.scale) + np.asarray(self.translate, float)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "normals", np.asarray(vn, float))
        object.__setattr__(self, "uv", None if uv is None else np.asarray(uv, float))
        object.__setattr__(self, "bvh", build_bvh(v, f))

    def __hash__(self) -> int:
        return id(self)

    def normals_at(self, p: F64, tri: I64, b: F64) -> F64:
        """Interpolated vertex normals ``(m, 3)`` (smooth shading)."""
        f = self.faces[tri]
        w = np.stack([1.0 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], axis=-1)[..., None]
        n = np.sum(self.normals[f] * w, axis=1)
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def surface(self, p: F64, tri: I64, b: F64) -> Surface:
        f = self.faces[tri]
        w = np.stack([1.0 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], axis=-1)[..., None]
        n = self.normals_at(p, tri, b)
        v = self.vertices[f]
        e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
        if self.uv is not None:
            t = self.uv[f]
            uv = np.sum(t * w, axis=1)
            d1, d2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
            det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
            det = np.where(np.abs(det) > 1e-20, det, 1e-20)
            dpdu = (d2[:, 1:2] * e1 - d1[:, 1:2] * e2) / det[:, None]
            dpdv = (-d2[:, 0:1] * e1 + d1[:, 0:1] * e2) / det[:, None]
        else:
            c = self.vertices.mean(axis=0)
            s = Sphere(tuple(c), 1.0).surface(c + n, tri, b)  # sphere mapping of the normal
            uv, dpdu, dpdv = s.uv, s.dpdu, s.dpdv
        return Surface(n, uv, dpdu, dpdv)
