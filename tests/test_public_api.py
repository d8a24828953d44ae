"""The curated top-level API: lazily loaded names resolve, and ``import envmap`` stays light
(DESIGN §5.8: heavy dependencies load in the leaf module that needs them)."""

import subprocess
import sys

import pytest

import envmap


@pytest.mark.parametrize("name", sorted(envmap._FUNCTIONS))
def test_lazy_functions_resolve(name):
    module, attr = envmap._FUNCTIONS[name]
    f = getattr(envmap, name)
    assert callable(f) and f.__name__ == attr


@pytest.mark.parametrize("name", sorted(envmap._VALUES))
def test_lazy_values_resolve(name):
    # FILTERS: the registry object of its module, not a copy
    import importlib

    module, attr = envmap._VALUES[name]
    assert getattr(envmap, name) is getattr(importlib.import_module(module, "envmap"), attr)


@pytest.mark.parametrize("name", envmap._SUBPACKAGES)
def test_lazy_subpackages_resolve(name):
    assert getattr(envmap, name).__name__ == f"envmap.{name}"


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        envmap.nope  # noqa: B018


def test_import_envmap_loads_no_heavy_dependency():
    code = (
        "import sys, envmap; "
        "print(sorted(m for m in ('cv2', 'colour', 'matplotlib', 'dask', 'trimesh', "
        "'OpenImageIO', 'envmap.shading') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
