"""Export targets: what each engine-facing format holds, how its faces are oriented,
which lobes and encodings it can carry, and the function that writes it.

========  ===============================  =====================  ====================
format    file(s)                          encodings (default)    lobes: level mapping
========  ===============================  =====================  ====================
ktx2      OUT.ktx2                         rgba16f rgba32f        phong, blinn_phong:
                                           rgb9e5 rgbm rgbd       cmft gloss; ggx:
                                                                  Filament lod
dds       OUT.dds                          the same               the same
ktx1      OUT.ktx (cmgen form, ``sh``)     rgba16f rgba32f        ggx: Filament lod
                                           rgb9e5 rgbm
filament  OUT/ : OUT_ibl.ktx,              as ktx1                ggx: Filament lod
          OUT_skybox.ktx, sh.txt
gltf-ibl  OUT.gltf + PNG faces             rgbd                   ggx: linear
                                                                  r = m/(M − 1)
threejs   OUT/ : OUT.hdr, OUT.exr,         rgba16f rgba32f        ggx: Filament lod
          OUT.ktx2, OUT_lightprobe.json    rgb9e5
========  ===============================  =====================  ====================

Level mappings: *cmft gloss* — level ``m`` of ``M`` has glossiness
``g = 1 − m/(M − 1)`` and specular exponent ``2^(s·g + b)`` (docs/conventions.md §3.5,
cmft's ``glossScale``/``glossBias``); *Filament lod* — perceptual roughness ``r`` is
read at ``lod = (M − 1)·r(2 − r)``; *linear* — ``r = m/(M − 1)``
(EXT_lights_image_based: "the mip levels evenly map to roughness values from 0 to 1").
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import UsageError
from ..registry import Registry
from .encodings import ENCODINGS
from .orientation import ORIENT_DX, ORIENT_GL, ORIENT_GLTF, ORIENT_THREEJS, faces_mirror_x

MAPPING_TEXT = {
    "cmft": "cmft gloss: level m of M has glossiness g = 1 − m/(M − 1), material exponent "
    "h = 2^(s·g + b)",
    "filament": "Filament: roughness r is read at lod = (M − 1)·r(2 − r)",
    "linear": "EXT_lights_image_based: roughness r = m/(M − 1)",
}


@dataclass(frozen=True)
class ExportFormat:
    """One export target (module table)."""

    name: str
    description: str
    extension: str  #: ``""``: a folder
    encodings: tuple[str, ...]
    lobes: tuple[tuple[str, str], ...]  #: (lobe name, :data:`MAPPING_TEXT` key)
    orientation: str
    #: ``write(chain, raw, path, encoding, meta, extras)`` → ``[(file, job)]``; ``raw``:
    #: the levels' encoded texels, ``(6, N_m, N_m, texel_bytes)`` uint8 each
    write: Callable[..., list[tuple[str, Callable[[str], None]]]]
    power_of_two: bool = False
    irradiance: tuple[str, ...] = ("sh", "cube")
    default_lobe: str = "ggx"

    def mapping(self, lobe: str) -> str:
        for name, key in self.lobes:
            if name == lobe:
                return key
        names = ", ".join(n for n, _ in self.lobes)
        raise UsageError(f"{self.name} cannot name a {lobe} chain's levels (it holds: {names})")

    def check(self, encoding: str, irradiance: str, size: int | None) -> None:
        """Usage checks before anything is built or written (UsageError, exit 2)."""
        if encoding not in self.encodings:
            raise UsageError(f"{self.name} cannot store encoding {encoding} (valid: "
                             f"{', '.join(self.encodings)})")  # fmt: skip
        if irradiance not in self.irradiance:
            raise UsageError(f"{self.name} carries irradiance as {' or '.join(self.irradiance)}, "
                             f"not {irradiance}")  # fmt: skip
        if self.power_of_two and size is not None and (size < 1 or size & (size - 1)):
            raise UsageError(f"{self.name} needs a power-of-two face size, got {size}")


def ibl_meta(chain, fmt: ExportFormat, encoding: str, sh_json: dict | None,
             irradiance: str) -> dict[str, Any]:  # fmt: skip
    """The description every export carries (KTX2 key ``envmap:ibl``, glTF ``extras``,
    JSON beside the images): orientation, lobe, mapping, per-level parameters, SH,
    suns, encoding and its range."""
    from .. import __version__
    from ..prefilter.mipchain import suns_to_json

    enc = ENCODINGS.get(encoding)
    return {
        "writer": f"envmap {__version__}",
        "format": fmt.name,
        "encoding": enc.name,
        "range": enc.range,
        "orientation": fmt.orientation,
        "lobe": chain.lobe,
        "mapping": MAPPING_TEXT[fmt.mapping(chain.lobe)],
        "levels": chain.num_levels,
        "size": chain.levels[0].size,
        "roughness": None if chain.roughness is None else list(chain.roughness),
        "material_exponents": list(chain.material_exponents),
        "lobe_exponents": list(chain.lobe_exponents),
        "gloss_scale": chain.gloss_scale,
        "gloss_bias": chain.gloss_bias,
        "irradiance": irradiance,
        "sh": sh_json,
        "suns": suns_to_json(chain),
    }


def _bytes_job(data: bytes) -> Callable[[str], None]:
    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    return write


def _text_job(text: str) -> Callable[[str], None]:
    return _bytes_job(text.encode("utf-8"))


def _write_ktx2(chain, raw, path, encoding, meta, extras):
    from .ktx2 import encode_ktx2

    sc = extras.get("supercompression", "none")
    return [(path, _bytes_job(encode_ktx2(raw, encoding, meta, sc, meta["writer"])))]


def _write_dds(chain, raw, path, encoding, meta, extras):
    from .dds import encode_dds

    gloss = (chain.gloss_scale or 0.0, chain.gloss_bias or 0.0)
    return [(path, _bytes_job(encode_dds(raw, encoding, chain.lobe, gloss)))]


def _filament_sh(meta) -> str:
    from .ktx1 import sh_text

    return sh_text(meta["sh"]["filament"]) if meta.get("sh") else ""


def _ktx1_keys(meta) -> dict[str, str]:
    """KTX1 key/values: cmgen's ``sh`` and envmap's description (the KTX2 key
    ``envmap:ibl``, JSON; Filament's ``Ktx1Bundle`` reads ``sh`` and ignores the rest)."""
    from .ktx2 import META_KEY

    kv = {"sh": _filament_sh(meta)} if meta.get("sh") else {}
    return {**kv, META_KEY: json.dumps(meta, sort_keys=True)}


def _write_ktx1(chain, raw, path, encoding, meta, extras):
    from .ktx1 import encode_ktx1

    return [(path, _bytes_job(encode_ktx1(raw, encoding, _ktx1_keys(meta))))]


def _folder(path: str) -> tuple[str, str]:
    stem = os.path.basename(os.path.normpath(path))
    return os.path.normpath(path), stem


def _write_filament(chain, raw, path, encoding, meta, extras):
    from .ktx1 import encode_ktx1

    d, stem = _folder(path)
    sh = _filament_sh(meta)
    jobs = [
        (os.path.join(d, f"{stem}_ibl.ktx"),
         _bytes_job(encode_ktx1(raw, encoding, _ktx1_keys(meta)))),
        (os.path.join(d, f"{stem}_skybox.ktx"),
         _bytes_job(encode_ktx1(raw[:1], encoding))),
    ]  # fmt: skip
    if sh:
        jobs.append((os.path.join(d, "sh.txt"), _text_job(sh)))
    return jobs


def _png_job(rgba: np.ndarray) -> Callable[[str], None]:
    def write(tmp: str) -> None:
        import cv2

        bgra = np.ascontiguousarray(rgba[..., [2, 1, 0, 3]])
        ok = cv2.imwrite(tmp, bgra, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            raise OSError("OpenCV could not write the PNG")

    return write


def _write_gltf(chain, raw_levels, path, encoding, meta, extras):
    d = os.path.dirname(os.path.abspath(path))
    stem = os.path.splitext(os.path.basename(path))[0]
    faces = ("px", "nx", "py", "ny", "pz", "nz")
    images, spec, jobs = [], [], []
    for m, raw in enumerate(raw_levels):
        row = []
        for f in range(6):
            name = f"{stem}_specular_{m:02d}_{faces[f]}.png"
            row.append(len(images))
            images.append({"uri": name, "mimeType": "image/png"})
            jobs.append((os.path.join(d, name), _png_job(raw[f])))
        spec.append(row)
    sh = meta["sh"]["irradiance_coefficients"] if meta.get("sh") else [[0.0] * 3] * 9
    gltf = {
        "asset": {"version": "2.0", "generator": meta["writer"]},
        "extensionsUsed": ["EXT_lights_image_based"],
        "extensions": {"EXT_lights_image_based": {"lights": [{
            "name": stem,
            "intensity": 1.0,
            "rotation": [0.0, 0.0, 0.0, 1.0],
            "irradianceCoefficients": [list(r[:3]) for r in sh],
            "specularImageSize": chain.levels[0].size,
            "specularImages": spec,
        }]}},
        "scene": 0,
        "scenes": [{"nodes": [], "extensions": {"EXT_lights_image_based": {"light": 0}}}],
        "images": images,
        "extras": {"envmap": meta},
    }  # fmt: skip
    jobs.append((path, _text_job(json.dumps(gltf, indent=1) + "\n")))
    return jobs


def _write_threejs(chain, raw, path, encoding, meta, extras):
    from ..hdr.formats import _as_image, _stored, _writer_job, format_for_path
    from ..hdr.metadata import META_PREFIX
    from .ktx2 import encode_ktx2

    d, stem = _folder(path)
    # level 0 as a lat-long of height 2N (more texels than the cube: bilinear magnifies),
    # rolled a quarter turn to three.js's equirect u = atan2(z, x)/2π + 1/2 (W = 8N)
    lat = chain.levels[0].to("latlong", size=max(1, chain.levels[0].size * 2), filter="bilinear")
    # (the same quarter turn as Blender's equirect: the ``blender`` convention, exact here)
    from ..conventions import CONVENTIONS

    px = np.asarray(CONVENTIONS.get("blender").from_internal(lat).pixels)[..., :3]
    jobs = []
    for ext, dtype in ((".hdr", "float"), (".exr", "half")):
        p = os.path.join(d, stem + ext)
        fmt = format_for_path(p)
        st = fmt.sample_type(dtype)
        # EXR: PIZ (EXRLoader reads it; 1.6× faster to write than zip, same size here) and
        # the convention, so that envmap.load turns it back to envmap's orientation
        attrs = {"compression": "piz", "oiio:updirection": "y",
                 META_PREFIX + "projection": "latlong",
                 META_PREFIX + "convention": "blender"} if ext == ".exr" else {}  # fmt: skip
        jobs.append((p, _writer_job(fmt, _stored(_as_image(px), fmt, st, p), attrs, st)))
    k2 = encode_ktx2([faces_mirror_x(f) for f in raw], encoding, meta,
                     extras.get("supercompression", "none"), meta["writer"])  # fmt: skip
    jobs.append((os.path.join(d, stem + ".ktx2"), _bytes_job(k2)))
    probe = {
        "SphericalHarmonics3": meta["sh"]["threejs"] if meta.get("sh") else [0.0] * 27,
        "note": "LightProbe(new SphericalHarmonics3().fromArray(SphericalHarmonics3)): "
        "radiance coefficients L_lm (three.js folds the cosine lobe and π into its shader)",
        "envmap": meta,
    }
    jobs.append(
        (os.path.join(d, stem + "_lightprobe.json"), _text_job(json.dumps(probe, indent=1) + "\n"))
    )
    return jobs


_PHONG_GGX = (("phong", "cmft"), ("blinn_phong", "cmft"), ("ggx", "filament"))
_FLOATS = ("rgba16f", "rgba32f", "rgb9e5")

EXPORT_FORMATS: Registry[ExportFormat] = Registry("export format")
EXPORT_FORMATS.add("ktx2", ExportFormat(
    "ktx2", "KTX 2.0 cube map, all levels", ".ktx2", (*_FLOATS, "rgbm", "rgbd"), _PHONG_GGX,
    ORIENT_GL, _write_ktx2))  # fmt: skip
EXPORT_FORMATS.add("dds", ExportFormat(
    "dds", "DirectDraw Surface (DX10) cube map, all levels", ".dds",
    (*_FLOATS, "rgbm", "rgbd"), _PHONG_GGX, ORIENT_DX, _write_dds))  # fmt: skip
EXPORT_FORMATS.add("ktx1", ExportFormat(
    "ktx1", "KTX 1.1 cube map as Filament's cmgen writes it (SH in key 'sh')", ".ktx",
    (*_FLOATS, "rgbm"), (("ggx", "filament"),), ORIENT_GL, _write_ktx1,
    power_of_two=True, irradiance=("sh",)), "ktx")  # fmt: skip
EXPORT_FORMATS.add("filament", ExportFormat(
    "filament", "cmgen-style folder: NAME_ibl.ktx, NAME_skybox.ktx, sh.txt", "",
    (*_FLOATS, "rgbm"), (("ggx", "filament"),), ORIENT_GL, _write_filament,
    power_of_two=True, irradiance=("sh",)))  # fmt: skip
EXPORT_FORMATS.add("gltf-ibl", ExportFormat(
    "gltf-ibl", "glTF EXT_lights_image_based: JSON + RGBD PNG faces per level", ".gltf",
    ("rgbd",), (("ggx", "linear"),), ORIENT_GLTF, _write_gltf, power_of_two=True,
    irradiance=("sh",)), "gltf")  # fmt: skip
EXPORT_FORMATS.add("threejs", ExportFormat(
    "threejs", "three.js folder: NAME.hdr (RGBELoader), NAME.exr (EXRLoader), NAME.ktx2 "
    "(KTX2Loader), NAME_lightprobe.json (SphericalHarmonics3)", "", _FLOATS,
    (("ggx", "filament"),), ORIENT_THREEJS, _write_threejs, irradiance=("sh",)))  # fmt: skip


def format_for(path: str, format: str | None) -> ExportFormat:  # noqa: A002
    """The :data:`EXPORT_FORMATS` entry ``format``, else the one whose extension
    ``path`` has."""
    if format is not None:
        return EXPORT_FORMATS.get(format)
    ext = os.path.splitext(os.fspath(path))[1].lower()
    for _, f in EXPORT_FORMATS.items():
        if f.extension and f.extension == ext:
            return f
    raise UsageError(
        f"{path}: cannot tell the export format from {ext or 'no extension'!r}; "
        f"pass format= (CLI --format): {', '.join(EXPORT_FORMATS.names())}"
    )
