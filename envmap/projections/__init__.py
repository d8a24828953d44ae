"""Registered projections (CONVENTIONS.md §2).

>>> from envmap import projections
>>> projections.get("latlong").dir_to_uv([0.0, 0.0, 1.0])
array([0.5, 0.5])
"""

from __future__ import annotations

from ..registry import Registry
from .base import Projection
from .cubemap import CubeMap
from .disk import Angular, MirrorBall
from .latlong import LatLong
from .octahedral import Octahedral
from .paraboloid import DualParaboloid

REGISTRY: Registry[Projection] = Registry("projection")
REGISTRY.add("latlong", LatLong(), "equirectangular", "latlon", "equirect", "spherical")
REGISTRY.add("cubemap", CubeMap(), "cube")
REGISTRY.add("mirror_ball", MirrorBall(), "mirrorball", "chrome_ball", "ball", "sphere")
REGISTRY.add("angular", Angular(), "angmap", "lightprobe", "light_probe")
REGISTRY.add("dual_paraboloid", DualParaboloid(), "paraboloid", "dualparaboloid")
REGISTRY.add("octahedral", Octahedral(), "octahedron", "oct")


def get(name: str | Projection) -> Projection:
    """The projection registered as ``name`` (a :class:`Projection` passes through)."""
    if isinstance(name, Projection):
        return name
    return REGISTRY.get(name)


def names() -> list[str]:
    """Canonical projection names, in registry order."""
    return REGISTRY.names()


__all__ = [
    "REGISTRY",
    "Angular",
    "CubeMap",
    "DualParaboloid",
    "LatLong",
    "MirrorBall",
    "Octahedral",
    "Projection",
    "get",
    "names",
]
