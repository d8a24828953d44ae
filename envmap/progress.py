"""Progress bars for long work, shown only when stdout is a terminal.

One wrapper around :mod:`tqdm` so every command (prefilter levels, batch files, bracket
merging, ball unwrapping) reports progress the same way: a bar with rate and ETA on an
interactive terminal, nothing at all when the output is piped, redirected or captured by
tests (so logs and JSON reports stay clean).  The environment variable
``ENVMAP_PROGRESS`` overrides that choice for every bar: ``1`` draws the bars (to a pipe
too, e.g. in tests), ``0`` hides them on a terminal.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = ["progress", "progress_enabled", "progress_forced"]

#: environment variable forcing every bar on (``1``) or off (``0``)
ENV = "ENVMAP_PROGRESS"


def progress_forced() -> bool | None:
    """``True`` / ``False`` when :data:`ENV` forces the bars on / off, else ``None``."""
    v = os.environ.get(ENV, "").strip().lower()
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("0", "false", "no", "off"):
        return False
    return None


def progress_enabled(stream: Any = None) -> bool:
    """True when :data:`ENV` forces the bars on, or (unforced) when ``stream`` (default
    ``sys.stdout``) is an interactive terminal."""
    forced = progress_forced()
    if forced is not None:
        return forced
    stream = sys.stdout if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # closed or replaced streams
        return False


def progress(
    iterable: Iterable[T] | None = None,
    *,
    total: int | None = None,
    desc: str = "",
    unit: str = "it",
    enabled: bool | None = None,
) -> Iterator[T] | Any:
    """Wrap ``iterable`` (or make a manual bar with ``total``) in a progress bar.

    Parameters
    ----------
    iterable : iterable, optional
        What to iterate; without it the returned bar is updated by hand
        (``bar.update(n)``) and must be closed (use it as a context manager).
    total : int, optional
        Number of steps (default ``len(iterable)`` where defined).
    desc, unit : str
        Label and unit shown on the bar.
    enabled : bool, optional
        Force the bar on or off; default :func:`progress_enabled`.

    Returns
    -------
    tqdm.tqdm or _Off
        Iterable (and context manager), drawn on stderr so stdout stays parseable.  A
        disabled bar is a stand-in with the same ``update`` / ``set_description`` /
        ``set_postfix`` / ``close`` calls, doing nothing (and tqdm, ~0.1 s to import,
        is not imported for it).
    """
    on = progress_enabled() if enabled is None else bool(enabled)
    if not on:
        return _Off(iterable)
    from tqdm import tqdm  # leaf import: keeps ``import envmap`` fast

    return tqdm(
        iterable,
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        dynamic_ncols=True,
        leave=False,
    )


class _Off:
    """A progress bar that is not shown: iterates ``iterable`` unchanged, ignores the
    rest."""

    def __init__(self, iterable: Iterable | None) -> None:
        self._it = iterable

    def __iter__(self) -> Iterator:
        return iter(self._it if self._it is not None else ())

    def __enter__(self) -> _Off:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def update(self, n: float = 1) -> None:
        return None

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None:
        return None

    def set_postfix(self, *args: Any, **kwargs: Any) -> None:
        return None

    def close(self) -> None:
        return None
