"""``envmap prefilter IN OUT_DIR``: a prefiltered mip chain (docs/conventions.md §3.5, §4.1)."""

from __future__ import annotations

import argparse
import sys
import time

HELP = "write a prefiltered radiance mip chain (a folder + manifest.json, or a mip-mapped EXR)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options, registry_choice
    from .names import registry, snapshot

    DEFAULT_SUN = snapshot("envmap.prefilter.mipchain:DEFAULT_SUN")
    LAYOUTS = registry("envmap.layouts:LAYOUTS")
    LOBES = registry("envmap.prefilter.lobes:LOBES")
    PREFILTER_METHODS = registry("envmap.prefilter.methods:PREFILTER_METHODS")
    PROJECTIONS = registry("envmap.projections:PROJECTIONS")
    SUN_MODES = registry("envmap.prefilter.mipchain:SUN_MODES")

    add_input_options(p, negative_default="clamp")
    p.add_argument(
        "output",
        metavar="OUT",
        help="a folder (level_NN.exr + manifest.json), or FILE.exr for one tiled, "
        "mip-mapped OpenEXR with a MIP level per chain level",
    )
    p.add_argument(
        "--lobe",
        type=registry_choice(LOBES),
        default="phong",
        metavar="LOBE",
        help="lobe (default phong): " + ", ".join(LOBES.names()),
    )
    p.add_argument(
        "--levels",
        metavar="N|auto",
        help="number of levels (default log2(size) + 1: the fixed cmft-compatible chain), "
        "or auto: the chain designed for --tolerance (exponent ladder and level sizes "
        "chosen by the lobe, suns analytic)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        metavar="T",
        help="with --levels auto: largest relative lookup error asked for (default 1e-2)",
    )
    p.add_argument(
        "--size",
        type=int,
        help="level-0 size (default the input's); with --levels auto the largest face size",
    )
    p.add_argument(
        "--to",
        type=registry_choice(PROJECTIONS),
        default="cubemap",
        metavar="PROJECTION",
        help="projection of the levels (default cubemap)",
    )
    p.add_argument(
        "--method",
        type=registry_choice(PREFILTER_METHODS),
        default="auto",
        metavar="METHOD",
        help="filter method (default auto: per level the cheapest method predicted to "
        "stay within 1e-3 of brute; brute is the slow reference): "
        + ", ".join(PREFILTER_METHODS.names())
        + " (ggx: brute, fis, cube, auto)",
    )
    p.add_argument(
        "--sun",
        type=registry_choice(SUN_MODES),
        default=None,
        metavar="MODE",
        help=f"analytic suns (default {DEFAULT_SUN}; auto with --levels auto): auto splits "
        "compact suns out, filters "
        "the residual and stores the suns with the chain for exact lookups; on requires "
        "one; off filters the whole map",
    )
    p.add_argument("--gloss-scale", type=float, default=10.0, help="s of §3.5 (default 10)")
    p.add_argument("--gloss-bias", type=float, default=1.0, help="b of §3.5 (default 1)")
    p.add_argument(
        "--layout",
        type=registry_choice(LAYOUTS),
        default="hstrip",
        metavar="LAYOUT",
        help="cube layout of the level files (default hstrip)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing chain")


def sun_lines(chain) -> list[str]:  # type: ignore[no-untyped-def]
    """One line per sun of ``chain``: direction, radius, radiance, flux share."""
    import math

    from ..prefilter.sun import cap_radius

    out = []
    for k, (s, share) in enumerate(zip(chain.suns, chain.sun_flux_shares(), strict=True)):
        d = ", ".join(f"{x:.4f}" for x in s.direction)
        rad = ", ".join(f"{x:.6g}" for x in s.radiance)
        deg = math.degrees(cap_radius(s.solid_angle))
        out.append(f"sun {k}: direction ({d})  radius {deg:.3g}°  radiance ({rad})  "
                   f"flux share {share:.1%}")  # fmt: skip
    return out


def design_lines(chain) -> list[str]:  # type: ignore[no-untyped-def]
    """What a ``levels=auto`` chain's design chose and predicts (none for a fixed chain)."""
    d = chain.design
    if not d:
        return []
    return [
        f"design: tolerance {d['tolerance']:g}, exponent ratio {d['ratio']:.4g} between "
        f"levels, {d['texels_per_hwhm']:g} texels per lobe HWHM, {d['interpolation']} reads, "
        f"{d['blend']} exponent blend",
        f"predicted lookup error {d['predicted_error']:.2g} (direction "
        f"{d['predicted_direction']:.2g}, exponent {d['predicted_exponent']:.2g}, filtering "
        f"{d['predicted_filter']:.2g}; suns exact to ~1e-4), {d['memory_bytes'] / 2**20:.1f} "
        f"MiB, levels by {d['method']}",
    ]


