"""What ``envmap view`` shows: the items named on its command line, loaded once each
(the data the page asks for is in :mod:`.payloads`).

An item is one PATH, of a kind from :data:`ITEM_KINDS`, tried in order:

=======  ==========================================================================
chain    a mip-chain folder (``manifest.json``) or a mip-mapped EXR
         (:func:`envmap.prefilter.load_mipchain`, :func:`~envmap.prefilter.load_mipchain_exr`,
         or an exported KTX2 / DDS / KTX1 cube, :func:`envmap.export.read_chain`)
scene    a shading scene, ``.toml`` / ``.json`` (:mod:`envmap.shading.scene_io`), rendered
         once with its per-term layers
probe    any map :func:`envmap.load` reads, in any projection; a cube-face pattern
=======  ==========================================================================
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..envmap import EnvMap
from ..errors import EnvmapError, InputFileError, UsageError
from ..registry import Registry


def _finite(x: Any) -> Any:
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


@dataclass
class Item:
    """One PATH: its kind, what was loaded and a small cache of what was computed."""

    path: str
    kind: str
    value: Any
    cache: dict[Any, Any] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    key_locks: dict[Any, threading.Lock] = field(default_factory=dict)

    def cached(self, key: Any, make: Callable[[], Any]) -> Any:
        """``make()`` once per ``key`` (at most 32 kept, oldest dropped first); each key
        has its own lock, so a slow entry (the sun search) does not hold up the others."""
        with self.lock:
            if key in self.cache:
                return self.cache[key]
            key_lock = self.key_locks.setdefault(key, threading.Lock())
        with key_lock:
            with self.lock:
                if key in self.cache:
                    return self.cache[key]
            value = make()
            with self.lock:
                if len(self.cache) >= 32:
                    self.cache.pop(next(iter(self.cache)))
                self.cache[key] = value
                self.key_locks.pop(key, None)
            return value

    # ---- what every kind shows -------------------------------------------------
    def envmap(self, level: int = 0) -> EnvMap | None:
        """The map the panorama and the flat view show (a chain: ``level``)."""
        if self.kind == "probe":
            return self.value
        if self.kind == "chain":
            lv = self.value.levels
            if not 0 <= level < len(lv):
                raise UsageError(f"level {level} out of range 0..{len(lv) - 1}")
            return lv[level]
        return self.value[2]  # scene: its environment probe, if any

    def info(self) -> dict[str, Any]:
        out: dict[str, Any] = {"path": self.path, "kind": self.kind, "name": Path(self.path).name}
        em = self.envmap()
        if em is not None:
            out["projection"] = em.projection.name
            out["shape"] = list(em.shape)
        if self.kind == "chain":
            ch = self.value
            out["chain"] = {
                "levels": ch.num_levels,
                "lobe": ch.lobe,
                "parameter": "roughness" if ch.roughness is not None else "exponent",
                "material_exponents": list(ch.material_exponents),
                "roughness": None if ch.roughness is None else list(ch.roughness),
                "level_shapes": [list(lv.shape) for lv in ch.levels],
                "suns": len(ch.suns),
            }
        if self.kind == "scene":
            out["layers"] = ["image", *self.value[1].layers.keys()]
        return out

    def statistics(self) -> dict[str, Any] | None:
        """:func:`envmap.statistics` of the shown map (with its sun; without one where
        the sun search fails), JSON-safe; None without a map.  Asked for after the page
        is ready: the sun search is the slowest step of opening a large map."""
        em = self.envmap()
        if em is None:
            return None

        def make() -> dict[str, Any]:
            from ..hdr.stats import statistics

            try:
                return _finite(statistics(em))
            except EnvmapError:
                return _finite(statistics(em, sun=False))

        return self.cached("stats", make)


# ---- loading ---------------------------------------------------------------------
def _load_chain(path: str) -> Any:
    from ..prefilter import load_mipchain
    from ..prefilter.mipchain_exr import is_mipchain_exr, load_mipchain_exr

    p = Path(path)
    if is_pattern(path):
        return None
    if p.is_dir() and (p / "manifest.json").is_file():
        return load_mipchain(p)
    if is_mipchain_exr(p):
        return load_mipchain_exr(p)
    from ..export.readback import is_exported

    if is_exported(p):  # a KTX2 / DDS / KTX1 cube of `envmap export`: every level
        from ..export import read_chain

        return read_chain(p)
    return None


def _load_scene(path: str) -> Any:
    if Path(path).suffix.lower() not in (".toml", ".json"):
        return None
    from ..shading.render import render
    from ..shading.scene_io import load_shading_scene

    scene, opts = load_shading_scene(path)
    rendering = render(scene, **{k: v for k, v in opts.items() if v is not None})
    env = scene.environment
    probe = env.radiance if env is not None else None
    return scene, rendering, probe


def _load_probe(path: str) -> Any:
    from .. import load

    if Path(path).is_dir():
        raise InputFileError(f"{path}: a folder without a mip-chain manifest.json")
    return load(path, nonfinite="repair")


#: item kind → loader (returns None when the path is not of that kind), tried in order
ITEM_KINDS: Registry[Callable[[str], Any]] = Registry("item kind")
ITEM_KINDS.add("chain", _load_chain)
ITEM_KINDS.add("scene", _load_scene)
ITEM_KINDS.add("probe", _load_probe)


def is_pattern(path: str) -> bool:
    """Whether ``path`` is a cube-face pattern (contains ``{face}``)."""
    from ..hdr.metadata import FACE_TOKEN

    return FACE_TOKEN in path


def path_exists(path: str) -> bool:
    """Whether ``path`` exists; a cube-face pattern (``{face}``, :func:`envmap.load`)
    exists when all six face files do."""
    from ..hdr.metadata import FACE_TOKEN
    from ..layouts import FACE_FILE_NAMES

    if is_pattern(path):
        return all(os.path.isfile(path.replace(FACE_TOKEN, f)) for f in FACE_FILE_NAMES)
    return os.path.exists(path)


def load_item(path: str) -> Item:
    """Load ``path`` as the first kind of :data:`ITEM_KINDS` that takes it.

    Raises
    ------
    InputFileError
        One line naming the file and the problem.
    """
    if not path_exists(path):
        raise InputFileError(f"{path}: no such file or folder")
    for kind in ITEM_KINDS.names():
        try:
            value = ITEM_KINDS.get(kind)(path)
        except (EnvmapError, OSError, ValueError) as e:
            msg = " ".join(str(e).split())
            raise InputFileError(msg if path in msg else f"{path}: {msg}") from e
        if value is not None:
            return Item(path, kind, value)
    raise InputFileError(f"{path}: not a probe, a mip chain or a shading scene")
