"""``envmap convert IN OUT --to PROJECTION``."""

from __future__ import annotations

import argparse
import sys

HELP = "convert an environment map to another projection, size, layout or convention"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..conventions import CONVENTIONS
    from ..sampling import FILTERS
    from . import add_input_options, add_output_options, registry_choice

    add_input_options(p)
    add_output_options(
        p,
        size_help="target height in texels (cube: face size); default keeps the source "
        "resolution at the target's densest texels",
    )
    p.add_argument(
        "--filter",
        default="area",
        type=registry_choice(FILTERS),
        metavar="FILTER",
        help="resampling filter (default %(default)s: keeps the flux of a compact sun; "
        "--filter bilinear is faster but can change a sunny probe's flux by ~10 %%): "
        + ", ".join(FILTERS.names()),
    )
    p.add_argument(
        "--rotate",
        metavar="YAW,PITCH,ROLL",
        help="rotate the content by yaw (about +Y), pitch, roll in degrees",
    )
    p.add_argument(
        "--convention",
        type=registry_choice(CONVENTIONS),
        metavar="CONVENTION",
        help="pixel/orientation convention of the output file: " + ", ".join(CONVENTIONS.names()),
    )


def run(args: argparse.Namespace) -> int:
    from .. import convert, save
    from ..errors import UsageError
    from . import load_input

    if args.size is not None and args.size < 1:
        raise UsageError(f"--size must be ≥ 1, got {args.size}")
    em = load_input(args)
    out = convert(em, args.to, size=args.size, filter=args.filter, rotation=args.rotate)
    save(
        out,
        args.output,
        layout=args.layout,
        convention=args.convention,
        force=args.force,
        input_paths=[args.input],
    )
    step = out.meta.get("provenance", ("",))[-1]
    print(f"{args.output}: {step}", file=sys.stdout)
    return 0
