// envmap view: plain WebGL2, no libraries.  Every number comes from the server (envmap);
// this page only displays: it looks a lat-long up along view rays, tone maps with the
// curves of envmap.hdr.tonemap, and draws overlays.  Test hooks: window.viewer.
"use strict";

const $ = (id) => document.getElementById(id);
const REC709_Y = [0.2126, 0.7152, 0.0722];
// envmap.hdr.tonemap curves by name (index = the shader's uCurve)
const CURVES = ["clamp", "reinhard", "reinhard_luminance", "aces_narkowicz", "aces_hill"];
// false-colour ramp over log2 luminance (t in [0, 1]); also drawn as the scale bar
const RAMP = [[0.0, [0.05, 0.0, 0.35]], [0.25, [0.0, 0.45, 1.0]], [0.5, [0.0, 0.8, 0.2]],
              [0.75, [1.0, 0.85, 0.0]], [1.0, [1.0, 0.0, 0.0]]];

const VERT = `#version 300 es
in vec2 aPos; out vec2 vPos;
void main() { vPos = aPos; gl_Position = vec4(aPos, 0.0, 1.0); }`;

const FRAG = `#version 300 es
precision highp float;
in vec2 vPos; out vec4 outColor;
uniform sampler2D uTex;
uniform int uMode;                 // 0: flat image, 1: look-around (texture is a lat-long)
uniform vec3 uF, uR, uU;           // camera forward, right, up (world, +Y up, +Z forward)
uniform float uTanY, uAspect;
uniform float uScale;              // 2^exposure
uniform int uCurve; uniform float uWhite;   // uWhite <= 0: none
uniform int uFalse; uniform vec2 uRange;    // false colour over log2 Y in uRange
uniform int uLinear;               // 1: write exposed linear values (read-back)
const float PI = 3.141592653589793;
const vec3 Y709 = vec3(0.2126, 0.7152, 0.0722);
const mat3 HILL_IN = mat3(0.59719, 0.07600, 0.02840, 0.35458, 0.90834, 0.13383,
                          0.04823, 0.01566, 0.83777);   // column major
const mat3 HILL_OUT = mat3(1.60475, -0.10208, -0.00327, -0.53108, 1.10813, -0.07276,
                           -0.07367, -0.00605, 1.07602);
vec3 fetchRadiance() {
  if (uMode == 1) {
    vec3 d = normalize(uF + vPos.x * uTanY * uAspect * uR + vPos.y * uTanY * uU);
    // envmap's lat-long (docs/conventions.md 2.1): u = 1/2 - atan2(x, z)/2pi, v = theta/pi
    float u = 0.5 - atan(d.x, d.z) / (2.0 * PI);
    float v = atan(length(d.xz), d.y) / PI;
    return texture(uTex, vec2(u, v)).rgb;
  }
  return texture(uTex, vec2(vPos.x * 0.5 + 0.5, 0.5 - vPos.y * 0.5)).rgb;
}
vec3 reinhard(vec3 x) {
  return uWhite > 0.0 ? x * (1.0 + x / (uWhite * uWhite)) / (1.0 + x) : x / (1.0 + x);
}
vec3 hillFit(vec3 v) {
  return (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081);
}
vec3 curve(vec3 x) {
  if (uCurve == 0) return x / (uWhite > 0.0 ? uWhite : 1.0);
  if (uCurve == 1) return reinhard(x);
  if (uCurve == 2) {
    float y = dot(x, Y709);
    return y > 0.0 ? x * (reinhard(vec3(y)).x / y) : vec3(0.0);
  }
  if (uCurve == 3) return x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14);
  return HILL_OUT * hillFit(HILL_IN * x);
}
vec3 srgb(vec3 c) {
  return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
}
vec3 ramp(float t) {
  vec3 c0 = vec3(0.05, 0.0, 0.35), c1 = vec3(0.0, 0.45, 1.0), c2 = vec3(0.0, 0.8, 0.2),
       c3 = vec3(1.0, 0.85, 0.0), c4 = vec3(1.0, 0.0, 0.0);
  t = clamp(t, 0.0, 1.0) * 4.0;
  if (t < 1.0) return mix(c0, c1, t);
  if (t < 2.0) return mix(c1, c2, t - 1.0);
  if (t < 3.0) return mix(c2, c3, t - 2.0);
  return mix(c3, c4, t - 3.0);
}
void main() {
  vec3 x = fetchRadiance();
  if (uLinear == 1) { outColor = vec4(x * uScale, 1.0); return; }
  x = max(x, vec3(0.0));
  if (uFalse == 1) {
    float y = dot(x, Y709);
    outColor = vec4(y > 0.0 ? ramp((log2(y) - uRange.x) / (uRange.y - uRange.x)) : vec3(0.0), 1.0);
    return;
  }
  outColor = vec4(srgb(clamp(curve(x * uScale), 0.0, 1.0)), 1.0);
}`;

