"""The ``envmap`` command line: one module per subcommand, ``main(argv) -> int``.

Exit codes: 0 ok, 1 bad input or output file, 2 bad usage (DESIGN.md §5.11).  Errors
are one line on stderr, never a traceback (``--debug`` shows it).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from ..errors import EnvmapError, InputFileError, OutputFileError, UsageError
from ..registry import Registry

if TYPE_CHECKING:
    from ..envmap import EnvMap
    from .names import LazyRegistry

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
COMMANDS.add("export", "envmap.cli.export")
COMMANDS.add("view", "envmap.cli.view")


#: an argument that starts with '-' but is a number or a comma-separated list of numbers
#: (``--rotate -90,0,0``, ``--position -1,0,0``, ``--exposure -2``): a value, not an option.
#: argparse's own matcher takes only single numbers, so a vector with a leading minus
#: failed with "expected one argument".
_NEGATIVE_VALUE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(,\s*[-+]?[\d.eE+-]*)*$")


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so main() owns the exit code, and that
    reads a leading-minus number list as a value (:data:`_NEGATIVE_VALUE`)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {_did_you_mean(message)}")


_INVALID_CHOICE = re.compile(r"invalid choice: '([^']*)' \(choose from (.*)\)$")


def _did_you_mean(message: str) -> str:
    """argparse's "invalid choice" (a subcommand) with the closest choice suggested."""
    import difflib

    m = _INVALID_CHOICE.search(message)
    if m is None:
        return message
    choices = re.findall(r"'([^']*)'", m.group(2))
    close = difflib.get_close_matches(m.group(1), choices, n=1)
    return f"{message}; did you mean {close[0]!r}?" if close else message


#: the library's hints in API words → CLI words, applied to every error the CLI prints
#: (the library names keyword arguments, the CLI names options)
CLI_WORDS: tuple[tuple[re.Pattern[str], str], ...] = tuple(
    (re.compile(a), b)
    for a, b in (
        (r"pass projection= \(CLI: (--from [^)]*)\)", r"pass \1"),
        (r"pass projection=", "pass --from NAME"),
        (r"use --force \(force=True\)", "use --force"),
        (r"\(pass force=True to overwrite\)", "(use --force to overwrite)"),
        (r"pass layout=", "pass --layout LAYOUT"),
        (r"pass convention=", "pass --input-convention NAME"),
        (r"pass channels=", "pass --channels"),
        (r"\bsun='(\w+)'", r"--sun \1"),
        (r" \((?:nonfinite|negative)='\w+'\)", ""),
    )
)


def cli_words(message: str) -> str:
    """``message`` with the API spellings of :data:`CLI_WORDS` replaced by options."""
    for pattern, repl in CLI_WORDS:
        message = pattern.sub(repl, message)
    return message


def registry_choice(registry: Registry | LazyRegistry) -> object:
    """argparse ``type=`` that resolves names and aliases through a registry, with the
    registry's "did you mean" message on a miss (a :class:`~envmap.cli.names.LazyRegistry`
    imports its registry only then)."""

    def parse(value: str) -> str:
        try:
            return registry.canonical(value)
        except UsageError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    parse.__name__ = registry.kind
    return parse


def add_input_options(
    p: argparse.ArgumentParser, nonfinite_default: str = "error", negative_default: str = "keep"
) -> None:
    """``IN``, ``--from``, ``--input-convention``, ``--part``, ``--channels``,
    ``--nonfinite`` and ``--negative``: how every command reads a map (see
    :func:`load_input`).  ``nonfinite_default`` is ``error`` for every command that
    computes with the pixels; ``envmap info`` reads with ``keep`` so it can count them.
    ``negative_default`` is ``clamp`` where negatives would reach a filtered or shaded
    result (``prefilter``), ``keep`` where the values pass through (``convert``)."""
    from .names import registry

    projections = registry("envmap.projections:PROJECTIONS")
    conventions = registry("envmap.conventions:CONVENTIONS")
    p.add_argument("input", metavar="IN", help="input image (EXR, HDR, PFM, TIFF, PNG, JPEG)")
    p.add_argument(
        "--from",
        dest="source",
        type=registry_choice(projections),
        metavar="PROJECTION",
        help="source projection (default: file metadata, else the image shape; square "
        "images need it): " + ", ".join(projections.names()),
    )
    p.add_argument(
        "--input-convention",
        type=registry_choice(conventions),
        metavar="CONVENTION",
        help="convention of the input (default: from its metadata): "
        + ", ".join(conventions.names()),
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
        type=registry_choice(registry("envmap.hdr.policy:NONFINITE_POLICIES")),
        metavar="POLICY",
        help=f"NaN/Inf in the input (default {nonfinite_default}): error (with the count "
        "and first positions), repair (fill with the solid-angle weighted mean of the "
        "neighbours) or keep",
    )
    add_negative_option(p, negative_default)


