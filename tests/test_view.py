"""``envmap view`` in a real headless browser (Debian's chromium driven by playwright;
no browser download): one server and one browser for the module, several checks per
page, pixels read back from the canvases.

The expected values are independent of the viewer: axis colours of a probe rendered by
the tests' geometry oracle, direction formulas of docs/conventions.md written out here,
``envmap.sample`` and ``MipChain.lookup`` called in the test, tone curves written out.
Set ``ENVMAP_VIEW_SCREENSHOTS=docs/images`` to refresh the README's screenshots.
The server-only checks (refusals, Ctrl-C) run without a browser too.
"""

from __future__ import annotations

import http.client
import json
import math
import os
import re
import shutil
import socket
import urllib.parse
from pathlib import Path

import cv2
import numpy as np
import pytest
from oracle_projections import render as oracle_render
from view_helpers import AXIS_RGB, axis_labels, start_viewer, stop_viewer

import envmap
import probes_synth as ps
from envmap.prefilter import build_mipchain, load_mipchain, save_mipchain

DATA = Path(__file__).parent / "data" / "probes"
CHROMIUM = next((p for p in ("/usr/bin/chromium", shutil.which("chromium")) if p and
                 os.path.exists(p)), None)  # fmt: skip
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]  # fmt: skip
CUBE_LAYOUTS = ("hcross", "vcross", "hstrip", "vstrip", "faces")
#: sky and a bright sun (radius 3°, 87 % of the flux at 32 rows) about sun_dir
SUNNY = ps.SkySunPatches(sun_rgb=(3000.0, 3000.0, 3000.0), patches=())

SCENE = """
[camera]
eye = [0.0, 0.0, -4.0]
target = [0.0, 0.0, 0.0]
width = 32
height = 24
fov_deg = 40
samples_per_axis = 1

[materials.m]
kind = "phong_normalized"
C_D = [0.8, 0.6, 0.2]
C_S = [1.0, 0.9, 0.6]
k_D = 0.5
k_S = 0.5
exponent = 20

[[objects]]
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = 1.0
material = "m"

[[lights]]
kind = "point"
position = [2.0, 3.0, -2.0]
color = [8.0, 8.0, 8.0]

[environment]
probe = "axes_latlong.exr"
sh_order = 2
chain_size = 8

[render]
terms = ["diffuse", "specular", "ibl_diffuse", "ibl_specular"]
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The viewed files: the labelled probe as a lat-long, a cube in every layout and a
    mirror ball; a real probe; a chain of it; a chain of a constant map; a scene; an
    unreadable file; a 2048 × 1024 probe (page-ready time)."""
    d = tmp_path_factory.mktemp("view")
    f = {}
    f["latlong"] = d / "axes_latlong.exr"
    envmap.save(oracle_render(axis_labels, "latlong", 16, samples_per_axis=1), f["latlong"])
    cube = oracle_render(axis_labels, "cubemap", 8, samples_per_axis=1)
    for lay in CUBE_LAYOUTS:
        f[lay] = d / ("axes_{face}.exr" if lay == "faces" else f"axes_{lay}.exr")
        envmap.save(cube, f[lay], layout=lay)
    f["ball"] = d / "axes_ball.exr"
    envmap.save(oracle_render(axis_labels, "mirror_ball", 32, samples_per_axis=1), f["ball"])
    f["dawn"] = DATA / "dawn.exr"
    dawn = envmap.load(f["dawn"])
    f["chain"] = d / "dawn_chain"
    small = cv2.resize(dawn.pixels, (64, 32), interpolation=cv2.INTER_AREA)  # quick build
    chain = build_mipchain(envmap.EnvMap(small, "latlong"), "phong", size=16, levels=4)
    save_mipchain(chain, f["chain"])
    f["white"] = d / "white_chain"
    white = envmap.EnvMap(np.full((8, 16, 3), 0.5, np.float32), "latlong")
    save_mipchain(build_mipchain(white, "phong", size=4, levels=3), f["white"])
    f["scene"] = d / "scene.toml"
    f["scene"].write_text(SCENE)
    f["sun"] = d / "sun.exr"
    envmap.save(oracle_render(SUNNY, "latlong", 32, samples_per_axis=2), f["sun"])
    f["bad"] = d / "bad.exr"
    f["bad"].write_bytes(b"not an image")
    f["big"] = d / "big.exr"
    big = cv2.resize(dawn.pixels, (2048, 1024), interpolation=cv2.INTER_LINEAR)
    envmap.save(envmap.EnvMap(big, "latlong"), f["big"])
    return f


