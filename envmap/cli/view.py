"""``envmap view PATH... [--port P] [--no-browser]``: look at probes, chains and shading
scenes in the browser (envmap/view/, docs/view.md)."""

from __future__ import annotations

import argparse
import os
import sys

HELP = "view probes, mip chains and shading scenes in the browser (a local, offline page)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "paths",
        nargs="+",
        metavar="PATH",
        help="a probe (any projection/format envmap reads), a mip chain (folder or "
        "mip-mapped EXR) or a shading scene (.toml/.json)",
    )
    p.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: a free one)")
    p.add_argument("--no-browser", action="store_true", help="print the URL only")


def _stop(signum: int, frame: object) -> None:
    """SIGTERM stops the server as Ctrl-C does."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from ..errors import InputFileError, UsageError
    from ..view.items import path_exists
    from ..view.server import Viewer, make_server

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be in 0..65535, got {args.port}")
    missing = [p for p in args.paths if not path_exists(p)]
    if missing:
        raise InputFileError(f"{missing[0]}: no such file or folder")
    viewer = Viewer(args.paths)
    try:
        server = make_server(viewer, args.port)
    except OSError as e:
        raise UsageError(f"--port {args.port}: cannot listen on 127.0.0.1 ({e.strerror})") from e
    url = f"http://127.0.0.1:{server.server_address[1]}/"
    import signal  # not needed by envmap --help, which imports every command module

    signal.signal(signal.SIGTERM, _stop)
    try:  # from here on Ctrl-C stops cleanly
        viewer.preload()
        print(f"envmap view: {url}  (Ctrl-C stops)", flush=True)
        if not args.no_browser:
            import webbrowser

            webbrowser.open(url)
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        print("envmap view: stopping (the files being read are finished first)", file=sys.stderr)
    finally:
        try:
            server.server_close()
            viewer.stop()
        except KeyboardInterrupt:  # a second Ctrl-C: leave at once, without a traceback
            os._exit(130)
    print("envmap view: stopped", file=sys.stderr)
    return 0