def _check_room_early(args: argparse.Namespace, levels: int | str | None) -> None:
    """With ``--size`` given, refuse before filtering a chain that cannot fit: its bytes
    are bounded by 4/3 of level 0 (each level a quarter of the one above) in float32
    RGB(A), checked against the file-size limit and the free space like every write
    (:func:`envmap.hdr.atomic._check_room`; the writers check again when writing)."""
    import os

    from .. import projections
    from ..hdr.atomic import _check_room, size_bounded

    if args.size is None or levels == "auto":  # auto: sizes by the lobe, checked on write
        return
    texels = 1
    for n in projections.get(args.to).shape(int(args.size)):
        texels *= int(n)
    levels = levels or 1
    nbytes = int(texels * 4 * 4 * 4 / 3 * 1.1) + 64 * 1024 * levels
    single = args.output.lower().endswith(".exr")  # else a folder: its parent's room
    _check_room([(args.output.rstrip(os.sep), size_bounded(lambda _: None, nbytes))],
                per_file=single)  # fmt: skip


def _levels_within(levels: int | None, n0: int, where: str) -> int | None:
    """``levels`` capped at ``floor(log2 n0) + 1`` (the last level 1×1), with a warning
    when it asked for more: further levels would all be 1×1 copies of the last."""
    import logging
    import math

    top = int(math.floor(math.log2(n0))) + 1
    if levels is None or levels <= top:
        return levels
    logging.getLogger("envmap").warning(
        "%s: --levels %d at level-0 size %d: level %d is already 1×1 and levels %d–%d "
        "would repeat it; writing %d levels",
        where,
        levels,
        n0,
        top - 1,
        top,
        levels - 1,
        top,
    )
    return top


def run(args: argparse.Namespace) -> int:
    from ..errors import UsageError
    from ..prefilter import build_mipchain, save_mipchain, save_mipchain_exr
    from . import load_input

    levels = args.levels
    if levels is not None and levels != "auto":
        try:
            levels = int(levels)
        except ValueError:
            raise UsageError(f"--levels must be a whole number or auto, got {levels!r}") from None
        if levels < 1:
            raise UsageError(f"--levels must be ≥ 1, got {levels}")
    if args.size is not None and args.size < 1:
        raise UsageError(f"--size must be ≥ 1, got {args.size}")
    if args.tolerance is not None:
        if levels != "auto":
            raise UsageError("--tolerance needs --levels auto (the fixed chain has no tolerance)")
        if not 0.0 < args.tolerance <= 0.5:
            raise UsageError(f"--tolerance must be in (0, 0.5], got {args.tolerance:g}")
    _check_room_early(args, levels)
    em = load_input(args)
    if levels != "auto":
        levels = _levels_within(levels, args.size or em.size, args.input)
    t0 = time.perf_counter()
    chain = build_mipchain(
        em,
        lobe=args.lobe,
        levels=levels,
        size=args.size,
        to=args.to,
        gloss_scale=args.gloss_scale,
        gloss_bias=args.gloss_bias,
        method=args.method,
        sun=args.sun,
        tolerance=args.tolerance,
        show_progress=None,  # a bar per level on a terminal only
    )
    save = save_mipchain_exr if args.output.lower().endswith(".exr") else save_mipchain
    files = save(chain, args.output, layout=args.layout, force=args.force, input_paths=[args.input])
    for m, lv in enumerate(chain.levels):
        par = (
            f"roughness = {chain.roughness[m]:.4g}"
            if chain.roughness is not None
            else f"h = {chain.material_exponents[m]:.4g}  n = {chain.lobe_exponents[m]:.4g}"
        )
        print(f"  level {m}: {lv.projection.name}{list(lv.shape)}  {par}")
    for line in sun_lines(chain) + design_lines(chain):
        print(f"  {line}")
    print(
        f"{args.output}: {len(chain.levels)} levels ({args.lobe}, {args.method}, "
        f"{len(chain.suns)} sun{'' if len(chain.suns) == 1 else 's'}) in "
        f"{time.perf_counter() - t0:.2f} s, {len(files)} files",
        file=sys.stdout,
    )
    return 0
