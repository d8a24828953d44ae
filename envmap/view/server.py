"""The ``envmap view`` HTTP server: 127.0.0.1 only, the page from ``static/`` and JSON /
float16 endpoints (:data:`ENDPOINTS`) computed by :mod:`envmap.view.payloads` for the
items of :mod:`envmap.view.items`.

Every request names its file with ``path=``: one of the PATHs given on the command line
(as given, or any spelling that resolves to it), or a file inside a given folder.
Anything else is refused with 403 before the file system is touched beyond resolving
the name; a missing file is 404, an unreadable one 422, a bad parameter 400.  Errors are
one line of JSON ``{"error": "..."}``, never a traceback.  Static files are served only
from the fixed list :data:`STATIC_FILES` (no path from the request reaches the disk).
"""

from __future__ import annotations

import json
import logging
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from ..errors import EnvmapError, InputFileError, UsageError
from ..registry import Registry
from . import items as it
from . import payloads as pl

log = logging.getLogger("envmap")

#: the page's files: URL path → (package file, content type)
STATIC_FILES = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
    "/viewer.css": ("viewer.css", "text/css; charset=utf-8"),
}


class HttpError(Exception):
    """An error answered with ``status`` and a one-line message."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Reply:
    status: int
    content_type: str
    body: bytes


def json_reply(obj: Any, status: int = 200) -> Reply:
    return Reply(status, "application/json", json.dumps(obj, allow_nan=False).encode("utf-8"))


class Viewer:
    """The server's state: the allowed roots and the items loaded so far (by resolved
    path; a failed load is remembered with its message).  Each path is loaded once,
    under its own lock, so a page's parallel requests wait for one load."""

    def __init__(self, paths: Sequence[str]) -> None:
        self.given = [str(p) for p in paths]
        self.roots = [Path(p).resolve() for p in self.given]
        self._items: dict[Path, it.Item | str] = {}
        self._locks: dict[Path, threading.Lock] = {}
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._preload: threading.Thread | None = None

    def resolve(self, name: str | None) -> Path:
        """The allowed file for request parameter ``name`` (403 / 404 otherwise): a
        given PATH (a cube-face pattern only as given) or a file inside a given folder."""
        if not name:
            raise HttpError(400, "missing path= parameter")
        real = Path(name).resolve()
        if real not in self.roots and not any(
            r.is_dir() and real.is_relative_to(r) and not it.is_pattern(str(real))
            for r in self.roots
        ):
            raise HttpError(403, f"{name}: not one of the viewed paths")
        if not it.path_exists(str(real)):
            raise HttpError(404, f"{name}: no such file or folder")
        return real

    def item(self, name: str | None) -> it.Item:
        real = self.resolve(name)
        with self._lock:
            lock = self._locks.setdefault(real, threading.Lock())
        with lock:
            got = self._items.get(real)
            if got is None:
                try:
                    got = it.load_item(str(real))
                except InputFileError as e:
                    got = " ".join(str(e).split())
                self._items[real] = got
        if isinstance(got, str):
            raise HttpError(422, got)
        return got

    def preload(self) -> threading.Thread:
        """Load every given PATH in a background thread while the browser starts;
        errors are kept for the page.  :meth:`stop` ends it after the current file."""

        def work() -> None:
            for name in self.given:
                if self._stopping.is_set():
                    return
                try:
                    self.item(name)
                except Exception:  # shown when the page asks for it
                    log.debug("view: preloading %s failed", name, exc_info=True)

        self._preload = threading.Thread(target=work, name="envmap-view-preload")
        self._preload.start()
        return self._preload

    def stop(self) -> None:
        """Stop preloading and wait for the file being loaded: a thread still inside a
        native reader when the interpreter exits aborts the process."""
        self._stopping.set()
        if self._preload is not None:
            self._preload.join()


# ---- endpoints: name → handler(viewer, query) -> Reply ---------------------------------
Query = dict[str, str]
ENDPOINTS: Registry[Callable[[Viewer, Query], Reply]] = Registry("endpoint")


def _number(q: Query, key: str, kind: type, default: float | None = None) -> Any:
    """Parameter ``key`` as ``kind`` (``int`` or ``float``, finite), or ``default``."""
    v = q.get(key)
    if v is None or v == "":
        if default is None:
            raise HttpError(400, f"missing {key}= parameter")
        return kind(default)
    try:
        x = kind(v)
    except ValueError:
        raise HttpError(400, f"{key}= must be a{'n integer' if kind is int else ' number'}, "
                             f"got {v!r}") from None  # fmt: skip
    if not math.isfinite(x):
        raise HttpError(400, f"{key}= must be finite, got {v!r}")
    return x


