"""``envmap ball PHOTO... -o OUT --to P``: chrome-ball photos → one light probe."""

from __future__ import annotations

import argparse
import sys

HELP = "find, crop and unwrap chrome-ball photos; merge views taken from several yaws"


def _pair(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not START,END in degrees") from None
    return a, b


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import registry_choice
    from .names import registry

    FILTERS = registry("envmap.sampling.filters:FILTERS")
    LAYOUTS = registry("envmap.layouts:LAYOUTS")
    PROJECTIONS = registry("envmap.projections:PROJECTIONS")

    p.add_argument(
        "photos", nargs="+", metavar="PHOTO", help="photos of the ball (linear HDR or sRGB)"
    )
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output probe image")
    p.add_argument(
        "--to",
        required=True,
        type=registry_choice(PROJECTIONS),
        metavar="PROJECTION",
        help="projection of the output: " + ", ".join(PROJECTIONS.names()),
    )
    p.add_argument("--size", type=int, help="output height in texels (cube: face size)")
    p.add_argument(
        "--circle",
        action="append",
        metavar="CX,CY,R",
        help="the ball's silhouette in pixels from the photo's top-left corner; one per "
        "photo (default: detected)",
    )
    p.add_argument(
        "--yaw",
        action="append",
        type=float,
        metavar="DEG",
        help="camera yaw about +Y of each photo, degrees (first 0; positive: the "
        "photographer walked to their right); required for two or more photos",
    )
    p.add_argument(
        "--r-max",
        type=float,
        default=0.95,
        help="usable ball radius, fraction of the silhouette (default %(default)s)",
    )
    p.add_argument(
        "--camera-cone",
        type=_pair,
        default=(20.0, 35.0),
        metavar="START,END",
        help="blend weight 0 within START°, 1 beyond END° of each camera (default 20,35)",
    )
    p.add_argument(
        "--rim-cone",
        type=_pair,
        default=(40.0, 60.0),
        metavar="START,END",
        help="blend weight 0 within START°, 1 beyond END° of each rim direction (default 40,60)",
    )
    p.add_argument(
        "--filter",
        default="bilinear",
        type=registry_choice(FILTERS),
        metavar="FILTER",
        help="unwrap filter (default %(default)s): " + ", ".join(FILTERS.names()),
    )
    p.add_argument(
        "--layout",
        type=registry_choice(LAYOUTS),
        metavar="LAYOUT",
        help="cube layout of the output (default hstrip): " + ", ".join(LAYOUTS.names()),
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing output")


def run(args: argparse.Namespace) -> int:
    from .. import save
    from ..capture.ball import BallNotFoundError, crop_ball, find_ball, parse_circle
    from ..capture.views import BlendWeights, merge_views
    from ..errors import UsageError
    from ..hdr.formats import format_for_path
    from ..hdr.io import read_image
    from ..progress import progress

    format_for_path(args.output)  # a bad extension fails before any work
    n = len(args.photos)
    circles = [parse_circle(c) for c in args.circle] if args.circle else None
    if circles is not None and len(circles) != n:
        raise UsageError(f"{n} photos but {len(circles)} --circle; give one per photo")
    yaws = args.yaw
    if yaws is None:
        if n > 1:
            raise UsageError(f"{n} photos need one --yaw each (the first 0), e.g. --yaw 0 --yaw 90")
        yaws = [0.0]
    if len(yaws) != n:
        raise UsageError(f"{n} photos but {len(yaws)} --yaw; give one per photo")
    if args.size is not None and args.size < 1:
        raise UsageError(f"--size must be ≥ 1, got {args.size}")
    blend = BlendWeights(tuple(args.camera_cone), tuple(args.rim_cone))
    balls = []
    for k, path in enumerate(progress(args.photos, desc="balls", unit="photo")):
        px, _ = read_image(path)
        if circles is None:
            try:
                c = find_ball(px)
            except BallNotFoundError as e:
                raise BallNotFoundError(f"{path}: {e}") from None
            how = "found"
        else:
            c, how = circles[k], "given"
        try:
            balls.append(crop_ball(px, c, r_max=args.r_max, meta={"source": str(path)}))
        except UsageError as e:
            raise UsageError(f"{path}: {e}") from None
        print(f"{path}: ball {how} at --circle {c} (yaw {yaws[k]:g})", file=sys.stdout)
    out = merge_views(balls, yaws, args.to, args.size, filter=args.filter, blend=blend)
    save(out, args.output, layout=args.layout, force=args.force, input_paths=args.photos)
    print(f"{args.output}: {n} view(s) → {out.projection.name} {list(out.shape)}", file=sys.stdout)
    return 0