// ---- one WebGL2 canvas showing one float16 image --------------------------------------
class GLView {
  constructor(canvas, mode) {
    this.canvas = canvas;
    this.mode = mode;
    const gl = canvas.getContext("webgl2", { preserveDrawingBuffer: true, antialias: false });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    this.floatTargets = !!gl.getExtension("EXT_color_buffer_float");
    const sh = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src); gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const p = gl.createProgram();
    gl.attachShader(p, sh(gl.VERTEX_SHADER, VERT));
    gl.attachShader(p, sh(gl.FRAGMENT_SHADER, FRAG));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    this.prog = p;
    this.loc = {};
    for (const n of ["uTex", "uMode", "uF", "uR", "uU", "uTanY", "uAspect", "uScale", "uCurve",
                     "uWhite", "uFalse", "uRange", "uLinear"]) this.loc[n] = gl.getUniformLocation(p, n);
    const buf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
    const a = gl.getAttribLocation(p, "aPos");
    gl.enableVertexAttribArray(a);
    gl.vertexAttribPointer(a, 2, gl.FLOAT, false, 0, 0);
    this.tex = null;
    this.shape = null;
  }
  setImage(blob) {  // blob: {meta, data: Uint16Array (H*W*3 float16)}
    const gl = this.gl, [h, w] = blob.meta.shape;
    if (this.tex) gl.deleteTexture(this.tex);
    this.tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.tex);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGB16F, w, h, 0, gl.RGB, gl.HALF_FLOAT, blob.data);
    const filt = this.mode === 1 ? gl.LINEAR : gl.NEAREST;
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, filt);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, filt);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, this.mode === 1 ? gl.REPEAT : gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    this.shape = [h, w];
  }
  draw(state, linear = false) {
    const gl = this.gl, L = this.loc;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(0, 0, 0, 1); gl.clear(gl.COLOR_BUFFER_BIT);
    if (!this.tex) return;
    gl.useProgram(this.prog);
    gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, this.tex);
    gl.uniform1i(L.uTex, 0);
    gl.uniform1i(L.uMode, this.mode);
    const cam = camera(state);
    gl.uniform3fv(L.uF, cam.f); gl.uniform3fv(L.uR, cam.r); gl.uniform3fv(L.uU, cam.u);
    gl.uniform1f(L.uTanY, Math.tan(state.fov * Math.PI / 360));
    gl.uniform1f(L.uAspect, this.canvas.width / this.canvas.height);
    gl.uniform1f(L.uScale, Math.pow(2, state.exposure));
    gl.uniform1i(L.uCurve, Math.max(0, CURVES.indexOf(state.tonemap)));
    gl.uniform1f(L.uWhite, state.white > 0 ? state.white : 0);
    gl.uniform1i(L.uFalse, state.falseColour ? 1 : 0);
    gl.uniform2f(L.uRange, state.range[0], state.range[1]);
    gl.uniform1i(L.uLinear, linear ? 1 : 0);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  }
  readLinear(state, x, y) {  // exposed linear RGB at canvas pixel (x right, y down)
    const gl = this.gl;
    if (!this.floatTargets) throw new Error("no EXT_color_buffer_float: cannot read floats");
    const w = this.canvas.width, h = this.canvas.height;
    const fb = gl.createFramebuffer(), rb = gl.createRenderbuffer();
    gl.bindRenderbuffer(gl.RENDERBUFFER, rb);
    gl.renderbufferStorage(gl.RENDERBUFFER, gl.RGBA32F, w, h);
    gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
    gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.RENDERBUFFER, rb);
    this.draw(state, true);
    const out = new Float32Array(4);
    gl.readPixels(x, h - 1 - y, 1, 1, gl.RGBA, gl.FLOAT, out);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.deleteFramebuffer(fb); gl.deleteRenderbuffer(rb);
    this.draw(state);
    return [out[0], out[1], out[2]];
  }
  readDisplay(x, y) {  // 8-bit sRGB RGBA of the canvas as shown
    const gl = this.gl, out = new Uint8Array(4);
    gl.readPixels(x, this.canvas.height - 1 - y, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, out);
    return Array.from(out);
  }
}

