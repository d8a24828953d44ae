"""Package structure: the product does not import its test oracle, the import graph of
``envmap/`` has no cycles between files, ``probes_synth`` is built on ``envmap``, and
each concept (directional light, course material, sun disk) has one type.

The graph is read from the source with :mod:`ast` (nothing is imported): every
``import`` / ``from … import`` statement counts, at module level or inside a function
(a lazy import still ties the two files together); only statements under
``if TYPE_CHECKING:`` are skipped (they never run).  An edge goes from a file to the
file that defines the imported name: ``from . import x`` in package ``p`` is
``p/x.py`` (or ``p/x/__init__.py``) when ``x`` is a submodule and ``p/__init__.py``
otherwise; ``from .a import b`` is ``p/a/b.py`` when ``b`` is a submodule, else the
file of ``p.a``; ``import a.b`` is the file of ``a.b``.  The parent packages Python
also runs on the way are not edges (every file would otherwise be in a cycle with
``envmap/__init__.py``, which re-exports the API).
Imports of third-party packages are outside the graph, so lazy imports of heavy
dependencies are free.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: files under envmap/ allowed to import probes_synth, each only inside a function
#: (lazily, so ``import envmap`` never loads the oracle), with the reason
ORACLE_USERS = {
    # the CLI front-ends that exist to run the synthetic scenes / the ray-traced demo
    "envmap/cli/synth.py": "`envmap synth` renders probes_synth scenes",
    "envmap/cli/demo.py": "`envmap demo` renders a probes_synth probe",
    # a documentation figure that compares envmap's shading with the ray tracer
    "envmap/shading/figures.py": "the envmap_vs_raytrace figure shows the oracle",
    # `envmap bench` measures accuracy against the oracle's exact renders
    "envmap/bench/conversions.py": "ground truth of the conversion benchmark",
    "envmap/bench/irradiance.py": "ground truth of the irradiance benchmark",
    "envmap/bench/prefilter.py": "ground truth of the prefilter benchmark",
    "envmap/bench/shading.py": "reference_shading of the shading benchmark",
    "envmap/bench/singular.py": "ground truth of the singular-point benchmark",
    "envmap/bench/stability.py": "ground truth of the stability benchmark",
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _files(package: str) -> dict[str, Path]:
    """Module name → file of every module of ``package`` (a top-level folder)."""
    return {_module_name(p): p for p in sorted((ROOT / package).rglob("*.py"))}


def _is_type_checking(node: ast.AST) -> bool:
    t = node.test if isinstance(node, ast.If) else None
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _import_nodes(tree: ast.AST) -> list[tuple[ast.AST, bool]]:
    """Every import statement of ``tree`` with whether it runs at module level
    (``if TYPE_CHECKING:`` bodies skipped)."""
    out: list[tuple[ast.AST, bool]] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                for c in child.orelse:  # type: ignore[attr-defined]
                    visit(c, top)
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                out.append((child, top))
            inner = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            visit(child, top and not inner)

    visit(tree, True)
    return out


def imports_of(path: Path) -> list[tuple[str, bool, tuple[str, ...]]]:
    """Import statements of ``path``: (absolute module name, module level?, imported
    names — empty for ``import m``)."""
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out: list[tuple[str, bool, tuple[str, ...]]] = []
    for node, top in _import_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, top, ()) for a in node.names]
            continue
        assert isinstance(node, ast.ImportFrom)
        if node.level:
            base = package.split(".")
            base = base[: len(base) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module or ""
        out.append((target, top, tuple(a.name for a in node.names)))
    return out


def import_graph(package: str) -> dict[str, set[str]]:
    """File-level import graph of ``package``: module → the modules of the package
    whose files its import statements name (see the module doc)."""
    files = _files(package)
    graph: dict[str, set[str]] = {}
    for mod, path in files.items():
        edges: set[str] = set()
        for target, _, names in imports_of(path):
            if not names:  # import a.b.c: the file of a.b.c
                edges.add(target)
            for name in names:  # from t import n: t.n if it is a module, else t
                edges.add(f"{target}.{name}" if f"{target}.{name}" in files else target)
        graph[mod] = (edges & set(files)) - {mod}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan 1972)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(graph) + 100))
    try:
        for v in sorted(graph):
            if v not in index:
                strong(v)
    finally:
        sys.setrecursionlimit(limit)
    return sorted(out)


def _rel(mod: str) -> str:
    return str(_files(mod.split(".")[0])[mod].relative_to(ROOT))


def test_cycle_finder_on_a_known_graph():
    """The checker itself: a 3-cycle, a 2-cycle and a tail are found as written."""
    g = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"f"}, "f": {"e"}}
    assert cycles(g) == [["a", "b", "c"], ["e", "f"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_relative_imports_resolve_to_files(tmp_path, monkeypatch):
    """``from . import x`` is the file of submodule ``x`` (not the package), a name that
    is not a module is its package's ``__init__``, function-level imports count and
    ``if TYPE_CHECKING:`` imports do not."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from . import a\nVERSION = 1\n")
    (pkg / "a.py").write_text("def f():\n    from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text(
        "from typing import TYPE_CHECKING\nfrom .. import VERSION, a\n"
        "if TYPE_CHECKING:\n    from . import c\n"
    )
    (pkg / "sub" / "c.py").write_text("import pkg.sub.b\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    g = import_graph("pkg")
    assert g == {"pkg": {"pkg.a"}, "pkg.a": {"pkg.sub.b"}, "pkg.sub": set(),
                 "pkg.sub.b": {"pkg", "pkg.a"}, "pkg.sub.c": {"pkg.sub.b"}}  # fmt: skip
    assert cycles(g) == [["pkg", "pkg.a", "pkg.sub.b"]]


def test_envmap_does_not_import_probes_synth():
    """No file under envmap/ imports probes_synth, except the listed oracle users, and
    those only inside functions."""
    bad = []
    for path in _files("envmap").values():
        rel = str(path.relative_to(ROOT))
        for target, top, _ in imports_of(path):
            if target.split(".")[0] != "probes_synth":
                continue
            if rel not in ORACLE_USERS:
                bad.append(f"{rel} imports {target}")
            elif top:
                bad.append(f"{rel} imports {target} at module level (must be lazy)")
    assert not bad, "\n".join(sorted(set(bad)))


def test_oracle_users_exist_and_use_the_oracle():
    """The allow-list is not stale: each listed file exists and imports probes_synth."""
    for rel in ORACLE_USERS:
        targets = [t for t, _, _ in imports_of(ROOT / rel)]
        assert any(t.split(".")[0] == "probes_synth" for t in targets), rel


@pytest.mark.parametrize("package", ["envmap", "probes_synth"])
def test_no_import_cycles_between_files(package):
    found = cycles(import_graph(package))
    assert not found, "import cycles:\n" + "\n".join(
        " ↔ ".join(_rel(m) for m in comp) for comp in found
    )


def test_probes_synth_is_built_on_envmap():
    """probes_synth imports envmap, and its tracer casts rays with envmap.raytrace (the
    one ray-casting module both use)."""
    files = _files("probes_synth")

    def importers(prefix: str) -> set[str]:
        def uses(p: Path) -> bool:
            return any(t == prefix or t.startswith(prefix + ".") for t, _, _ in imports_of(p))

        return {m for m, p in files.items() if uses(p)}

    assert len(importers("envmap")) >= 5
    assert {"probes_synth.tracer", "probes_synth.probe"} <= importers("envmap.raytrace")


def _class_definitions(name: str) -> list[str]:
    """Files under envmap/ and probes_synth/ that define a class ``name``."""
    out = []
    for package in ("envmap", "probes_synth"):
        for path in _files(package).values():
            tree = ast.parse(path.read_text(encoding="utf-8"))
            if any(isinstance(n, ast.ClassDef) and n.name == name for n in ast.walk(tree)):
                out.append(str(path.relative_to(ROOT)))
    return out


def test_one_type_per_concept():
    """One directional light (sun extraction and shading), one course material (the
    shading renderer, the probes_synth tracer and reference), one sun disk (radians)."""
    assert _class_definitions("DirectionalLight") == ["envmap/lights.py"]
    assert _class_definitions("Material") == ["envmap/shading/materials.py"]
    assert _class_definitions("Sun") == ["probes_synth/scene.py"]
    for gone in ("Phong", "BlinnPhong", "SunDisk"):
        assert _class_definitions(gone) == [], gone

    import envmap.lights
    import envmap.prefilter
    import envmap.shading
    import probes_synth
    from probes_synth import reference, scene

    light = envmap.lights.DirectionalLight
    assert envmap.prefilter.DirectionalLight is light
    assert envmap.shading.DirectionalLight is light
    assert envmap.shading.LIGHTS.get("directional") is light
    assert probes_synth.Material is envmap.shading.Material is reference.Material
    for kind in ("phong", "blinn_phong"):
        assert scene.MATERIALS.get(kind).cls is envmap.shading.Material
