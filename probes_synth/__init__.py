"""probes_synth — synthetic probes with exact ground truth for envmap's tests.

* Scenes: :class:`Scene` (sky, sun, objects) from dataclasses, dicts, JSON or TOML;
  built-in scenes ``sky_sun``, ``studio``, ``room``, ``checker``, ``axes``, ``furnace``
  (:func:`get_scene`).
* :func:`trace`: a vectorised numpy ray tracer (spheres, planes, boxes, rectangles;
  one mirror bounce; sun and area lights with shadows).
* :func:`render_probe`: the radiance seen from a point, rendered directly into any
  envmap projection as texel averages (the sun disk added exactly).
* :func:`reference_shading`: the reflectance integral under a distant environment,
  with an error estimate (the reference for IBL, irradiance and SH), for envmap's
  course :class:`~envmap.shading.Material` (re-exported here as :class:`Material`).
* :class:`SkySunPatches` / :func:`render`: the analytic test probe of the core;
  :func:`radiance` evaluates an analytic environment at given directions.
"""

from envmap.shading.materials import Material

from .analytic import DEFAULT_PROBE, Patch, SkySunPatches, integrate_sphere, radiance, render
from .loading import load_scene, scene_from_dict
from .probe import render_probe
from .reference import Shading, reference_shading
from .scene import Scene, SceneError, Sun
from .scenes import get_scene, scene_names
from .tracer import primary_hits, probe_radiance, trace

__all__ = [
    "DEFAULT_PROBE",
    "Material",
    "Patch",
    "Scene",
    "SceneError",
    "Shading",
    "SkySunPatches",
    "Sun",
    "get_scene",
    "integrate_sphere",
    "load_scene",
    "primary_hits",
    "probe_radiance",
    "radiance",
    "reference_shading",
    "render",
    "render_probe",
    "scene_from_dict",
    "scene_names",
    "trace",
]
