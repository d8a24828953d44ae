"""Atomic writes and the checks made before writing.

Every write goes to a temporary file beside its output (same extension, so that codecs
that pick the format from the name still work), and only when every file of a write
(the six faces of a cube map, a sidecar) is complete are all of them moved into place
with ``os.replace``; when anything fails, every temporary file is removed and nothing is
replaced.  Inputs are never overwritten, existing outputs only with ``force=True``.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Callable, Iterable

from ..errors import EnvmapError, OutputFileError


def _one_line(msg: object) -> str:
    return " ".join(str(msg).split()) or "unknown error"


def _same_file(a: str, b: str) -> bool:
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _check_target(path: str, force: bool, inputs: Iterable[str], what: str = "output") -> None:
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise OutputFileError(f"{path}: directory {d} does not exist")
    for inp in inputs:
        if _same_file(path, os.fspath(inp)):
            raise OutputFileError(f"{path}: refusing to overwrite the input file {inp}")
    if os.path.isdir(path):
        raise OutputFileError(f"{path}: is a directory")
    if what == "output" and os.path.lexists(path) and not force:
        raise OutputFileError(f"{path} exists; use --force (force=True) to overwrite it")


def _temp_path(path: str) -> str:
    """Create an empty, unique temporary file beside ``path`` with the same extension."""
    d = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path))
    for _ in range(100):
        tmp = os.path.join(d, f".{stem}.tmp-{secrets.token_hex(4)}{ext}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise OutputFileError(f"{path}: cannot create a temporary file in {d}")


def _write_atomically(jobs: list[tuple[str, Callable[[str], None]]]) -> None:
    """Run ``write(tmp)`` for every ``(final path, write)``, then move all into place.

    On any failure every temporary file is removed and nothing is replaced.
    """
    temps: list[tuple[str, str]] = []
    final, tmp = (jobs[0][0] if jobs else ""), ""
    try:
        for final, write in jobs:
            tmp = _temp_path(final)
            temps.append((tmp, final))
            write(tmp)
        for tmp, final in temps:
            os.replace(tmp, final)
    except BaseException as e:
        for t, _ in temps:
            with contextlib.suppress(OSError):
                os.unlink(t)
        if isinstance(e, EnvmapError) or not isinstance(e, Exception):
            raise
        reason = _one_line(e).replace(tmp, final) if tmp else _one_line(e)
        raise OutputFileError(f"{final}: cannot write: {reason}") from e


def _text_job(text: str):
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)

    return write