function camera(state) {  // yaw 0, pitch 0 looks at +Z; yaw +90 at +X; right = f x up
  const y = state.yaw * Math.PI / 180, p = state.pitch * Math.PI / 180;
  const f = [Math.sin(y) * Math.cos(p), Math.sin(p), Math.cos(y) * Math.cos(p)];
  let r = [-f[2], 0, f[0]];  // f x (0, 1, 0)
  const n = Math.hypot(r[0], r[2]) || 1;
  r = [r[0] / n, 0, r[2] / n];
  const u = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
  return { f, r, u };
}

// ---- server data ------------------------------------------------------------------------
async function fetchOk(url) {
  const res = await fetch(url);
  if (!res.ok) {
    let msg = `${res.status} ${res.statusText}`;
    try { msg = (await res.json()).error || msg; } catch (e) { /* not JSON */ }
    const err = new Error(msg); err.status = res.status; throw err;
  }
  return res;
}
async function getJSON(url) { return (await fetchOk(url)).json(); }
async function getBlob(url) {  // envmap.view.payloads.pack: uint32 n, n bytes JSON, pad, float16
  const buf = await (await fetchOk(url)).arrayBuffer();
  const n = new DataView(buf).getUint32(0, true);
  const meta = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  const off = 4 + n + ((4 - ((4 + n) % 4)) % 4);
  return { meta, data: new Uint16Array(buf, off, (buf.byteLength - off) / 2) };
}
const q = (o) => Object.entries(o).filter(([, v]) => v !== null && v !== undefined && v !== "")
  .map(([k, v]) => `${k}=${encodeURIComponent(v)}`).join("&");

function showError(msg) {
  const e = $("error");
  e.textContent = msg; e.hidden = !msg;
  document.body.dataset.error = msg || "";
}

// ---- the page ---------------------------------------------------------------------------
const state = { yaw: 0, pitch: 0, fov: 75, exposure: 0, tonemap: "aces_narkowicz", white: 0,
                falseColour: false, range: [-8, 8], path: null, info: null, view: "",
                level: 0, layer: "", lobe: null };
let pano, flat, sphere, irr;
const timing = { frames: [] };

function fmt(v, d = 6) { return v === null || v === undefined ? "n/a" : Number(v).toPrecision(d); }
function fmtDir(d) { return d.map((x) => (x >= 0 ? "+" : "") + x.toFixed(4)).join(", "); }

function render() {
  if (!pano) return;  // before the first open
  const t0 = performance.now();
  if (pano.tex) { pano.draw(state); drawOverlay(); }
  flat.draw(state);
  if (sphere && sphere.tex) sphere.draw(state);
  if (irr && irr.tex) irr.draw(state);
  timing.frames.push(performance.now() - t0);
  if (timing.frames.length > 240) timing.frames.shift();
  const c = camera(state).f;
  $("view-dir").textContent = `looking at (${fmtDir(c)})  yaw ${state.yaw.toFixed(1)}°  ` +
    `pitch ${state.pitch.toFixed(1)}°  fov ${state.fov.toFixed(0)}°`;
}
let pending = false;
function requestRender() {
  if (pending) return;
  pending = true;
  requestAnimationFrame(() => { pending = false; render(); });
}

