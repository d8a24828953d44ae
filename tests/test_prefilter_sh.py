"""The ``sh`` prefilter method against ``brute``, the callable ``envmap.prefilter`` and
the ``envmap prefilter`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest

import envmap
import probes_synth as ps
from envmap import metrics
from envmap.cli import main
from envmap.prefilter import MipChain, load_mipchain, prefilter_brute, prefilter_sh, sh_order_for


@pytest.fixture(scope="module")
def probe():
    return ps.render(ps.DEFAULT_PROBE, "cubemap", 32, samples_per_axis=4)


@pytest.mark.parametrize("n", [1, 4, 16])
def test_sh_method_matches_brute_for_wide_lobes(probe, n):
    """Bands are kept while |â_l(n)| ≥ 1e-3 (order 18, 7, 13 here): measured e_rel vs the
    brute discrete integral 6.7e-4, 2.1e-4, 3.6e-4 (sun + hard-edged patches probe,
    deterministic); bounds 1.3× those."""
    b = prefilter_brute(probe, n, "cubemap", 16)
    s = prefilter_sh(probe, n, "cubemap", 16)
    err = metrics.rel_rmse_luminance(s, b)
    print(f"\nn = {n}: sh vs brute {err:.2e} ({s.meta['provenance'][-1]})")
    assert err <= {1: 8.7e-4, 4: 2.8e-4, 16: 4.7e-4}[n]


def test_narrow_lobes_are_capped_and_say_so(probe):
    s = prefilter_sh(probe, 2048.0, "cubemap", 8, max_order=12)
    assert "capped" in s.meta["provenance"][-1]
    # a wide lobe's order follows the exact coefficients, not the Gaussian estimate
    assert sh_order_for(1.0) >= 10 and sh_order_for(4.0) < sh_order_for(64.0)


def test_constant_environment_stays_constant():
    em = envmap.EnvMap(np.full((6, 16, 16, 3), 0.7, np.float32), "cubemap")
    for n in (1.0, 8.0):
        s = prefilter_sh(em, n, "latlong", 8)
        # texel-centre quadrature of Y_lm (l > 0) on a 16² cube aliases the cube's own
        # l = 4, 8 symmetry into the constant: measured 1.8e-4 (n = 1), 1.47e-3 (n = 8)
        # relative; bound 1.3× the larger
        assert np.allclose(s.pixels, 0.7, rtol=1.9e-3, atol=0)


def test_callable_package_and_cli(probe, tmp_path, capsys):
    chain = envmap.prefilter(probe, levels=3, size=8, method="sh")
    assert isinstance(chain, MipChain) and [lv.size for lv in chain.levels] == [8, 4, 2]
    src = tmp_path / "probe.exr"
    envmap.save(probe, str(src))
    out = tmp_path / "chain"
    code = main(["prefilter", str(src), str(out), "--size", "8", "--levels", "3", "--method", "sh"])
    assert code == 0, capsys.readouterr().err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["lobe"] == "phong" and len(manifest["levels"]) == 3
    back = load_mipchain(out)
    assert np.array_equal(back.levels[1].pixels, chain.levels[1].pixels)
    assert main(["prefilter", str(src), str(out), "--size", "8"]) == 1  # exists, no --force
    assert main(["prefilter", str(src), str(out), "--levels", "0"]) == 2
    exr = tmp_path / "chain.exr"  # one tiled, mip-mapped OpenEXR
    assert (
        main(["prefilter", str(src), str(exr), "--size", "8", "--levels", "3", "--method", "sh"])
        == 0
    )
    from envmap.prefilter import load_mipchain_exr

    one = load_mipchain_exr(str(exr))
    assert np.array_equal(one.levels[2].pixels, chain.levels[2].pixels)
