"""The steps a batch can run: a registry of pure ``input path + options → output paths``.

Each :class:`Step` declares its options (parsed the same way from the command line and
from a SPEC.toml), the deterministic output name of an input, how to predict its memory
footprint from the image header alone (:mod:`envmap.batch.footprint`), and the function
that does the work in a worker process.  Adding a step = one :class:`Step` here.

Every step reads its input with :func:`envmap.load` (read options ``source``,
``convention``, ``nonfinite``, ``negative``, ``max_pixels`` passed through) and writes
only through envmap's atomic writers (a temporary name, then ``os.replace``), so an
interrupted step leaves nothing at the output's name.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..registry import Registry
from .options import (
    Option,
    _bool,
    _choice,
    _ext,
    _float,
    _int_ge0,
    _int_ge1,
    _registry_name,
    _rotation,
    parse_options,
)

__all__ = ["STEPS", "Option", "Step", "load_input", "parse_options", "remove_stale_temporaries"]


@dataclass(frozen=True)
class Step:
    """A batch step.

    Attributes
    ----------
    name, help : str
    options : tuple of Option
    output_name : callable ``(stem, options) -> str``
        The primary output's file (or folder) name inside the output directory.
    run : callable ``(input, output, options, read) -> list[str]``
        Does the work (in a worker); returns every path written.
    footprint : callable ``(header, options) -> int``
        Predicted peak memory in bytes from the header (:class:`~envmap.batch.footprint.Header`).
    """

    name: str
    help: str
    options: tuple[Option, ...]
    output_name: Callable[[str, Mapping[str, Any]], str]
    run: Callable[[str, str, Mapping[str, Any], Mapping[str, Any]], list[str]]
    footprint: Callable[[Any, Mapping[str, Any]], int] = field(repr=False, default=None)  # type: ignore[assignment]


# -------------------------------------------------------------------------------------
# Shared helpers for step functions
# -------------------------------------------------------------------------------------
def load_input(path: str, read: Mapping[str, Any]):
    """:func:`envmap.load` with the batch's read options (only those that are set, so
    keywords a reader does not know are never sent by default)."""
    from .. import load

    kw = {
        k: read[k]
        for k in ("convention", "nonfinite", "negative", "max_pixels", "ldr_fallback")
        if read.get(k) is not None
    }
    return load(path, read.get("source"), **kw)


# -------------------------------------------------------------------------------------
# The steps
# -------------------------------------------------------------------------------------
def _convert_run(src: str, out: str, o: Mapping[str, Any], read: Mapping[str, Any]) -> list[str]:
    from .. import convert, save

    em = load_input(src, read)
    res = convert(em, o["to"], size=o["size"], filter=o["filter"], rotation=o["rotate"])
    return save(
        res,
        out,
        layout=o["layout"],
        convention=o["convention"],
        force=True,
        dtype=o["dtype"],
        input_paths=[src],
    )


def _prefilter_run(src: str, out: str, o: Mapping[str, Any], read: Mapping[str, Any]) -> list[str]:
    from ..prefilter import build_mipchain, save_mipchain, save_mipchain_exr

    em = load_input(src, read)
    chain = build_mipchain(
        em,
        lobe=o["lobe"],
        levels=o["levels"],
        size=o["size"],
        to=o["to"],
        gloss_scale=o["gloss_scale"],
        gloss_bias=o["gloss_bias"],
        method=o["method"],
        sun=o["sun"],
    )
    if o["container"] == "exr":
        return save_mipchain_exr(chain, out, layout=o["layout"], force=True, input_paths=[src])
    # a folder of levels + manifest.json, written as a unit (renamed into place)
    return save_mipchain(chain, out, layout=o["layout"], force=True, input_paths=[src])


def _irradiance_run(src: str, out: str, o: Mapping[str, Any], read: Mapping[str, Any]) -> list[str]:
    import json

    from .. import save
    from ..hdr.atomic import _text_job, _write_atomically
    from ..prefilter import sh_irradiance_map, sh_project, sh_to_json, sh_window

    em = load_input(src, read)
    sh = sh_window(sh_project(em, order=o["order"]), o["window"])
    res = sh_irradiance_map(sh, o["to"], o["size"]).with_meta(
        colorspace=em.colorspace,
        provenance=tuple(em.meta.get("provenance", ()))
        + (f"irradiance: SH order {o['order']}, window {o['window']}",),
    )
    files = save(res, out, layout=o["layout"], force=True, input_paths=[src])
    if o["sh_json"]:
        side = os.path.splitext(out)[0] + "_sh.json"
        _write_atomically([(side, _text_job(json.dumps(sh_to_json(sh), indent=2) + "\n"))])
        files.append(side)
    return files


def _preview_run(src: str, out: str, o: Mapping[str, Any], read: Mapping[str, Any]) -> list[str]:
    from ..hdr.tonemap import write_preview

    em = load_input(src, read)
    written = write_preview(em, out, exposure=o["exposure"], method=o["tonemap"], force=True)
    if isinstance(written, (list, tuple)):
        return [os.fspath(p) for p in written]
    return [out]


def _footprints():
    from . import footprint

    return footprint


def _fp(name: str) -> Callable[[Any, Mapping[str, Any]], int]:
    def predict(header: Any, options: Mapping[str, Any]) -> int:
        return int(getattr(_footprints(), name)(header, options))

    return predict


_PROJ = _registry_name("envmap.projections", "PROJECTIONS")
_ANY_LAYOUT = _registry_name("envmap.layouts", "LAYOUTS")


def _LAYOUT(v: Any) -> str:  # noqa: N802 - a parser, like the registry ones
    name = _ANY_LAYOUT(v)
    if name == "faces":
        raise ValueError("batch writes cube maps as one image per input; 'faces' is not allowed")
    return name


_CONV = _registry_name("envmap.conventions", "CONVENTIONS")

STEPS: Registry[Step] = Registry("batch step")
STEPS.add(
    "convert",
    Step(
        "convert",
        "envmap.convert each input (envmap.load → envmap.convert → envmap.save)",
        (
            Option("to", _PROJ, None, "target projection", required=True),
            Option("size", _int_ge1, None, "target height (cube: face size)"),
            Option("filter", _registry_name("envmap.sampling", "FILTERS"), "area", "filter"),
            Option("rotate", _rotation, None, "YAW,PITCH,ROLL in degrees"),
            Option("layout", _LAYOUT, None, "cube layout of the output (not faces)"),
            Option("convention", _CONV, None, "convention of the output files"),
            Option("dtype", _registry_name("envmap.hdr.formats", "SAMPLE_TYPES"), None, "type"),
            Option("ext", _ext, "exr", "output format extension"),
        ),
        lambda stem, o: f"{stem}_{o['to']}.{o['ext']}",
        _convert_run,
        _fp("convert"),
    ),
)
STEPS.add(
    "prefilter",
    Step(
        "prefilter",
        "a prefiltered radiance mip chain of each input (build_mipchain + save_mipchain[_exr])",
        (
            Option("lobe", _registry_name("envmap.prefilter", "LOBES"), "phong", "lobe"),
            Option("levels", _int_ge1, None, "number of levels"),
            Option("size", _int_ge1, None, "level-0 size (default the input's)"),
            Option("to", _PROJ, "cubemap", "projection of the levels"),
            Option(
                "method", _registry_name("envmap.prefilter", "PREFILTER_METHODS"), "auto", "method"
            ),
            Option("gloss_scale", _float, 10.0, "s of docs/conventions.md §3.5"),
            Option("gloss_bias", _float, 1.0, "b of docs/conventions.md §3.5"),
            Option(
                "sun",
                _registry_name("envmap.prefilter", "SUN_MODES"),
                "off",
                "analytic sun(s): off, auto (split out a compact sun), on (require one)",
            ),
            Option("layout", _LAYOUT, "hstrip", "cube layout of the levels"),
            Option("container", _choice("exr", "folder"), "exr", "one mip-mapped EXR or a folder"),
        ),
        lambda stem, o: f"{stem}_mip.exr" if o["container"] == "exr" else f"{stem}_mip",
        _prefilter_run,
        _fp("prefilter"),
    ),
)
STEPS.add(
    "irradiance",
    Step(
        "irradiance",
        "the irradiance map Ē = E/π of each input, via SH (docs/conventions.md §4.2)",
        (
            Option("to", _PROJ, "cubemap", "projection of the map"),
            Option("size", _int_ge1, 32, "size of the map"),
            Option("order", _int_ge0, 2, "SH order"),
            Option("window", _registry_name("envmap.prefilter", "SH_WINDOWS"), "none", "window"),
            Option("layout", _LAYOUT, None, "cube layout of the output"),
            Option("ext", _ext, "exr", "output format extension"),
            Option(
                "sh_json", _bool, False, "also write the coefficients as STEM_irradiance_sh.json"
            ),
        ),
        lambda stem, o: f"{stem}_irradiance.{o['ext']}",
        _irradiance_run,
        _fp("irradiance"),
    ),
)
STEPS.add(
    "preview",
    Step(
        "preview",
        "a tone-mapped 8-bit preview of each input (envmap.hdr.tonemap.write_preview)",
        (
            Option("exposure", _float, 0.0, "exposure in stops"),
            Option(
                "tonemap",
                _registry_name("envmap.hdr.tonemap", "TONEMAPS"),
                "filmic",
                "tone-mapping operator",
            ),
            Option("ext", _ext, "png", "preview format extension"),
        ),
        lambda stem, o: f"{stem}_preview.{o['ext']}",
        _preview_run,
        _fp("preview"),
    ),
)


def remove_stale_temporaries(folder: str) -> int:
    """Delete temporary files/folders an interrupted batch left in ``folder``: envmap's
    (:func:`envmap.hdr.atomic.remove_stale_temporaries`: of dead processes) and the
    ``.NAME.tmp-XXXXXXXX[.ext]`` / ``.NAME.old-XXXXXXXX`` names of earlier versions.
    Call only while holding the output folder's lock."""
    import re

    from ..hdr.atomic import remove_entry
    from ..hdr.atomic import remove_stale_temporaries as remove_dead

    pat = re.compile(r"^\..+\.(tmp|old)-[0-9a-f]{8}(\.[A-Za-z0-9]+)?$")
    # only those of dead processes: the lock keeps other batches out, not a single
    # `envmap convert` writing into the same folder now
    n = remove_dead(folder)
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            if pat.match(entry.name):
                remove_entry(entry)
                n += 1
    return n