function drawOverlay() {
  const cv = $("pano-overlay"), ctx = cv.getContext("2d");
  ctx.clearRect(0, 0, cv.width, cv.height);
  viewer.sunMark = null;
  const sun = state.info && state.info.statistics && state.info.statistics.sun;
  if (!sun || !pano.tex) return;
  const { f, r, u } = camera(state), d = sun.direction;
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cz = dot(d, f);
  if (cz <= 0.05) return;
  const t = Math.tan(state.fov * Math.PI / 360), asp = cv.width / cv.height;
  const x = (dot(d, r) / cz / (t * asp) + 1) / 2 * cv.width;
  const y = (1 - dot(d, u) / cz / t) / 2 * cv.height;
  const rad = Math.max(6, Math.tan((sun.angular_radius_deg || 0.5) * Math.PI / 180) / t * cv.height / 2);
  viewer.sunMark = { x, y, r: rad };  // canvas pixels (test hook)
  ctx.strokeStyle = "#ffe14d"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.arc(x, y, rad + 4, 0, 2 * Math.PI); ctx.stroke();
  ctx.fillStyle = "#ffe14d"; ctx.font = "12px sans-serif"; ctx.fillText("sun", x + rad + 6, y - 4);
}

function updateScale() {
  const st = state.info && state.info.statistics && state.info.statistics.luminance;
  const lo = st && st.percentiles && st.percentiles.p1 > 0 ? Math.floor(Math.log2(st.percentiles.p1)) : -8;
  const hi = st && st.max > 0 ? Math.ceil(Math.log2(st.max)) : 8;
  state.range = [lo, hi > lo ? hi : lo + 1];
  const cv = $("scalebar"), ctx = cv.getContext("2d");
  for (let i = 0; i < cv.width; i++) {
    const t = i / (cv.width - 1) * 4, k = Math.min(3, Math.floor(t)), s = t - k;
    const c = RAMP[k][1].map((a, j) => a + (RAMP[k + 1][1][j] - a) * s);
    ctx.fillStyle = `rgb(${c.map((v) => Math.round(255 * v)).join(",")})`;
    ctx.fillRect(i, 0, 1, cv.height);
  }
  const [a, b] = state.range, mid = (a + b) / 2;
  $("scale-labels").textContent = `Y: 2^${a} = ${fmt(2 ** a, 3)} … 2^${mid} = ${fmt(2 ** mid, 3)} … ` +
    `2^${b} = ${fmt(2 ** b, 3)}`;
  $("scale").hidden = !state.falseColour;
}

function sunText(info) {
  const s = info.statistics && info.statistics.sun;
  if (!info.statistics) return "";
  if (!s) return "no sun found";
  const share = s.flux_share === null ? "n/a" : (100 * s.flux_share).toFixed(1) + " %";
  return `sun: direction (${fmtDir(s.direction)})  elevation ${s.elevation_deg.toFixed(1)}°  ` +
    `solid angle ${fmt(s.solid_angle_sr, 3)} sr  flux share ${share}`;
}

function flatUrl() {
  return `/api/flat?${q({ path: state.path, view: state.view, level: state.level, layer: state.layer })}`;
}
async function loadFlat(blobP = null) {  // blobP: the flat image already asked for
  const info = state.info;
  const blob = await (blobP || getBlob(flatUrl()));
  const [h, w] = blob.meta.shape, box = 512;
  const s = Math.min(box / w, box / h, 4);
  flat.canvas.width = Math.max(1, Math.round(w * s));
  flat.canvas.height = Math.max(1, Math.round(h * s));
  flat.setImage(blob);
  flat.meta = blob.meta;
  return info;
}

