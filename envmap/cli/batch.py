"""``envmap batch SPEC.toml`` / ``envmap batch STEP IN_GLOB... --out DIR [options]``."""

from __future__ import annotations

import argparse
import os
import sys

HELP = (
    "run convert, prefilter, irradiance or preview over many files (process pool or Dask; "
    "memory budget; resumable; JSON report)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..batch.steps import STEPS  # imports no numpy
    from . import registry_choice
    from .names import registry

    CONVENTIONS = registry("envmap.conventions:CONVENTIONS")
    NEGATIVE_POLICIES = registry("envmap.hdr.policy:NEGATIVE_POLICIES")
    NONFINITE_POLICIES = registry("envmap.hdr.policy:NONFINITE_POLICIES")
    PROJECTIONS = registry("envmap.projections:PROJECTIONS")

    p.add_argument(
        "target",
        metavar="SPEC.toml|STEP",
        help="a batch spec file (docs/batch.md), or a step: " + ", ".join(STEPS.names()),
    )
    p.add_argument("inputs", nargs="*", metavar="IN_GLOB", help="input files or globs (** ok)")
    p.add_argument("--out", metavar="DIR", help="output folder (created if missing)")
    p.add_argument("--jobs", type=int, help="concurrent jobs (default: CPU count; 0: no pool)")
    p.add_argument(
        "--max-memory",
        metavar="SIZE",
        help="memory budget for concurrent jobs, e.g. 8GiB (default 75%% of physical memory)",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on Dask distributed: a scheduler address (tcp://host:8786) or 'local'",
    )
    p.add_argument("--force", action="store_true", help="redo outputs that are up to date")
    p.add_argument(
        "--report", metavar="FILE", help="JSON report (default DIR/envmap_batch_report.json)"
    )
    p.add_argument(
        "--from",
        dest="source",
        type=registry_choice(PROJECTIONS),
        metavar="PROJECTION",
        help="projection of the inputs (default: inferred)",
    )
    p.add_argument(
        "--input-convention",
        type=registry_choice(CONVENTIONS),
        metavar="CONVENTION",
        help="convention of the inputs (default: from their metadata)",
    )

    p.add_argument(
        "--nonfinite",
        type=registry_choice(NONFINITE_POLICIES),
        metavar="POLICY",
        help="NaN/Inf texels in an input (default: the reader's, error): "
        + ", ".join(NONFINITE_POLICIES.names()),
    )
    p.add_argument(
        "--negative",
        type=registry_choice(NEGATIVE_POLICIES),
        metavar="POLICY",
        help="negative texels (default: the reader's, keep): "
        + ", ".join(NEGATIVE_POLICIES.names()),
    )
    p.add_argument("--max-pixels", type=int, help="refuse inputs whose header declares more")
    p.add_argument(
        "--ldr-fallback",
        action="store_true",
        default=None,
        help="read the SDR base of an Ultra HDR JPEG whose gain map cannot be decoded, "
        "with a warning (default: the job fails)",
    )
    seen: dict[str, list[tuple[str, object]]] = {}
    opts = {}
    for name, step in STEPS.items():
        for o in step.options:
            seen.setdefault(o.name, []).append((name, "required" if o.required else o.default))
            opts.setdefault(o.name, o)
    g = p.add_argument_group("step options (each applies to the steps named)")
    for name, o in opts.items():
        steps = seen[name]
        defaults = {d for _, d in steps}
        help_ = "/".join(n for n, _ in steps) + ": " + o.help
        if len(defaults) > 1:
            help_ += " (" + ", ".join(f"{n}: {d}" for n, d in steps if d is not None) + ")"
        elif steps[0][1] not in (None, False):
            help_ += f" (default {steps[0][1]})"
        if o.default is False:
            g.add_argument(
                o.flag,
                dest=f"opt_{name}",
                action="store_true",
                default=argparse.SUPPRESS,
                help=help_,
            )
        else:
            g.add_argument(
                o.flag,
                dest=f"opt_{name}",
                default=argparse.SUPPRESS,
                metavar=name.upper(),
                help=help_,
            )


def run(args: argparse.Namespace) -> int:
    from ..batch import BatchSpec, run_batch
    from ..errors import UsageError

    given = {k[4:]: v for k, v in vars(args).items() if k.startswith("opt_")}
    read = {
        "source": args.source,
        "convention": args.input_convention,
        "nonfinite": args.nonfinite,
        "negative": args.negative,
        "max_pixels": args.max_pixels,
        "ldr_fallback": args.ldr_fallback,
    }
    report = os.path.abspath(args.report) if args.report else None
    if args.target.lower().endswith(".toml"):
        if args.inputs or given or args.out or any(v is not None for v in read.values()):
            raise UsageError(
                "envmap batch SPEC.toml: inputs, --out, --from and step options go in the "
                "spec file (only --jobs, --max-memory, --dask, --force, --report here)"
            )
        spec = BatchSpec.from_toml(
            args.target,
            jobs=args.jobs,
            max_memory=args.max_memory,
            dask=args.dask,
            report=report,
            force=True if args.force else None,
        )
    else:
        if not args.inputs:
            raise UsageError(f"envmap batch {args.target}: give input files or globs")
        if not args.out:
            raise UsageError(f"envmap batch {args.target}: --out DIR is required")
        spec = BatchSpec.create(
            args.target,
            args.inputs,
            args.out,
            given,
            read,
            jobs=args.jobs,
            max_memory=args.max_memory,
            dask=args.dask,
            force=args.force,
            report=report,
        )
    rep = run_batch(spec)
    for r in rep.failures():
        print(f"envmap: error: {r.error}", file=sys.stderr)
    s = rep.summary
    print(
        f"batch {spec.step}: {s['total']} files: {s['ok']} ok, {s['skipped']} up to date, "
        f"{s['failed']} failed in {rep.wall_s:.2f} s; report {spec.report}",
        file=sys.stdout,
    )
    return rep.exit_code
