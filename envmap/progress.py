"""Progress bars for long work, shown only when stdout is a terminal.

One wrapper around :mod:`tqdm` so every command (prefilter levels, batch files, bracket
merging, ball unwrapping) reports progress the same way: a bar with rate and ETA on an
interactive terminal, nothing at all when the output is piped, redirected or captured by
tests (so logs and JSON reports stay clean).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")

__all__ = ["progress", "progress_enabled"]


def progress_enabled(stream: Any = None) -> bool:
    """True when ``stream`` (default ``sys.stdout``) is an interactive terminal."""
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
    tqdm.tqdm
        Iterable (and context manager); a disabled bar costs one attribute check per
        step.  The bar is drawn on stderr so stdout stays parseable.
    """
    from tqdm import tqdm  # leaf import: keeps ``import envmap`` fast

    on = progress_enabled() if enabled is None else bool(enabled)
    return tqdm(
        iterable,
        total=total,
        desc=desc,
        unit=unit,
        disable=not on,
        file=sys.stderr,
        dynamic_ncols=True,
        leave=False,
    )
