"""``envmap info IN [--json]``: a map's statistics, or a mip chain's levels and suns (a
chain folder with ``manifest.json`` or a mip-chain EXR)."""

from __future__ import annotations

import argparse
import json

HELP = (
    "print projection, shape, statistics and flux of an environment map, or the levels, "
    "exponents and suns of a mip chain (folder or mip-chain EXR)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options

    add_input_options(p, nonfinite_default="keep")  # describe NaN/Inf, don't refuse
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument(
        "--no-sun", action="store_true", help="skip the sun (brightest compact region) search"
    )


def describe(em, *, sun: bool = True) -> dict:
    """Statistics of an EnvMap as a JSON-ready dict (keys documented in docs/cli.md and,
    for the statistics of :func:`envmap.hdr.stats.statistics`, docs/colour.md)."""
    import numpy as np

    from ..hdr.stats import statistics

    st = statistics(em, sun=sun)
    om = em.solid_angle * em.valid
    lum = st["luminance"]
    return {
        "path": em.meta.get("source"),
        "projection": em.projection.name,
        "shape": list(em.shape),
        "size": em.size,
        "channels": em.channels,
        "dtype": em.meta.get("file_dtype", str(em.pixels.dtype)),
        "layout": em.meta.get("layout"),
        "convention": em.meta.get("convention", "envmap"),
        "colorspace": em.colorspace,
        "chromaticities": _chromaticities(em),
        "luminance": {
            "min": lum["min"] if lum["min"] is not None else 0.0,
            "max": lum["max"] if lum["max"] is not None else 0.0,
            "mean_solid_angle_weighted": lum["mean"] if lum["mean"] is not None else 0.0,
            "percentiles": lum["percentiles"],
            "weights": lum["weights"],
        },
        "dynamic_range": st["dynamic_range"],
        "channel_mean": st["mean"],
        "channel_min": st["min"],
        "channel_max": st["max"],
        "solid_angle_sum_sr": float(np.sum(om)),
        "solid_angle_sum_over_4pi": float(np.sum(om) / (4 * np.pi)),
        "flux": st["flux"],
        "flux_luminance": st["flux_luminance"],
        "nonfinite_count": st["nonfinite_count"],
        "negative_count": st["negative_count"],
        "sun": st["sun"],
        "world_from_probe": [list(r) for r in em.world_from_probe.tolist()],
    }


def _chromaticities(em) -> list[float] | None:  # type: ignore[no-untyped-def]
    """The map's chromaticities (Rx, Ry, Gx, Gy, Bx, By, Wx, Wy): the file's, else those of
    its named colour space."""
    from ..errors import UsageError
    from ..hdr.colour import colour_space_of

    try:
        return [round(float(v), 6) for v in colour_space_of(em).chromaticities]
    except UsageError:  # a colour space name envmap does not know: no chromaticities
        return None


def _colour_note(ch: list[float] | None) -> str:
    """`` (white x, y; values as stored, not converted)`` for a space that is not linear
    Rec. 709, so a D50 file does not read as Rec. 709."""
    from ..hdr.colour import COLOUR_SPACES

    if ch is None or ch == [round(v, 6) for v in COLOUR_SPACES.get("lin_rec709").chromaticities]:
        return ""
    return (f"  (chromaticities R {ch[0]:.4f},{ch[1]:.4f}  G {ch[2]:.4f},{ch[3]:.4f}  "
            f"B {ch[4]:.4f},{ch[5]:.4f}  white {ch[6]:.4f},{ch[7]:.4f}: values as stored, "
            "not converted; luminance uses these primaries)")  # fmt: skip


def _text(info: dict, path: str, searched: bool) -> str:
    lum = info["luminance"]
    pct = "  ".join(
        f"{k} {v:.4g}" if v is not None else f"{k} -" for k, v in lum["percentiles"].items()
    )
    dr = info["dynamic_range"]
    robust = f"{dr['stops']:.2f} stops (p0.1…p99.9)" if dr["stops"] is not None else "-"
    raw = dr["stops_raw"] if dr["stops_raw"] is not None else 0.0
    sun = info["sun"]
    if sun is None:
        sun_line = "none found (no compact region with ≥ 10 % of the flux)" if searched else "-"
    else:
        d = ", ".join(f"{x:.4f}" for x in sun["direction"])
        sun_line = (
            f"direction ({d})  elevation {sun['elevation_deg']:.2f}°  radius "
            f"{sun['angular_radius_deg']:.3g}°  flux share {sun['flux_share']:.1%}"
        )
    lines = [
        f"{path}",
        f"  projection   {info['projection']}  shape {info['shape']}  "
        f"channels {info['channels']}  dtype {info['dtype']}",
        f"  convention   {info['convention']}  layout {info['layout'] or '-'}  "
        f"colorspace {info['colorspace']}{_colour_note(info['chromaticities'])}",
        f"  luminance    min {lum['min']:.4g}  max {lum['max']:.4g}  "
        f"mean (Ω-weighted) {lum['mean_solid_angle_weighted']:.4g}",
        f"  percentiles  {pct}  (by solid angle)",
        f"  dyn. range   {robust}, raw {raw:.2f} stops",
        f"  ΣΩ           {info['solid_angle_sum_sr']:.9g} sr "
        f"({info['solid_angle_sum_over_4pi']:.9f} × 4π)",
        f"  flux         {', '.join(f'{f:.6g}' for f in info['flux'])}",
        f"  non-finite   {info['nonfinite_count']}   negative {info['negative_count']}",
        f"  sun          {sun_line}",
    ]
    if info.get("repaired_on_read"):
        lines.append(f"  repaired     {info['repaired_on_read']}")
    return "\n".join(lines)


def describe_chain(chain) -> dict:  # type: ignore[no-untyped-def]
    """A :class:`~envmap.prefilter.MipChain` as a JSON-ready dict: lobe, projection, per
    level size, shape and exponents (roughness for ggx), and the suns
    (:func:`envmap.prefilter.mipchain.suns_to_json`)."""
    from ..prefilter.mipchain import suns_to_json

    levels = []
    for m, lv in enumerate(chain.levels):
        e = {"level": m, "size": lv.size, "shape": list(lv.shape),
             "exponent": chain.lobe_exponents[m],
             "material_exponent": chain.material_exponents[m]}  # fmt: skip
        if chain.roughness is not None:
            e["roughness"] = chain.roughness[m]
        levels.append(e)
    return {
        "kind": "mipchain",
        "lobe": chain.lobe,
        "projection": chain.projection.name,
        "channels": chain.levels[0].channels,
        "gloss_scale": chain.gloss_scale,
        "gloss_bias": chain.gloss_bias,
        "levels": levels,
        "suns": suns_to_json(chain),
        "interpolation": chain.interpolation,
        "blend": chain.blend,
        "design": chain.design,
    }


def _chain_text(chain, path: str) -> str:  # type: ignore[no-untyped-def]
    from .prefilter import design_lines, sun_lines

    head = (f"  mip chain    {chain.num_levels} levels  lobe {chain.lobe}  projection "
            f"{chain.projection.name}  channels {chain.levels[0].channels}")  # fmt: skip
    lines = [f"{path}", head]
    for m, lv in enumerate(chain.levels):
        par = (
            f"roughness {chain.roughness[m]:.4g}"
            if chain.roughness is not None
            else f"h {chain.material_exponents[m]:.4g}  n {chain.lobe_exponents[m]:.4g}"
        )
        lines.append(f"  level {m:<6} size {lv.size:<5} shape {list(lv.shape)}  {par}")
    suns = sun_lines(chain)
    none = ["  suns         none (filtered into the levels)"]
    lines += [f"  {s}" for s in suns] if suns else none
    lines.append(f"  lookup       {chain.interpolation} reads, {chain.blend} exponent blend")
    lines += [f"  {s}" for s in design_lines(chain)]
    return "\n".join(lines)


def _load_chain(path: str):  # type: ignore[no-untyped-def]
    """The chain at ``path`` (a folder with manifest.json or a mip-chain EXR), else None."""
    from pathlib import Path

    from ..prefilter import load_mipchain, load_mipchain_exr
    from ..prefilter.mipchain import MANIFEST
    from ..prefilter.mipchain_exr import is_mipchain_exr

    if Path(path).is_dir():
        if not (Path(path) / MANIFEST).is_file():
            from ..errors import InputFileError

            raise InputFileError(f"{path}: a folder without {MANIFEST} (not a mip chain)")
        return load_mipchain(path)
    from ..export import is_exported, read_chain

    if is_exported(path):  # a KTX2 / DDS / KTX1 cube written by envmap export
        return read_chain(path)
    return load_mipchain_exr(path) if is_mipchain_exr(path) else None


def run(args: argparse.Namespace) -> int:
    from . import load_input

    chain = _load_chain(args.input)
    if chain is not None:
        from ..export import describe_file, is_exported

        ibl = describe_file(args.input) if is_exported(args.input) else None
        if args.json:
            extra = {"export": ibl} if ibl else {}
            print(json.dumps({"path": args.input, **describe_chain(chain), **extra}, indent=2))
        else:
            print(_chain_text(chain, args.input))
            for k, v in (ibl or {}).items():
                if k == "encoding_error" and v:  # per level: rel. RMSE of luminance
                    v = "rel. RMSE per level " + " ".join(f"{r['rel_rmse']:.1e}" for r in v)
                print(f"  {k:<14} {v if v is not None else 'unknown (not in the file)'}")
        return 0

    em = load_input(args)
    info = describe(em, sun=not args.no_sun)
    info["path"] = args.input
    from ..hdr.exr_table import damaged_chunk_offsets

    damage = damaged_chunk_offsets(args.input)
    if damage is not None and damage[0]:
        info["repaired_on_read"] = (
            f"chunk table: {damage[0]} of {damage[1]} offsets invalid (zero or past the "
            "end); OpenEXR rebuilt it by scanning the chunks"
        )
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(_text(info, args.input, not args.no_sun))
    return 0
