"""One API vocabulary (docs/api.md): the public callables of envmap and probes_synth spell
each concept one way, and every registry is named by the rule.

The walk covers ``envmap.__all__``, the ``__all__`` of every envmap subpackage and of
probes_synth (modules without ``__all__``: their public names), the constructors and
public methods of every public class (``EnvMap``, ``MipChain``, ``Camera`` …).  The
expected names are the vocabulary table of docs/api.md, written out here; nothing is
derived from the code under test.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import pkgutil
import re
import types

import pytest

import envmap
import probes_synth
from envmap.registry import Registry

PACKAGES = ("envmap", "probes_synth")

#: modules whose public names are the API (docs/api.md, "Public entry points")
API_MODULES = (
    "envmap",
    *(f"envmap.{n}" for n in envmap._SUBPACKAGES),
    "envmap.projections",
    "envmap.sampling",
    "envmap.geometry",
    "envmap.envmap",
    "probes_synth",
)

#: parameter name → what the vocabulary calls it instead
BANNED = {
    "n": "lobe_exponent (the lobe's own Phong exponent) or a name for what it counts",
    "h": "exponent (the material exponent)",
    "alpha": "roughness (GGX α = roughness² only internally)",
    "r": "roughness (or a specific name)",
    "n_phong": "lobe_exponent",
    "tonemap": "method (which tone mapper)",
    "algorithm": "method",
    "spp": "samples_per_axis (K per axis, K² in total)",
    "pixel_spp": "pixel_samples_per_axis",
    "proj": "to (a target) or projection (what an input is)",
    "target_projection": "to",
    "dst_projection": "to",
    "out_projection": "to",
}

#: ``r`` of a circle is its radius, not a roughness
R_ALLOWED = {"envmap.capture.Circle"}

#: ``projection=`` names what an *input* is (docs/api.md); everywhere else it is ``to=``
PROJECTION_ALLOWED = {
    "envmap.EnvMap": "the projection of the pixels given",
    "envmap.load": "a hint for what the file holds",
    "envmap.hdr.load": "a hint for what the file holds",
    "envmap.conventions.Convention.rule": "the projection of the map converted",
    "envmap.conventions.Convention.applies_to": "the projection of the map converted",
    "envmap.conventions.Convention.exact": "the projection of the map converted",
    "envmap.conventions.Convention.attributes": "the projection of the map written",
    "envmap.sampling.downsample2": "the projection of the pixels given",
    "envmap.sampling.mip_pyramid": "the projection of the pixels given",
    "envmap.shading.Camera": "the camera model (perspective/orthographic), a camera field",
}

#: functions that produce a map in a chosen projection: the target is ``to``
PRODUCERS = (
    "envmap.convert",
    "envmap.EnvMap.to",
    "envmap.prefilter.build_mipchain",
    "envmap.prefilter.prefilter_auto",
    "envmap.prefilter.prefilter_brute",
    "envmap.prefilter.prefilter_fis",
    "envmap.prefilter.prefilter_sh",
    "envmap.prefilter.prefilter_spatial",
    "envmap.prefilter.prefilter_ggx_brute",
    "envmap.prefilter.prefilter_ggx_fis",
    "envmap.prefilter.sh_irradiance_map",
    "envmap.capture.unwrap_view",
    "envmap.capture.merge_views",
    "probes_synth.render",
    "probes_synth.render_probe",
)

#: functions that choose an algorithm by name: the argument is ``method``
METHOD_CHOOSERS = (
    "envmap.prefilter.build_mipchain",
    "envmap.prefilter.sh_project",
    "envmap.tonemap",
    "envmap.hdr.write_preview",
    "envmap.capture.merge_brackets",
)

#: the only spellings of a lobe's sharpness
EXPONENT_NAMES = {"exponent", "exponents", "lobe_exponent", "lobe_exponents", "material_exponents",
                  "exponent_range"}  # (low, high) material exponents of a levels="auto" chain


def _public_names(mod: types.ModuleType) -> list[str]:
    names = getattr(mod, "__all__", None)
    if names is None:
        names = [
            k
            for k, v in vars(mod).items()
            if not k.startswith("_") and getattr(v, "__module__", None) == mod.__name__
        ]
    return list(names)


def _ours(obj: object) -> bool:
    return (getattr(obj, "__module__", None) or "").split(".")[0] in PACKAGES


def _signature(f: object) -> list[str]:
    try:
        return [p for p in inspect.signature(f).parameters if p not in ("self", "cls")]
    except (TypeError, ValueError):  # builtins without a signature
        return []


def _walk() -> dict[str, list[str]]:
    """Public qualified name → parameter names, for every public callable."""
    out: dict[str, list[str]] = {}
    seen: set[int] = set()

    def visit(qual: str, obj: object) -> None:
        if isinstance(obj, types.ModuleType):
            if id(obj) in seen or obj.__name__.split(".")[0] not in PACKAGES:
                return
            seen.add(id(obj))
            for k in _public_names(obj):
                visit(f"{obj.__name__}.{k}", getattr(obj, k))
            if callable(obj):  # envmap.prefilter is callable (build_mipchain)
                out.setdefault(obj.__name__, _signature(obj.__call__))
            return
        if inspect.isclass(obj):
            if not _ours(obj):
                return
            out.setdefault(qual, _signature(obj))
            for klass in obj.__mro__:
                if not _ours(klass):
                    continue
                for k, v in vars(klass).items():
                    if k.startswith("_"):
                        continue
                    f = v.__func__ if isinstance(v, staticmethod | classmethod) else v
                    if inspect.isfunction(f):
                        out.setdefault(f"{qual}.{k}", _signature(f))
            return
        if callable(obj) and _ours(obj) and not isinstance(obj, Registry):
            out.setdefault(qual, _signature(obj))

    for name in API_MODULES:
        visit(name, importlib.import_module(name))
    return out


API = _walk()


def _all_modules():
    for pkg in (envmap, probes_synth):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if not info.name.endswith("__main__"):
                yield importlib.import_module(info.name)


def _canonical(qual: str) -> str:
    # ``envmap.envmap.EnvMap`` and ``envmap.EnvMap`` are one class
    return qual.replace("envmap.envmap.", "envmap.")


def test_the_walk_sees_the_api():
    """Guard against a walk that finds nothing (then every test below would pass)."""
    must = ("envmap.convert", "envmap.EnvMap.to", "envmap.prefilter.MipChain.lookup",
            "probes_synth.render_probe", "envmap.shading.Camera", "envmap.hdr.load")  # fmt: skip
    for qual in must:
        assert qual in {_canonical(q) for q in API}, qual
    assert len(API) > 300  # measured 444 callables on this branch


def test_no_banned_parameter_names():
    bad = []
    for qual, params in API.items():
        q = _canonical(qual)
        for p in params:
            if p == "r" and q in R_ALLOWED:
                continue
            if p in BANNED:
                bad.append(f"{q}({p}=): use {BANNED[p]}")
    assert not bad, "\n".join(sorted(bad))


def test_projection_names_only_an_input():
    bad = sorted(
        _canonical(q)
        for q, params in API.items()
        if "projection" in params
        and _canonical(q) not in PROJECTION_ALLOWED
        and _canonical(q).rsplit(".", 1)[0] not in PROJECTION_ALLOWED
    )
    assert not bad, f"projection= names a target here (use to=): {bad}"


@pytest.mark.parametrize("qual", PRODUCERS)
def test_target_projection_is_spelled_to(qual):
    params = {_canonical(q): p for q, p in API.items()}
    assert qual in params, f"{qual} is not public any more: update docs/api.md and this list"
    assert "to" in params[qual]


def test_name_is_only_an_object_name():
    """``name=`` is what a registry entry is called (its constructor, ``get(name)``),
    never a choice of algorithm or window (``method=``, ``window=`` …)."""
    bad = []
    for qual, params in API.items():
        if "name" not in params:
            continue
        leaf = qual.rsplit(".", 1)[-1]
        obj_name = leaf[:1].isupper()  # a class: the entry's own name
        getter = leaf in ("get", "canonical", "add", "register") or leaf.startswith("get_")
        if not (obj_name or getter):
            bad.append(_canonical(qual))
    assert not bad, f"name= chooses something here: {sorted(bad)}"


@pytest.mark.parametrize("qual", METHOD_CHOOSERS)
def test_algorithm_choice_is_method(qual):
    params = {_canonical(q): p for q, p in API.items()}
    assert "method" in params[qual]


def test_lobe_sharpness_has_one_spelling():
    bad = [
        f"{_canonical(q)}({p}=)"
        for q, params in API.items()
        for p in params
        if ("exponent" in p and p not in EXPONENT_NAMES) or ("rough" in p and p != "roughness")
    ]
    assert not bad, bad
    lookup = {_canonical(q): p for q, p in API.items()}["envmap.prefilter.MipChain.lookup"]
    assert lookup[:2] == ["dirs", "exponent"] and "roughness" in lookup


def test_no_spp_anywhere():
    """No ``spp`` in any function of any module (public or not), nor in any CLI flag:
    the count is ``samples_per_axis`` (K per axis, K² per texel or pixel)."""
    bad = []
    for mod in _all_modules():
        for k, v in vars(mod).items():
            if getattr(v, "__module__", None) != mod.__name__:
                continue
            members = [(k, v)]
            if inspect.isclass(v):
                members += [(f"{k}.{a}", b) for a, b in vars(v).items()]
            for q, f in members:
                f = f.__func__ if isinstance(f, staticmethod | classmethod) else f
                if inspect.isfunction(f) or inspect.isclass(f):
                    bad += [f"{mod.__name__}.{q}({p}=)" for p in _signature(f) if "spp" in p]
    from envmap.cli import build_parser

    def flags(parser: argparse.ArgumentParser):
        for action in parser._actions:
            yield from action.option_strings
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from flags(sub)

    all_flags = set(flags(build_parser()))
    bad += [f for f in all_flags if "spp" in f]
    assert not bad, bad
    assert "--samples-per-axis" in all_flags


#: generic names that do not say what a registry holds
GENERIC = {"REGISTRY", "REGISTRIES", "ITEMS", "ENTRIES", "NAMES", "METHODS", "MODELS"}


def _singular(word: str) -> str:
    w = word.lower()
    if w.endswith("ies"):
        return w[:-3] + "y"
    return w[:-1]


def test_registries_are_named_by_what_they_hold():
    """Every module-level Registry: an uppercase plural constant (``PROJECTIONS``,
    ``PREFILTER_METHODS``), not a generic word, whose last word is what its ``kind``
    says it holds; one name per registry object within a package."""
    found: dict[tuple[str, str], set[int]] = {}
    bad = []
    for mod in _all_modules():
        for attr, obj in vars(mod).items():
            if not isinstance(obj, Registry) or attr.startswith("_"):
                continue
            found.setdefault((mod.__name__.split(".")[0], attr), set()).add(id(obj))
            last = attr.rsplit("_", 1)[-1]
            kind = re.sub(r"[\s_-]", "", obj.kind.lower())
            if (
                not re.fullmatch(r"[A-Z][A-Z0-9]*(_[A-Z0-9]+)*S", attr)
                or attr in GENERIC
                or _singular(last) not in kind
            ):
                bad.append(f"{mod.__name__}.{attr} (kind {obj.kind!r})")
    assert not bad, bad
    assert len(found) >= 30  # measured 35 names (envmap 29, probes_synth 6)
    clashes = [k for k, ids in found.items() if len(ids) > 1]
    assert not clashes, f"two registries share a name within a package: {clashes}"
    assert ("envmap", "PROJECTIONS") in found and ("envmap", "PREFILTER_METHODS") in found
