"""probes_synth — synthetic probes with exact ground truth for envmap's tests.

This first part provides analytic environments (:class:`SkySunPatches`) and
texel-average rendering into any envmap projection (:func:`render`).
"""

from .analytic import DEFAULT_PROBE, Patch, SkySunPatches, integrate_sphere, render

__all__ = ["DEFAULT_PROBE", "Patch", "SkySunPatches", "integrate_sphere", "render"]
