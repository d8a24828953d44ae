"""``envmap irradiance IN OUT``: the diffuse (irradiance / π) map, from SH."""

from __future__ import annotations

import argparse
import json
import sys

HELP = "write the irradiance map Ē = E/π (docs/conventions.md §4.2) of an environment map, via SH"
#: default --threads: one (a 2048×1024 HDR → 6×256²: with a second BLAS thread
#: spinning the process took 0.67 s CPU against 0.39 s on one, the same 0.40 s wall)
THREADS = 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options, add_output_options
    from .sh import add_sh_options

    add_input_options(p)
    add_output_options(p, to_default="cubemap", size_help="size of the map (default 32)")
    add_sh_options(p, "--sh-order")
    p.add_argument("--sh-json", metavar="FILE", help="also write the coefficients as JSON")


def run(args: argparse.Namespace) -> int:
    from .. import save
    from ..errors import UsageError
    from ..hdr.atomic import _check_target, _text_job, _write_atomically
    from ..prefilter import sh_irradiance_map, sh_to_json
    from .sh import project

    args.size = 32 if args.size is None else args.size
    if args.size < 1:
        raise UsageError(f"--size must be ≥ 1, got {args.size}")
    if args.sh_json:
        _check_target(args.sh_json, args.force, [args.input], "SH JSON")
    em, sh = project(args)
    out = sh_irradiance_map(sh, args.to, args.size).with_meta(
        colorspace=em.colorspace,
        provenance=tuple(em.meta.get("provenance", ()))
        + (f"irradiance: SH order {args.order}, window {args.window}",),
    )
    save(out, args.output, layout=args.layout, force=args.force, input_paths=[args.input])
    if args.sh_json:
        text = json.dumps(sh_to_json(sh), indent=2) + "\n"
        _write_atomically([(args.sh_json, _text_job(text))])
    print(
        f"{args.output}: Ē from SH order {args.order} (window {args.window}) → "
        f"{out.projection.name}{list(out.shape)}",
        file=sys.stdout,
    )
    return 0