@pytest.fixture(scope="module")
def server(files):
    proc, url = start_viewer(files.values())
    yield url
    rc, err = stop_viewer(proc)
    assert rc == 0 and "Traceback" not in err


@pytest.fixture(scope="module")
def page(server, tmp_path_factory):
    if CHROMIUM is None:
        pytest.skip("no chromium here (Debian: apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")),
            executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": 1280, "height": 760},
        )  # fmt: skip
        pg = ctx.new_page()
        pg.goto(server)
        pg.wait_for_function("['1', 'error'].includes(document.body.dataset.ready)")
        assert pg.evaluate("document.body.dataset.ready") == "1", pg.inner_text("#error")
        yield pg
        ctx.close()


def _open(page, path, exposure=0.0, tonemap="aces_narkowicz"):
    """Open ``path`` at ``exposure`` with ``tonemap`` (one round trip)."""
    state = page.evaluate(
        "async ([p, e, t]) => { const r = await viewer.open(p); viewer.setExposure(e);"
        " viewer.setTonemap(t); return r; }",
        [str(path), exposure, tonemap],
    )
    assert state == "1", page.inner_text("#error")


def _shot(page, name, height=480):
    """With ``ENVMAP_VIEW_SCREENSHOTS=DIR``: the page's top ``height`` pixels, scaled to
    3/4 and 6 bits per channel, to ``DIR/name`` (the README's pictures: docs/images)."""
    out = os.environ.get("ENVMAP_VIEW_SCREENSHOTS")
    if out:
        png = page.screenshot(clip={"x": 0, "y": 0, "width": 1280, "height": height})
        img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        img = cv2.resize(img, (960, round(height * 0.75)), interpolation=cv2.INTER_AREA)
        img = img // 4 * 4 + 2  # 6 bits per channel: the file shrinks by ~40 %
        ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        tmp = Path(out) / f".{name}.tmp"
        tmp.write_bytes(buf.tobytes())
        os.replace(tmp, Path(out) / name)


# ---- server only ---------------------------------------------------------------------
def _get(url, target):
    """Raw ``GET target``, sent as written (no client-side ``..`` clean-up)."""
    parts = urllib.parse.urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
    conn.putrequest("GET", target, skip_accept_encoding=True)
    conn.endheaders()
    res = conn.getresponse()
    body = res.read()
    conn.close()
    return res.status, body


def test_refuses_paths_outside_and_keeps_serving(server, files, tmp_path):
    secret = files["latlong"].parent / "secret.txt"
    secret.write_text("TOPSECRET-CONTENT")
    link = files["chain"] / "link.exr"  # inside a given folder, pointing outside it
    link.symlink_to(secret)
    q = urllib.parse.quote
    for target in [
        "/../../etc/passwd",
        "/static/../../../../etc/passwd",
        "/api/info?path=../../etc/passwd",
        "/api/info?path=/etc/passwd",
        f"/api/info?path={q(str(secret))}",
        f"/api/flat?path={q(str(files['chain']))}/../secret.txt",
        f"/api/panorama?path={q(str(link))}",
        "/api/nothing?path=x",
    ]:
        status, body = _get(server, target)
        assert status in (403, 404), (target, status)
        err = json.loads(body)["error"]
        assert "\n" not in err and "Traceback" not in err and b"TOPSECRET" not in body
    status, body = _get(server, f"/api/info?path={q(str(files['bad']))}")
    err = json.loads(body)["error"]
    assert status == 422 and "bad.exr" in err and "\n" not in err
    status, body = _get(server, f"/api/info?path={q(str(files['latlong']))}")
    assert status == 200 and json.loads(body)["projection"] == "latlong"


def test_bad_parameters_are_400(server, files):
    q = urllib.parse.quote
    scene, chain, ll = (q(str(files[k])) for k in ("scene", "chain", "latlong"))
    for target in [
        f"/api/texel?path={scene}&x=1&y=1&layer=nope",
        f"/api/flat?path={scene}&layer=nope",
        f"/api/texel?path={ll}&x=999&y=0",
        f"/api/texel?path={ll}&x=a&y=0",
        f"/api/sphere?path={chain}&value=nan",
        f"/api/panorama?path={chain}&level=9",
        f"/api/flat?path={ll}&view=nowhere",
        f"/api/sphere?path={ll}&value=10",  # not a chain
    ]:
        status, body = _get(server, target)
        err = json.loads(body)["error"]
        assert status == 400 and "\n" not in err and "Traceback" not in err, (target, body)