def _int(q: Query, key: str, default: int | None = None) -> int:
    return _number(q, key, int, default)


def _float(q: Query, key: str, default: float | None = None) -> float:
    return _number(q, key, float, default)


def _blob(data: bytes) -> Reply:
    return Reply(200, "application/octet-stream", data)


def _items(v: Viewer, q: Query) -> Reply:
    from .. import projections
    from ..hdr.tonemap import TONEMAPS

    return json_reply({
        "paths": v.given,
        "projections": projections.names(),
        "tonemaps": TONEMAPS.names(),
    })  # fmt: skip


def _info(v: Viewer, q: Query) -> Reply:
    item = v.item(q.get("path"))
    info = item.info()
    info["path"] = q["path"]
    return json_reply(info)


ENDPOINTS.add("items", _items)
ENDPOINTS.add("info", _info)
ENDPOINTS.add("stats", lambda v, q: json_reply(v.item(q.get("path")).statistics()))
ENDPOINTS.add(
    "panorama", lambda v, q: _blob(pl.panorama(v.item(q.get("path")), _int(q, "level", 0)))
)
ENDPOINTS.add(
    "flat",
    lambda v, q: _blob(
        pl.flat(v.item(q.get("path")), q.get("view"), _int(q, "level", 0), q.get("layer"))
    ),
)
ENDPOINTS.add(
    "texel",
    lambda v, q: json_reply(
        pl.texel(
            v.item(q.get("path")),
            q.get("view"),
            _int(q, "x"),
            _int(q, "y"),
            _int(q, "level", 0),
            q.get("layer"),
        )
    ),
)
ENDPOINTS.add(
    "sphere", lambda v, q: _blob(pl.chain_sphere(v.item(q.get("path")), _float(q, "value")))
)
ENDPOINTS.add("irradiance", lambda v, q: _blob(pl.irradiance_sphere(v.item(q.get("path")))))
ENDPOINTS.add(
    "thumb",
    lambda v, q: Reply(
        200,
        "image/png",
        pl.thumbnail(
            v.item(q.get("path")),
            _int(q, "level", 0),
            _float(q, "exposure", 0.0),
            q.get("tonemap") or "filmic",
        ),
    ),
)


def _static(name: str) -> bytes:
    return resources.files(__package__).joinpath("static", name).read_bytes()


def answer(viewer: Viewer, url: str) -> Reply:
    """The reply to ``GET url`` (never raises)."""
    parts = urlsplit(url)
    try:
        if parts.path == "/favicon.ico":
            return Reply(204, "image/x-icon", b"")
        if parts.path in STATIC_FILES:
            name, ctype = STATIC_FILES[parts.path]
            return Reply(200, ctype, _static(name))
        if not parts.path.startswith("/api/"):
            raise HttpError(404, f"{parts.path}: not found")
        name = parts.path[len("/api/") :]
        if name not in ENDPOINTS.names():
            raise HttpError(404, f"{parts.path}: no such endpoint")
        query = {k: vals[-1] for k, vals in parse_qs(parts.query).items()}
        return ENDPOINTS.get(name)(viewer, query)
    except HttpError as e:
        return json_reply({"error": str(e)}, e.status)
    except InputFileError as e:
        return json_reply({"error": " ".join(str(e).split())}, 422)
    except (UsageError, EnvmapError, ValueError) as e:
        return json_reply({"error": " ".join(str(e).split())}, 400)
    except Exception as e:  # never a traceback to the page
        log.debug("view: %s failed", url, exc_info=True)
        return json_reply({"error": f"internal error: {type(e).__name__}: {e}"}, 500)


def make_server(viewer: Viewer, port: int = 0) -> ThreadingHTTPServer:
    """A threading HTTP server for ``viewer`` on 127.0.0.1:``port`` (0: a free port)."""

    class Handler(BaseHTTPRequestHandler):
        server_version = "envmap-view"

        def do_GET(self) -> None:  # noqa: N802 (http.server's name)
            reply = answer(viewer, self.path)
            try:
                self.send_response(reply.status)
                self.send_header("Content-Type", reply.content_type)
                self.send_header("Content-Length", str(len(reply.body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(reply.body)
            except (BrokenPipeError, ConnectionResetError):  # the page went away
                pass

        def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
            log.info("view: " + format, *args)

    server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
    # not daemon threads: server_close() waits for the requests in flight, so that no
    # thread is inside native code when the interpreter exits (that aborts the process)
    server.daemon_threads = False
    return server
