"""A self-contained HTML page that shows an avatar's .glb with one slider per expression: the .glb embedded as
base64 and a small WebGL renderer written here, so the page works from the file system with no network and no
library. Layout and use: docs/avatar-files.md; the file is facemodes.io.viewer's."""

from __future__ import annotations

import base64
import html

from ..io.viewer import write_viewer_page

PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>
body { margin: 0; font: 14px sans-serif; background: #1d2126; color: #dde; display: flex; }
#view { width: 640px; height: 640px; display: block; cursor: grab; }
#panel { padding: 12px 16px; width: 320px; }
#panel h1 { font-size: 16px; margin: 0 0 8px; }
.row { margin: 6px 0; } .row label { display: block; } .row input { width: 100%; }
button { margin: 2px 4px 2px 0; background: #2f3640; color: #dde; border: 1px solid #556; padding: 3px 8px; }
#info, #status { color: #aab; font-size: 12px; white-space: pre-line; margin-top: 8px; }
</style></head>
<body><canvas id="view" width="640" height="640"></canvas>
<div id="panel"><h1>__TITLE__</h1>
<div>weights: semantic coordinates (mm sqrt(t)); drag the face to turn it</div>
<div id="presets"></div><div id="sliders"></div><div id="info"></div><div id="status">loading</div></div>
<script id="glb" type="application/octet-stream">__GLB__</script>
<script>
"use strict";
const status = (text) => { document.getElementById("status").textContent = text; };
window.onerror = (message) => status("error: " + message);

function parseGlb(bytes) {
  const dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (dv.getUint32(0, true) !== 0x46546C67 || dv.getUint32(4, true) !== 2) throw new Error("not a glTF 2.0 binary");
  const jsonLength = dv.getUint32(12, true);
  const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  const binLength = dv.getUint32(20 + jsonLength, true);
  return { json, bin: bytes.subarray(28 + jsonLength, 28 + jsonLength + binLength) };
}
function viewBytes(g, index) {
  const v = g.json.bufferViews[index];
  return g.bin.slice(v.byteOffset || 0, (v.byteOffset || 0) + v.byteLength);
}
function accessor(g, index) {
  const a = g.json.accessors[index];
  const size = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 }[a.type];
  const Type = { 5126: Float32Array, 5125: Uint32Array, 5123: Uint16Array }[a.componentType];
  const bytes = viewBytes(g, a.bufferView).slice(a.byteOffset || 0);
  return new Type(bytes.buffer, 0, a.count * size);
}

// 4 x 4 matrices, column-major as WebGL wants them.
const mul = (a, b) => { const o = new Float32Array(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let s = 0; for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k]; o[c * 4 + r] = s; }
  return o; };
const perspective = (fovy, aspect, near, far) => { const f = 1 / Math.tan(fovy / 2), o = new Float32Array(16);
  o[0] = f / aspect; o[5] = f; o[10] = (far + near) / (near - far); o[11] = -1; o[14] = 2 * far * near / (near - far);
  return o; };
const rotation = (axis, angle) => { const c = Math.cos(angle), s = Math.sin(angle), o = new Float32Array(16);
  o[0] = o[5] = o[10] = o[15] = 1;
  if (axis === "x") { o[5] = c; o[6] = s; o[9] = -s; o[10] = c; } else { o[0] = c; o[2] = -s; o[8] = s; o[10] = c; }
  return o; };
const translation = (x, y, z) => { const o = new Float32Array(16); o[0] = o[5] = o[10] = o[15] = 1;
  o[12] = x; o[13] = y; o[14] = z; return o; };
function nodeMatrix(node) {  // translation * rotation * scale (glTF's order)
  const [x, y, z, w] = node.rotation || [0, 0, 0, 1], [sx, sy, sz] = node.scale || [1, 1, 1];
  const [tx, ty, tz] = node.translation || [0, 0, 0];
  return new Float32Array([
    (1 - 2 * (y * y + z * z)) * sx, 2 * (x * y + z * w) * sx, 2 * (x * z - y * w) * sx, 0,
    2 * (x * y - z * w) * sy, (1 - 2 * (x * x + z * z)) * sy, 2 * (y * z + x * w) * sy, 0,
    2 * (x * z + y * w) * sz, 2 * (y * z - x * w) * sz, (1 - 2 * (x * x + y * y)) * sz, 0,
    tx, ty, tz, 1]);
}