def add_negative_option(p: argparse.ArgumentParser, default: str, flag: str = "--negative") -> None:
    """The ``--negative keep|clamp`` value policy option (:data:`NEGATIVE_POLICIES`)."""
    from .names import registry

    p.add_argument(
        flag,
        dest="negative",
        default=default,
        type=registry_choice(registry("envmap.hdr.policy:NEGATIVE_POLICIES")),
        metavar="POLICY",
        help=f"negative values in the input: keep or clamp (to 0, with a warning giving "
        f"their count and the flux removed); default {default}",
    )
    p.add_argument(
        "--max-memory",
        metavar="SIZE",
        help="refuse, before reading pixels, an input whose predicted memory (from its "
        "header) exceeds SIZE, e.g. 8GiB (default: the memory available now)",
    )
    p.add_argument(
        "--ldr-fallback",
        action="store_true",
        help="an Ultra HDR JPEG whose gain map cannot be decoded (truncated, damaged): "
        "read its SDR base image with a warning (default: exit 1)",
    )


def load_input(args: argparse.Namespace) -> EnvMap:
    """Read the map named by :func:`add_input_options`: ``IN``, ``--from``,
    ``--input-convention``, ``--part``, ``--channels``, ``--nonfinite`` and
    ``--negative``."""
    from .. import load

    check_memory(args)
    return load(
        args.input,
        args.source,
        convention=args.input_convention,
        part=getattr(args, "part", None),
        channels=getattr(args, "channels", None),
        nonfinite=getattr(args, "nonfinite", "error"),
        negative=getattr(args, "negative", "keep"),
        ldr_fallback=getattr(args, "ldr_fallback", False),
    )


#: the footprint model (:mod:`envmap.batch.footprint`) of each command, by the batch
#: step it matches; commands not listed (info, prefilter, …) are held to the cost of
#: reading the input: the prefilter model's per-input-texel constants were fitted up to
#: 2048 × 1024 and predict 142 GiB for a 16384 × 8192 input, which is not measured
_MEMORY_MODELS = {"convert": "convert", "preview": "preview", "irradiance": "irradiance",
                  "sh": "irradiance"}  # fmt: skip


def _available_memory() -> int:
    """Bytes of memory available now (``MemAvailable``; else 75 % of physical memory)."""
    from ..memory import meminfo_available

    got = meminfo_available()
    if got is not None:
        return got
    from ..batch.spec import default_max_memory

    return default_max_memory()


def check_memory(args: argparse.Namespace) -> None:
    """Refuse the input of ``args`` when the memory its command is predicted to take
    (:func:`envmap.batch.footprint.predict`, from the header alone) exceeds
    ``--max-memory`` (default: the memory available now) — before any pixel is read.

    Raises
    ------
    InputFileError
        The prediction exceeds the budget (the message gives both and the way out).
    """
    from ..batch import footprint
    from ..hdr.metadata import FACE_TOKEN

    if FACE_TOKEN in str(args.input):
        return  # six face files: each is read (and checked by max_pixels) on its own
    try:
        head = footprint.read_header(args.input)
    except EnvmapError:
        return  # the reader gives its own, more precise, error
    model = _MEMORY_MODELS.get(getattr(args, "command", None) or "")
    opts = {"to": getattr(args, "to", None) or "cubemap", "size": getattr(args, "size", None),
            "method": getattr(args, "method", None) or "auto"}  # fmt: skip
    if model is None:
        need = footprint.READ * head.texels * max(3, head.channels) * 4
    else:
        from ..batch.steps import STEPS

        need = footprint.predict(STEPS.get(model), head, opts)
    given = getattr(args, "max_memory", None)
    if given:
        from ..batch.spec import parse_memory  # (with batch's glob: only when given)

        budget = parse_memory(given)
    else:
        budget = _available_memory()
    if need > budget:
        gib = 2**30
        raise InputFileError(
            f"{args.input}: a {head.width}x{head.height} image needs about {need / gib:.3g} "
            f"GiB for {args.command or 'reading'} (predicted from its header), over the "
            f"memory budget of {budget / gib:.3g} GiB "
            f"({'--max-memory' if given else 'the memory available now'}); pass "
            "--max-memory SIZE to allow more, or lower --size"
        )


