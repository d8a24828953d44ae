"""The compiled tracer engine (probes_synth.kernels, numba) against the numpy engine.

Ground truth: the numpy engine, the tracer as it was before the compiled kernels
(array passes over envmap.raytrace, a separately written implementation: (n, m)
distance matrices per primitive kind instead of one ray at a time).  Both draw the same
random numbers, so they must agree per ray to rounding, not just within Monte Carlo
noise: a flipped shadow decision or a wrong tie between coincident surfaces changes a
ray's radiance by O(1).
"""

from __future__ import annotations

import numpy as np
import pytest

from probes_synth import get_scene, scene_names
from probes_synth import scene as S
from probes_synth import tracer as T

#: measured max relative difference 8e-13 (ten-object scene), 6e-14 (room), 0 elsewhere:
#: different summation orders of 3-term dot products; 1e-9 leaves a 1000× margin and is
#: still 1e8× below one flipped shadow or tie decision
REL = 1e-9


def _coincident_scene() -> S.Scene:
    """Every primitive kind, both light kinds, a window, a texture, Blinn and Phong,
    and ties: a plane on the room's floor and a rect on its wall (of the room's
    material: which of two coincident surfaces a ray hits is decided by the rounding of
    two different distance formulas, so a reflected ray, whose origin carries the
    previous hit's rounding, may pick either; the radiance must not depend on it)."""
    d, e = S.Diffuse((0.6, 0.6, 0.6)), S.Emissive((5.0, 5.0, 5.0))
    tex = S.Diffuse(texture=S.Checker(0.25, ((0.9, 0.9, 0.9), (0.1, 0.1, 0.1))))
    return S.Scene(
        sky=S.GradientSky(),
        sun=S.Sun.from_degrees((0.3, 0.8, 0.5), 0.27),
        ambient=(0.05, 0.05, 0.05),
        objects=(
            S.Sphere((0, 0, 4), 1.0, S.Material("blinn_phong", (0.2, 0.4, 0.8))),
            S.Sphere((2, 0.5, 3), 0.5, S.Mirror()),
            S.Sphere((1, 2, -2), 0.3, e),
            S.Sphere((-2, 0, -3), 0.8, tex),
            S.Plane((0, -1, 0), (0, 1, 0), d),
            S.Box((-8, -1, -8), (8, 6, 8), True, d),
            S.Rect((0, 3, 8), (2, 0, 0), (0, 1.5, 0), window=True),
            S.Box((-3, -1, 1), (-2, 0, 2), False, S.Material("phong", (0.8, 0.3, 0.2))),
            S.Rect((0, 5.9, 0), (1, 0, 0), (0, 0, 1), e),
            S.Rect((8, 1, 0), (0, 1, 0), (0, 0, 1), d),
        ),
    )


def _blockers_scene() -> S.Scene:
    """Occluders at the edges of the shadow-ray culling (kernels._cull_lists, applied in
    kernels.surface): a sphere and a box just under an emissive rect (inside its
    bounding ball), a rect grazing an emissive sphere, a plane cutting through the room
    and the ceiling light, and an emissive sphere outside the inside box (seen through a
    window): nothing may be culled that blocks a shadow ray."""
    d, e = S.Diffuse((0.6, 0.6, 0.6)), S.Emissive((4.0, 4.0, 4.0))
    return S.Scene(
        sky=S.GradientSky(),
        ambient=(0.02, 0.02, 0.02),
        objects=(
            S.Box((-4, -1, -4), (4, 3, 4), True, d),
            S.Rect((0, 2.9, 0), (0.8, 0, 0), (0, 0, 0.8), e),
            S.Sphere((0.5, 2.6, 0.2), 0.25, d),
            S.Box((-0.9, 2.5, -0.9), (-0.5, 2.85, -0.5), False, d),
            S.Sphere((2.5, 0.5, 2.5), 0.3, e),
            S.Rect((2.5, 0.5, 2.1), (0.3, 0, 0), (0, 0.3, 0), d),
            S.Plane((0, 0.2, 0), (1, 0.3, 0), d),
            S.Rect((4, 1, 0), (0, 1, 0), (0, 0, 1), window=True),
            S.Sphere((5.5, 1, 0), 0.5, e),
        ),
    )