def test_ctrl_c_while_loading_stops_cleanly(files):
    # Ctrl-C as soon as the URL is printed, while the background load is inside the
    # EXR reader: the process used to abort ("terminate called without an active
    # exception", exit −6)
    proc, _ = start_viewer([files["big"], files["scene"]])
    rc, err = stop_viewer(proc)
    assert rc == 0 and err.strip().endswith("envmap view: stopped"), err


def test_cli_errors(files, capsys):
    from envmap.cli import main

    assert main(["view", "--no-browser", str(files["latlong"].parent / "nope.exr")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("envmap: error: ") and "nope.exr" in err and "\n" not in err
    assert main(["view", "--no-browser", "--port", "70000", str(files["latlong"])]) == 2
    with socket.socket() as taken:  # a port already in use: exit 2, one line
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = str(taken.getsockname()[1])
        capsys.readouterr()
        assert main(["view", "--no-browser", "--port", port, str(files["latlong"])]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("envmap: error: --port") and "\n" not in err


# ---- in the browser ------------------------------------------------------------------
#: (yaw, pitch) of the look-around view → the axis at the canvas centre
LOOKS = {(0, 0): (0, 0, 1), (90, 0): (1, 0, 0), (-90, 0): (-1, 0, 0), (0, 89): (0, 1, 0)}


@pytest.mark.parametrize("kind", ["latlong", *CUBE_LAYOUTS, "ball"])
def test_look_around_shows_each_axis(page, files, kind):
    _open(page, files[kind])
    seen = page.evaluate("(ls) => ls.map(([y, p]) => viewer.lookAt(y, p, 20))", list(LOOKS))
    for axis, got in zip(LOOKS.values(), seen, strict=True):
        # 0.1 and 1.0 as float16: within 2.5e-5 (half-float rounding of 0.1); the cone
        # around each axis is 45° wide, far wider than a texel plus the 20° view
        np.testing.assert_allclose(got, AXIS_RGB[axis], atol=1e-4, err_msg=f"{kind} {axis}")


def _aces(x):  # Narkowicz's fit (``filmic``)
    return x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)


def _srgb8(y):
    y = min(max(y, 0.0), 1.0)
    return round(255 * (12.92 * y if y <= 0.0031308 else 1.055 * y ** (1 / 2.4) - 0.055))


def test_exposure_and_tone_curves(page, files):
    from envmap.hdr.tonemap import TONEMAPS

    # the page offers exactly envmap's tone mappers (those of `envmap preview`)
    offered = page.evaluate("Array.from(document.getElementById('tonemap').options, o => o.value)")
    assert offered == TONEMAPS.names()
    _open(page, files["latlong"])
    page.evaluate("viewer.setView(0, 0, 20)")
    base = np.array(page.evaluate("viewer.readLinear('pano', 320, 180)"))
    page.evaluate("viewer.setExposure(1)")
    doubled = np.array(page.evaluate("viewer.readLinear('pano', 320, 180)"))
    # 2^1 times the float16 texel, in float32: exact but for float32 rounding (6e-8)
    np.testing.assert_allclose(doubled, 2 * base, rtol=1e-6)
    np.testing.assert_allclose(base, AXIS_RGB[(0, 0, 1)], atol=1e-4)
    for name, curve in (("aces_narkowicz", _aces), ("reinhard", lambda x: x / (1 + x))):
        page.evaluate("(t) => viewer.setTonemap(t)", name)
        shown = page.evaluate("viewer.readDisplay('pano', 320, 180)")[:3]
        want = [_srgb8(curve(v)) for v in doubled]
        # 8-bit codes: ±1 for float32 (GPU) vs float64 curves at a rounding boundary
        assert np.abs(np.array(shown) - want).max() <= 1, (name, shown, want)


def _latlong_dir(x, y, w, h):
    """docs/conventions.md §2.1 at the texel centre: λ = π(1 − 2u), θ = πv."""
    lam, th = math.pi * (1 - 2 * (x + 0.5) / w), math.pi * (y + 0.5) / h
    return np.array([math.sin(lam) * math.sin(th), math.cos(th), math.cos(lam) * math.sin(th)])


def _hover(page, x, y):
    """Move the mouse over flat-view pixel (x, y) (or the one the browser's whole-pixel
    mouse position lands on); that pixel and the status line's direction and radiance."""
    box = page.locator("#flat").bounding_box()
    w, h = page.evaluate("viewer.flatShape()")
    page.mouse.move(box["x"] + (x + 0.5) * box["width"] / w,
                    box["y"] + (y + 0.5) * box["height"] / h)  # fmt: skip
    page.wait_for_function("(s => s.done && s.done === s.pixel)"
                           "(document.getElementById('status').dataset)")  # fmt: skip
    text = page.inner_text("#status")
    num = r"([-+]?[\d.]+(?:e[-+]?\d+)?)"
    px = re.search(r"pixel \((\d+), (\d+)\)", text)
    d = re.search(rf"direction \({num}, {num}, {num}\)", text)
    v = re.search(rf"radiance \({num}, {num}, {num}\)", text)
    assert px and d and v, text
    return (*map(int, px.groups()), np.array(d.groups(), float), np.array(v.groups(), float),
            text)  # fmt: skip


def test_status_line_equals_sample(page, files):
    _open(page, files["dawn"])
    em = envmap.load(files["dawn"])
    h, w = em.shape
    for x, y in ((100, 40), (333, 200), (511, 0)):
        x, y, d, v, text = _hover(page, x, y)
        want_d = _latlong_dir(x, y, w, h)
        np.testing.assert_allclose(d, want_d, atol=6e-5, err_msg=text)  # printed to 1e-4
        # bilinear at a texel centre is the texel; the line prints 7 significant digits
        np.testing.assert_allclose(v, envmap.sample(em, want_d), rtol=1e-6, err_msg=text)
    _shot(page, "view_probe.png")
    page.click("#falsecolour")
    _shot(page, "view_falsecolour.png")
    page.click("#falsecolour")
    # the same map shown as a cube by the server: the direction of a face texel and
    # envmap.sample (nearest: the printed direction is rounded) of the converted map
    page.evaluate("viewer.setViewAs('cubemap')")
    fw, fh = page.evaluate("viewer.flatShape()")
    assert fw * 3 == fh * 4  # an hcross
    n = fw // 4
    _, _, d, v, text = _hover(page, n + n // 2, n + n // 3)  # +Z face (hcross row 1, column 1)
    assert np.argmax(np.abs(d)) == 2 and d[2] > 0, text
    shown = em.to("cubemap", size=n)
    np.testing.assert_allclose(v, envmap.sample(shown, d, "nearest"), rtol=1e-6, err_msg=text)


def _sphere_reflected(i, j, s):
    """The chain sphere's reflected direction at pixel (row i, column j) of s × s
    (envmap/view/payloads.py: orthographic from −Z, screen right = −X)."""
    a, b = 2 * (j + 0.5) / s - 1, 1 - 2 * (i + 0.5) / s
    n = np.array([-a, b, -math.sqrt(1 - a * a - b * b)])
    v = np.array([0.0, 0.0, 1.0])
    return v - 2 * (v @ n) * n


#: read the linear values at [(row, column), ...] of one canvas (one round trip)
_READ = "([c, pts]) => pts.map(([i, j]) => viewer.readLinear(c, j, i))"


def test_chain_sphere_matches_lookup(page, files):
    _open(page, files["chain"])
    chain = load_mipchain(files["chain"])
    s = page.evaluate("viewer.canvasSize('sphere')")[0]
    for h in (3.0, 60.0):  # between levels (exponents 2048, 203, 20, 2)
        page.evaluate(f"viewer.setLobe({h})")
        pts = ((64, 64), (20, 70), (100, 30), (64, 2))
        seen = page.evaluate(_READ, ["sphere", pts])
        for (i, j), got in zip(pts, seen, strict=True):
            want = chain.lookup(_sphere_reflected(i, j, s), exponent=h)
            # float16 storage of the page's texture: relative 2^-11 = 4.9e-4
            np.testing.assert_allclose(got, want, rtol=1e-3, atol=1e-6, err_msg=f"{h} {i},{j}")
    _shot(page, "view_chain.png", height=760)
    # a constant map's SH irradiance sphere is Ē = E/π = L everywhere (order 2 is exact
    # for a constant); L = 0.5 is exact in float16
    _open(page, files["white"])
    got = page.evaluate(_READ, ["irradiance", ((64, 64), (10, 64), (64, 120))])
    np.testing.assert_allclose(got, 0.5, rtol=1e-3)


def test_scene_layers(page, files):
    from envmap.shading.render import render
    from envmap.shading.scene_io import load_shading_scene

    _open(page, files["scene"])
    scene, opts = load_shading_scene(files["scene"])
    r = render(scene, **{k: v for k, v in opts.items() if v is not None})
    layers = page.evaluate("Array.from(document.getElementById('layer').options, o => o.value)")
    assert layers == ["image", *r.layers]
    w, h = page.evaluate("viewer.canvasSize('flat')")
    for name in ("image", "ibl_specular"):
        page.evaluate("(n) => viewer.setLayer(n)", name)
        px = r.image if name == "image" else r.layers[name]
        scale = w // px.shape[1]  # the flat canvas shows each pixel as scale × scale
        for y, x in ((12, 16), (8, 12)):
            got = page.evaluate(f"viewer.readLinear('flat', {x * scale + 1}, {y * scale + 1})")
            np.testing.assert_allclose(got, px[y, x], rtol=1e-3, atol=1e-5, err_msg=name)


def test_sun_marked(page, files):
    _open(page, files["sun"])
    page.wait_for_function("document.body.dataset.stats === '1'")
    want = envmap.statistics(envmap.load(files["sun"]))["sun"]
    d = np.array(want["direction"])
    truth = np.array(SUNNY.sun_dir) / np.linalg.norm(SUNNY.sun_dir)
    # the detected sun is the analytic one within a texel (5.6° at 32 rows); 0.6° here
    assert math.degrees(math.acos(min(1.0, d @ truth))) < 2.0
    text = page.inner_text("#sun")
    assert f"({', '.join(f'{v:+.4f}' for v in d)})" in text, text
    assert f"flux share {100 * want['flux_share']:.1f} %" in text, text
    assert f"solid angle {want['solid_angle_sr']:.3g} sr" in text, text
    # looking straight at it, the mark is at the canvas centre (pinhole: ½-pixel offset)
    yaw, pitch = math.degrees(math.atan2(d[0], d[2])), math.degrees(math.asin(d[1]))
    page.evaluate(f"viewer.setView({yaw}, {pitch}, 40)")
    mark = page.evaluate("viewer.sunMark")
    w, h = page.evaluate("viewer.canvasSize('pano')")
    assert abs(mark["x"] - w / 2) < 0.5 and abs(mark["y"] - h / 2) < 0.5, mark


def test_bad_file_shows_error(page, files):
    state = page.evaluate("(p) => viewer.open(p)", str(files["bad"]))
    assert state == "error"
    msg = page.inner_text("#error")
    assert "bad.exr" in msg and "Traceback" not in msg
    statuses = page.evaluate("""async () => Promise.all(
        ['/api/info?path=../../etc/passwd', '/api/flat?path=%2Fetc%2Fpasswd', '/api/items']
        .map(async (u) => (await fetch(u)).status))""")
    assert statuses[:2] in ([403, 403], [403, 404]) and statuses[2] == 200
    # a path outside the PATHs asked for by the page itself: refused, said on the page
    assert page.evaluate("viewer.open('/etc/passwd')") == "error"
    assert "/etc/passwd: not one of the viewed paths" in page.inner_text("#error")
    _open(page, files["latlong"])  # and the page goes on working


def test_big_probe_timing(page, server, files, record_property):
    """Page ready and frame time for a 2048 × 1024 probe: reported, not asserted."""
    page.goto(f"{server}?path={urllib.parse.quote(str(files['big']))}")
    page.wait_for_function("['1', 'error'].includes(document.body.dataset.ready)",
                           timeout=60000)  # fmt: skip
    assert page.evaluate("document.body.dataset.ready") == "1"
    ready = page.evaluate("viewer.readyMs")
    turn = page.evaluate("viewer.measureTurn(10)")
    record_property("ready_ms", ready)
    record_property("turn", turn)
    print(f"\nenvmap view, 2048x1024 probe: page ready {ready:.0f} ms; turning: frame "
          f"{turn['frame_ms']:.1f} ms, draw {turn['draw_ms']:.1f} ms")  # fmt: skip
