"""Every command shown in README.md and docs/*.md runs, as written, on small inputs.

The commands are *extracted* from the fenced blocks of the documents at collection
time, so a command added to the docs is picked up without touching this file:

* every line ``uv run envmap ...`` or ``envmap ...`` (an optional ``$`` prompt, ``\\``
  continuations joined, ``# comments`` dropped) of every fenced block whose language is
  ``sh``, ``console``, ``bash``, ``shell`` or none, in README.md and docs/*.md;
* every fenced ``python`` block of README.md (standing alone) and of docs/*.md (given
  the names of :data:`PY_PRELUDE`: ``em``, ``dirs``, ``normals``), run as a script.

Each runs in its own empty folder holding the small inputs of :data:`FIXTURES` under the
names the documents use (``probe.exr``, ``ball.png``, ``b1.jpg`` …), through
``envmap.cli.main(argv)``, with the value substitutions of :data:`SHRINK` /
:data:`APPEND` (documented sizes that would take minutes; everything else runs exactly
as written — in particular the README's ``prefilter … --levels 9 --size 256``, which
with the old ``method="brute"`` default took > 150 s for level 0 alone on this 64×128
probe and must now finish within :data:`TIME_LIMIT_S`).  Each must exit 0 within
:data:`TIME_LIMIT_S` and its stated output must exist and be sane (finite, the stated
projection and size; see :data:`CHECKS`).  Commands that are not meant to run here are
listed in :data:`NOT_RUN` with the reason; every entry there must still match a command
in the docs.

To extend: a new input name → a builder in :data:`FIXTURES`; a new slow option → a row
of :data:`SHRINK` (python: :data:`PY_SHRINK`); a new subcommand → an entry of
:data:`CHECKS`.  Failures name the document, the line and the command as run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import glob
import json
import math
import os
import re
import resource
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import envmap
import probes_synth as ps
from envmap.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
#: fence languages whose lines are shell commands
SHELL_LANGS = {"", "sh", "console", "bash", "shell", "zsh"}
#: bound per command on its CPU time (seconds: this process, all threads, plus the child
#: processes it reaped), which the other jobs on a shared machine do not inflate the way
#: they inflate wall time.  Measured here: ≤ 8.6 s (the demo), the README's prefilter
#: chain 1.6 s; with the old ``method="brute"`` default level 0 alone took > 110 s.
TIME_LIMIT_S = 60.0
#: wall-clock bound, which is what bounds the batch commands (their workers are forked
#: by a pool's server process, not reaped by this one, so their CPU is not counted):
#: ≤ 17 s measured at load average 5 on 2 cores; 7× margin for a busier machine
WALL_LIMIT_S = 120.0


# ---- extraction -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class DocCommand:
    doc: str  # path relative to the repository
    line: int  # 1-based line of the command's first line
    text: str  # as written (continuations joined, comment removed)
    tokens: tuple[tuple[str, bool], ...]  # (value, was quoted) after ``envmap``

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}: {self.text}"


_FENCE = re.compile(r"^\s*(`{3,}|~{3,})\s*([\w+-]*)")
_TOKEN = re.compile(r"'[^']*'|\"[^\"]*\"|[^\s'\"]+")


def fenced_blocks(path: Path) -> list[tuple[str, int, list[str]]]:
    """``(language, first content line (1-based), lines)`` of each fenced block."""
    out, lines = [], path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, lang, start, body = m.group(1), m.group(2).lower(), i + 2, []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(fence):
            body.append(lines[i])
            i += 1
        out.append((lang, start, body))
        i += 1
    return out


def _tokens(text: str) -> list[tuple[str, bool]]:
    toks = []
    for t in _TOKEN.findall(text):
        if t.startswith("#"):
            break  # a shell comment
        quoted = t[0] in "'\"" and t[-1] == t[0] and len(t) >= 2
        toks.append((t[1:-1] if quoted else t, quoted))
    return toks


def doc_commands() -> list[DocCommand]:
    cmds = []
    for path in DOCS:
        rel = path.relative_to(REPO).as_posix()
        for lang, start, body in fenced_blocks(path):
            if lang not in SHELL_LANGS:
                continue
            k = 0
            while k < len(body):
                first, text = k, body[k].strip()
                while text.endswith("\\") and k + 1 < len(body):
                    k += 1
                    text = text[:-1].rstrip() + " " + body[k].strip()
                k += 1
                text = text.removeprefix("$ ")
                toks = _tokens(text)
                words = [v for v, _ in toks]
                if words[:3] == ["uv", "run", "envmap"]:
                    toks = toks[3:]
                elif words[:1] == ["envmap"]:
                    toks = toks[1:]
                else:
                    continue  # not an envmap command (pytest, dask, python …)
                shown = re.split(r"\s#", text)[0].strip()
                cmds.append(DocCommand(rel, start + first, shown, tuple(toks)))
    return cmds


def python_blocks() -> list[tuple[str, int, str]]:
    """``(doc, first line, code)`` of every fenced python block of README.md and docs/."""
    return [
        (path.relative_to(REPO).as_posix(), start, "\n".join(body))
        for path in DOCS
        for lang, start, body in fenced_blocks(path)
        if lang in ("python", "py")
    ]


#: (doc, regex searched in the command text, why it is not run here)
NOT_RUN: list[tuple[str, str, str]] = [
    ("docs/cli.md", r"^envmap \[--debug\]", "synopsis of the command line, not a command"),
    ("docs/batch.md", r"^envmap batch SPEC\.toml \[", "synopsis (placeholders in brackets)"),
    ("docs/batch.md", r"^envmap batch STEP IN_GLOB\.\.\.", "synopsis (placeholders)"),
    (
        "docs/batch.md",
        r"--dask tcp://HEAD:8786",
        "needs a running Dask cluster at tcp://HEAD:8786 and a shared file system; "
        "the same step with --dask local is run",
    ),
    *[
        (
            doc,
            r"^(uv run )?envmap view ",
            "serves the page until Ctrl-C; tests/test_view.py "
            "starts `envmap view` on such inputs and drives it in headless chromium",
        )
        for doc in ("README.md", "docs/view.md")
    ],  # fmt: skip
]


def _not_run_reason(cmd: DocCommand) -> str | None:
    for doc, pattern, reason in NOT_RUN:
        if cmd.doc == doc and re.search(pattern, cmd.text):
            return reason
    return None


ALL_COMMANDS = doc_commands()
RUNNABLE = [c for c in ALL_COMMANDS if _not_run_reason(c) is None]


# ---- substitutions --------------------------------------------------------------------
#: (subcommand or "*", option) → value used instead of the documented one, and why.
#: ``prefilter`` is deliberately absent: its documented sizes must be fast as written.
SHRINK: dict[tuple[str, str], tuple[str, str]] = {
    ("convert", "--size"): ("32", "6×512² area conversions are slow on 2 shared cores"),
    ("ball", "--size"): ("32", "the 64-texel test photo holds no more detail"),
    ("synth", "--size"): ("16", "ray tracing 6×128² texels takes a while"),
    ("batch", "--size"): ("16", "several inputs per batch"),
    ("batch", "--jobs"): ("1", "the machine has 2 cores shared by many"),
    ("bench", "--repeats"): ("1", "timing repeats measure nothing here"),
    ("bench", "--sections"): ("planner", "one cheap section (see APPEND)"),
    ("*", "--spp"): ("1", "samples per texel axis: 1² instead of K²"),
    ("*", "--samples-per-axis"): ("1", "samples per texel axis: 1² instead of K²"),
}
#: subcommand → options appended unless the command already gives them, and why
APPEND: dict[str, tuple[list[str], str]] = {
    "bench": (
        ["--tiny", "--no-charts", "--sections", "planner"],
        "the suite's smoke-test sizes; one section (the full tiny run is 40 s, "
        "tests/test_bench_suite.py runs every section)",
    ),
    "batch": (["--jobs", "1"], "one worker (--dask local: 7 s instead of 19 s)"),
    "demo": (["--size", "16"], "the demo's probe size (default 128: ~15 s)"),
    "synth": (["--samples-per-axis|--spp", "1"], "1 sample per texel instead of 4²"),
    "shade": (["--size", "16"], "figure tile size (default 128)"),
}
#: regex → replacement applied to the python blocks, and why
PY_SHRINK: list[tuple[str, str, str]] = [
    (r"(envmap\.convert\([^)]*size=)\d+", r"\g<1>32", "a 6×512² area conversion is slow"),
    (r"width=512, height=512", "width=48, height=48", "a 512² render with IBL is slow"),
    (r"(render_probe\(.*\"cubemap\", )128", r"\g<1>16", "ray tracing 6×128² texels"),
    (r"\b(spp|samples_per_axis)=\d+", r"\g<1>=1", "1 sample per texel / pixel axis"),
]
#: names the docs' python snippets use without defining them (the README's blocks
#: define everything they use): name → value built in the working folder
PY_PRELUDE: dict[str, Callable[[], object]] = {
    "em": lambda: envmap.load("probe.exr"),
    "dirs": lambda: _unit_vectors(64),
    "normals": lambda: _unit_vectors(64),
}


def _unit_vectors(n: int) -> np.ndarray:
    v = np.random.default_rng(7).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _known_option(sub: str, spelling: str) -> str:
    """The first of ``a|b|…`` that the ``envmap sub`` parser knows (options renamed)."""
    names = spelling.split("|")
    for action in build_parser()._subparsers._group_actions[0].choices[sub]._actions:
        for n in names:
            if n in action.option_strings:
                return n
    return names[0]


def substituted(cmd: DocCommand) -> list[tuple[str, bool]]:
    toks = list(cmd.tokens)
    sub = toks[0][0] if toks else ""
    out, i = [], 0
    while i < len(toks):
        v, q = toks[i]
        key = (sub, v) if (sub, v) in SHRINK else ("*", v)
        if key in SHRINK and i + 1 < len(toks):
            out += [(v, q), (SHRINK[key][0], False)]
            i += 2
            continue
        out.append((v, q))
        i += 1
    extra, _ = APPEND.get(sub, ([], ""))
    given = {v for v, _ in out}
    j = 0
    while j < len(extra):
        opt = _known_option(sub, extra[j]) if "|" in extra[j] else extra[j]
        takes_value = j + 1 < len(extra) and not extra[j + 1].startswith("--")
        if opt not in given:
            out.append((opt, False))
            if takes_value:
                out.append((extra[j + 1], False))
        j += 2 if takes_value else 1
    return out


def expand_globs(toks: list[tuple[str, bool]]) -> list[str]:
    """What the shell passes: unquoted globs expanded in the working folder (sorted,
    left as written when nothing matches, as bash does); quoted ones left for envmap."""
    argv = []
    for v, quoted in toks:
        if not quoted and any(c in v for c in "*?[") and not v.startswith("-"):
            hits = sorted(glob.glob(v))
            argv += hits or [v]
        else:
            argv.append(v)
    return argv


# ---- small inputs ---------------------------------------------------------------------
def _probe() -> envmap.EnvMap:
    # the sky + sun scene at 64×128: small, but a brute 6×256² level 0 from it takes
    # minutes (measured > 150 s), so the README's prefilter command tests the default
    return ps.render_probe(ps.get_scene("sky_sun"), "latlong", 64)


def _write_jpeg(path: Path, codes: np.ndarray, exposure_time: float | None = None) -> None:
    import OpenImageIO as oiio

    h, w, c = codes.shape
    spec = oiio.ImageSpec(w, h, c, "uint8")
    if exposure_time is not None:
        spec.attribute("ExposureTime", float(exposure_time))
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec), oiio.geterror()
    out.write_image(np.ascontiguousarray(codes))
    out.close()


def _brackets(d: Path, stem: str, radiance: np.ndarray, times=(1 / 4, 1.0, 4.0)) -> None:
    # a plain gamma-2.2 camera, 8-bit, EXIF ExposureTime (what `envmap merge` reads)
    for k, t in enumerate(times):
        codes = np.round(255 * np.clip(radiance * t, 0, 1) ** (1 / 2.2)).astype(np.uint8)
        _write_jpeg(d / f"{stem}{k + 1}.jpg", codes, t)


def _ball_photo(probe: envmap.EnvMap, yaw_deg: float) -> np.ndarray:
    """A 128×160 photo of a chrome ball (radius 44 px) in front of a darker wall."""
    r = 44
    ball = envmap.convert(probe, "mirror_ball", size=2 * r, filter="area",
                          rotation=(-yaw_deg, 0.0, 0.0)).pixels  # fmt: skip
    yy, xx = np.mgrid[0:128, 0:160].astype(np.float64)
    img = (0.05 + 0.02 * np.sin(xx / 9.0) * np.cos(yy / 7.0))[..., None] * np.ones(3)
    t = (np.arange(2 * r) + 0.5) / (2 * r)
    inside = np.hypot(2 * t[None, :] - 1, 2 * t[:, None] - 1) <= 1.0
    y0, x0 = 64 - r, 78 - r
    patch = img[y0 : y0 + 2 * r, x0 : x0 + 2 * r]
    patch[inside] = ball[inside]
    return img.astype(np.float32)


def _fx_probe(d: Path, probe: envmap.EnvMap) -> None:
    envmap.save(probe, str(d / "probe.exr"))


def _fx_probes_folder(d: Path, probe: envmap.EnvMap) -> None:
    # batch globs: probes/*.exr, probes/**/*.exr, probes/*.hdr (distinct stems)
    small = envmap.convert(probe, "latlong", size=16, filter="area")
    (d / "probes" / "sub").mkdir(parents=True)
    for name in ("probes/a.exr", "probes/b.exr", "probes/sub/c.exr", "probes/d.hdr"):
        envmap.save(small, str(d / name))
    # the real probes' path in the docs (shade --gallery --env tests/data/probes/…)
    (d / "tests" / "data" / "probes").mkdir(parents=True)
    for name in ("apartment", "dawn", "esplanade"):
        envmap.save(small, str(d / "tests" / "data" / "probes" / f"{name}.exr"))


def _fx_ball_png(d: Path, probe: envmap.EnvMap) -> None:
    # pixels only (no envmap metadata), like a photo: `--from mirror_ball` is needed
    from envmap.hdr.io import write_image

    write_image(str(d / "ball.png"), envmap.convert(probe, "mirror_ball", size=64).pixels)


def _fx_brackets(d: Path, probe: envmap.EnvMap) -> None:
    _brackets(d, "b", probe.pixels.astype(np.float64))  # b1.jpg b2.jpg b3.jpg


def _fx_ball_photos(d: Path, probe: envmap.EnvMap) -> None:
    from envmap.hdr.io import write_image

    for name, yaw in (("view0", 0.0), ("view90", 90.0), ("view1", 90.0)):
        photo = _ball_photo(probe, yaw)
        write_image(str(d / f"{name}.jpg"), photo)  # one 8-bit photo per view
        write_image(str(d / f"{name}.exr"), photo)  # one merged HDR photo per view
        _brackets(d, f"{name}_", photo.astype(np.float64))  # view0_1.jpg …


def _fx_aliases(d: Path, probe: envmap.EnvMap) -> None:
    # other names a doc may give a lat-long probe
    for name in ("in.exr", "input.exr"):
        shutil.copy(d / "probe.exr", d / name)


#: builders of the inputs the documents name; each writes into the folder given (in
#: this order: a later one may copy an earlier one's file)
FIXTURES: dict[str, Callable[[Path, envmap.EnvMap], None]] = {
    "probe.exr": _fx_probe,
    "probes/ and tests/data/probes/": _fx_probes_folder,
    "ball.png": _fx_ball_png,
    "b1.jpg b2.jpg b3.jpg": _fx_brackets,
    "view0/view90/view1 .jpg .exr, view*_N.jpg": _fx_ball_photos,
    "in.exr input.exr": _fx_aliases,
}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("doc_inputs")
    probe = _probe()
    for build in FIXTURES.values():
        build(d, probe)
    return d


# ---- result checks --------------------------------------------------------------------
def _finite_map(path: str, where: str, to: str | None = None, size: int | None = None):
    assert os.path.isfile(path), f"{where}: {path} was not written"
    em = envmap.load(path)
    assert np.isfinite(em.pixels).all(), f"{where}: {path} has non-finite pixels"
    if to is not None:
        assert em.projection.name == to, f"{where}: {path} is {em.projection.name}, not {to}"
    if size is not None:
        assert em.size == size, f"{where}: {path} has size {em.size}, not {size}"
    return em


def _finite_image(path: str, where: str) -> np.ndarray:
    """An image that is not an environment map (a photo, a rendering)."""
    from envmap.hdr.io import read_image

    assert os.path.isfile(path), f"{where}: {path} was not written"
    px = np.asarray(read_image(str(path))[0])
    assert px.ndim == 3 and px.size and np.isfinite(px).all(), f"{where}: {path} {px.shape}"
    return px


def _check_map(args, stdout, where):
    _finite_map(args.output, where, getattr(args, "to", None), getattr(args, "size", None))


def _check_merge(args, stdout, where):
    px = _finite_image(args.output, where)  # a photo: same shape as the brackets
    shape = _finite_image(args.images[0], where).shape[:2]
    assert px.shape[:2] == shape, f"{where}: merged {px.shape} from {shape} brackets"
    assert (px >= 0).all() and px.max() > 0, f"{where}: merged HDR not positive"


def _check_irradiance(args, stdout, where):
    _check_map(args, stdout, where)
    if isinstance(args.sh_json, str):
        _check_sh_json(json.loads(Path(args.sh_json).read_text()), args.order, where)


def _check_sh_json(sh, order, where):
    c = np.asarray(sh["coefficients"], dtype=np.float64)
    assert c.shape[0] == (order + 1) ** 2 and np.isfinite(c).all(), f"{where}: SH {c.shape}"
    return c


def _latlong_flux(em) -> np.ndarray:
    """Σ Ω L of a lat-long with the row solid angles in closed form,
    Ω_j = (2π/W)(cos θ_j − cos θ_{j+1}), θ from the top row (independent of envmap)."""
    h, w = em.shape[:2]
    th = np.linspace(0.0, math.pi, h + 1)
    om = (2 * math.pi / w) * (np.cos(th[:-1]) - np.cos(th[1:]))
    return np.einsum("j,jic->c", om, em.pixels.astype(np.float64))


def _check_sh(args, stdout, where):
    if not args.json:
        assert stdout.strip(), f"{where}: nothing printed"
        return
    c = _check_sh_json(json.loads(stdout), args.order, where)
    em = envmap.load(args.input)
    if em.projection.name == "latlong":
        # L00 = Σ Ω L Y00, Y00 = 1/(2√π): the flux, with Ω in closed form; measured 3.7e-15
        # relative (float64 sums in another order), bound 1e-12
        flux = _latlong_flux(em)
        np.testing.assert_allclose(c[0], flux / (2 * math.sqrt(math.pi)), rtol=1e-12,
                                   err_msg=where)  # fmt: skip


def _check_info(args, stdout, where):
    if args.json:
        info = json.loads(stdout)
        em = envmap.load(args.input)
        assert info["shape"] == list(em.shape) and np.isfinite(info["flux"]).all(), where
        if em.projection.name == "latlong":
            # Σ Ω L with Ω in closed form: measured 2.9e-15 relative, bound 1e-12
            np.testing.assert_allclose(info["flux"], _latlong_flux(em), rtol=1e-12,
                                       err_msg=where)  # fmt: skip
    else:
        assert "projection" in stdout, f"{where}: {stdout[:200]}"


def _check_prefilter(args, stdout, where):
    from envmap.prefilter import load_mipchain, load_mipchain_exr

    out = args.output.rstrip("/")
    chain = (load_mipchain_exr if out.lower().endswith(".exr") else load_mipchain)(out)
    if args.levels == "auto":  # sizes by the lobe: the design's own, within its cap
        assert chain.design is not None, f"{where}: no design recorded"
        assert [lv.size for lv in chain.levels] == chain.design["sizes"], where
        assert chain.design["predicted_error"] <= chain.design["tolerance"], where
        return
    n0 = args.size if args.size is not None else envmap.load(args.input).size
    levels = int(args.levels) if args.levels is not None else int(math.log2(n0)) + 1
    assert chain.num_levels == levels, f"{where}: {chain.num_levels} levels, not {levels}"
    sizes = [lv.size for lv in chain.levels]
    assert sizes == [max(1, n0 >> m) for m in range(levels)], f"{where}: sizes {sizes}"
    for m, lv in enumerate(chain.levels):
        assert np.isfinite(lv.pixels).all() and lv.pixels.min() >= 0, f"{where}: level {m}"


def _check_png(path, where):
    import OpenImageIO as oiio

    assert os.path.isfile(path), f"{where}: {path} was not written"
    img = oiio.ImageBuf(str(path))
    assert img.spec().width > 0 and img.spec().nchannels in (3, 4), f"{where}: {path}"


def _check_preview(args, stdout, where):
    _check_png(args.output, where)


def _check_shade(args, stdout, where):
    if args.gallery:
        pngs = sorted(Path(args.gallery).glob("*.png"))
        assert pngs, f"{where}: no PNG in {args.gallery}"
        for p in pngs:
            _check_png(p, where)
        return
    img = _finite_image(args.output, where)
    assert img.max() > 0, f"{where}: black image"
    if args.preview:
        _check_png(args.preview, where)


def _check_batch(args, stdout, where):
    rep = json.loads(Path(args.report or Path(args.out) / "envmap_batch_report.json").read_text())
    s = rep["summary"]
    assert s["failed"] == 0 and s["total"] >= 1 and s["ok"] + s["skipped"] == s["total"], (
        f"{where}: {s}"
    )
    for f in rep["files"]:
        for o in f["outputs"]:
            assert os.path.exists(o), f"{where}: {o} listed but missing"


def _check_demo(args, stdout, where):
    d = Path(args.out)
    maps = sorted(d.glob("probe_*.exr"))
    assert len(maps) >= 5 and (d / "contact_sheet.png").is_file(), f"{where}: {maps}"
    for p in maps:
        _finite_map(str(p), where)
    # the chain the demo says it writes (issue 16: it used to write none), and figures
    manifest = json.loads((d / "chain" / "manifest.json").read_text())
    assert len(manifest["levels"]) >= 2, f"{where}: {manifest}"
    for name in ("shaded.png", "envmap_vs_raytrace.png"):
        assert (d / name).is_file(), f"{where}: {name} missing"


def _check_bench(args, stdout, where):
    rec = json.loads((Path(args.out) / "bench.json").read_text())
    assert rec, f"{where}: empty bench.json"


def _check_export(args, stdout, where):
    """The files exist; a KTX2/DDS/KTX1 cube reads back through envmap.load as a finite,
    non-negative cube map at every level; a glTF names PNG faces that exist."""
    out = args.output.rstrip("/")
    assert os.path.exists(out), f"{where}: {out} was not written"
    if out.lower().endswith((".ktx2", ".dds", ".ktx")):
        levels = envmap.export.read_cube(out)["levels"]
        for m in range(len(levels)):
            em = envmap.load(out, part=m)
            assert em.projection.name == "cubemap", f"{where}: level {m} {em.projection.name}"
            assert np.isfinite(em.pixels).all() and em.pixels.min() >= 0, f"{where}: level {m}"
    elif out.lower().endswith(".gltf"):
        g = json.loads(Path(out).read_text())
        for img in g["images"]:
            assert (Path(out).parent / img["uri"]).is_file(), f"{where}: {img['uri']} missing"
    else:
        assert os.path.isdir(out) and os.listdir(out), f"{where}: empty folder {out}"


def _check_help(args, stdout, where):
    pass  # main() returned 0; the text is checked in _run (no parsed args for --help)


#: subcommand → check of its result: (parsed args, stdout, "doc:line: command")
CHECKS: dict[str, Callable] = {
    "convert": _check_map,
    "synth": _check_map,
    "ball": _check_map,
    "irradiance": _check_irradiance,
    "merge": _check_merge,
    "sh": _check_sh,
    "info": _check_info,
    "prefilter": _check_prefilter,
    "export": _check_export,
    "preview": _check_preview,
    "shade": _check_shade,
    "batch": _check_batch,
    "demo": _check_demo,
    "bench": _check_bench,
}

_OUTPUT_ATTRS = ("output", "out", "sh_json", "preview", "gallery", "report")


def _outputs(args) -> list[str]:
    return [v for k in _OUTPUT_ATTRS if isinstance(v := getattr(args, k, None), str)]


def _remove(path: str) -> None:
    p = Path(path.rstrip("/"))
    if p.is_dir():
        shutil.rmtree(p)
    elif p.exists():
        p.unlink()


@contextlib.contextmanager
def _timer():
    """Yields a dict that gets ``cpu`` (s: this process's threads + reaped children) and
    ``wall`` (s) when the block ends."""

    def cpu() -> float:
        ch = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.process_time() + ch.ru_utime + ch.ru_stime

    t = {}
    c0, w0 = cpu(), time.perf_counter()
    try:
        yield t
    finally:
        t["cpu"], t["wall"] = cpu() - c0, time.perf_counter() - w0


def _assert_time(t: dict, head: str) -> None:
    print(f"{head.splitlines()[0]}\n  {t['cpu']:.1f} s CPU, {t['wall']:.1f} s wall")  # -s
    assert t["cpu"] <= TIME_LIMIT_S, f"{head}\n  took {t['cpu']:.1f} s CPU > {TIME_LIMIT_S} s"
    assert t["wall"] <= WALL_LIMIT_S, f"{head}\n  took {t['wall']:.1f} s > {WALL_LIMIT_S} s"


# ---- the tests ------------------------------------------------------------------------
def test_the_docs_show_commands():
    # the extraction works: the README's quick start alone has 17 commands
    readme = [c for c in ALL_COMMANDS if c.doc == "README.md"]
    assert len(readme) >= 17 and len(RUNNABLE) >= 25, [c.where for c in ALL_COMMANDS]
    assert any(c.text.startswith("uv run envmap prefilter probe.exr") for c in readme)


def test_not_run_entries_are_current():
    for doc, pattern, reason in NOT_RUN:
        hits = [c for c in ALL_COMMANDS if c.doc == doc and re.search(pattern, c.text)]
        assert hits, f"NOT_RUN entry ({doc}, {pattern!r}) matches no command any more"
        assert len(reason) > 10


@pytest.mark.parametrize("cmd", RUNNABLE, ids=[f"{c.doc}:{c.line}" for c in RUNNABLE])
def test_doc_command_runs(cmd, inputs, tmp_path, monkeypatch, capsys):
    cwd = tmp_path / "cwd"
    shutil.copytree(inputs, cwd)
    monkeypatch.chdir(cwd)
    toks = substituted(cmd)
    words = [v for v, _ in toks]
    head = f"{cmd.where}\n  run as: envmap {' '.join(words)}"
    if words and words[0] not in ("--help", "-h"):
        try:
            pre = build_parser().parse_args(words)
        except Exception as e:  # noqa: BLE001 - the message says which doc line
            pytest.fail(f"{head}\n  does not parse ({e}); fix the doc, or list it in NOT_RUN")
        for out in _outputs(pre):  # the documented output names may be inputs here
            _remove(out)
    argv = expand_globs(toks)
    with _timer() as t:
        code = main(argv)
    stdout, stderr = capsys.readouterr()
    assert code == 0, f"{head}\n  exit {code}:\n{stderr[-3000:]}"
    _assert_time(t, head)
    if words[0] in ("--help", "-h"):
        assert "convert" in stdout and "prefilter" in stdout, f"{head}\n{stdout[:500]}"
        return
    args = build_parser().parse_args(argv)
    check = CHECKS.get(args.command)
    assert check is not None, f"{head}\n  no result check for '{args.command}': add to CHECKS"
    check(args, stdout, head)


PY_BLOCKS = python_blocks()


@pytest.mark.parametrize("doc,line,code", PY_BLOCKS, ids=[f"{d}:{n}" for d, n, _ in PY_BLOCKS])
def test_python_block_runs(doc, line, code, inputs, tmp_path, monkeypatch, capsys):
    cwd = tmp_path / "cwd"
    shutil.copytree(inputs, cwd)
    monkeypatch.chdir(cwd)
    for pattern, repl, _why in PY_SHRINK:
        code = re.sub(pattern, repl, code)
    before = set(os.listdir(cwd))
    ns: dict = {"__name__": "__doc_block__"}
    if doc != "README.md":  # the README's blocks must stand alone
        ns.update({k: make() for k, make in PY_PRELUDE.items()})
    where = f"{doc}:{line}: the python block"
    with _timer() as t:
        try:
            exec(compile(code, f"{doc}:{line}", "exec"), ns)  # noqa: S102 - the docs' own code
        except Exception as e:  # noqa: BLE001 - say which doc block
            pytest.fail(f"{where} fails: {type(e).__name__}: {e}")
    _assert_time(t, where)
    # every file name in a string literal that was not an input must now exist
    names = set(re.findall(r"[\"']([\w./-]+\.(?:exr|hdr|png|jpg|json))[\"']", code))
    for name in sorted(names - before):
        assert os.path.exists(name), f"{where}: {name} was not written"
        if name.endswith(".exr") and os.path.isfile(name):
            _finite_map(name, where)
    # every array and map the block made is finite
    for k, v in ns.items():
        if isinstance(v, envmap.EnvMap):
            assert np.isfinite(v.pixels).all(), f"{where}: {k} not finite"
        elif isinstance(v, np.ndarray) and v.dtype.kind == "f":
            assert np.isfinite(v).all(), f"{where}: {k} not finite"
        elif hasattr(v, "levels") and hasattr(v, "lookup"):
            assert all(np.isfinite(lv.pixels).all() for lv in v.levels), f"{where}: {k}"


#: a relative path (``../x/y``) or a path into the machine's work folder
_PATHLIKE = re.compile(r"(?:\.\./)+[\w.-][\w./-]*|/work/[\w./-]+")


def test_docs_do_not_reach_outside_the_repository():
    """A user clones only this repository: no README/docs path may resolve outside it
    (relative paths are resolved from the document's folder; absolute paths into the
    developers' work folder are refused outright)."""
    bad = []
    for path in DOCS:
        for i, text in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for hit in _PATHLIKE.findall(text):
                inside = not hit.startswith("/") and (path.parent / hit).resolve().is_relative_to(
                    REPO.resolve()
                )
                if not inside:
                    bad.append(f"{path.relative_to(REPO)}:{i}: {hit}")
    assert not bad, "docs refer to paths outside the repository:\n" + "\n".join(bad)


def test_info_json_keys_are_documented(inputs, capsys):
    # every key `envmap info --json` prints is in the table of docs/colour.md
    assert main(["info", str(inputs / "probe.exr"), "--json"]) == 0
    keys = json.loads(capsys.readouterr().out)
    text = (REPO / "docs" / "colour.md").read_text(encoding="utf-8")
    section = text[text.index("### `envmap info` keys") :]
    section = section[: section.index("\n## ")]
    missing = [k for k in keys if f"`{k}`" not in section and f"`{k}." not in section]
    assert not missing, f"docs/colour.md's `envmap info` keys table lacks {missing}"
    # the keys of the nested objects (luminance, dynamic_range, sun): in that table or in
    # the statistics tables above it, as `key.sub`, `.sub` or `sub`
    nested = [
        f"{k}.{sub}"
        for k, v in keys.items()
        if isinstance(v, dict)
        for sub in v
        if not any(f"`{x}`" in text for x in (f"{k}.{sub}", f".{sub}", sub))
    ]
    assert not nested, f"docs/colour.md does not list {nested}"


# ---- the default prefilter method (auto) against a brute force written here -----------
def _brute(em, targets, kernel, integral):
    """``P(R) = Σ_i Ω_i K(R·d_i) L_i / I`` over every source texel (docs/conventions.md §4.1), with
    the reference's normalisation rule (``prefilter_brute``'s ``auto``): the analytic
    kernel integral ``I`` unless ``Σ Ω K / I`` deviates from 1 by more than 1e-2 at some
    target (a lobe too narrow for the grid), then ``Σ Ω K`` everywhere."""
    d = em.directions().reshape(-1, 3)
    w = kernel(targets.reshape(-1, 3) @ d.T) * em.solid_angle.reshape(1, -1)
    num = w @ em.pixels.reshape(-1, em.channels).astype(np.float64)
    ks = w.sum(axis=1)
    if np.max(np.abs(ks / integral - 1.0)) <= 1e-2:
        return num / integral
    return num / ks[:, None]


def test_default_phong_chain_matches_brute_force():
    # envmap.prefilter(em, ...) without method= (now auto) on the sky + sun + patches
    # cube 6×8², 4 levels: h_m = 2^(s(1 − m/(M−1)) + b), s = 10, b = 1 (docs/conventions.md §3.5),
    # phong lobe n = h, K = max(c, 0)^n, ∫K dω = 2π/(n + 1)
    em = ps.render(ps.DEFAULT_PROBE, "cubemap", 8)
    m_count = 4
    chain = envmap.prefilter(em, lobe="phong", levels=m_count, size=8)
    for m, lv in enumerate(chain.levels):
        n = 2.0 ** (10.0 * (1 - m / (m_count - 1)) + 1.0)
        ref = _brute(em, lv.directions(), lambda c, n=n: np.maximum(c, 0.0) ** n,
                     2 * math.pi / (n + 1))  # fmt: skip
        err = np.max(np.abs(lv.pixels.reshape(-1, 3) - ref) / ref)
        # measured ≤ 1.4e-5 (levels 0–2: the cube method's ε = 1e-5 cut-off; level 3:
        # brute, 4e-8); 7× margin.  The planner's own target is 1e-3: a switch to another
        # method that only just meets it shows up here.
        assert err <= 1e-4, f"level {m} (n = {n:g}): {err:.3g} off the brute-force integral"


def test_default_ggx_chain_matches_brute_force():
    # lobe="ggx" without method= (auto): level m has perceptual roughness
    # r_m = 1 − sqrt(1 − m/(M−1)), α = r² (Filament); the split-sum kernel about R is
    # K(c) = D(h) max(c, 0)/4 with (n·h)² = (1 + c)/2 and D = α²/(π((n·h)²(α² − 1) + 1)²)
    # (Karis 2013); its integral by quadrature here: I = 2π ∫₀¹ K(c) dc.  Level 0 (r = 0)
    # is the input itself.
    from scipy import integrate

    em = ps.render(ps.DEFAULT_PROBE, "cubemap", 16)
    m_count = 5
    chain = envmap.prefilter(em, lobe="ggx", levels=m_count, size=16)
    np.testing.assert_allclose(chain.levels[0].pixels, em.pixels, rtol=1e-6)
    for m, lv in enumerate(chain.levels[1:], 1):
        r = 1.0 - math.sqrt(1.0 - m / (m_count - 1))
        a2 = r**4

        def kernel(c, a2=a2):
            nh2 = (1.0 + c) / 2.0
            return a2 / (math.pi * (nh2 * (a2 - 1.0) + 1.0) ** 2) * np.maximum(c, 0.0) / 4.0

        integral = 2 * math.pi * integrate.quad(kernel, 0.0, 1.0, epsabs=1e-14, limit=200)[0]
        ref = _brute(em, lv.directions(), kernel, integral)
        err = np.max(np.abs(lv.pixels.reshape(-1, 3) - ref) / ref)
        # measured 5.9e-4, 3.2e-4, 4.7e-4, 5e-8 (levels 1–4): the cube method drops the
        # lobe's last 1e-4 of mass, which next to the bright sun is worth ~5e-4 of the
        # value; bound = the planner's 1e-3 target (1.7× margin)
        assert err <= 1e-3, f"level {m} (r = {r:.4g}): {err:.3g} off the brute-force integral"


# ---- the TOML examples -----------------------------------------------------------------
def _toml_blocks() -> list[tuple[str, int, str]]:
    return [
        (path.relative_to(REPO).as_posix(), start, "\n".join(body))
        for path in DOCS
        for lang, start, body in fenced_blocks(path)
        if lang == "toml"
    ]


@pytest.mark.parametrize("doc, line, text", _toml_blocks(), ids=lambda v: str(v)[:40])
def test_toml_block_parses_and_a_synth_scene_loads(doc, line, text, tmp_path):
    """Every ``toml`` block is valid TOML; a probes_synth scene (sky/objects, no camera:
    the ``envmap shade`` format has one) loads through ``probes_synth.load_scene`` as
    written — docs/probes_synth.md once wrote ``kind = "box"`` where the loader wants
    ``shape``."""
    tomllib = pytest.importorskip("tomllib")
    data = tomllib.loads(text)
    assert data, f"{doc}:{line}: empty TOML block"
    if "objects" in data and "camera" not in data:
        f = tmp_path / "scene.toml"
        f.write_text(text, encoding="utf-8")
        scene = ps.load_scene(f)
        assert len(scene.objects) == len(data["objects"]), f"{doc}:{line}"


_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")


def test_doc_images_are_committed_files():
    """Every image a README/docs page shows (``![alt](path)``) is a file of the
    repository, so a lone clone renders it (docs/shading.md once linked git-ignored
    gallery images)."""
    import subprocess

    try:
        tracked = set(
            subprocess.run(
                ["git", "ls-files"],
                cwd=REPO,
                capture_output=True,
                text=True,
                check=True,
                timeout=60,
            ).stdout.split()  # fmt: skip
        )
    except (OSError, subprocess.SubprocessError):
        tracked = None  # not a git checkout (an sdist): existence is all there is
    bad = []
    for path in DOCS:
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for target in _IMAGE.findall(line):
                if "://" in target:
                    continue
                f = (path.parent / target).resolve()
                rel = f.relative_to(REPO.resolve()).as_posix() if f.is_relative_to(REPO) else None
                ok = f.is_file() and (tracked is None or rel in tracked)
                if not ok:
                    bad.append(f"{path.relative_to(REPO)}:{i}: {target}")
    assert not bad, "images not in the repository:\n" + "\n".join(bad)
