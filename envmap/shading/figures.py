"""The course's shading figures, reproduced by the renderer (registry :data:`FIGURES`).

Each figure is a function ``(environment or None, size) → (H, W, 3)`` scene-linear
image.  Sphere grids are rendered in one pass with an orthographic camera looking along
+Z (every sphere then sees the same view and light directions, as in the slides);
columns run left to right, rows top to bottom.

* ``phong_grid``: k_S ∈ {0, 0.5, 1} (rows) × k_D ∈ {0, 0.5, 1} (columns), k_A = 0.5,
  h = 50, Phong.
* ``shininess``: h ∈ {2, 8, 32, 128, 512}, k_A = k_D = 0.5, k_S = 1.
* ``phong_vs_blinn``: Phong h = 50, Blinn–Phong h = 50, Blinn–Phong h = 200 (≈ 4 × 50,
  docs/conventions.md §3.3), light at 60° to the view.
* ``envmap_vs_raytrace``: a mirror sphere in the probes_synth ``room`` scene; rows at
  offsets 0, 0.25, 0.5, 1 from the probe point; columns ray traced, environment mapped,
  |difference| × 4 (:func:`probes_synth.compare.envmap_vs_raytrace`), at +3 EV.

Without an environment the sphere figures use the course lighting: an ambient light
``C_A = 0.2`` and one white directional light (``C_L = 1``) from the upper left, with
the literal course material.  With an environment they use its IBL (SH diffuse, chain
specular, extracted sun) instead, with the energy-normalised specular (the literal form
loses ``2/(h+1)`` of the reflection, so highlights would vanish), and k_A = 0 (§5.3:
ambient double-counts under IBL).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..registry import Registry
from .camera import Camera
from .lights import AmbientLight, DirectionalLight
from .materials import Material
from .render import ShadingScene, render
from .shapes import Sphere

F32 = NDArray[np.float32]
FIGURES: Registry[Callable[..., F32]] = Registry("figure")
C_D = (0.85, 0.3, 0.2)
LIGHT_DIR = (1.0, 1.0, -1.0)  # upper left, in front (the camera looks along +Z, right = −X)


def sphere_grid(materials: list[list[Material]], env, size: int, light_dir=LIGHT_DIR) -> F32:
    """Render a grid of unit spheres (``materials[row][col]``) in one orthographic pass."""
    rows, cols = len(materials), len(materials[0])
    pitch = 2.3
    shapes, mats = [], {}
    for r, row in enumerate(materials):
        for c, m in enumerate(row):
            x = -(c - (cols - 1) / 2.0) * pitch  # image right is −X
            y = ((rows - 1) / 2.0 - r) * pitch
            name = f"m{r}_{c}"
            if env is not None:
                m = replace(m, k_A=0.0, normalized=True)
            mats[name] = m
            shapes.append(Sphere((x, y, 0.0), 1.0, name))
    cam = Camera((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), cols * size, rows * size,
                 "orthographic", ortho_height=rows * pitch, samples_per_axis=2)  # fmt: skip
    lights = () if env is not None else (AmbientLight((0.2, 0.2, 0.2)),
                                         DirectionalLight(light_dir, (1.0, 1.0, 1.0)))  # fmt: skip
    scene = ShadingScene(cam, tuple(shapes), mats, lights, env)
    return render(scene, background=False).image


@FIGURES.register("phong_grid")
def phong_grid(env=None, size: int = 128) -> F32:
    """k_S (rows 0, 0.5, 1) × k_D (columns 0, 0.5, 1), k_A = 0.5, h = 50."""
    grid = [[Material("phong", C_D, (1, 1, 1), 0.5, kd, ks, 50.0) for kd in (0.0, 0.5, 1.0)]
            for ks in (0.0, 0.5, 1.0)]  # fmt: skip
    return sphere_grid(grid, env, size)


@FIGURES.register("shininess")
def shininess(env=None, size: int = 128) -> F32:
    """h = 2, 8, 32, 128, 512 left to right; k_A = k_D = 0.5, k_S = 1."""
    row = [Material("phong", C_D, (1, 1, 1), 0.5, 0.5, 1.0, h) for h in (2, 8, 32, 128, 512)]
    return sphere_grid([row], env, size)


@FIGURES.register("phong_vs_blinn", "phong_vs_blinn_phong")
def phong_vs_blinn(env=None, size: int = 128) -> F32:
    """Phong h = 50, Blinn–Phong h = 50, Blinn–Phong h = 200 (light 60° off the view)."""
    row = [Material("phong", C_D, (1, 1, 1), 0.5, 0.5, 1.0, 50.0),
           Material("blinn_phong", C_D, (1, 1, 1), 0.5, 0.5, 1.0, 50.0),
           Material("blinn_phong", C_D, (1, 1, 1), 0.5, 0.5, 1.0, 200.0)]  # fmt: skip
    s60 = np.sin(np.radians(60.0))
    return sphere_grid([row], env, size, light_dir=(s60, 0.0, -0.5))


@FIGURES.register("envmap_vs_raytrace")
def envmap_vs_raytrace(env=None, size: int = 128) -> F32:
    """Mirror sphere in the ``room``: traced | mapped | |diff| × 4, offsets 0 … 1
    (the room is its own environment; ``env`` is not used)."""
    # the one figure that shows the oracle: the ray tracer is probes_synth (which builds
    # on envmap), imported here only when this figure is drawn (tests/test_import_structure)
    import probes_synth as ps
    from probes_synth.compare import envmap_vs_raytrace as compare

    res = compare(ps.get_scene("room"), (0.0, 0.25, 0.5, 1.0), radius=0.1,
                  image_size=size, pixel_samples_per_axis=2)  # fmt: skip
    # the room is dim: shown at +3 EV (× 8), like ``envmap demo``
    rows = [8.0 * np.concatenate([c.traced, c.mapped, 4.0 * np.abs(c.traced - c.mapped)], 1)
            for c in res]  # fmt: skip
    return np.concatenate(rows, axis=0).astype(np.float32)


def figure(name: str, env=None, size: int = 128) -> F32:
    """Render the figure ``name`` (:data:`FIGURES`)."""
    return FIGURES.get(name)(env, size)


#: figure name → (column labels, row labels) drawn on its preview
#: (:func:`envmap.shading.output.label_preview`)
FIGURE_LABELS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "phong_grid": (("k_D = 0", "k_D = 0.5", "k_D = 1"), ("k_S = 0", "k_S = 0.5", "k_S = 1")),
    "shininess": (("h = 2", "h = 8", "h = 32", "h = 128", "h = 512"), ()),
    "phong_vs_blinn": (("Phong h = 50", "Blinn-Phong h = 50", "Blinn-Phong h = 200"), ()),
    "envmap_vs_raytrace": (
        ("ray traced", "env. mapped", "|diff| x 4"),
        ("offset 0", "offset 0.25", "offset 0.5", "offset 1"),
    ),
}


def figure_labels(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(columns, rows)`` labels of figure ``name`` (empty for an unlabelled one)."""
    return FIGURE_LABELS.get(FIGURES.canonical(name), ((), ()))
