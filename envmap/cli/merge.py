"""``envmap merge IMG1 IMG2 ... -o OUT.exr [--times T ...]``: bracketed exposures → HDR."""

from __future__ import annotations

import argparse
import sys

HELP = "merge bracketed 8-bit exposures into one HDR image (camera response recovered)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import registry_choice
    from .names import registry

    MERGE_METHODS = registry("envmap.capture.merge:MERGE_METHODS")

    p.add_argument("images", nargs="+", metavar="IMG", help="8-bit exposures of one view")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output image (EXR …)")
    p.add_argument(
        "--times",
        nargs="+",
        metavar="T",
        help="exposure times in seconds, one per image (e.g. 1/250 1/60 1/15); default: "
        "each file's EXIF ExposureTime",
    )
    p.add_argument(
        "--method",
        default="debevec",
        type=registry_choice(MERGE_METHODS),
        metavar="METHOD",
        help="(default %(default)s) "
        + "; ".join(f"{n}: {d}" for n, d in MERGE_METHODS.descriptions().items()),
    )
    p.add_argument("--align", action="store_true", help="align the images first (OpenCV MTB)")
    p.add_argument(
        "--response", metavar="CSV", help="also write the recovered response (code,r,g,b)"
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")


def _parse_time(text: str) -> float:
    from fractions import Fraction

    from ..errors import UsageError

    try:
        t = float(Fraction(text.strip()))
    except (ValueError, ZeroDivisionError):
        raise UsageError(
            f"--times: {text!r} is not a time in seconds (e.g. 0.01 or 1/100)"
        ) from None
    if not t > 0:
        raise UsageError(f"--times: {text!r} must be positive")
    return t


def run(args: argparse.Namespace) -> int:
    from ..capture.merge import MERGE_METHODS, merge_brackets, read_bracket, write_merge
    from ..errors import UsageError
    from ..hdr.formats import format_for_path
    from ..progress import progress

    format_for_path(args.output)  # a bad extension fails before any work
    method = MERGE_METHODS.get(args.method)
    if len(args.images) < 2:
        raise UsageError(f"merge needs at least 2 exposures, got {len(args.images)}")
    times = None
    if args.times is not None:
        times = [_parse_time(t) for t in args.times]
        if len(times) != len(args.images):
            raise UsageError(f"{len(args.images)} images but {len(times)} --times")
    brackets = [read_bracket(p) for p in progress(args.images, desc="read", unit="image")]
    if times is None and method.needs_times:
        missing = [b.path for b in brackets if b.exposure_time is None]
        if missing:
            raise UsageError(
                f"{missing[0]}: no EXIF ExposureTime; pass --times with one time per image"
            )
        times = [b.exposure_time for b in brackets]
    result = merge_brackets(
        [b.codes for b in brackets],
        times,
        method.name,
        align=args.align,
        names=[b.path for b in brackets],
    )
    write_merge(
        result,
        args.output,
        response_path=args.response,
        force=args.force,
        input_paths=args.images,
    )
    what = "radiance up to scale" if result.radiance else "exposure fusion, not radiance"
    shifts = f", shifts {result.shifts.tolist()}" if args.align else ""
    print(
        f"{args.output}: {result.method} merge of {len(brackets)} exposures ({what}){shifts}",
        file=sys.stdout,
    )
    return 0
