"""The batch manifest: what makes an output "complete and up to date", and the lock.

The manifest is a folder ``DIR/.envmap-batch/`` with one JSON record per job, named
after the job's primary output (``records/NAME.json``), written atomically by the worker
*after* every output of the job is in place.  A record holds:

* ``input``: the input path; ``input_sha256``: SHA-256 of the input's bytes;
* ``key``: SHA-256 of the canonical JSON of the step name, its resolved options, the read
  options and envmap's version (:func:`params_key`);
* ``outputs``: every file written, relative to ``DIR``, with its size and SHA-256.

A job is skipped when its record exists, the input hash and key match, and every listed
output exists with the recorded size and hash.  Anything else (no record, other input
bytes, other options, a missing, truncated or edited output) reruns the job.  Because
records are per job and written last, a batch killed at any moment (including the parent
process) loses at most the jobs in flight; the next run redoes exactly those.

One batch at a time may write to a ``DIR``: :func:`lock` takes an exclusive
``fcntl.flock`` on ``DIR/.envmap-batch/lock`` (released by the kernel if the process
dies), and only then are temporary files of an interrupted run removed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterator, Mapping
from typing import Any

from ..errors import InputFileError, OutputFileError

__all__ = ["MANIFEST_DIR", "file_sha256", "is_up_to_date", "lock", "params_key", "write_record"]

MANIFEST_DIR = ".envmap-batch"
RECORD_VERSION = 1
_CHUNK = 1 << 20


def file_sha256(path: str) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB chunks.

    Raises
    ------
    InputFileError
        Missing, not a regular file, or unreadable (one line naming it).
    """
    if not os.path.exists(path):
        raise InputFileError(f"{path}: no such file")
    if not os.path.isfile(path):
        raise InputFileError(f"{path}: not a regular file")
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while chunk := f.read(_CHUNK):
                h.update(chunk)
    except OSError as e:
        raise InputFileError(f"{path}: cannot read: {e.strerror or e}") from None
    return h.hexdigest()


def params_key(step: str, options: Mapping[str, Any], read: Mapping[str, Any]) -> str:
    """Hash of everything that decides a job's outputs besides the input bytes."""
    from .. import __version__

    doc = {"step": step, "options": dict(options), "read": dict(read), "envmap": __version__}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def record_path(out_dir: str, name: str) -> str:
    return os.path.join(out_dir, MANIFEST_DIR, "records", name + ".json")


def read_record(out_dir: str, name: str) -> dict[str, Any] | None:
    try:
        with open(record_path(out_dir, name), encoding="utf-8") as f:
            rec = json.load(f)
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and rec.get("version") == RECORD_VERSION else None


def is_up_to_date(out_dir: str, name: str, input_sha: str, key: str) -> list[str] | None:
    """The outputs (absolute paths) of an up-to-date job, else ``None``."""
    rec = read_record(out_dir, name)
    if rec is None or rec.get("input_sha256") != input_sha or rec.get("key") != key:
        return None
    outs = []
    try:
        for o in rec["outputs"]:
            p = os.path.join(out_dir, o["path"])
            if not os.path.isfile(p) or os.path.getsize(p) != o["size"]:
                return None
            if file_sha256(p) != o["sha256"]:
                return None
            outs.append(p)
    except (KeyError, TypeError, InputFileError, OSError):
        return None
    return outs or None


def write_record(
    out_dir: str, name: str, input_path: str, input_sha: str, key: str, outputs: list[str]
) -> None:
    """Atomically write the record of a finished job (after its outputs exist)."""
    from ..hdr.atomic import _text_job, _write_atomically

    entries = []
    for p in outputs:
        entries.append(
            {
                "path": os.path.relpath(p, out_dir),
                "size": os.path.getsize(p),
                "sha256": file_sha256(p),
            }
        )
    rec = {
        "version": RECORD_VERSION,
        "input": input_path,
        "input_sha256": input_sha,
        "key": key,
        "outputs": entries,
    }
    path = record_path(out_dir, name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    _write_atomically([(path, _text_job(json.dumps(rec, indent=1, sort_keys=True) + "\n"))])


@contextlib.contextmanager
def lock(out_dir: str) -> Iterator[None]:
    """Hold the exclusive lock of ``out_dir`` for the duration of a batch.

    Raises
    ------
    OutputFileError
        Another batch holds it, or the folder cannot be created.
    """
    import fcntl

    d = os.path.join(out_dir, MANIFEST_DIR)
    try:
        os.makedirs(os.path.join(d, "records"), exist_ok=True)
        fd = os.open(os.path.join(d, "lock"), os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as e:
        what = "write into" if os.path.isdir(out_dir) else "create"
        reason = e.strerror or e
        raise OutputFileError(f"{out_dir}: cannot {what} the output folder: {reason}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise OutputFileError(
                f"{out_dir}: another envmap batch is writing to this folder"
            ) from None
        yield
    finally:
        os.close(fd)
