"""``envmap convert IN OUT --to PROJECTION``."""

from __future__ import annotations

import argparse
import sys

HELP = "convert an environment map to another projection, size, layout or convention"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from . import add_input_options, add_output_options, registry_choice
    from .names import registry

    CONVENTIONS = registry("envmap.conventions:CONVENTIONS")
    FILTERS = registry("envmap.sampling.filters:FILTERS")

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


#: inputs of at least this many texels (4096 × 2048: seconds of work) get a progress bar
#: on a terminal; smaller ones finish before a bar would be read
PROGRESS_TEXELS = 4096 * 2048


def _show_progress(path: str) -> bool:
    """Whether to draw the read / convert / write bar: as :data:`ENVMAP_PROGRESS
    <envmap.progress.ENV>` forces, else on a terminal for inputs of at least
    :data:`PROGRESS_TEXELS` texels (from the header; no header, no bar)."""
    from ..errors import EnvmapError
    from ..progress import progress_enabled, progress_forced

    forced = progress_forced()
    if forced is not None:
        return forced
    if not progress_enabled():
        return False
    from ..batch.footprint import read_header

    try:
        return read_header(path).texels >= PROGRESS_TEXELS
    except (EnvmapError, OSError):
        return False  # six face files, unreadable header: the reader says what is wrong


def _maps_ahead(args: argparse.Namespace):
    """Start making the conversion's maps on a thread while the input's pixels are read
    (:func:`envmap.sampling.prepare`: they depend on the grids only; the reader
    releases the GIL), when envmap has more than one thread.  The source is ``--from``,
    else the reader's own rule for the header's shape (a 2:1 image is a lat-long):
    where the file's metadata says otherwise (a 2:1 dual paraboloid) the maps made are
    not the ones asked for, and ``convert`` makes its own.  Only single-image
    projections (a cube's faces depend on its layout).  Returns the thread, or None."""
    import threading

    from .. import projections
    from ..batch.footprint import read_header
    from ..hdr.io import _infer_from_shape
    from ..hdr.metadata import FACE_TOKEN
    from ..threads import threads

    if threads() <= 1 or FACE_TOKEN in args.input:
        return None  # (one thread asked for: the reading and the maps one after the other)
    try:
        head = read_header(args.input)
        shape = (head.height, head.width)
        source = args.source or _infer_from_shape(args.input, shape)[0]
    except Exception:  # noqa: BLE001 - the reader reports a bad file or shape itself
        return None
    if projections.get(source).image_ndim != 2:
        return None
    if not AHEAD_TEXELS <= head.texels <= AHEAD_MAX_TEXELS:
        return None

    def work() -> None:
        from ..sampling import prepare

        try:
            prepare(source, shape, args.to, args.size, args.filter, args.rotate)
        except Exception:  # noqa: BLE001,S110 - convert raises the same, with its message
            pass

    t = threading.Thread(target=work, name="envmap-maps-ahead", daemon=True)
    t.start()
    return t


#: inputs of at least this many texels have their maps made while they are read (a
#: 2048 × 1024 → 6 × 256² ``area`` plan is ~0.1 s; below ~1 M texels the thread's
#: start-up is most of what it could save)
AHEAD_TEXELS = 1 << 20
#: and at most this many: the maps of a larger input (seconds of reading) would be made
#: while its pixels arrive, their memory on top of the read's, for a gain that is a
#: small part of the process (and its ``area`` plan is applied as it is made, not kept)
AHEAD_MAX_TEXELS = 4096 * 2048


def run(args: argparse.Namespace) -> int:
    from .. import convert, save
    from ..errors import UsageError
    from ..progress import progress
    from . import load_input

    if args.size is not None and args.size < 1:
        raise UsageError(f"--size must be ≥ 1, got {args.size}")
    # the three steps that take the time of a large map (16384 × 8192 → cube 6 × 2048²:
    # about a half each for reading and converting, BENCHMARKS.md "Scale")
    with progress(total=3, desc="read", unit="step", enabled=_show_progress(args.input)) as bar:
        ahead = _maps_ahead(args)
        em = load_input(args)
        if ahead is not None:
            if ahead.is_alive():  # the source's atlas and pyramid, while the maps are made
                from ..sampling.footprint import warm_source

                warm_source(em, args.filter)
            ahead.join()
        bar.set_description("convert", refresh=False)
        bar.update(1)
        out = convert(em, args.to, size=args.size, filter=args.filter, rotation=args.rotate)
        bar.set_description("write", refresh=False)
        bar.update(1)
        save(
            out,
            args.output,
            layout=args.layout,
            convention=args.convention,
            force=args.force,
            input_paths=[args.input],
        )
        bar.update(1)
    step = out.meta.get("provenance", ("",))[-1]
    print(f"{args.output}: {step}", file=sys.stdout)
    return 0
