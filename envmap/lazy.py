"""Packages whose exported names load on first use (PEP 562 module ``__getattr__``).

A package that re-exports its submodules' names imports every submodule when it is
imported; one whose commands need only one of them (``envmap sh`` needs
``envmap.prefilter.sh``, every command's memory check ``envmap.batch.footprint``)
declares them here instead, and each submodule loads when a name of it is first read
(issue 18; ``tests/test_lazy_imports.py``).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[dict[str, str], Callable[[str], Any], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package`` (its ``__name__``).

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : mapping
        Submodule (relative name) → its exported names, separated by spaces.

    Returns
    -------
    (lazy, __getattr__, __dir__)
        ``lazy``: exported name → submodule.  ``__getattr__(name)`` imports the
        submodule of an exported name and keeps the value in the package (later reads
        are plain attribute reads); a submodule's own name imports it; anything else is
        an ``AttributeError``.  ``__dir__`` lists the package's names and the exports.
    """
    lazy = {name: mod for mod, names in exports.items() for name in names.split()}

    def __getattr__(name: str) -> Any:  # noqa: N807 (the module hook's name)
        mod = lazy.get(name)
        if mod is not None:
            value = getattr(importlib.import_module(f"{package}.{mod}"), name)
            setattr(sys.modules[package], name, value)
            return value
        if not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}"):
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:  # noqa: N807
        return sorted(set(vars(sys.modules[package])) | set(lazy))

    return lazy, __getattr__, __dir__
