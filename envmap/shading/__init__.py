"""Shading: a small vectorised renderer of the course model under local lights and IBL.

* :class:`Camera` (perspective / orthographic, supersampling), shapes (:data:`SHAPES`:
  sphere, plane, box, triangle mesh), :class:`Material` (Phong / Blinn–Phong, literal or
  energy-normalised; :data:`MATERIALS`), textures (:data:`TEXTURES`: mip-mapped image,
  procedural, height maps for bump mapping), lights (:data:`LIGHTS`: ambient,
  directional, point, rect and sphere area lights);
* :func:`prepare_environment` → :class:`Environment` (SH diffuse, mip-chain specular,
  extracted sun), docs/conventions.md §5.3; :data:`SPECULAR_INTEGRALS` (``chain``, or
  ``exact``: stopped at the horizon, Blinn–Phong view dependent);
* :func:`render` → :class:`Rendering` (image and per-term layers);
  :func:`load_shading_scene` reads TOML/JSON scene files; :mod:`.figures` holds the
  course figures.
"""

from __future__ import annotations

from .camera import Camera
from .ibl import Environment, prepare_environment
from .lights import LIGHTS, AmbientLight, DirectionalLight, PointLight, RectLight, SphereLight
from .materials import MATERIALS, SPECULAR_MODELS, Material
from .render import TERMS, Rendering, ShadingScene, render
from .scene_io import load_shading_scene
from .shapes import SHAPES, Box, Mesh, Plane, Sphere
from .specular_integrals import SPECULAR_INTEGRALS
from .textures import TEXTURES, HeightMap, ImageTexture

__all__ = [
    "LIGHTS",
    "MATERIALS",
    "SPECULAR_INTEGRALS",
    "SPECULAR_MODELS",
    "SHAPES",
    "TERMS",
    "TEXTURES",
    "AmbientLight",
    "Box",
    "Camera",
    "DirectionalLight",
    "Environment",
    "HeightMap",
    "ImageTexture",
    "Material",
    "Mesh",
    "Plane",
    "PointLight",
    "RectLight",
    "Rendering",
    "ShadingScene",
    "Sphere",
    "SphereLight",
    "load_shading_scene",
    "prepare_environment",
    "render",
]
