"""What the CLI's help lists from the library's registries, without importing them.

``envmap --help`` and ``envmap CMD --help`` name the projections, filters, lobes … of
registries whose modules import numpy and the algorithms (0.1–0.4 s of CPU here, more
than the rest of the start-up: issue 18).  The help is built from a snapshot of their
names (:data:`envmap.cli._names_snapshot.SNAPSHOT`); an option's value is resolved by
the registry itself, imported when the option is parsed (:class:`LazyRegistry`).
``tests/test_lazy_imports.py`` checks that the snapshot equals the live registries;
``python -m envmap.cli.names`` rewrites it after a registry changes.
"""

from __future__ import annotations

import importlib
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

#: the library values the CLI's help shows: ``"module:attribute"`` of a
#: :class:`~envmap.registry.Registry` (its kind and canonical names are kept, and for
#: :data:`DESCRIBED` the entries' ``description``) or of a string constant (kept as it
#: is); registries of modules that import no numpy (``envmap.batch.steps``) are used
#: directly
KEYS = (
    "envmap.projections:PROJECTIONS",
    "envmap.sampling.filters:FILTERS",
    "envmap.conventions:CONVENTIONS",
    "envmap.layouts:LAYOUTS",
    "envmap.hdr.policy:NONFINITE_POLICIES",
    "envmap.hdr.policy:NEGATIVE_POLICIES",
    "envmap.hdr.tonemap:TONEMAPS",
    "envmap.prefilter.lobes:LOBES",
    "envmap.prefilter.methods:PREFILTER_METHODS",
    "envmap.prefilter.methods:GGX_METHODS",
    "envmap.prefilter.mipchain:SUN_MODES",
    "envmap.prefilter.mipchain:DEFAULT_SUN",
    "envmap.prefilter.sh:SH_WINDOWS",
    "envmap.export.targets:EXPORT_FORMATS",
    "envmap.export.encodings:ENCODINGS",
    "envmap.capture.merge:MERGE_METHODS",
    "envmap.shading.figures:FIGURES",
    "envmap.shading.specular_integrals:SPECULAR_INTEGRALS",
    "probes_synth.scenes:SCENES",
)
#: the keys whose entries' ``description`` the help shows too
DESCRIBED = ("envmap.capture.merge:MERGE_METHODS",)


def live(key: str) -> Any:
    """The object ``key`` (``"module:attribute"``) names, its module imported."""
    module, attr = key.split(":")
    return getattr(importlib.import_module(module), attr)


def summary(key: str) -> Any:
    """What the snapshot keeps of ``key``'s object: ``(kind, names)`` of a registry (plus
    the entries' descriptions for :data:`DESCRIBED`), else the object itself."""
    obj = live(key)
    if not (hasattr(obj, "names") and hasattr(obj, "kind")):
        return obj
    names = tuple(obj.names())
    if key in DESCRIBED:
        return (obj.kind, names, tuple(obj.get(name).description for name in names))
    return (obj.kind, names)


def snapshot(key: str) -> Any:
    """The snapshot's entry for ``key`` (one of :data:`KEYS`)."""
    from ._names_snapshot import SNAPSHOT

    return SNAPSHOT[key]


class LazyRegistry:
    """A registry as the CLI's help sees it: ``kind`` and ``names()`` from the snapshot;
    ``canonical`` (an option's value, when it is parsed) from the registry itself.

    Parameters
    ----------
    key : str
        ``"module:attribute"`` of the registry (one of :data:`KEYS`).
    """

    def __init__(self, key: str) -> None:
        self.key = key
        entry = snapshot(key)
        self.kind, self._names = entry[0], entry[1]
        self._about = entry[2] if len(entry) > 2 else None

    def names(self) -> list[str]:
        """Canonical names, in registry order."""
        return list(self._names)

    def descriptions(self) -> dict[str, str]:
        """Canonical name → the entry's ``description`` (registries whose entries all
        have one)."""
        if self._about is None:
            raise AttributeError(f"the {self.kind} registry has no descriptions")
        return dict(zip(self._names, self._about, strict=True))

    def canonical(self, name: str) -> str:
        """The canonical name for ``name`` or an alias (the registry's own lookup and
        "did you mean" message)."""
        return live(self.key).canonical(name)


def registry(key: str) -> LazyRegistry:
    """:class:`LazyRegistry` of ``key``."""
    return LazyRegistry(key)


def write_snapshot(path: Path | None = None) -> Path:
    """Rewrite ``_names_snapshot.py`` from the live registries (:data:`KEYS`)."""
    from pathlib import Path  # pathlib (with urllib) is not needed by the help

    path = Path(__file__).with_name("_names_snapshot.py") if path is None else path
    lines = [
        '"""Snapshot of the registry names the CLI\'s help shows (written by ``python -m',
        'envmap.cli.names``; checked against the registries by tests/test_lazy_imports.py)."""',
        "",
        "# ruff: noqa: E501",
        "",
        "SNAPSHOT = {",
    ]

    import json  # the help reads the snapshot only

    def q(x: str) -> str:
        return json.dumps(x, ensure_ascii=False)

    for key in KEYS:
        value = summary(key)
        if isinstance(value, tuple):
            lines += [f"    {q(key)}: ({q(value[0])},"]
            for part in value[1:]:
                lines += ["        ("] + [f"            {q(x)}," for x in part] + ["        ),"]
            lines += ["    ),"]
        else:
            lines += [f"    {q(key)}: {q(value)},"]
    lines += ["}  # fmt: skip", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


if __name__ == "__main__":
    from pathlib import Path

    print(f"wrote {write_snapshot(Path(sys.argv[1]) if len(sys.argv) > 1 else None)}")