async function loadSphere() {
  const ch = state.info.chain;
  const blob = await getBlob(`/api/sphere?${q({ path: state.path, value: state.lobe })}`);
  sphere.setImage(blob);
  $("lobe-value").textContent = `${ch.parameter} ${fmt(state.lobe, 4)}`;
  requestRender();
}

function lobeRange(ch) {
  const v = ch.parameter === "roughness" ? ch.roughness : ch.material_exponents;
  return [Math.min(...v), Math.max(...v)];
}
function sliderToLobe(ch, pos) {
  const [a, b] = lobeRange(ch), t = pos / 1000;
  if (ch.parameter === "roughness") return a + (b - a) * t;
  return Math.exp(Math.log(Math.max(a, 1e-3)) + (Math.log(b) - Math.log(Math.max(a, 1e-3))) * t);
}

function thumbs() {
  const ch = state.info.chain, box = $("levels");
  box.textContent = "";
  for (let m = 0; m < ch.levels; m++) {
    const fig = document.createElement("figure");
    const img = document.createElement("img");
    img.src = `/api/thumb?${q({ path: state.path, level: m, exposure: state.exposure,
                                tonemap: state.tonemap })}`;
    const v = ch.parameter === "roughness" ? ch.roughness[m] : ch.material_exponents[m];
    img.alt = `level ${m}`;
    const cap = document.createElement("figcaption");
    cap.textContent = `${m}: ${fmt(v, 3)}`;
    fig.append(img, cap);
    fig.className = m === state.level ? "on" : "";
    fig.onclick = () => { state.level = m; openLevel(); };
    box.append(fig);
  }
}
async function openLevel() {
  thumbs();
  pano.setImage(await getBlob(`/api/panorama?${q({ path: state.path, level: state.level })}`));
  await loadFlat();
  requestRender();
}

async function open(path) {
  showError("");
  document.body.dataset.ready = "";
  state.path = path; state.view = ""; state.level = 0; state.layer = "";
  if ([...$("item").options].some((o) => o.value === path)) $("item").value = path;
  const st = $("status");
  st.textContent = "move the cursor over the map"; st.dataset.pixel = ""; st.dataset.done = "";
  // the images are asked for together with the info (a map without a look-around view
  // answers 400, ignored below)
  const panoP = getBlob(`/api/panorama?${q({ path })}`), flatP = getBlob(flatUrl());
  panoP.catch(() => {}); flatP.catch(() => {});
  try {
    if (!pano) {  // made while the server answers (each costs a few hundred ms in software)
      pano = new GLView($("pano"), 1);
      flat = new GLView($("flat"), 0);
    }
    const info = await getJSON(`/api/info?${q({ path })}`);
    state.info = info;
    const isScene = info.kind === "scene";
    $("layer-label").hidden = !isScene;
    $("view-as").disabled = isScene;
    if (isScene) {
      $("layer").textContent = "";
      for (const n of info.layers) $("layer").append(new Option(n, n));
      state.layer = "image";
    } else {
      $("view-as").value = info.projection;
    }
    const jobs = [];
    if (info.projection) {
      jobs.push(panoP.then((b) => pano.setImage(b)));
    } else { pano.tex = null; }
    $("pano-panel").hidden = !info.projection;
    jobs.push(loadFlat(flatP));
    $("chain-panel").hidden = info.kind !== "chain";
    if (sphere) { sphere.tex = null; irr.tex = null; }
    if (info.kind === "chain") {
      if (!sphere) {  // the chain's canvases get their WebGL contexts when first needed
        sphere = new GLView($("sphere"), 0);
        irr = new GLView($("irradiance"), 0);
      }
      const ch = info.chain;
      $("lobe-name").textContent = ch.parameter;
      $("chain-info").textContent = `${ch.levels} levels, lobe ${ch.lobe}, ${info.projection}` +
        (ch.suns ? `, ${ch.suns} sun(s) split out` : "");
      state.lobe = sliderToLobe(ch, Number($("lobe").value));
      thumbs();
      jobs.push(loadSphere());
      jobs.push(getBlob(`/api/irradiance?${q({ path })}`).then((b) => irr.setImage(b)));
    }
    await Promise.all(jobs);
    $("sun").textContent = info.projection ? "sun: looking…" : "";
    updateScale();
    render();
    await new Promise((r) => requestAnimationFrame(r));
    viewer.readyMs = performance.now() - viewer.openedAt;
    document.body.dataset.ready = "1";
  } catch (e) {
    showError(String(e.message || e));
    document.body.dataset.ready = "error";
    return;
  }
  if (state.info.projection) loadStats(path);  // not awaited: the page is ready
}

