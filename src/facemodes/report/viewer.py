"""The avatar's viewer page: a self-contained HTML page with the avatar's .glb embedded as base64 and three.js
(vendored in facemodes/data/three/, MIT) inlined, so that it works from the file system with no network and no
server. three.js's GLTFLoader reads the .glb, its renderer draws the textured mesh and plays the glTF animations;
the page adds one slider per morph target, and a time slider over a replayed sequence (facemodes.report.replay).
Layout and use: docs/avatar-files.md; the file is facemodes.io.viewer's."""

from __future__ import annotations

import base64
import html
import re
from functools import cache
from pathlib import Path

from ..io.viewer import write_viewer_page

THREE_JS = Path(__file__).resolve().parents[1] / "data" / "three" / "three.bundle.min.js"

PAGE = r"""<!DOCTYPE html>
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
<div>weights: semantic coordinates (mm sqrt(t)); an expression's button plays its animation from the neutral;
drag the face to turn it, scroll to zoom</div>
<div id="presets"></div><div id="sequence"></div><div id="sliders"></div><div id="info"></div><div id="status">loading</div></div>
<script id="glb" type="application/octet-stream">__GLB__</script>
<script>__THREE__</script>
<script>
"use strict";
const status = (text) => { document.getElementById("status").textContent = text; };
window.facemodes = { ready: false, frames: 0 };
window.onerror = (message) => status("error: " + message);

function glbBytes() {
  const raw = atob(document.getElementById("glb").textContent.trim()), bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  return bytes;
}

async function main() {
  const canvas = document.getElementById("view");
  // preserveDrawingBuffer: the picture stays for screenshots and "save image" between frames.
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(640, 640);
  const gltf = await new THREE.GLTFLoader().parseAsync(glbBytes().buffer, "");
  const root = gltf.scene;
  let mesh = null;
  root.traverse((o) => { if (o.isMesh && !mesh) mesh = o; });
  if (!mesh) throw new Error("the .glb has no mesh");
  const influences = mesh.morphTargetInfluences || [];
  const names = [];  // GLTFLoader names the targets from mesh.extras.targetNames
  for (const [name, k] of Object.entries(mesh.morphTargetDictionary || {})) names[k] = name;
  for (let k = 0; k < influences.length; k++) if (names[k] === undefined) names[k] = "target " + (k + 1);
  const facts = (gltf.parser.json.extras && gltf.parser.json.extras.facemodes) || {};
  const expressions = facts.expressions || {};

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1d2126);
  scene.add(root);
  // The glTF material is matte (roughness 1): a sky light and a light from beside the eye show its shape.
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 1.2));
  const camera = new THREE.PerspectiveCamera(30, 1, 0.01, 100);
  const lamp = new THREE.DirectionalLight(0xffffff, 2.2);
  lamp.position.set(0.3, 0.5, 1);
  camera.add(lamp);
  scene.add(camera);

  root.updateMatrixWorld(true);
  const box = new THREE.Box3().setFromObject(root), centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()), radius = 0.5 * Math.max(size.x, size.y);
  const distance = 1.25 * radius / Math.tan(Math.PI / 12);
  camera.near = distance / 10; camera.far = distance * 10; camera.updateProjectionMatrix();
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.target.copy(centre);
  controls.minPolarAngle = Math.PI / 2 - 1.5; controls.maxPolarAngle = Math.PI / 2 + 1.5;
  const look = (yaw, pitch) => {  // radians: yaw > 0 from the face's right, pitch > 0 from above
    camera.position.set(centre.x - distance * Math.sin(yaw) * Math.cos(pitch), centre.y + distance * Math.sin(pitch),
                        centre.z + distance * Math.cos(yaw) * Math.cos(pitch));
    controls.update();
  };

  const draw = () => { renderer.render(scene, camera); window.facemodes.frames += 1; };
  let pending = false;
  const redraw = () => { if (!pending) { pending = true; requestAnimationFrame(() => { pending = false; draw(); }); } };
  controls.addEventListener("change", redraw);

  // Each target's slider spans the largest weight an expression or an animation (a replayed sequence) gives it.
  const reach = names.map((_, k) => Math.max(0, ...Object.values(expressions).map((w) => Math.abs(w[k] || 0))));
  for (const clip of gltf.animations) for (const track of clip.tracks) {
    if (track.name.endsWith(".morphTargetInfluences")) {
      track.values.forEach((x, j) => { reach[j % names.length] = Math.max(reach[j % names.length], Math.abs(x)); });
    }
  }
  window.facemodes.weights = () => Array.from(influences);  // the weights the face is drawn with
  const sliders = names.map((name, k) => {
    const span = reach[k] > 0 ? 1.5 * reach[k] : 1;
    const row = document.createElement("div"); row.className = "row";
    const label = document.createElement("label"), input = document.createElement("input");
    input.type = "range"; input.id = "w-" + name; input.min = -span; input.max = span; input.step = span / 150;
    input.value = 0;
    const show = () => { const v = influences[k];
      label.textContent = `${name}: ${Math.abs(v) < span * 1e-6 ? 0 : v.toPrecision(3)}`; };
    input.addEventListener("input", () => { stopAnimation(); influences[k] = Number(input.value); show(); redraw(); });
    show(); row.append(label, input); document.getElementById("sliders").append(row);
    return { input, show };
  });
  const showWeights = () => sliders.forEach((s, k) => { s.input.value = influences[k]; s.show(); });

  // The glTF animations (one per expression, neutral to expression) through three.js's mixer; a slider or a
  // button takes the weights back where the animation has them.
  const mixer = new THREE.AnimationMixer(root);
  let playing = null, last = 0;
  function stopAnimation() {
    if (!playing) return;
    const now = Array.from(influences);
    mixer.stopAllAction();  // which puts back the weights from before the animation
    now.forEach((v, k) => { influences[k] = v; });
    playing = null;
  }
  let ticked = () => {};  // what else follows the animation (the sequence's time slider)
  function tick(time) {
    if (!playing) return;
    mixer.update(Math.max(0, time - last) / 1000); last = time;
    showWeights(); ticked(playing); draw();
    if (playing.isRunning()) requestAnimationFrame(tick); else stopAnimation();
  }
  function play(clip, from = 0) {
    stopAnimation();
    playing = mixer.clipAction(clip).reset().setLoop(THREE.LoopOnce, 1);
    playing.clampWhenFinished = true;
    playing.play();
    playing.time = from;
    last = performance.now();
    requestAnimationFrame(tick);
  }
  const setWeights = (w) => { stopAnimation(); influences.forEach((_, k) => { influences[k] = Number(w[k] || 0); });
                              showWeights(); redraw(); };
  const clips = Object.fromEntries(gltf.animations.map((clip) => [clip.name, clip]));
  const presets = document.getElementById("presets");
  for (const [name, w] of [["neutral", []], ...Object.entries(expressions)]) {
    const b = document.createElement("button"); b.textContent = name; b.id = "preset-" + name;
    b.addEventListener("click", () => (clips[name] ? play(clips[name]) : setWeights(w))); presets.append(b);
  }
  document.getElementById("info").textContent = Object.values(facts.captions || {}).join("\n");

  // A sequence take's replay (facemodes replay): its animation on a time slider, with each frame's reading.
  const sequence = facts.sequence;
  let seek = null;
  if (sequence && clips[sequence.take]) {
    const clip = clips[sequence.take], times = sequence.time_s, t0 = times[0];
    const box = document.getElementById("sequence");
    const head = document.createElement("div"); head.textContent = "sequence " + sequence.take;
    const button = document.createElement("button"); button.id = "play-sequence"; button.textContent = "play";
    const slider = document.createElement("input"); slider.type = "range"; slider.id = "time";
    slider.min = 0; slider.max = clip.duration; slider.step = "any"; slider.value = 0; slider.style.width = "100%";
    const label = document.createElement("div"); label.id = "time-label";
    box.append(head, button, slider, label);
    const frameAt = (t) => {  // the frame shown at t s after the first: the last one at or before it
      let i = 0;
      while (i + 1 < times.length && times[i + 1] - t0 <= t + 1e-9) i++;
      return i;
    };
    const showTime = (t) => {
      const i = frameAt(t);
      slider.value = t;
      let text = `t ${(t0 + t).toFixed(3)} s, frame ${i + 1} of ${times.length}`;
      if (sequence.expression) text += `: ${sequence.expression[i]} (confidence ${sequence.confidence[i].toFixed(2)})`;
      label.textContent = text + `\nreplay error ${(100 * sequence.residual[i]).toFixed(1)} %, `
                          + `${(100 * sequence.coverage[i]).toFixed(0)} % of the face measured`;
      window.facemodes.frame = i;
    };
    seek = (t) => {  // the weights at time t, held (an action played at t, then stopped with its weights kept)
      play(clip, t);
      mixer.update(0);
      stopAnimation();
      showWeights(); showTime(t); redraw();
    };
    ticked = (action) => { if (action.getClip() === clip) showTime(action.time); };
    slider.addEventListener("input", () => seek(Number(slider.value)));
    button.addEventListener("click", () => {
      if (playing && playing.getClip() === clip) { stopAnimation(); return; }
      const t = Number(slider.value);
      play(clip, t >= clip.duration - 1e-6 ? 0 : t);
    });
    showTime(0);
  }

  // The query string sets weights by target name (?smile=0.02), an expression (?expression=smile; ?play=smile
  // plays its animation), the view (?yaw=0.5&pitch=0.2) or a replay's time (?time=1.2, s after its first frame).
  const query = new URLSearchParams(location.search);
  if (query.has("expression") && expressions[query.get("expression")]) setWeights(expressions[query.get("expression")]);
  names.forEach((name, k) => { if (query.has(name)) influences[k] = Number(query.get(name)) || 0; });
  showWeights();
  look(Number(query.get("yaw")) || 0, Number(query.get("pitch")) || 0);
  draw();
  if (query.has("play") && clips[query.get("play")]) play(clips[query.get("play")]);
  if (seek && query.has("time")) seek(Number(query.get("time")) || 0);
  window.facemodes.ready = true;
  const triangles = (mesh.geometry.index ? mesh.geometry.index.count : mesh.geometry.attributes.position.count) / 3;
  status(`${mesh.geometry.attributes.position.count} vertices, ${triangles} triangles, ${names.length} morph targets, `
         + `${gltf.animations.length} animations (three.js r${THREE.REVISION})`);
}
main().catch((error) => { status("error: " + error.message); window.facemodes.error = String(error); });
</script></body></html>
"""


@cache
def three_js() -> str:
    """The vendored three.js bundle (facemodes/data/three/README.md), as inlined into the page."""
    text = THREE_JS.read_text(encoding="utf-8")
    if "</script" in text.lower():  # would end the page's <script> element early
        raise ValueError(f"{THREE_JS}: contains </script, cannot be inlined")
    return text


def viewer_html(glb: bytes, title: str = "facemodes avatar") -> str:
    """The page for the .glb bytes `glb`."""
    # One pass over the placeholders, so that none is looked for inside the title, the .glb or three.js.
    values = {"__TITLE__": html.escape(title), "__GLB__": base64.b64encode(glb).decode("ascii"),
              "__THREE__": three_js()}
    return re.sub("__TITLE__|__GLB__|__THREE__", lambda m: values[m.group(0)], PAGE)


def write_viewer(path, glb: bytes, title: str = "facemodes avatar") -> None:
    """The page for `glb` written as the viewer page file."""
    write_viewer_page(path, viewer_html(glb, title))
