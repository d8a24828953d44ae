"""Atomic writes and the checks made before writing.

Every write goes to a temporary file beside its output (same extension, so that codecs
that pick the format from the name still work), and only when every file of a write
(the six faces of a cube map, a sidecar) is complete are all of them moved into place
with ``os.replace``; when anything fails, every temporary file is removed and nothing is
replaced.  Inputs are never overwritten, existing outputs only with ``force=True``.

Room is checked before anything is written: a job may carry ``size_bound`` (an upper
bound of the bytes it writes, :func:`size_bounded`); the write is refused, with a
one-line error, when a bound exceeds the process's file-size limit (``RLIMIT_FSIZE``,
``ulimit -f``) or the bounds together exceed the free space of the output folder.  Some
codecs never return from a write that fails half way (OpenImageIO's ``write_image``
deadlocks on a full disk; libjpeg calls ``exit()``), so these checks come first; the
errors of the write itself (ENOSPC, EDQUOT, EFBIG, EIO) still become the same error.

Temporary names are recognisable and say who owns them:
``.NAME.envmap-tmp-PID-XXXXXXXX[.ext]`` (files and folders).  Before writing into a
folder, :func:`remove_stale_temporaries` deletes the temporaries there whose process
is gone (a write killed with ``kill -9``); nothing else is ever touched.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
from collections.abc import Callable, Iterable

from ..errors import EnvmapError, OutputFileError

#: marker of envmap's temporary names: ``.NAME.envmap-tmp-PID-XXXXXXXX[.ext]``
TEMP_MARK = "envmap-tmp"
_TEMP_RE = re.compile(r"^\..+\." + TEMP_MARK + r"-(\d+)-[0-9a-f]{8}(\.[A-Za-z0-9]+)?$")
#: slack added to every size bound: file headers, attributes, allocation granularity
SIZE_SLACK = 64 * 1024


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


def temp_name(path: str) -> str:
    """A fresh temporary name beside ``path``: ``.NAME.envmap-tmp-PID-XXXXXXXX[.ext]``
    (same extension as ``path``; nothing is created)."""
    d = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path.rstrip(os.sep)) or "out")
    return os.path.join(d, f".{stem}.{TEMP_MARK}-{os.getpid()}-{secrets.token_hex(4)}{ext}")


def _temp_path(path: str) -> str:
    """Create an empty, unique temporary file beside ``path`` with the same extension."""
    d = os.path.dirname(os.path.abspath(path))
    for _ in range(100):
        tmp = temp_name(path)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        except OSError as e:
            raise OutputFileError(
                f"{path}: cannot create a file in {d}: {_one_line(e.strerror or e)}"
            ) from None
        os.close(fd)
        return tmp
    raise OutputFileError(f"{path}: cannot create a temporary file in {d}")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: someone else's live process
        return True
    try:  # a killed process nobody has reaped yet (a zombie) is gone too
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[-1].split()[0] != b"Z"
    except (OSError, IndexError):
        return True


def remove_stale_temporaries(folder: str) -> int:
    """Delete envmap's temporary files and folders in ``folder`` whose process is gone.

    Only names ``.NAME.envmap-tmp-PID-XXXXXXXX[.ext]`` whose ``PID`` is not a live
    process (or a zombie) are removed; every other entry is left alone.  Returns how
    many were removed (0 when the folder cannot be listed).
    """
    n = 0
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder or "."):
            m = _TEMP_RE.match(entry.name)
            if m is None or _pid_alive(int(m.group(1))):
                continue
            remove_entry(entry)
            n += 1
    return n


def remove_entry(entry: os.DirEntry) -> None:
    """Delete one directory entry: a folder with its contents, else the file or link
    (errors ignored: what cannot be removed stays)."""
    if entry.is_dir(follow_symlinks=False):
        shutil.rmtree(entry.path, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            os.unlink(entry.path)


def size_bounded(write: Callable[[str], None], nbytes: int) -> Callable[[str], None]:
    """``write`` with ``size_bound = nbytes + SIZE_SLACK`` attached (an upper bound of
    the bytes it writes, checked by :func:`_write_atomically` before writing)."""
    write.size_bound = int(nbytes) + SIZE_SLACK  # type: ignore[attr-defined]
    return write


def _file_size_limit() -> int | None:
    """The soft ``RLIMIT_FSIZE`` in bytes, ``None`` when unlimited (or not POSIX)."""
    try:
        import resource
    except ImportError:  # pragma: no cover - Windows
        return None
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    return None if soft == resource.RLIM_INFINITY else int(soft)


def _free_bytes(folder: str) -> int | None:
    """Bytes an unprivileged write can still use in ``folder`` (``None``: unknown)."""
    try:
        st = os.statvfs(folder)
    except (OSError, AttributeError):
        return None
    return int(st.f_bavail) * int(st.f_frsize)


def _check_room(jobs: list[tuple[str, Callable[[str], None]]], per_file: bool = True) -> None:
    """Refuse writes whose size bounds exceed the file-size limit or the free space
    (``per_file=False``: a bound covers several files; free space only)."""
    limit = _file_size_limit() if per_file else None
    need: dict[str, tuple[int, str]] = {}
    for final, write in jobs:
        bound = getattr(write, "size_bound", None)
        if bound is None:
            continue
        if limit is not None and bound > limit:
            raise OutputFileError(
                f"{final}: cannot write: it may need up to {bound} bytes, over the file-size "
                f"limit of {limit} bytes (ulimit -f)"
            )
        d = os.path.dirname(os.path.abspath(final))
        total, _ = need.get(d, (0, final))
        need[d] = (total + bound, final)
    for d, (total, final) in need.items():
        free = _free_bytes(d)
        if free is not None and total > free:
            raise OutputFileError(
                f"{final}: cannot write: no space left on the device of {d} (needs up to "
                f"{total} bytes, {free} free)"
            )


_SPACE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO}


def _reason(e: BaseException, tmp: str, final: str) -> str:
    if isinstance(e, OSError) and e.errno in _SPACE_ERRNOS:
        return e.strerror or os.strerror(e.errno)
    return _one_line(e).replace(tmp, final) if tmp else _one_line(e)


def _write_atomically(jobs: list[tuple[str, Callable[[str], None]]]) -> None:
    """Run ``write(tmp)`` for every ``(final path, write)``, then move all into place.

    Stale temporaries of dead processes in the output folders are removed first, and
    the room for the jobs' ``size_bound`` is checked (:func:`_check_room`).  On any
    failure every temporary file is removed and nothing is replaced.
    """
    for d in dict.fromkeys(os.path.dirname(os.path.abspath(f)) for f, _ in jobs):
        remove_stale_temporaries(d)
    _check_room(jobs)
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
        raise OutputFileError(f"{final}: cannot write: {_reason(e, tmp, final)}") from e


def _text_job(text: str):
    data = text.encode("utf-8")

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:  # close() raises ENOSPC/EDQUOT of buffered data
            f.write(data)

    return size_bounded(write, len(data))


def _check_folder_target(
    folder: str, force: bool, inputs: Iterable[str], owns: Callable[[str], bool], marker: str
) -> None:
    """Checks before (re)writing the folder output ``folder`` as a unit.

    The parent must exist (it is never created); no input may lie inside ``folder``;
    an existing ``folder`` must be a real folder holding only names ``owns`` accepts
    (files of an earlier output, never anything else) and, if it holds ``marker``
    (a complete earlier output), may be replaced only with ``force``.
    """
    parent = os.path.dirname(os.path.abspath(folder.rstrip(os.sep) or folder))
    if not os.path.isdir(parent):
        raise OutputFileError(f"{folder}: directory {parent} does not exist")
    real = os.path.realpath(folder)
    for inp in inputs:
        ri = os.path.realpath(os.fspath(inp))
        if ri == real or ri.startswith(real.rstrip(os.sep) + os.sep):
            raise OutputFileError(f"{folder}: refusing to replace the folder of the input {inp}")
    if not os.path.lexists(folder):
        return
    if os.path.islink(folder) or not os.path.isdir(folder):
        raise OutputFileError(f"{folder}: exists and is not a folder")
    try:
        names = os.listdir(folder)
    except OSError as e:
        raise OutputFileError(f"{folder}: cannot list: {_one_line(e.strerror or e)}") from None
    for inp in inputs:  # hard links to an input inside the folder
        for n in names:
            if _same_file(os.path.join(folder, n), os.fspath(inp)):
                raise OutputFileError(f"{folder}: refusing to replace the input file {inp}")
    foreign = sorted(n for n in names if not owns(n))
    if foreign:
        shown = ", ".join(foreign[:3]) + (" …" if len(foreign) > 3 else "")
        raise OutputFileError(
            f"{folder}: holds files that are not part of this output ({shown}); "
            "choose a new or empty folder"
        )
    if marker in names and not force:
        raise OutputFileError(f"{folder} exists; use --force (force=True) to overwrite it")


def _write_folder_atomically(
    folder: str,
    fill: Callable[[str], list[str]],
    *,
    force: bool,
    inputs: Iterable[str] = (),
    owns: Callable[[str], bool],
    marker: str,
    nbytes: int | None = None,
) -> list[str]:
    """Write a folder output as a unit: ``fill(tmp)`` writes every file into a fresh
    temporary sibling folder (``.NAME.envmap-tmp-PID-XXXXXXXX``) and returns their
    paths; the finished folder is then renamed to ``folder``.  An existing ``folder``
    (:func:`_check_folder_target`) is first renamed aside and removed after, so a
    reader sees the old output, briefly none, or the new one — never a mix or a part.

    Returns the files' final paths.  On any failure the temporary folder is removed
    and ``folder`` is left as it was.
    """
    folder = os.fspath(folder)
    inputs = [os.fspath(x) for x in inputs]
    _check_folder_target(folder, force, inputs, owns, marker)
    final = os.path.abspath(folder.rstrip(os.sep) or folder)
    parent = os.path.dirname(final)
    remove_stale_temporaries(parent)
    if nbytes is not None:
        # the files inside check the file-size limit one by one when written
        room = [(final, size_bounded(lambda _: None, nbytes))]  # the parent's free space
        _check_room(room, per_file=False)
    tmp = temp_name(final)
    try:
        os.mkdir(tmp)
    except OSError as e:
        raise OutputFileError(
            f"{folder}: cannot create a folder in {parent}: {_one_line(e.strerror or e)}"
        ) from None
    old = None
    try:
        files = fill(tmp)
        if os.path.lexists(final):
            old = temp_name(final)
            os.rename(final, old)
        os.rename(tmp, final)
    except BaseException as e:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not os.path.lexists(final):
            with contextlib.suppress(OSError):
                os.rename(old, final)
        if isinstance(e, EnvmapError) and str(e).count(tmp):  # name the final folder
            raise type(e)(str(e).replace(tmp, final)) from e
        if isinstance(e, EnvmapError) or not isinstance(e, Exception):
            raise
        raise OutputFileError(f"{folder}: cannot write: {_reason(e, tmp, final)}") from e
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return [os.path.join(folder, os.path.relpath(f, tmp)) for f in files]