async function loadStats(path) {  // after the page is ready: the sun search takes longest
  document.body.dataset.stats = "";
  try {
    const st = await getJSON(`/api/stats?${q({ path })}`);
    if (state.path !== path) return;
    state.info.statistics = st;
    $("sun").textContent = sunText(state.info);
    updateScale();
    requestRender();
    viewer.statsMs = performance.now() - viewer.openedAt;
    document.body.dataset.stats = "1";
  } catch (e) { showError(String(e.message || e)); }
}

async function onHover(ev) {
  if (!flat || !flat.meta) return;
  const rect = flat.canvas.getBoundingClientRect();
  const [h, w] = flat.meta.source_shape || flat.meta.shape;  // texels, not the sent image
  const x = Math.floor((ev.clientX - rect.left) / rect.width * w);
  const y = Math.floor((ev.clientY - rect.top) / rect.height * h);
  if (x < 0 || y < 0 || x >= w || y >= h) return;
  const key = `${x},${y}`;
  const st = $("status");
  if (st.dataset.pixel === key) return;
  st.dataset.pixel = key; st.dataset.done = "";
  try {
    const t = await getJSON(`/api/texel?${q({ path: state.path, view: state.view, level: state.level,
                                              layer: state.layer, x, y })}`);
    if (st.dataset.pixel !== key) return;
    let s = `pixel (${x}, ${y})`;
    if (!t.valid) s += "  outside the map";
    else {
      if (t.direction) s += `  direction (${fmtDir(t.direction)})`;
      if (t.face !== null && t.face !== undefined) s += `  face ${t.face}`;
      s += `  radiance (${t.value.map((v) => fmt(v, 7)).join(", ")})`;
    }
    st.textContent = s;
    st.dataset.done = key;
  } catch (e) { showError(String(e.message || e)); }
}

function wire() {
  const cv = $("pano");
  let drag = null;
  cv.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; cv.setPointerCapture(e.pointerId); });
  cv.addEventListener("pointerup", () => { drag = null; });
  cv.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const k = state.fov / cv.clientHeight;
    state.yaw += (e.clientX - drag[0]) * k;
    state.pitch = Math.max(-89.9, Math.min(89.9, state.pitch + (e.clientY - drag[1]) * k));
    drag = [e.clientX, e.clientY];
    requestRender();
  });
  cv.addEventListener("wheel", (e) => {
    e.preventDefault();
    state.fov = Math.max(5, Math.min(150, state.fov * Math.exp(e.deltaY * 0.001)));
    requestRender();
  }, { passive: false });
  $("exposure").addEventListener("input", (e) => {
    state.exposure = Number(e.target.value);
    $("exposure-value").textContent = `${state.exposure >= 0 ? "+" : ""}${state.exposure.toFixed(1)} EV`;
    requestRender();
  });
  $("exposure").addEventListener("change", () => { if (state.info && state.info.chain) thumbs(); });
  $("tonemap").addEventListener("change", (e) => {
    state.tonemap = e.target.value; requestRender();
    if (state.info && state.info.chain) thumbs();
  });
  $("white").addEventListener("input", (e) => { state.white = Number(e.target.value) || 0; requestRender(); });
  $("falsecolour").addEventListener("change", (e) => {
    state.falseColour = e.target.checked; updateScale(); requestRender();
  });
  $("item").addEventListener("change", (e) => open(e.target.value));
  $("view-as").addEventListener("change", async (e) => {
    state.view = e.target.value === state.info.projection ? "" : e.target.value;
    try { await loadFlat(); requestRender(); } catch (err) { showError(String(err.message || err)); }
  });
  $("layer").addEventListener("change", async (e) => {
    state.layer = e.target.value;
    try { await loadFlat(); requestRender(); } catch (err) { showError(String(err.message || err)); }
  });
  let lobeTimer = null;
  $("lobe").addEventListener("input", (e) => {
    state.lobe = sliderToLobe(state.info.chain, Number(e.target.value));
    clearTimeout(lobeTimer);
    lobeTimer = setTimeout(() => loadSphere().catch((err) => showError(String(err.message || err))), 60);
  });
  $("flat").addEventListener("mousemove", onHover);
}