def _rays(n: int) -> np.ndarray:
    """Random unit directions plus the six axis directions and the axis planes' diagonals
    (zero direction components: the slab test's 0·inf = NaN path)."""
    d = S.normalize(np.random.default_rng(7).normal(size=(n, 3)))
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    diag = S.normalize(np.array([[1, 1, 0], [1, 0, -1], [0, -1, 1], [-1, 1, 0.0]]))
    return np.concatenate([d, axes, diag])


SCENES = {name: get_scene for name in scene_names()} | {"coincident": _coincident_scene,
                                                        "blockers": _blockers_scene}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_numba_engine_matches_numpy_engine(name: str) -> None:
    sc = SCENES[name]() if name in ("coincident", "blockers") else get_scene(name)
    d = _rays(6000)
    o = np.array([0.1, 0.5, -0.2])
    # chunk below the ray count: the random stream continues across chunks; threads=2
    # with chunks above the split threshold runs the kernels on two threads
    kw = {"rng": 11, "chunk": 5000, "area_samples": 4}
    want = T.trace(sc, o, d, engine="numpy", **kw)
    got = T.trace(sc, o, d, engine="numba", threads=2, **kw)
    assert np.all(np.isfinite(got))
    err = np.abs(got - want) / np.maximum(np.abs(want), 1e-12)
    assert err.max() <= REL, (name, err.max(), int(np.argmax(err.max(axis=1))))
    # the scene is not trivially dark: something was shaded
    assert np.count_nonzero(want) > 0


def test_primary_hits_of_the_kernels_match_intersect() -> None:
    """Nearest hits (distance, facing normal, object id) of the compiled kernel against
    envmap.raytrace.intersect, ties between coincident surfaces included."""
    sc = _coincident_scene()
    packed = T.pack(sc)
    d = _rays(4000)
    o = np.broadcast_to(np.array([0.1, 0.5, -0.2]), d.shape).copy()
    want = T.intersect(packed.geometry, o, d)
    got = T.ENGINES.get("numba")(sc, packed, 1).hits(o, d)
    assert np.array_equal(got.obj, want.obj)
    hit = want.obj >= 0
    assert hit.mean() > 0.9  # inside the room: nearly every ray hits something
    # distances and normals: rounding of the dot products only (measured 2e-15)
    assert np.allclose(got.t[hit], want.t[hit], rtol=1e-12, atol=0)
    assert np.allclose(got.normal, want.normal, rtol=0, atol=1e-12)
    assert np.all(np.isinf(got.t[~hit]))


def test_unknown_engine_is_refused() -> None:
    with pytest.raises(ValueError, match="tracer engine"):
        T.trace(get_scene("furnace"), np.zeros(3), [[0.0, 0.0, 1.0]], engine="cuda")


def test_render_probe_is_the_same_image_on_both_engines(monkeypatch) -> None:
    """render_probe (refinement passes and the sun splat included) on each engine, forced
    through PROBES_SYNTH_ENGINE: the same random numbers, so the same image to rounding
    (measured 0 after the float32 store), not merely within the Monte Carlo noise."""
    from probes_synth import render_probe

    sc = get_scene("room")
    ims = {}
    for eng in ("numpy", "numba"):
        monkeypatch.setenv(T.ENGINE_ENV, eng)
        ims[eng] = render_probe(sc, "latlong", 16, samples_per_axis=2).pixels
    a, b = ims["numpy"], ims["numba"]
    assert a.max() > 0.1  # the room is lit
    # float32 texels of float64 sums that agree to 1e-12: one float32 ulp (6e-8) at most
    assert np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-6)) <= 1.2e-7


