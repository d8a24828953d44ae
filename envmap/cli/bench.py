"""``envmap bench [--quick] [--out DIR] [--sections S,...] [--no-charts]``."""

from __future__ import annotations

import argparse

HELP = (
    "benchmark suite: time vs accuracy of conversions, prefiltering, irradiance, shading, "
    "the planner, scaling and stability; writes JSON, CSV, PNG charts and a Markdown summary"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="half sizes, fewer settings (≤ 2 min)")
    # smoke-test sizes (1/8 of the full run, one timed run): keeps the suite working
    p.add_argument("--tiny", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", default="bench_out", help="output folder (default bench_out)")
    p.add_argument(
        "--sections",
        default=None,
        help="comma-separated sections (default all: conversions, prefilter, irradiance, "
        "shading, planner, scaling, stability)",
    )
    p.add_argument("--repeats", type=int, default=None, help="timed runs per measurement")
    p.add_argument(
        "--probe",
        action="append",
        default=[],
        metavar="FILE",
        help="real probe for the irradiance section (repeatable; default: tests/data/probes "
        "of a source checkout, else synthetic scenes only)",
    )
    p.add_argument("--no-charts", action="store_true", help="skip the PNG charts")


def run(args: argparse.Namespace) -> int:
    import sys

    from ..bench import MODES, SECTIONS, Config, run_suite
    from ..bench.report import write_outputs
    from ..errors import UsageError

    mode = "tiny" if args.tiny else "quick" if args.quick else "full"
    scale, repeats, quick = MODES[mode]
    if args.repeats is not None:
        if args.repeats < 1:
            raise UsageError(f"--repeats must be ≥ 1, got {args.repeats}")
        repeats = args.repeats
    sections = None
    if args.sections:
        sections = [SECTIONS.canonical(s) for s in args.sections.split(",") if s.strip()]
    import os

    from ..errors import InputFileError

    for path in args.probe:
        if not os.path.isfile(path):
            raise InputFileError(f"{path}: no such probe file")
    cfg = Config(scale=scale, repeats=repeats, quick=quick, probes=tuple(args.probe))
    cmd = " ".join(
        ["envmap bench"]
        + ([f"--{mode}"] if mode != "full" else [])
        + ([f"--sections {args.sections}"] if args.sections else [])
        + ([f"--repeats {args.repeats}"] if args.repeats is not None else [])
        + [f"--probe {p}" for p in args.probe]
        + [f"--out {args.out}"]
    )
    record, results = run_suite(
        cfg, sections, command_line=cmd, say=lambda s: print(s, file=sys.stderr)
    )
    paths = write_outputs(args.out, record, results, charts=not args.no_charts)
    from ..bench.report import to_markdown

    print(to_markdown(record, results, []))
    print(f"wrote {len(paths)} files to {args.out}")
    return 0