function normalsOf(pos, idx) {
  const n = new Float32Array(pos.length);
  for (let t = 0; t < idx.length; t += 3) {
    const a = 3 * idx[t], b = 3 * idx[t + 1], c = 3 * idx[t + 2];
    const ux = pos[b] - pos[a], uy = pos[b + 1] - pos[a + 1], uz = pos[b + 2] - pos[a + 2];
    const vx = pos[c] - pos[a], vy = pos[c + 1] - pos[a + 1], vz = pos[c + 2] - pos[a + 2];
    const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    for (const i of [a, b, c]) { n[i] += nx; n[i + 1] += ny; n[i + 2] += nz; }
  }
  return n;  // the shader normalises
}

function shader(gl, type, source) {
  const s = gl.createShader(type); gl.shaderSource(s, source); gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
  return s;
}

async function main() {
  const text = document.getElementById("glb").textContent.trim();
  const raw = atob(text), bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  const g = parseGlb(bytes);
  const prim = g.json.meshes[0].primitives[0], mesh = g.json.meshes[0];
  const names = (mesh.extras && mesh.extras.targetNames) || prim.targets.map((_, i) => "target " + (i + 1));
  const base = accessor(g, prim.attributes.POSITION), uv = accessor(g, prim.attributes.TEXCOORD_0);
  const indices = accessor(g, prim.indices), targets = prim.targets.map((t) => accessor(g, t.POSITION));
  const facts = (g.json.extras && g.json.extras.facemodes) || {};
  const expressions = facts.expressions || {};

  const canvas = document.getElementById("view");
  const gl = canvas.getContext("webgl", { preserveDrawingBuffer: true, antialias: true });
  if (!gl) throw new Error("this browser has no WebGL");
  if (indices instanceof Uint32Array && !gl.getExtension("OES_element_index_uint"))
    throw new Error("this browser cannot draw more than 65535 vertices");
  const program = gl.createProgram();
  gl.attachShader(program, shader(gl, gl.VERTEX_SHADER, `
    attribute vec3 position; attribute vec3 normal; attribute vec2 uv;
    uniform mat4 projection, view, model; varying vec3 n; varying vec2 t;
    void main() { gl_Position = projection * view * model * vec4(position, 1.0);
                  n = mat3(view * model) * normal; t = uv; }`));
  gl.attachShader(program, shader(gl, gl.FRAGMENT_SHADER, `
    precision mediump float; uniform sampler2D skin; varying vec3 n; varying vec2 t;
    void main() { float light = 0.25 + 0.75 * abs(dot(normalize(n), normalize(vec3(0.3, 0.5, 1.0))));
                  gl_FragColor = vec4(texture2D(skin, t).rgb * light, 1.0); }`));
  gl.linkProgram(program);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(program));
  gl.useProgram(program);
  const buffer = (data, target = gl.ARRAY_BUFFER) => { const b = gl.createBuffer(); gl.bindBuffer(target, b);
    gl.bufferData(target, data, gl.DYNAMIC_DRAW); return b; };
  const attribute = (name, b, size) => { const loc = gl.getAttribLocation(program, name);
    gl.bindBuffer(gl.ARRAY_BUFFER, b); gl.enableVertexAttribArray(loc); gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0); };
  const positions = new Float32Array(base), posBuffer = buffer(positions), normBuffer = buffer(normalsOf(base, indices));
  attribute("uv", buffer(uv), 2);
  buffer(indices, gl.ELEMENT_ARRAY_BUFFER);

  const image = g.json.images[g.json.textures[prim.material !== undefined ?
    g.json.materials[prim.material].pbrMetallicRoughness.baseColorTexture.index : 0].source];
  const bitmap = await createImageBitmap(new Blob([viewBytes(g, image.bufferView)], { type: image.mimeType }));
  gl.bindTexture(gl.TEXTURE_2D, gl.createTexture());
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, gl.RGBA, gl.UNSIGNED_BYTE, bitmap);
  for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
                        [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]])
    gl.texParameteri(gl.TEXTURE_2D, k, v);

  const model = nodeMatrix(g.json.nodes[0]);
  let radius = 0;  // the face's size in metres after the node's transform
  for (let i = 0; i < base.length; i += 3) {
    const x = model[0] * base[i] + model[4] * base[i + 1] + model[8] * base[i + 2] + model[12];
    const y = model[1] * base[i] + model[5] * base[i + 1] + model[9] * base[i + 2] + model[13];
    radius = Math.max(radius, Math.hypot(x, y));
  }
  const distance = 1.25 * radius / Math.tan(Math.PI / 12);
  const weights = new Float32Array(targets.length);
  let yaw = 0, pitch = 0, pending = false;
  gl.enable(gl.DEPTH_TEST);
  gl.clearColor(0.114, 0.129, 0.149, 1);

  function draw() {
    pending = false;
    positions.set(base);
    targets.forEach((t, k) => { const w = weights[k]; if (w) for (let i = 0; i < t.length; i++) positions[i] += w * t[i]; });
    gl.bindBuffer(gl.ARRAY_BUFFER, posBuffer); gl.bufferData(gl.ARRAY_BUFFER, positions, gl.DYNAMIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, normBuffer); gl.bufferData(gl.ARRAY_BUFFER, normalsOf(positions, indices), gl.DYNAMIC_DRAW);
    attribute("position", posBuffer, 3); attribute("normal", normBuffer, 3);
    const view = mul(translation(0, 0, -distance), mul(rotation("x", pitch), rotation("y", yaw)));
    gl.uniformMatrix4fv(gl.getUniformLocation(program, "projection"), false,
                        perspective(Math.PI / 6, canvas.width / canvas.height, distance / 10, distance * 10));
    gl.uniformMatrix4fv(gl.getUniformLocation(program, "view"), false, view);
    gl.uniformMatrix4fv(gl.getUniformLocation(program, "model"), false, model);
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.drawElements(gl.TRIANGLES, indices.length, indices instanceof Uint32Array ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT, 0);
    window.facemodes.frames += 1;
  }
  const redraw = () => { if (!pending) { pending = true; requestAnimationFrame(draw); } };

  const sliders = names.map((name, k) => {
    let span = 0;
    for (const w of Object.values(expressions)) span = Math.max(span, Math.abs(w[k] || 0));
    span = span > 0 ? 1.5 * span : 1;
    const row = document.createElement("div"); row.className = "row";
    const label = document.createElement("label"), input = document.createElement("input");
    input.type = "range"; input.id = "w-" + name; input.min = -span; input.max = span; input.step = span / 150;
    input.value = 0;
    const show = () => { const v = Number(input.value); label.textContent = `${name}: ${Math.abs(v) < span * 1e-6 ? 0 : v.toPrecision(3)}`; };
    input.addEventListener("input", () => { weights[k] = Number(input.value); show(); redraw(); });
    show(); row.append(label, input); document.getElementById("sliders").append(row);
    return { input, show };
  });
  const setWeights = (w) => { sliders.forEach((s, k) => { s.input.value = w[k] || 0; weights[k] = Number(s.input.value); s.show(); });
                              redraw(); };
  const presets = document.getElementById("presets");
  for (const [name, w] of [["neutral", []], ...Object.entries(expressions)]) {
    const b = document.createElement("button"); b.textContent = name; b.id = "preset-" + name;
    b.addEventListener("click", () => setWeights(w)); presets.append(b);
  }
  const info = facts.captions ? Object.entries(facts.captions).map(([k, v]) => v).join("\\n") : "";
  document.getElementById("info").textContent = info;

  canvas.addEventListener("pointerdown", (e) => {
    const x0 = e.clientX, y0 = e.clientY, yaw0 = yaw, pitch0 = pitch;
    const move = (m) => { yaw = yaw0 + (m.clientX - x0) / 200; pitch = Math.max(-1.5, Math.min(1.5, pitch0 + (m.clientY - y0) / 200)); redraw(); };
    const up = () => { window.removeEventListener("pointermove", move); window.removeEventListener("pointerup", up); };
    window.addEventListener("pointermove", move); window.addEventListener("pointerup", up);
  });

  // The query string sets weights by target name (?smile=0.02), an expression (?expression=smile) or the view.
  const query = new URLSearchParams(location.search);
  if (query.has("expression") && expressions[query.get("expression")]) setWeights(expressions[query.get("expression")]);
  names.forEach((name, k) => { if (query.has(name)) { sliders[k].input.value = query.get(name);
    weights[k] = Number(sliders[k].input.value); sliders[k].show(); } });
  yaw = Number(query.get("yaw") || 0); pitch = Number(query.get("pitch") || 0);
  draw();
  window.facemodes.ready = true;
  status(`${base.length / 3} vertices, ${indices.length / 3} triangles, ${targets.length} morph targets`);
}
window.facemodes = { ready: false, frames: 0 };
main().catch((error) => { status("error: " + error.message); window.facemodes.error = String(error); });
</script></body></html>
"""


def viewer_html(glb: bytes, title: str = "facemodes avatar") -> str:
    """The page for the .glb bytes `glb`."""
    return (PAGE.replace("__TITLE__", html.escape(title))
            .replace("__GLB__", base64.b64encode(glb).decode("ascii")))


def write_viewer(path, glb: bytes, title: str = "facemodes avatar") -> None:
    """The page for `glb` written as the viewer page file (facemodes.io.viewer)."""
    write_viewer_page(path, viewer_html(glb, title))

