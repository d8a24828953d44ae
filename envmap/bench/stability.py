"""Stability measurements ("test stability where methods fail") and the ``stability``
section: singular sets (:mod:`envmap.bench.singular`), lobe extremes, HDR extremes.

* :func:`phong_closed_form` — the normalised Phong lobe applied to
  :func:`~envmap.bench.singular.smooth_radiance` in closed form (the lobe's first and
  second moments), the ground truth for every exponent from 0 to ∞;
* :func:`lobe_profile` — every prefilter method at exponents 0 … 1e5 against it;
* :func:`blinn_grazing` — a ``blinn_phong`` chain lookup against the Blinn–Phong
  reflectance integral as the view goes grazing;
* :func:`hdr_profile` — a sun of 1e2 … 1e6 times the sky: SH irradiance (ringing) with
  and without sun extraction, and narrow lobes (aliasing) against brute.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..metrics import luminance, rel_rmse_luminance
from ..prefilter import PREFILTER_METHODS, build_mipchain, prefilter_brute
from ..projections import get as _get_projection
from .core import SECTIONS, Chart, Config, SectionResult, md_table
from .irradiance import sh_irradiance
from .singular import DELTAS_DEG, SINGULAR_SETS, render_smooth, singular_profile

#: the constant, linear and quadratic parts of smooth_radiance: L = a + B d + dᵀ C d
_A = np.array([2.0, 1.5, 1.8])
_B = np.array([[0.6, 0.3, -0.4], [-0.4, 0.5, 0.0], [0.2, -0.3, 0.6]])
_C = np.zeros((3, 3, 3))
_C[0, 0, 2] = _C[0, 2, 0] = 0.25  # 0.5 x z
_C[1, 1, 2] = _C[1, 2, 1] = 0.10  # 0.2 y z
_C[2, 0, 1] = _C[2, 1, 0] = 0.15  # 0.3 x y

LOBE_EXPONENTS = (0.0, 1.0, 10.0, 100.0, 1e3, 1e4, 1e5)
SUN_RATIOS = (1e2, 1e3, 1e4, 1e5, 1e6)
VIEW_ANGLES_DEG = (0.0, 30.0, 60.0, 75.0, 85.0, 89.0)

#: the cube projection object (PREFILTER_METHODS take a Projection)
CUBE = _get_projection("cubemap")


def phong_closed_form(r: np.ndarray, n: float) -> np.ndarray:
    """``P_n[L](R)`` for ``L = smooth_radiance``: the normalised lobe's moments are
    ``E[d] = (n+1)/(n+2) R`` and ``E[d dᵀ] = I/(n+3) + n/(n+3) R Rᵀ``.  ``r (..., 3)``."""
    r = np.asarray(r, float)
    lin = (n + 1.0) / (n + 2.0) * np.einsum("ci,...i->...c", _B, r)
    trace = np.einsum("cii->c", _C)
    quad = trace / (n + 3.0) + n / (n + 3.0) * np.einsum("cij,...i,...j->...c", _C, r, r)
    return _A + lin + quad


def lobe_profile(size: int = 8, exponents=LOBE_EXPONENTS) -> list[dict[str, Any]]:
    """Every method of PREFILTER_METHODS at every exponent on a smooth cube map: finiteness, error
    against the closed form, and against the plain texel values (the limit n → ∞)."""
    em = render_smooth("cubemap", size)
    dirs = em.directions()
    rows = []
    for n in exponents:
        truth = phong_closed_form(dirs, n)
        for meth in PREFILTER_METHODS.names():
            with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"):
                out = PREFILTER_METHODS.get(meth)(em, float(n), CUBE, size)
            px = out.pixels.astype(np.float64)
            rows.append(
                {
                    "method": meth,
                    "n": n,
                    "size": size,
                    "finite": bool(np.isfinite(px).all()),
                    "error_closed_form": float(
                        np.sqrt(np.mean((px - truth) ** 2) / np.mean(truth**2))
                    ),
                    "error_vs_plain_lookup": rel_rmse_luminance(out, em),
                    "black_fraction": float(np.mean(luminance(px) <= 0)),
                }
            )
    return rows


def blinn_grazing(
    h: float = 128.0, size: int = 32, angles=VIEW_ANGLES_DEG, points: int = 64, samples: int = 1024
) -> list[dict[str, Any]]:
    """``blinn_phong`` chain lookup at R = reflect(E, N) vs the normalised Blinn–Phong
    reflectance integral (``probes_synth.reference_shading``, ``k_d = 0``) per view angle."""
    import probes_synth
    from probes_synth import Material, reference_shading

    sky = dataclasses.replace(probes_synth.DEFAULT_PROBE, sun_radius_deg=0.0, patches=())
    em = probes_synth.render(sky, "cubemap", size, samples_per_axis=3)
    chain = build_mipchain(em, "blinn_phong", levels=6, size=size, method="sh")
    rng = np.random.default_rng(3)
    nrm = rng.normal(size=(points, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    t = np.cross(nrm, rng.normal(size=(points, 3)))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    mat = Material(
        "blinn_phong", (1, 1, 1), (1, 1, 1), k_D=0.0, k_S=1.0, exponent=h, normalized=True
    )
    rows = []
    for deg in angles:
        a = np.radians(deg)
        view = np.cos(a) * nrm + np.sin(a) * t
        refl = 2.0 * np.sum(view * nrm, axis=1, keepdims=True) * nrm - view
        got = chain.lookup(refl, h).astype(np.float64)
        ref = reference_shading(sky, nrm, view, mat, samples=samples, batches=8)
        y, yr = luminance(got), luminance(ref.value)
        yc = y * np.cos(a)  # the lookup scaled by N·V

        def rel(u: np.ndarray, yr: np.ndarray = yr) -> float:
            return float(np.sqrt(np.mean((u - yr) ** 2) / np.mean(yr**2)))

        rows.append(
            {
                "view_angle_deg": deg,
                "h": h,
                "error": rel(y),
                "error_times_ndotv": rel(yc),
                "mean_ratio": float(np.mean(y) / np.mean(yr)),
                "reference_rel_sigma": float(
                    np.sqrt(np.mean(luminance(ref.error) ** 2) / np.mean(yr**2))
                ),
            }
        )
    return rows


def sun_scene(ratio: float):
    """Uniform sky (1), darker ground (0.5), a 3° sun of ``ratio`` × the sky."""
    import probes_synth

    return dataclasses.replace(
        probes_synth.DEFAULT_PROBE,
        patches=(),
        zenith=(1, 1, 1),
        horizon=(1, 1, 1),
        ground=(0.5, 0.5, 0.5),
        sun_rgb=(ratio, ratio, ratio),
    )


def hdr_profile(size: int = 32, ratios=SUN_RATIOS, lobe_n=(100.0, 1000.0)) -> list[dict]:
    """SH irradiance error and negative lobes (orders 2/8, window none/hann, ± sun
    extraction) vs brute, and narrow-lobe methods vs brute, per sun ratio."""
    import probes_synth

    rows = []
    for ratio in ratios:
        scene = sun_scene(ratio)
        em = probes_synth.render(scene, "latlong", size, samples_per_axis=4)
        ref = prefilter_brute(em, 1.0, "latlong", size // 2)
        my = float(np.mean(luminance(ref.pixels)))
        for order in (2, 8):
            for window in ("none", "hann"):
                for sun in (False, True):
                    out = sh_irradiance(em, order, window, sun, ref)
                    rows.append(
                        {
                            "kind": "irradiance",
                            "ratio": ratio,
                            "order": order,
                            "window": window,
                            "sun_extracted": sun,
                            "error": rel_rmse_luminance(out, ref),
                            "neg": min(0.0, float(luminance(out.pixels).min())) / my,
                        }
                    )
        cube = probes_synth.render(scene, "cubemap", size, samples_per_axis=4)
        for n in lobe_n:
            rb = prefilter_brute(cube, n, "cubemap", size // 2)
            for meth in ("spatial", "sh", "fis"):
                out = PREFILTER_METHODS.get(meth)(cube, n, CUBE, size // 2)
                rows.append(
                    {
                        "kind": "lobe",
                        "ratio": ratio,
                        "n": n,
                        "method": meth,
                        "error": rel_rmse_luminance(out, rb),
                        "finite": bool(np.isfinite(out.pixels).all()),
                    }
                )
    return rows


@SECTIONS.register("stability")
def run(cfg: Config) -> SectionResult:
    res = SectionResult("stability")
    size = cfg.size(64, 16)
    sing = []
    for proj in SINGULAR_SETS:
        sing += singular_profile(proj, size)
    res.rows += [{"study": "singular", **r} for r in sing]
    series: dict[str, list[tuple[float, float, str]]] = {}
    for r in sing:
        x = max(r["delta_deg"], 1e-5)  # δ = 0 drawn at 1e-5°
        series.setdefault(f"{r['projection']}: {r['set']}", []).append((x, r["error"], ""))
    res.charts.append(
        Chart(
            "stability_singular",
            f"bilinear lookup error vs angle from each "
            f"singular set (size {size}; δ=0 drawn at 1e-5°)",
            "angle from the singular set [deg]",
            "max relative error",
            series,
            pareto=False,
            lines=True,
        )
    )
    tab = []
    for proj, sets in SINGULAR_SETS.items():
        for name in sets:
            rr = [r for r in sing if r["projection"] == proj and r["set"] == name]
            on = rr[0]
            tab.append(
                [
                    proj,
                    name,
                    on["error"],
                    max(r["error"] for r in rr),
                    on["interior_error"],
                    all(r["finite"] for r in rr),
                ]
            )
    res.tables.append(
        md_table(["projection", "set", "error on it", "max over δ", "interior max", "finite"], tab)
    )

    lobes = lobe_profile(8)
    res.rows += [{"study": "lobes", **r} for r in lobes]
    ls: dict[str, list[tuple[float, float, str]]] = {}
    for r in lobes:
        ls.setdefault(r["method"], []).append((max(r["n"], 0.1), r["error_closed_form"], ""))
    res.charts.append(
        Chart(
            "stability_lobes",
            "prefilter error vs Phong exponent (cube 6×8², smooth radiance; n=0 drawn at 0.1)",
            "Phong exponent n",
            "relative RMSE vs closed form",
            ls,
            pareto=False,
            lines=True,
        )
    )
    res.tables.append(
        md_table(
            ["method"] + [f"n={n:g}" for n in LOBE_EXPONENTS],
            [
                [m]
                + [
                    next(r["error_closed_form"] for r in lobes if r["method"] == m and r["n"] == n)
                    for n in LOBE_EXPONENTS
                ]
                for m in PREFILTER_METHODS.names()
            ],
        )
    )

    blinn = blinn_grazing(samples=256 if cfg.scale < 0.3 else 1024)
    res.rows += [{"study": "blinn_grazing", **r} for r in blinn]
    res.charts.append(
        Chart(
            "stability_blinn",
            "blinn_phong chain (h=128) vs Blinn–Phong integral by view angle",
            "90° − view angle [deg]",
            "relative RMSE",
            {
                "blinn_phong lookup": [
                    (max(90 - r["view_angle_deg"], 0.5), r["error"], "") for r in blinn
                ],
                "lookup × N·V": [
                    (max(90 - r["view_angle_deg"], 0.5), r["error_times_ndotv"], "") for r in blinn
                ],
            },
            pareto=False,
            lines=True,
        )
    )
    res.tables.append(
        md_table(
            ["view angle", "e_rel", "e_rel of lookup × N·V", "chain/reference mean", "ref σ"],
            [
                [
                    r["view_angle_deg"],
                    r["error"],
                    r["error_times_ndotv"],
                    r["mean_ratio"],
                    r["reference_rel_sigma"],
                ]
                for r in blinn
            ],
        )
    )

    # lat-long 64×32 at least: at 32×16 one texel (0.038 sr) exceeds extract_sun's
    # max_solid_angle (0.02 sr) and the sun is never extracted
    hdr_size = 32 if cfg.scale >= 0.5 else 16
    hdr = hdr_profile(hdr_size, SUN_RATIOS if not cfg.quick else SUN_RATIOS[::2])
    res.rows += [{"study": "hdr", **r} for r in hdr]
    hs: dict[str, list[tuple[float, float, str]]] = {}
    for r in hdr:
        if r["kind"] == "irradiance":
            lab = f"SH L{r['order']} {r['window']}{' +sun' if r['sun_extracted'] else ''}"
        else:
            lab = f"{r['method']} n={r['n']:g}"
        hs.setdefault(lab, []).append((r["ratio"], max(r["error"], 1e-8), ""))
    res.charts.append(
        Chart(
            "stability_hdr",
            "error vs sun / sky radiance ratio",
            "sun / sky",
            "relative RMSE vs brute",
            hs,
            pareto=False,
            lines=True,
        )
    )
    irr = [r for r in hdr if r["kind"] == "irradiance"]
    res.tables.append(
        md_table(
            ["sun/sky", "order", "window", "sun extracted", "e_rel", "most negative / mean"],
            [
                [r["ratio"], r["order"], r["window"], r["sun_extracted"], r["error"], r["neg"]]
                for r in irr
            ],
        )
    )
    nf = nonfinite_profile()
    res.rows += [{"study": "nonfinite", **r} for r in nf]
    res.tables.append(
        md_table(
            ["method (raw NaN/Inf input, no repair)", "non-finite output"],
            [[r["method"], r["nonfinite_fraction"]] for r in nf],
        )
    )
    res.notes.append(f"singular-set deltas (deg): {DELTAS_DEG}")
    return res


def nonfinite_profile(size: int = 16, n: float = 10.0) -> list[dict[str, Any]]:
    """Each method on a smooth cube map with one NaN, one +Inf and one negative texel,
    without any repair: the fraction of non-finite output texels."""
    em = render_smooth("cubemap", size)
    px = em.pixels.copy()
    px[0, 3, 3, 1] = np.nan
    px[2, 1, 1, 0] = np.inf
    px[3, 2, 2, :] = -5.0
    bad = em.with_pixels(px)
    rows = []
    for meth in PREFILTER_METHODS.names():
        with np.errstate(invalid="ignore", over="ignore"):
            out = PREFILTER_METHODS.get(meth)(bad, n, CUBE, size)
        rows.append(
            {"method": meth, "n": n, "nonfinite_fraction": float(np.mean(~np.isfinite(out.pixels)))}
        )
    return rows
