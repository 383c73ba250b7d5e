"""The avatar's HTML viewer in a real headless browser (Debian's chromium, software WebGL): the page loads from the
file system, three.js draws the face, dragging a slider changes the picture and an expression's button plays its glTF
animation."""

import re
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemodes.capture import expressions, face, phantom
from facemodes.report import viewer
from facemodes.report import gltf as avatar_gltf

sys.path.insert(0, str(Path(__file__).parent))
from browser import Browser, chromium  # noqa: E402

BACKGROUND = np.array([38, 33, 29])  # the page's clear colour, BGR


def test_the_page_embeds_everything_and_fetches_nothing(tmp_path):
    page = viewer.viewer_html(b"glTF", "actor <1>")
    assert "actor &lt;1&gt;" in page and "Z2xURg==" in page  # the .glb, base64
    for remote in ("<link", "src=\"", "import(", "importScripts"):
        assert remote not in page
    # The one URL in three.js is the XHTML namespace it names elements in (document.createElementNS), not a load.
    assert set(re.findall(r"https?://[^\s\"'`]*", page)) == {"http://www.w3.org/1999/xhtml"}


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    folder = tmp_path_factory.mktemp("viewer")
    shape = face.actor_shape(1)
    v, f = face.face_mesh(800, shape)
    rig = phantom.make_rig(0, (320, 256))
    image = phantom.render_face(rig, rig.left, phantom.face_grids(shape), phantom.speckle_texture(shape, 1))
    left = v @ rig.face_R.T + rig.face_t
    from facemodes.report import avatar

    uv = avatar.texture_coordinates(left, rig.left.K, rig.left.dist, rig.image_size)
    targets = np.array([expressions.displacement(v, name, shape, actor_seed=1) @ rig.face_R.T
                        for name in ("smile", "sad")])
    glb = avatar_gltf.glb_bytes(left, f, uv, image, targets, ["smile", "sad"],
                                {"smile": [1.0, 0.0], "sad": [0.0, 1.0]})
    path = folder / "avatar.html"
    viewer.write_viewer(path, glb, "test actor")
    return path


def canvas_pixels(browser):
    shot = cv2.imdecode(np.frombuffer(browser.screenshot(), np.uint8), cv2.IMREAD_COLOR)
    x, y, w, h = (int(round(c)) for c in browser.evaluate(
        "(() => { const r = document.getElementById('view').getBoundingClientRect(); "
        "return [r.left, r.top, r.width, r.height]; })()"))
    return shot[y:y + h, x:x + w].astype(int)


@pytest.mark.slow
@pytest.mark.skipif(chromium() is None, reason="chromium is not installed (make test-slow installs it as root)")
def test_the_viewer_draws_the_face_and_a_slider_moves_it(page):
    browser = Browser(width=1000, height=700)
    try:
        browser.navigate(page.as_uri())
        browser.wait_for("window.facemodes && (window.facemodes.ready || !!window.facemodes.error)")
        assert browser.evaluate("window.facemodes.error || ''") == ""
        assert "2 morph targets" in browser.evaluate("document.getElementById('status').textContent")
        before = canvas_pixels(browser)
        assert before.shape[:2] == (640, 640)
        face_pixels = np.abs(before - BACKGROUND).max(axis=2) > 12
        assert 0.15 < face_pixels.mean() < 0.9  # a face fills the canvas, not all of it
        assert before[face_pixels].std() > 20  # textured, not a flat silhouette
        # Drag the smile slider's thumb from the middle (0) most of the way to its right end, as a user does.
        x, y, w, h = browser.evaluate(
            "(() => { const r = document.getElementById('w-smile').getBoundingClientRect(); "
            "return [r.left, r.top, r.width, r.height]; })()")
        frames = browser.evaluate("window.facemodes.frames")
        browser.mouse("mousePressed", x + w / 2, y + h / 2, buttons=1)
        for step in range(1, 6):
            browser.mouse("mouseMoved", x + w / 2 + step * 0.08 * w, y + h / 2, buttons=1)
        browser.mouse("mouseReleased", x + 0.9 * w, y + h / 2)
        assert float(browser.evaluate("document.getElementById('w-smile').value")) > 0.5
        browser.wait_for(f"window.facemodes.frames > {frames}")
        browser.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        after = canvas_pixels(browser)
        changed = np.abs(after - before).max(axis=2) > 30
        assert changed.sum() > 500, changed.sum()  # the mouth and cheeks moved
        assert changed.mean() < 0.5  # and not the whole picture (the face did not jump)
    finally:
        browser.close()


@pytest.mark.slow
@pytest.mark.skipif(chromium() is None, reason="chromium is not installed (make test-slow installs it as root)")
def test_an_expressions_button_plays_its_animation_and_the_page_loads_nothing_else(page):
    browser = Browser(width=1000, height=700)
    try:
        browser.call("Network.enable", session=True)
        browser.navigate(page.as_uri())
        browser.wait_for("window.facemodes && (window.facemodes.ready || !!window.facemodes.error)")
        assert browser.evaluate("window.facemodes.error || ''") == ""
        assert "2 animations" in browser.evaluate("document.getElementById('status').textContent")
        value = "Number(document.getElementById('w-{}').value)".format
        assert browser.evaluate(value("smile")) == 0
        # The animation runs from the neutral to the expression's weights (smile: 1, sad: 0) in 1 s, and stays: the
        # slider's value sampled at each frame until it gets there.
        seen = browser.evaluate(
            "new Promise((done) => { const seen = [], slider = document.getElementById('w-smile');"
            " const sample = () => { seen.push(Number(slider.value));"
            " if (seen[seen.length - 1] === 1 || seen.length > 2000) done(seen); else requestAnimationFrame(sample); };"
            " document.getElementById('preset-smile').click(); requestAnimationFrame(sample); })", timeout=30)
        assert seen[-1] == 1 and any(0 < x < 1 for x in seen), seen
        assert all(b >= a for a, b in zip(seen, seen[1:])), seen
        assert browser.evaluate(value("sad")) == 0
        browser.evaluate("document.getElementById('preset-neutral').click()")
        browser.wait_for(f"{value('smile')} === 0", timeout=5)
        # The page itself and the texture GLTFLoader hands the browser from the .glb's bytes (a blob: URL).
        loaded = [e["params"]["request"]["url"] for e in browser.events
                  if e.get("method") == "Network.requestWillBeSent"]
        assert loaded[0] == page.as_uri() and all(url.startswith("blob:") for url in loaded[1:]), loaded
    finally:
        browser.close()
