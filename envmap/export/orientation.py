"""How each export target orients its cube faces and panoramas relative to envmap's frame
(docs/conventions.md §1.3, §2.2), as text for the files' metadata and ``envmap info``,
and the one face remapping that is not a :mod:`envmap.conventions` preset (three.js's
x-mirrored cube lookup).  Kept free of heavy imports: the readers that
``envmap.load`` uses import it."""

from __future__ import annotations

import numpy as np

ORIENT_GL = ("OpenGL/Vulkan cube-map rules (right-handed world, +Y up): faces +X −X +Y −Y "
             "+Z −Z, texel row 0 at t = 0 — envmap's own faces "
             "(docs/conventions.md §2.2)")  # fmt: skip
ORIENT_DX = ("Direct3D cube-map rules in a left-handed world z_D3D = −z_envmap "
             "(docs/conventions.md §1.3.1, preset lh): ±Z swapped, every face flipped")  # fmt: skip
ORIENT_THREEJS = ("three.js: world frame = envmap's (+Y up); cube textures are sampled at "
                  "(−x, y, z) (three.js flipEnvMap), so the KTX2 holds envmap's faces with ±X "
                  "swapped and every face mirrored left↔right; the equirect .hdr/.exr has "
                  "u = atan2(z, x)/2π + 1/2 (envmap's u + 1/4), row 0 at +Y")  # fmt: skip
ORIENT_GLTF = ("glTF: +Y up, +Z forward (the same frame as envmap); faces in OpenGL cube "
               "order and rules, as for KTX")  # fmt: skip

#: orientation text by export format name
ORIENTATIONS = {
    "ktx2": ORIENT_GL,
    "dds": ORIENT_DX,
    "ktx1": ORIENT_GL,
    "filament": ORIENT_GL,
    "gltf-ibl": ORIENT_GLTF,
    "threejs": ORIENT_THREEJS,
}


def faces_mirror_x(level: np.ndarray) -> np.ndarray:
    """``(6, N, N, C)`` faces whose texel at cube direction ``c`` holds the input's value
    at ``(−c_x, c_y, c_z)``: ±X swapped, every face mirrored left↔right (an involution).
    three.js samples a cube texture at ``(−x, y, z)`` (its ``flipEnvMap``), so these
    faces give three.js direction ``d`` envmap's ``L(d)``."""
    return np.ascontiguousarray(level[[1, 0, 2, 3, 4, 5], :, ::-1])
