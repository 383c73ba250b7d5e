"""A sequence take replayed on the avatar: each frame's weights on the semantic morph targets, keyed at the frames'
times as a glTF animation; `facemodes replay` writes the .glb and its viewer page together, and refuses a still
take's displacements."""

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemodes.capture import expressions, face, phantom
from facemodes.cli import main
from facemodes.coding import projection as coding
from facemodes.fem import modal_basis as fem
from facemodes.io.displacements import Displacements, read_displacements, write_displacements
from facemodes.io.glb import read_glb
from facemodes.io.modes import mesh_sha256, write_modes
from facemodes.io.rig import write_rig
from facemodes.io.semantic import write_semantic
from facemodes.io.statistics import write_statistics
from facemodes.io.viewer import read_viewer_page
from facemodes.report import replay

sys.path.insert(0, str(Path(__file__).parent))
from browser import Browser, chromium  # noqa: E402

EXPRESSIONS = ("smile", "sad")
FPS = 25.0


def replay_files(folder, displacements, out, *extra):
    """facemodes replay of the fixture actor's files with this displacements file, writing `out`: its exit code."""
    files = ("modes.h5", "semantic.h5", displacements, "rig.json", "left.png", "right.png")
    return main(["replay", *(str(folder / n) for n in files), *extra, "--out", str(out)])