def add_output_options(
    p: argparse.ArgumentParser, to_default: str | None = None, size_help: str = ""
) -> None:
    """``OUT``, ``--to``, ``--size``, ``--layout`` and ``--force``: how every command that
    writes a map names and shapes it (``--to`` is required unless ``to_default``)."""
    from .names import registry

    projections = registry("envmap.projections:PROJECTIONS")
    layouts = registry("envmap.layouts:LAYOUTS")
    p.add_argument("output", metavar="OUT", help="output image; the extension picks the format")
    p.add_argument(
        "--to",
        required=to_default is None,
        default=to_default,
        type=registry_choice(projections),
        metavar="PROJECTION",
        help="projection of the output"
        + (f" (default {to_default})" if to_default else "")
        + ": "
        + ", ".join(projections.names()),
    )
    p.add_argument("--size", type=int, help=size_help or "height in texels (cube: face size)")
    p.add_argument(
        "--layout",
        type=registry_choice(layouts),
        metavar="LAYOUT",
        help="cube layout of the output (default hstrip): " + ", ".join(layouts.names()),
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing output")


def registry_epilog(p: argparse.ArgumentParser | None = None) -> str:
    """The projection and filter lists, for a subcommand only those its options take
    (``--from``/``--to``: projections, ``--filter``: filters); none for ``bench``."""
    from .names import registry

    projections = registry("envmap.projections:PROJECTIONS")
    filters = registry("envmap.sampling.filters:FILTERS")
    opts = None if p is None else set(p._option_string_actions)
    lines = []
    if opts is None or opts & {"--from", "--to"}:
        lines.append(f"projections: {', '.join(projections.names())}")
    if opts is None or "--filter" in opts:
        lines.append(f"filters: {', '.join(filters.names())}")
    return "\n".join(lines)


def add_threads_option(p: argparse.ArgumentParser, default: object) -> None:
    """``--threads N``: threads for BLAS, OpenCV and envmap's own pools (before or after
    the subcommand; ``default`` SUPPRESS on subparsers so they keep the top-level value)."""
    p.add_argument(
        "--threads",
        type=int,
        default=default,
        metavar="N",
        help="threads for BLAS, OpenCV and envmap's pools (default: the usable cores "
        "less the 1-minute load average, at least 1; sh and irradiance: 1)",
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
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if argv is None or name == selected:
            mod.add_arguments(p)
            add_threads_option(p, argparse.SUPPRESS)
            p.epilog = registry_epilog(p) or None
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (never raises for expected errors)."""
    from ..threads import load_time_threads, threads_in_argv

    argv = list(sys.argv[1:] if argv is None else argv)
    command = _selected_command(argv)
    # a command's own default count (``THREADS`` in its module: sh and irradiance, whose
    # work is tens of ms and a second BLAS thread only spins), else the free cores
    default = getattr(importlib.import_module(COMMANDS.get(command)), "THREADS", None) \
        if command else None  # fmt: skip
    given = threads_in_argv(argv)
    # numpy may load while the options are parsed (a registry's values): its OpenBLAS
    # then starts with the count --threads will set, not with every core
    with load_time_threads(default if given is None else given):
        return _main(argv, default)


def _main(argv: list[str], default_threads: int | None = None) -> int:
    debug = "--debug" in argv
    try:
        parser = build_parser(argv)
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help / --version
            return int(e.code or 0)
        import logging  # after parsing: --help does not need it (traceback, threading …)

        logging.basicConfig(
            level=logging.INFO if args.verbose else logging.WARNING,
            format="envmap: %(message)s",
        )
        if not getattr(args, "_run", None):
            parser.print_help(sys.stderr)
            return 2
        from ..threads import limit_threads

        n = getattr(args, "threads", None)
        with limit_threads(default_threads if n is None else n) as settings:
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
    msg = cli_words(" ".join(str(e).split())) or type(e).__name__
    print(f"envmap: error: {msg}", file=sys.stderr)


def run() -> None:  # console-script entry point (and ``python -m envmap``)
    _end(main())


def _end(code: int) -> None:
    """End the process with ``code``, without the interpreter's teardown when nothing is
    left to wait for.

    A command returns once every output is written, renamed into place and closed; what
    the teardown would still do is free memory and unload modules (OpenCV,
    OpenImageIO, OpenEXR and their thread pools), 13–37 ms of a 0.6 s ``convert``
    (BENCHMARKS.md "Whole processes").  So the buffered streams are flushed and the
    process ends there (``os._exit``).  A process that has started others (``batch``'s
    worker pool: :mod:`multiprocessing` loaded) exits the usual way, which stops them,
    and so does one under a profiler or a tracer (``python -m cProfile``, coverage),
    which report at exit.
    """
    if "multiprocessing" in sys.modules or sys.getprofile() or sys.gettrace():
        sys.exit(code)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken pipe: nothing more to say
            pass
    os._exit(code)
