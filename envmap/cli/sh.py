"""``envmap sh IN [--order L] [--window W] [--json]``: spherical-harmonic coefficients."""

from __future__ import annotations

import argparse
import json

HELP = "project an environment map onto real spherical harmonics and print the coefficients"
#: default --threads: one (a 2048×1024 HDR: the projection is ~15 ms; with a second
#: BLAS thread spinning the process took 0.43 s CPU against 0.28 s on one, same wall)
THREADS = 1


def add_sh_options(p: argparse.ArgumentParser, order_flag: str = "--order") -> None:
    """``--order`` and ``--window`` (shared with ``envmap irradiance``)."""
    from . import registry_choice
    from .names import registry

    SH_WINDOWS = registry("envmap.prefilter.sh:SH_WINDOWS")

    p.add_argument(
        order_flag,
        dest="order",
        type=int,
        default=2,
        help="SH order L ((L+1)² coefficients per channel; default %(default)s)",
    )
    p.add_argument(
        "--window",
        type=registry_choice(SH_WINDOWS),
        default="none",
        metavar="WINDOW",
        help="ringing window (default none): " + ", ".join(SH_WINDOWS.names()),
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options

    add_input_options(p)
    add_sh_options(p)
    p.add_argument(
        "--json",
        action="store_true",
        help="print JSON: envmap basis plus three.js / Filament forms",
    )


def project(args: argparse.Namespace):
    from ..errors import UsageError
    from ..prefilter import sh_project, sh_window
    from . import load_input

    if args.order < 0:
        raise UsageError(f"--order must be ≥ 0, got {args.order}")
    em = load_input(args)
    return em, sh_window(sh_project(em, order=args.order), args.window)


def run(args: argparse.Namespace) -> int:
    from ..prefilter import sh_to_json

    _, sh = project(args)
    if args.json:
        print(json.dumps(sh_to_json(sh), indent=2))
        return 0
    print(
        f"{args.input}: real SH order {sh.order} (docs/conventions.md §4.3 basis), "
        f"window {args.window}"
    )
    k = 0
    for l in range(sh.order + 1):
        for m in range(-l, l + 1):
            vals = "  ".join(f"{v:+.6g}" for v in sh.coeffs[k])
            print(f"  l={l} m={m:+d}  {vals}")
            k += 1
    return 0
