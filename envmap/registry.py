"""Name → object registries (projections, filters, conventions, layouts …).

Names coming from the CLI or a configuration file are resolved only here; code never
dispatches with ``if name == ...`` chains (DESIGN.md §5.3).
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from .errors import UnknownNameError

T = TypeVar("T")


class Registry(Generic[T]):
    """An ordered mapping from canonical names (plus aliases) to objects.

    Parameters
    ----------
    kind : str
        What the registry holds, used in error messages ("projection", "filter" …).
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, T] = {}
        self._aliases: dict[str, str] = {}

    def add(self, name: str, obj: T, *aliases: str) -> T:
        """Register ``obj`` under ``name`` and ``aliases``; returns ``obj``."""
        key = self._norm(name)
        if key in self._items or key in self._aliases:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._items[key] = obj
        for alias in aliases:
            self._aliases[self._norm(alias)] = key
        return obj

    def register(self, name: str, *aliases: str) -> Callable[[T], T]:
        """Decorator form of :meth:`add`."""

        def deco(obj: T) -> T:
            return self.add(name, obj, *aliases)

        return deco

    @staticmethod
    def _norm(name: str) -> str:
        return name.strip().lower().replace("-", "_")

    def canonical(self, name: str) -> str:
        """The canonical name for ``name`` or an alias of it."""
        key = self._norm(name)
        key = self._aliases.get(key, key)
        if key not in self._items:
            choices = self.names()
            close = difflib.get_close_matches(key, choices + list(self._aliases), n=1)
            hint = f"; did you mean {self._aliases.get(close[0], close[0])!r}?" if close else ""
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}{hint} (valid: {', '.join(choices)})"
            )
        return key

    def get(self, name: str) -> T:
        """The object registered as ``name`` (or an alias).

        Raises
        ------
        UnknownNameError
            With the valid names and the closest match.
        """
        return self._items[self.canonical(name)]

    def names(self) -> list[str]:
        """Canonical names in registration order."""
        return list(self._items)

    def __contains__(self, name: object) -> bool:
        if not isinstance(name, str):
            return False
        key = self._norm(name)
        return key in self._items or key in self._aliases

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def items(self) -> list[tuple[str, T]]:
        return list(self._items.items())

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        """``Registry('filter': area, nearest, …)``: the kind and canonical names."""
        return f"Registry({self.kind!r}: {', '.join(self._items)})"
