"""Exception hierarchy of envmap.

Every error envmap raises on purpose derives from :class:`EnvmapError`, and also from
the built-in exception a caller would expect (``ValueError``, ``KeyError`` …), so generic
``except ValueError`` code keeps working.  The CLI maps :class:`InputFileError` and
:class:`OutputFileError` (a bad file, a failed write) to exit code 1, and
:class:`UsageError` (and every other ``EnvmapError``) to exit code 2.
"""

from __future__ import annotations


class EnvmapError(Exception):
    """Base class of all envmap errors."""


class UsageError(EnvmapError, ValueError):
    """Bad arguments: an unknown name, a bad size, an option that does not apply."""


class UnknownNameError(UsageError, KeyError):
    """A name not found in a registry (the message lists valid names)."""

    def __str__(self) -> str:  # KeyError would otherwise repr() the message
        return str(self.args[0]) if self.args else ""


class InputFileError(EnvmapError, OSError):
    """An input file that cannot be read or is not what was asked for (exit code 1)."""


class OutputFileError(EnvmapError, OSError):
    """An output that cannot be written, or would overwrite something it must not
    (exit code 1)."""
