"""Built-in named scenes (registry :data:`SCENES`; :func:`get_scene`, :func:`scene_names`).

Probe position: the origin for every scene (inside the room for ``room``).
"""

from __future__ import annotations

from collections.abc import Callable

from envmap.registry import Registry

from .scene import (
    Box,
    Checker,
    ConstantSky,
    DaylightSky,
    Diffuse,
    Emissive,
    GradientSky,
    Material,
    Mirror,
    Plane,
    Rect,
    Scene,
    Sphere,
    Sun,
)

SCENES: Registry[Callable[[], Scene]] = Registry("scene")
SUN_DIR = (0.35, 0.6, 0.55)
BLACK = ConstantSky((0.0, 0.0, 0.0))


@SCENES.register("sky_sun")
def sky_sun() -> Scene:
    """Daylight sky and a 0.27° sun at 1e5 × the mean zenith radiance; no geometry."""
    return Scene(sky=DaylightSky(SUN_DIR), sun=Sun.from_degrees(SUN_DIR, 0.27))


@SCENES.register("studio")
def studio() -> Scene:
    """Coloured emissive rects (soft boxes) and spheres on black, a grey floor."""
    return Scene(
        sky=BLACK,
        objects=(
            Rect((3, 2, 0), (0, 0, 1), (0, 1, 0), Emissive((8.0, 7.5, 7.0))),
            Rect((-3, 1.5, 1), (0, 0, 0.7), (0, 0.7, 0), Emissive((1.0, 2.0, 6.0))),
            Rect((0, 4, 0), (1.5, 0, 0), (0, 0, 1.5), Emissive((3.0, 3.0, 3.0))),
            Sphere((0, 1, 4), 0.5, Emissive((6.0, 1.0, 0.5))),
            Sphere((1.5, 0.3, -3), 0.3, Emissive((0.5, 6.0, 1.0))),
            Plane((0, -1, 0), (0, 1, 0), Diffuse((0.3, 0.3, 0.3))),
        ),
    )


@SCENES.register("room")
def room() -> Scene:
    """A 6 × 3 × 6 room (floor y = −1) with a 2 × 1.4 window in the +Z wall, toward a
    daylight sky whose sun shines in; a diffuse sphere, a box and a mirror ball inside."""
    sun_dir = (0.25, 0.45, 0.86)
    return Scene(
        sky=DaylightSky(sun_dir),
        sun=Sun.from_degrees(sun_dir, 0.27),
        objects=(
            Box((-3, -1, -3), (3, 2, 3), True, Diffuse((0.7, 0.65, 0.6))),
            Rect((0, 0.7, 3), (1.0, 0, 0), (0, 0.7, 0), window=True),
            Sphere((-1.2, -0.4, 1.2), 0.6, Diffuse((0.8, 0.2, 0.2))),
            Box((0.8, -1, -1.8), (1.8, 0, -0.8), False, Material("phong", (0.2, 0.4, 0.8))),
            Sphere((1.2, -0.6, 1.0), 0.4, Mirror((0.9, 0.9, 0.9))),
            Rect((0, 1.99, 0), (0.5, 0, 0), (0, 0, 0.5), Emissive((2.0, 2.0, 2.0))),
        ),
    )


@SCENES.register("checker")
def checker() -> Scene:
    """A high-frequency (0.1 unit) checker ground at y = −1 under a gradient sky and a
    sun (for aliasing tests)."""
    tex = Checker(0.1, ((0.9, 0.9, 0.9), (0.05, 0.05, 0.05)))
    return Scene(
        sky=GradientSky(),
        sun=Sun.from_degrees(SUN_DIR, 0.27, (2e4, 2e4, 2e4)),
        objects=(Plane((0, -1, 0), (0, 1, 0), Diffuse(texture=tex)),),
    )


@SCENES.register("axes")
def axes() -> Scene:
    """Six emissive squares (half-size 0.3 at distance 1.5) on the axes, on black:
    +X red, −X green, +Y magenta, −Y cyan, +Z blue, −Z yellow (as SkySunPatches)."""
    specs = (
        ((1, 0, 0), (1.0, 0.1, 0.1)),
        ((-1, 0, 0), (0.1, 1.0, 0.1)),
        ((0, 1, 0), (1.0, 0.1, 1.0)),
        ((0, -1, 0), (0.1, 1.0, 1.0)),
        ((0, 0, 1), (0.1, 0.1, 1.0)),
        ((0, 0, -1), (1.0, 1.0, 0.1)),
    )
    objs = []
    for axis, rgb in specs:
        a = [i for i in range(3) if axis[i] == 0]
        u = [0.0, 0.0, 0.0]
        v = [0.0, 0.0, 0.0]
        u[a[0]], v[a[1]] = 0.3, 0.3
        c = tuple(1.5 * x for x in axis)
        objs.append(Rect(c, tuple(u), tuple(v), Emissive(rgb)))
    return Scene(sky=BLACK, objects=tuple(objs))


@SCENES.register("furnace")
def furnace() -> Scene:
    """Constant radiance 1 from every direction."""
    return Scene(sky=ConstantSky((1.0, 1.0, 1.0)))


def get_scene(name: str) -> Scene:
    """The built-in scene ``name`` (see :func:`scene_names`)."""
    return SCENES.get(name)()


def scene_names() -> list[str]:
    """Names of the built-in scenes."""
    return SCENES.names()