def test_auto_engine_rule(monkeypatch) -> None:
    monkeypatch.delenv(T.ENGINE_ENV, raising=False)
    monkeypatch.setattr(T, "_COMPILED_LOADED", False)
    assert T.auto_engine(T.AUTO_RAYS - 1) == "numpy"
    assert T.auto_engine(T.AUTO_RAYS) == "numba"
    monkeypatch.setattr(T, "_COMPILED_LOADED", True)  # loaded: no cost left to save
    assert T.auto_engine(1) == "numba"
    monkeypatch.setenv(T.ENGINE_ENV, "numpy")
    assert T.auto_engine(10 * T.AUTO_RAYS) == "numpy"
    monkeypatch.setenv(T.ENGINE_ENV, "cuda")
    with pytest.raises(ValueError, match="tracer engine"):
        T.auto_engine(1)


def _fresh(code: str, **env: str) -> str:
    """stdout's last line of ``code`` run in a fresh interpreter (repository root)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    e = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", T.ENGINE_ENV)}
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                       env=e | env, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout.strip().splitlines()[-1]


def test_numba_loads_only_for_a_compiled_trace() -> None:
    """``import probes_synth`` and a small ``auto`` trace leave numba unloaded (the
    import graph, not a time; tests/test_lazy_imports.py covers ``envmap --help``,
    ``import envmap`` and ``envmap sh``); ``engine="numba"`` loads it."""
    out = _fresh(
        "import sys, numpy as np\n"
        "import probes_synth as ps\n"
        "a = 'numba' in sys.modules\n"
        "ps.trace(ps.get_scene('room'), np.zeros(3), np.eye(3))\n"
        "b = 'numba' in sys.modules\n"
        "ps.trace(ps.get_scene('room'), np.zeros(3), np.eye(3), engine='numba')\n"
        "print(a, b, 'numba' in sys.modules)"
    )
    assert out == "False False True"


def test_kernel_cache_falls_back_to_the_user_cache_dir(tmp_path) -> None:
    """A read-only package directory (simulated: the in-tree ``__pycache__`` refuses a
    file, as numba's writability probe sees it; the tests run as root, which ignores
    permission bits) puts the compiled kernels in the user cache dir
    (``$XDG_CACHE_HOME/numba/…``); ``NUMBA_CACHE_DIR`` takes precedence over both."""
    code = (
        "import numba.core.caching as C\n"
        "def refuse(self):\n"
        "    raise PermissionError(13, 'Read-only file system', self.get_cache_path())\n"
        "C.InTreeCacheLocator.ensure_cache_path = refuse\n"
        "from probes_synth import kernels\n"
        "print(kernels.surface._cache.cache_path)"
    )
    user = tmp_path / "xdg"
    path = _fresh(code, XDG_CACHE_HOME=str(user))
    assert path.startswith(str(user / "numba")), path
    path = _fresh(code, XDG_CACHE_HOME=str(user), NUMBA_CACHE_DIR=str(tmp_path / "nc"))
    assert path.startswith(str(tmp_path / "nc")), path
    # writable (this checkout): next to the module
    assert _fresh(code.replace("C.InTree", "# C.InTree")).endswith("probes_synth/__pycache__")


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_invalid_rays_give_zero_and_leave_the_others_alone(engine: str) -> None:
    """A zero, NaN or infinite direction, or a non-finite origin, gives radiance 0
    (trace's contract); the valid rays get what they get traced alone (the invalid ones
    draw no random numbers), and a direction's length does not matter."""
    sc = get_scene("room")
    d = _rays(200)
    o = np.tile([0.1, 0.5, -0.2], (len(d), 1))
    want = T.trace(sc, o, d, engine=engine, rng=3)
    bad_d, bad_o = [5, 17, 40], [60, 99]
    d2, o2 = d * 4.0, o.copy()  # scaled by a power of two: normalised to the same bits
    d2[5], d2[17], d2[40] = 0.0, (np.nan, 0, 1), (np.inf, 0, 0)
    o2[60], o2[99] = (np.nan, 0, 0), (0, -np.inf, 0)
    with np.errstate(invalid="ignore"):
        got = T.trace(sc, o2, d2, engine=engine, rng=3)
    assert np.all(got[bad_d + bad_o] == 0)
    keep = np.setdiff1d(np.arange(len(d)), bad_d + bad_o)
    alone = T.trace(sc, o[keep], d[keep], engine=engine, rng=3)
    assert np.array_equal(got[keep], alone)
    assert np.count_nonzero(want) > 0