def accessor_values(gltf, blob, index):
    """An accessor's floats, as a viewer reads them."""
    a = gltf["accessors"][index]
    view = gltf["bufferViews"][a["bufferView"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}[a["type"]]
    return np.frombuffer(blob, "<f4", a["count"] * width, view["byteOffset"]).reshape(a["count"], width)


@pytest.fixture(scope="module")
def actor(tmp_path_factory):
    """A small phantom actor's files (its FE surface in the left camera's frame): modes, a semantic basis of two
    expressions, statistics, the rig and the neutral pair; and a sequence of 11 frames, neutral to smile to
    sad, 30 nodes unmeasured in each, as its displacements with the frames' times."""
    folder = tmp_path_factory.mktemp("replay")
    shape = face.actor_shape(1)
    v, f = face.face_mesh(500, shape)
    rig = phantom.make_rig(0, (320, 256))
    grids = phantom.face_grids(shape)
    texture = phantom.speckle_texture(shape, 1)
    for side, camera in (("left", rig.left), ("right", rig.right)):
        cv2.imwrite(str(folder / f"{side}.png"), phantom.render_face(rig, camera, grids, texture))
    write_rig(folder / "rig.json", rig.true_rig())
    left = v @ rig.face_R.T + rig.face_t
    basis = fem.modal_basis(left, f, thickness=3.0, n_modes=8)
    write_modes(folder / "modes.h5", basis)
    M = basis.mass_translational
    means = np.array([expressions.displacement(v, name, shape, actor_seed=1) @ rig.face_R.T for name in EXPRESSIONS])
    semantic = coding.semantic_basis(means, basis.shapes, M)
    write_semantic(folder / "semantic.h5", list(EXPRESSIONS), means, semantic)
    # Neutral to the smile's apex (frames 0-5), then across to the sad one (5-10).
    ramp = np.linspace(0, 1, 6)
    amounts = np.vstack([np.column_stack([ramp, 0 * ramp]), np.column_stack([1 - ramp[1:], ramp[1:]])])
    frames = np.einsum("fe,eni->fni", amounts, means)
    rng = np.random.default_rng(3)
    valid = np.ones(frames.shape[:2], bool)
    for row in valid:
        row[rng.choice(len(v), 30, replace=False)] = False
    takes = [f"smile/seq1#{i:06d}" for i in range(1, len(frames) + 1)]
    time_s = 2.0 + np.arange(len(frames)) / FPS
    write_displacements(folder / "sequence.h5", Displacements(frames, valid, takes, {
        "mesh_sha256": mesh_sha256(left, f), "frame_time_s": json.dumps(time_s.tolist())}))
    write_displacements(folder / "still.h5", Displacements(frames[5:6], valid[5:6], ["smile/take1"],
                                                           {"mesh_sha256": mesh_sha256(left, f)}))
    return dict(folder=folder, basis=basis, M=M, means=means, semantic=semantic, amounts=amounts, time_s=time_s,
                frames=frames, valid=valid)


def test_each_frames_weights_rebuild_it_on_the_avatars_morph_targets(actor):
    targets = actor["semantic"][:2]
    d = read_displacements(actor["folder"] / "sequence.h5")
    r = replay.sequence_replay(targets, actor["M"], d)
    assert r.take == "smile/seq1" and np.allclose(r.time_s, actor["time_s"])
    # The frames are the means mixed, and the means lie in the targets' span: each frame is rebuilt to round-off
    # from its measured nodes, and its weights are the mix of the means' own weights.
    assert r.residual.max() < 1e-8 and np.allclose(r.coverage, 1 - 30 / 500)
    own = coding.project(targets, actor["M"], actor["means"]).coordinates
    assert np.allclose(r.weights, actor["amounts"] @ own, atol=1e-9 * np.abs(own).max())
    assert np.allclose(coding.synthesize(targets, r.weights), actor["frames"], atol=1e-7)


def test_replay_writes_the_glb_with_the_sequence_keyed_at_its_frames_and_its_page_beside(actor, capsys):
    folder = actor["folder"]
    stats = coding.expression_statistics(
        coding.project(actor["basis"].shapes, actor["M"], actor["means"]).coordinates.repeat(3, axis=0)
        * (1 + 0.05 * np.random.default_rng(0).standard_normal((6, 1))), ["smile"] * 3 + ["sad"] * 3)
    write_statistics(folder / "statistics.h5", folder / "statistics.csv", stats)
    assert main(["project", str(folder / "modes.h5"), str(folder / "sequence.h5"),
                 "--out", str(folder / "coordinates.h5")]) == 0
    out = folder / "out" / "replay.glb"
    assert replay_files(folder, "sequence.h5", out, "--statistics", str(folder / "statistics.h5"),
                        "--coordinates", str(folder / "coordinates.h5")) == 0
    assert "11 frames of smile/seq1" in capsys.readouterr().err
    gltf, blob = read_glb(out)
    animations = {a["name"]: a for a in gltf["animations"]}
    assert set(animations) == {"smile", "sad", "smile/seq1"}
    sampler = animations["smile/seq1"]["samplers"][0]
    times = accessor_values(gltf, blob, sampler["input"])[:, 0]
    weights = accessor_values(gltf, blob, sampler["output"]).reshape(len(times), 2)
    assert np.allclose(times, actor["time_s"] - actor["time_s"][0], atol=1e-6)
    own = coding.project(actor["semantic"][:2], actor["M"], actor["means"]).coordinates
    assert np.allclose(weights, actor["amounts"] @ own, rtol=1e-6, atol=1e-6 * np.abs(own).max())
    facts = gltf["extras"]["facemodes"]["sequence"]
    assert facts["take"] == "smile/seq1" and np.allclose(facts["time_s"], actor["time_s"])
    # Each frame's expression, from the statistics: the neutral first, the smile at its apex, sad at the end.
    assert facts["expression"][0] == "neutral" and facts["expression"][5] == "smile"
    assert facts["expression"][-1] == "sad"
    title, embedded = read_viewer_page(out.with_suffix(".html"))
    assert embedded == out.read_bytes() and "sequence.h5" in title
    assert 'id="sequence"' in out.with_suffix(".html").read_text()
    assert main(["info", str(out)]) == 0
    assert "sequence smile/seq1: 11 frames from 2.000 s to 2.400 s" in capsys.readouterr().out


@pytest.mark.parametrize("displacements, name, says", [
    ("still.h5", "replay.glb", ["still.h5", "not a sequence take's frames"]),  # a still take's displacements
    ("sequence.h5", "replay.html", ["replay.html", ".glb"]),  # an --out that is not a .glb
])
def test_bad_input_is_refused_in_one_line_and_nothing_is_written(actor, capsys, displacements, name, says):
    folder = actor["folder"]
    out = folder / "refused" / name
    assert replay_files(folder, displacements, out) == 2
    said = capsys.readouterr().err.strip().splitlines()
    assert len(said) == 1 and all(words in said[0] for words in says), said
    assert not out.exists() and not out.with_suffix(".html").exists()


@pytest.mark.slow
@pytest.mark.skipif(chromium() is None, reason="chromium is not installed (make test-slow installs it as root)")
def test_the_time_slider_shows_each_frames_weights_and_play_runs_through_the_sequence(actor):
    folder = actor["folder"]
    out = folder / "page" / "replay.glb"
    assert replay_files(folder, "sequence.h5", out) == 0
    own = coding.project(actor["semantic"][:2], actor["M"], actor["means"]).coordinates
    weights = actor["amounts"] @ own
    browser = Browser(width=1000, height=700)
    try:
        browser.navigate(out.with_suffix(".html").as_uri())
        browser.wait_for("window.facemodes && (window.facemodes.ready || !!window.facemodes.error)")
        assert browser.evaluate("window.facemodes.error || ''") == ""
        assert "3 animations" in browser.evaluate("document.getElementById('status').textContent")
        # Scrubbed to each frame's time, the weights are that frame's.
        for i in (0, 3, 5, 8, 10):
            browser.evaluate(f"(() => {{ const s = document.getElementById('time'); s.value = {i / FPS};"
                             " s.dispatchEvent(new Event('input')); })()")
            shown = browser.evaluate("window.facemodes.weights()")
            assert np.allclose(shown, weights[i], rtol=1e-5, atol=1e-6 * np.abs(weights).max()), (i, shown)
            assert browser.evaluate("window.facemodes.frame") == i
            label = browser.evaluate("document.getElementById('time-label').textContent")
            assert f"frame {i + 1} of 11" in label and f"t {2 + i / FPS:.3f} s" in label, label
        # Halfway between two frames, halfway between their weights.
        browser.evaluate(f"(() => {{ const s = document.getElementById('time'); s.value = {2.5 / FPS};"
                         " s.dispatchEvent(new Event('input')); })()")
        shown = browser.evaluate("window.facemodes.weights()")
        assert np.allclose(shown, 0.5 * (weights[2] + weights[3]), rtol=1e-5, atol=1e-6 * np.abs(weights).max())
        # Play from the start: the slider runs forward to the last frame and stops there.
        browser.evaluate("(() => { const s = document.getElementById('time'); s.value = 0;"
                         " s.dispatchEvent(new Event('input')); })()")
        seen = browser.evaluate(
            "new Promise((done) => { const seen = [], slider = document.getElementById('time');"
            " const sample = () => { seen.push(Number(slider.value));"
            " if (window.facemodes.frame === 10 || seen.length > 2000) done(seen); else requestAnimationFrame(sample); };"
            " document.getElementById('play-sequence').click(); requestAnimationFrame(sample); })", timeout=30)
        assert all(b >= a for a, b in zip(seen, seen[1:])) and seen[-1] > 9.5 / FPS, seen
        shown = browser.evaluate("window.facemodes.weights()")
        assert np.allclose(shown, weights[10], rtol=1e-3, atol=1e-3 * np.abs(weights).max()), shown
    finally:
        browser.close()