// ---- test and measurement hooks ---------------------------------------------------------
const viewer = {
  openedAt: 0, readyMs: null, statsMs: null, sunMark: null, state,  // 0: the first page is timed from navigation start
  open: async (path) => { viewer.openedAt = performance.now(); await open(path); return document.body.dataset.ready; },
  lookAt: (yaw, pitch, fov) => {  // exposed linear RGB at the look-around canvas centre
    state.yaw = yaw; state.pitch = pitch; state.fov = fov;
    return pano.readLinear(state, pano.canvas.width >> 1, pano.canvas.height >> 1);
  },
  setView: (yaw, pitch, fov) => { state.yaw = yaw; state.pitch = pitch; if (fov) state.fov = fov; render(); },
  setExposure: (ev) => { const s = $("exposure"); s.value = ev; s.dispatchEvent(new Event("input")); render(); },
  setTonemap: (name) => { const s = $("tonemap"); s.value = name; s.dispatchEvent(new Event("change")); render(); },
  setLobe: async (v) => { state.lobe = v; await loadSphere(); render(); },
  setViewAs: async (name) => { state.view = name === state.info.projection ? "" : name; $("view-as").value = name; await loadFlat(); render(); },
  readLinear: (canvas, x, y) => ({ pano, flat, sphere, irradiance: irr })[canvas].readLinear(state, x, y),
  readDisplay: (canvas, x, y) => { render(); return ({ pano, flat, sphere, irradiance: irr })[canvas].readDisplay(x, y); },
  setLayer: async (name) => { state.layer = name; $("layer").value = name; await loadFlat(); render(); },
  flatShape: () => {  // [W, H] of the flat view's map (texels)
    const [h, w] = flat.meta.source_shape || flat.meta.shape; return [w, h];
  },
  canvasSize: (canvas) => { const c = $(canvas); return [c.width, c.height]; },
  measureTurn: async (n) => {  // frame-to-frame time while turning (ms), and draw time
    const gaps = [], draws = [];
    let last = null;
    for (let i = 0; i < n; i++) {
      await new Promise((r) => requestAnimationFrame(r));
      const t = performance.now();
      if (last !== null) gaps.push(t - last);
      last = t;
      state.yaw += 1; render(); pano.gl.finish();
      draws.push(performance.now() - t);
    }
    const mean = (a) => a.reduce((s, v) => s + v, 0) / a.length;
    return { frame_ms: mean(gaps), draw_ms: mean(draws) };
  },
};
window.viewer = viewer;

async function main() {
  wire();
  try {
    const items = await getJSON("/api/items");
    for (const n of items.tonemaps) {  // a curve the shader lacks is named, not faked
      if (CURVES.includes(n)) $("tonemap").append(new Option(n, n));
      else console.warn(`envmap view: no shader for tone mapper ${n}`);
    }
    $("tonemap").value = state.tonemap;
    for (const n of items.projections) $("view-as").append(new Option(n, n));
    for (const p of items.paths) {  // the file's name shown, its path as given in the title
      const o = new Option(p.split("/").filter(Boolean).pop() || p, p);
      o.title = p;
      $("item").append(o);
    }
    const want = new URLSearchParams(location.search).get("path");
    await open(want || items.paths[0]);
  } catch (e) { showError(String(e.message || e)); document.body.dataset.ready = "error"; }
}
main();
