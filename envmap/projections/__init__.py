"""Registered projections (docs/conventions.md §2).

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

PROJECTIONS: Registry[Projection] = Registry("projection")
PROJECTIONS.add("latlong", LatLong(), "equirectangular", "latlon", "equirect", "spherical")
PROJECTIONS.add("cubemap", CubeMap(), "cube")
PROJECTIONS.add("mirror_ball", MirrorBall(), "mirrorball", "chrome_ball", "ball", "sphere")
PROJECTIONS.add("angular", Angular(), "angmap", "lightprobe", "light_probe")
PROJECTIONS.add("dual_paraboloid", DualParaboloid(), "paraboloid", "dualparaboloid")
PROJECTIONS.add("octahedral", Octahedral(), "octahedron", "oct")


def get(name: str | Projection) -> Projection:
    """The projection registered as ``name`` (a :class:`Projection` passes through)."""
    if isinstance(name, Projection):
        return name
    return PROJECTIONS.get(name)


def names() -> list[str]:
    """Canonical projection names, in registry order."""
    return PROJECTIONS.names()


__all__ = [
    "PROJECTIONS",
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
