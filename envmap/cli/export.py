"""``envmap export IN OUT --format F``: an engine-ready IBL file (docs/export.md)."""

from __future__ import annotations

import argparse
import time

HELP = (
    "write a prefiltered chain as one file a renderer loads: KTX2, DDS, KTX1 (cmgen), a "
    "Filament or three.js folder, or glTF EXT_lights_image_based"
)


def _levels(value: str) -> int | str:
    if value == "auto":
        return value
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--levels must be auto or an integer, got {value!r}"
        ) from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"--levels must be ≥ 1, got {n}")
    return n


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options, registry_choice
    from .names import registry

    ENCODINGS = registry("envmap.export.encodings:ENCODINGS")
    EXPORT_FORMATS = registry("envmap.export.targets:EXPORT_FORMATS")
    GGX_METHODS = registry("envmap.prefilter.methods:GGX_METHODS")

    add_input_options(p)
    p.add_argument("output", metavar="OUT", help="output file (.ktx2 .dds .ktx .gltf) or folder")
    p.add_argument(
        "--format",
        type=registry_choice(EXPORT_FORMATS),
        metavar="FORMAT",
        help="target (default from OUT's extension): " + ", ".join(EXPORT_FORMATS.names()),
    )
    p.add_argument(
        "--lobe",
        metavar="LOBE",
        help="lobe of the chain built from a probe (default ggx): phong, blinn_phong or "
        "ggx, as the format can name it",
    )
    p.add_argument("--size", type=int, help="level-0 face size (default the input's)")
    p.add_argument(
        "--levels",
        type=_levels,
        help="number of levels N; default the full chain (gltf-ibl: down to 16², also "
        "with auto; other formats refuse auto: its face sizes do not halve)",
    )
    p.add_argument(
        "--encoding",
        type=registry_choice(ENCODINGS),
        metavar="ENCODING",
        help="texel encoding (default the format's first): " + ", ".join(ENCODINGS.names()),
    )
    p.add_argument(
        "--irradiance",
        choices=("sh", "cube"),
        default="sh",
        help="diffuse term: order-2 SH (default) or also an irradiance cube",
    )
    p.add_argument("--zstd", action="store_true", help="KTX2: Zstandard supercompression")
    p.add_argument(
        "--method",
        type=registry_choice(GGX_METHODS),
        default="auto",
        metavar="METHOD",
        help="filter method of a chain built from a probe (default auto)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")


def _refuse_input_as_output(inp: str, out: str) -> None:
    """Never overwrite the input (even with --force): OUT is IN, or a folder holding it."""
    import os

    from ..errors import OutputFileError
    from ..hdr.atomic import _same_file

    a, b = os.path.abspath(inp), os.path.abspath(out.rstrip("/\\") or out)
    if _same_file(inp, out) or a.startswith(b + os.sep):
        raise OutputFileError(f"{out}: refusing to overwrite the input {inp}")


def run(args: argparse.Namespace) -> int:
    from ..errors import UsageError
    from ..export import ENCODINGS, build_chain, encoding_error, export, format_for
    from ..prefilter import get_lobe
    from . import load_input
    from .info import _load_chain

    if args.size is not None and args.size < 1:
        raise UsageError(f"--size must be ≥ 1, got {args.size}")
    fmt = format_for(args.output, args.format)
    lobe = get_lobe(args.lobe).name if args.lobe else None
    enc = args.encoding or fmt.encodings[0]
    fmt.check(enc, args.irradiance, args.size)  # usage errors before reading or filtering
    fmt.mapping(lobe or fmt.default_lobe)
    _refuse_input_as_output(args.input, args.output)
    chain = _load_chain(args.input)  # a chain folder / mip-mapped EXR / exported cube
    sh_source, opts = None, {"size": args.size, "levels": args.levels, "method": args.method}
    t0 = time.perf_counter()
    if chain is None:  # a probe: prefilter it here (timed apart from the export)
        sh_source = load_input(args)
        chain = build_chain(sh_source, fmt, lobe, **opts)
        opts = {}  # (given with a chain, export refuses them: they build chains)
    t1 = time.perf_counter()
    files = export(chain, args.output, fmt.name, lobe=lobe, encoding=enc,
                   irradiance=args.irradiance, sh_source=sh_source,
                   supercompression="zstd" if args.zstd else "none", force=args.force,
                   **opts)  # fmt: skip
    t2 = time.perf_counter()
    built = f"chain built in {t1 - t0:.2f} s, " if sh_source is not None else ""
    print(f"{args.output}: {fmt.name} ({enc}), {chain.num_levels} levels of "
          f"{chain.levels[0].size}², {len(files)} file{'' if len(files) == 1 else 's'}; "
          f"{built}written in {t2 - t1:.2f} s")  # fmt: skip
    e = ENCODINGS.get(enc)
    if e.ldr:
        errs = encoding_error(chain, enc)
        print(f"  {enc} (range {e.range:g}) luminance error per level, rel. RMSE: "
              + " ".join(f"{r['rel_rmse']:.1e}" for r in errs)
              + f"; clipped at level 0: {errs[0]['clipped']:.2%}")  # fmt: skip
    return 0
