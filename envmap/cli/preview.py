"""``envmap preview IN OUT.png [--exposure EV] [--tonemap T] [--white W]``."""

from __future__ import annotations

import argparse
import math

HELP = "write a tone-mapped 8-bit sRGB preview (PNG/JPEG) of an environment map"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options, registry_choice
    from .names import registry

    LAYOUTS = registry("envmap.layouts:LAYOUTS")
    TONEMAPS = registry("envmap.hdr.tonemap:TONEMAPS")

    add_input_options(p)
    p.add_argument("output", metavar="OUT", help="preview image (.png, .jpg, .jpeg)")
    p.add_argument(
        "--exposure",
        type=float,
        default=0.0,
        metavar="EV",
        help="exposure in stops before tone mapping (default %(default)s)",
    )
    p.add_argument(
        "--tonemap",
        type=registry_choice(TONEMAPS),
        default="filmic",
        metavar="T",
        help="tone mapper (default filmic = aces_narkowicz): " + ", ".join(TONEMAPS.names()),
    )
    p.add_argument(
        "--white",
        type=float,
        metavar="W",
        help="value shown as white, for clamp and reinhard (default: 1 / none)",
    )
    p.add_argument(
        "--layout",
        type=registry_choice(LAYOUTS),
        metavar="LAYOUT",
        help="cube-map layout of the preview (default hcross)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing output")


def run(args: argparse.Namespace) -> int:
    from ..errors import UsageError
    from ..hdr.formats import format_for_path
    from ..hdr.tonemap import PREVIEW_FORMATS, write_preview
    from . import load_input

    if not math.isfinite(args.exposure):
        raise UsageError(f"--exposure must be a finite number of stops, got {args.exposure}")
    if format_for_path(args.output).name not in PREVIEW_FORMATS:
        raise UsageError(f"{args.output}: a preview is PNG or JPEG (.png, .jpg, .jpeg)")
    em = load_input(args)
    out = write_preview(
        em,
        args.output,
        exposure=args.exposure,
        method=args.tonemap,
        force=args.force,
        white=args.white,
        layout=args.layout,
    )
    print(f"{out}: preview of {args.input} ({args.tonemap}, {args.exposure:+g} EV)")
    return 0
