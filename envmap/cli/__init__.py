"""The ``envmap`` command line: one module per subcommand, ``main(argv) -> int``.

Exit codes: 0 ok, 1 bad input or output file, 2 bad usage (DESIGN.md §5.11).  Errors
are one line on stderr, never a traceback (``--debug`` shows it).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..errors import EnvmapError, InputFileError, OutputFileError, UsageError
from ..registry import Registry

if TYPE_CHECKING:
    from ..envmap import EnvMap

#: subcommand name → module (each has HELP, add_arguments(parser), run(args) -> int)
COMMANDS: Registry[str] = Registry("command")
COMMANDS.add("convert", "envmap.cli.convert")
COMMANDS.add("info", "envmap.cli.info")
COMMANDS.add("prefilter", "envmap.cli.prefilter")
COMMANDS.add("sh", "envmap.cli.sh")
COMMANDS.add("irradiance", "envmap.cli.irradiance")
COMMANDS.add("synth", "envmap.cli.synth")
COMMANDS.add("demo", "envmap.cli.demo")
COMMANDS.add("preview", "envmap.cli.preview")
COMMANDS.add("merge", "envmap.cli.merge")
COMMANDS.add("ball", "envmap.cli.ball")
COMMANDS.add("shade", "envmap.cli.shade")
COMMANDS.add("bench", "envmap.cli.bench")
COMMANDS.add("batch", "envmap.cli.batch")


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so main() owns the exit code."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


def registry_choice(registry: Registry) -> object:
    """argparse ``type=`` that resolves names and aliases through a registry, with the
    registry's "did you mean" message on a miss."""

    def parse(value: str) -> str:
        try:
            return registry.canonical(value)
        except UsageError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    parse.__name__ = registry.kind
    return parse


def add_input_options(p: argparse.ArgumentParser, nonfinite_default: str = "error") -> None:
    """``IN``, ``--from``, ``--input-convention``, ``--part``, ``--channels``,
    ``--nonfinite`` and ``--negative``: how every command reads a map (see
    :func:`load_input`).  ``nonfinite_default`` is ``error`` for every command that
    computes with the pixels; ``envmap info`` reads with ``keep`` so it can count them."""
    from .. import projections
    from ..conventions import CONVENTIONS
    from ..hdr.policy import NEGATIVE_POLICIES, NONFINITE_POLICIES

    p.add_argument("input", metavar="IN", help="input image (EXR, HDR, PFM, TIFF, PNG, JPEG)")
    p.add_argument(
        "--from",
        dest="source",
        type=registry_choice(projections.PROJECTIONS),
        metavar="PROJECTION",
        help="source projection (default: file metadata, else the image shape; square "
        "images need it): " + ", ".join(projections.names()),
    )
    p.add_argument(
        "--input-convention",
        type=registry_choice(CONVENTIONS),
        metavar="CONVENTION",
        help="convention of the input (default: from its metadata): "
        + ", ".join(CONVENTIONS.names()),
    )
    p.add_argument(
        "--part",
        metavar="PART",
        help="part of a multi-part EXR to read: index or name (default the first)",
    )
    p.add_argument(
        "--channels",
        metavar="NAMES",
        help="channels to read: a layer name or comma-separated channel names "
        "(default R,G,B(,A), else the one RGB layer, else Y)",
    )
    p.add_argument(
        "--nonfinite",
        default=nonfinite_default,
        type=registry_choice(NONFINITE_POLICIES),
        metavar="POLICY",
        help=f"NaN/Inf in the input (default {nonfinite_default}): error (with the count "
        "and first positions), repair (fill with the solid-angle weighted mean of the "
        "neighbours) or keep",
    )
    p.add_argument(
        "--negative",
        default="keep",
        type=registry_choice(NEGATIVE_POLICIES),
        metavar="POLICY",
        help="negative values in the input: keep (default) or clamp (to 0, with a warning)",
    )


def load_input(args: argparse.Namespace) -> EnvMap:
    """Read the map named by :func:`add_input_options`: ``IN``, ``--from``,
    ``--input-convention``, ``--part``, ``--channels``, ``--nonfinite`` and
    ``--negative``."""
    from .. import load

    return load(
        args.input,
        args.source,
        convention=args.input_convention,
        part=getattr(args, "part", None),
        channels=getattr(args, "channels", None),
        nonfinite=getattr(args, "nonfinite", "error"),
        negative=getattr(args, "negative", "keep"),
    )


def add_output_options(
    p: argparse.ArgumentParser, to_default: str | None = None, size_help: str = ""
) -> None:
    """``OUT``, ``--to``, ``--size``, ``--layout`` and ``--force``: how every command that
    writes a map names and shapes it (``--to`` is required unless ``to_default``)."""
    from .. import projections
    from ..layouts import LAYOUTS

    p.add_argument("output", metavar="OUT", help="output image; the extension picks the format")
    p.add_argument(
        "--to",
        required=to_default is None,
        default=to_default,
        type=registry_choice(projections.PROJECTIONS),
        metavar="PROJECTION",
        help="projection of the output"
        + (f" (default {to_default})" if to_default else "")
        + ": "
        + ", ".join(projections.names()),
    )
    p.add_argument("--size", type=int, help=size_help or "height in texels (cube: face size)")
    p.add_argument(
        "--layout",
        type=registry_choice(LAYOUTS),
        metavar="LAYOUT",
        help="cube layout of the output (default hstrip): " + ", ".join(LAYOUTS.names()),
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing output")


def registry_epilog() -> str:
    from .. import projections
    from ..sampling import FILTERS

    return f"projections: {', '.join(projections.names())}\nfilters: {', '.join(FILTERS.names())}"


def add_threads_option(p: argparse.ArgumentParser, default: object) -> None:
    """``--threads N``: threads for BLAS, OpenCV and envmap's own pools (before or after
    the subcommand; ``default`` SUPPRESS on subparsers so they keep the top-level value)."""
    p.add_argument(
        "--threads",
        type=int,
        default=default,
        metavar="N",
        help="threads for BLAS, OpenCV and envmap's pools (default: the usable cores "
        "less the 1-minute load average, at least 1)",
    )


def _selected_command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word that is not an option), canonical,
    or None when it names none or an unknown one."""
    words = iter(argv)
    for word in words:
        if word == "--threads":  # the one top-level option with a value
            next(words, None)
        elif not word.startswith("-"):
            try:
                return COMMANDS.canonical(word)
            except UsageError:
                return None
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``envmap`` parser.  With ``argv``, only the subcommand it names gets its
    arguments (the others keep their name and one-line help), so ``envmap --help`` and
    ``envmap sh --help`` import no subcommand's dependencies; without, all do."""
    from .. import __version__

    parser = _Parser(
        prog="envmap",
        description="Light probes and environment maps: convert, inspect, prefilter.",
        epilog=registry_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"envmap {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-v", "--verbose", action="store_true", help="log what is chosen")
    add_threads_option(parser, None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    selected = None if argv is None else _selected_command(argv)
    for name in COMMANDS.names():
        mod = importlib.import_module(COMMANDS.get(name))
        p = sub.add_parser(
            name,
            help=mod.HELP,
            description=mod.HELP,
            epilog=registry_epilog(),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if argv is None or name == selected:
            mod.add_arguments(p)
            add_threads_option(p, argparse.SUPPRESS)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (never raises for expected errors)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        parser = build_parser(argv)
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help / --version
            return int(e.code or 0)
        logging.basicConfig(
            level=logging.INFO if args.verbose else logging.WARNING,
            format="envmap: %(message)s",
        )
        if not getattr(args, "_run", None):
            parser.print_help(sys.stderr)
            return 2
        from ..threads import limit_threads

        with limit_threads(getattr(args, "threads", None)) as settings:
            logging.getLogger("envmap").info("threads: %s", settings)
            return int(args._run(args) or 0)
    except (InputFileError, OutputFileError) as e:
        if debug:
            raise
        _say(e)
        return 1
    except (UsageError, EnvmapError) as e:
        if debug:
            raise
        _say(e)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        except OSError:
            pass
        return 0
    except KeyboardInterrupt:
        print("envmap: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("envmap: error: out of memory (try a smaller --size)", file=sys.stderr)
        return 1
    except Exception as e:  # never a traceback for the user; --debug shows it
        if debug:
            raise
        _say(f"internal error: {type(e).__name__}: {e} (rerun with --debug for details)")
        return 1


def _say(e: object) -> None:
    msg = " ".join(str(e).split()) or type(e).__name__
    print(f"envmap: error: {msg}", file=sys.stderr)


def run() -> None:  # console-script entry point
    sys.exit(main())
