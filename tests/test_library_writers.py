"""What a user of the avatar's .glb, its viewer page and the modes' VTU depends on, checked with other programs'
readers: the .glb as pygltflib and the Khronos glTF validator read it, the VTU's frequencies as meshio and VTK's XML
layout have them, the page as a browser gets it (three.js inlined, nothing to fetch)."""

import json
import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path

import meshio
import numpy as np
import pytest

from facemodes.capture import expressions, face
from facemodes.fem import modal_basis as fem
from facemodes.io.viewer import read_viewer_page
from facemodes.report import viewer
from facemodes.io.glb import unpack_glb
from facemodes.io.modes import write_vtu
from facemodes.report import gltf as avatar_gltf

NAMES = ["smile", "sad", "surprise"]
WEIGHTS = {"smile": [0.02, 0.0, 0.0], "sad": [-0.002, 0.015, 0.0], "surprise": [0.001, 0.0, 0.03]}


@pytest.fixture(scope="module")
def glb():
    shape = face.actor_shape(1)
    v, f = face.face_mesh(400, shape)
    targets = np.array([expressions.displacement(v, name, shape, actor_seed=1) for name in NAMES]) / 0.02
    uv = (v[:, :2] - v[:, :2].min(axis=0)) / np.ptp(v[:, :2], axis=0)
    texture = (np.random.default_rng(0).random((96, 80)) * 255).astype(np.uint8)
    return avatar_gltf.glb_bytes(v, f, uv, texture, targets, NAMES, WEIGHTS, {"captions": {"smile": "a smile"}})


# ---------------------------------------------------------------- the .glb


def test_pygltflib_reads_the_morph_targets_their_names_and_the_animations(glb):
    import pygltflib

    gltf = pygltflib.GLTF2.load_from_bytes(glb)
    mesh = gltf.meshes[0]
    assert gltf.asset.version == "2.0" and len(gltf.meshes) == 1 and len(mesh.primitives) == 1
    assert len(mesh.primitives[0].targets) == len(NAMES) and mesh.extras["targetNames"] == NAMES
    assert [a.name for a in gltf.animations] == NAMES
    assert gltf.extras["facemodes"]["expressions"] == WEIGHTS
    # pygltflib writes the same binary chunk back: the buffer views are where the JSON says they are.
    assert unpack_glb(b"".join(gltf.save_to_bytes()))[1] == unpack_glb(glb)[1]


def test_the_glb_is_the_same_bytes_each_time(glb):
    shape = face.actor_shape(1)
    v, f = face.face_mesh(400, shape)
    targets = np.array([expressions.displacement(v, name, shape, actor_seed=1) for name in NAMES]) / 0.02
    uv = (v[:, :2] - v[:, :2].min(axis=0)) / np.ptp(v[:, :2], axis=0)
    texture = (np.random.default_rng(0).random((96, 80)) * 255).astype(np.uint8)
    assert avatar_gltf.glb_bytes(v, f, uv, texture, targets, NAMES, WEIGHTS, {"captions": {"smile": "a smile"}}) == glb


@cache
def _gltf_validator():
    """node and the gltf-validator npm package (the Khronos validator), or None: found by node from NODE_PATH and
    npm's global folder (`npm install -g gltf-validator`)."""
    node = shutil.which("node")
    if node is None:
        return None
    env = dict(os.environ)
    if shutil.which("npm"):
        root = subprocess.run(["npm", "root", "-g"], capture_output=True, text=True).stdout.strip()
        env["NODE_PATH"] = os.pathsep.join(p for p in (env.get("NODE_PATH", ""), root) if p)
    found = subprocess.run([node, "-e", "require.resolve('gltf-validator')"], env=env, capture_output=True)
    return (node, env) if found.returncode == 0 else None


VALIDATE = """
const validator = require("gltf-validator");
const bytes = new Uint8Array(require("fs").readFileSync(process.argv[1]));
validator.validateBytes(bytes).then((report) => console.log(JSON.stringify(report)),
                                    (error) => { console.error(String(error)); process.exit(1); });
"""


@pytest.mark.skipif(_gltf_validator() is None, reason="node with the gltf-validator npm package is not installed "
                                                      "(npm install -g gltf-validator)")
def test_the_khronos_validator_finds_no_error_and_no_warning_in_the_glb(glb, tmp_path):
    node, env = _gltf_validator()
    (tmp_path / "avatar.glb").write_bytes(glb)
    run = subprocess.run([node, "-e", VALIDATE, str(tmp_path / "avatar.glb")], env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    issues = report["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    info = report["info"]
    assert info["hasMorphTargets"] and info["hasTextures"] and info["animationCount"] == len(NAMES)


# ---------------------------------------------------------------- the modes' VTU


def test_the_vtu_frequencies_read_back_by_meshio_and_where_vtks_reader_takes_field_data(tmp_path):
    v, f = face.face_mesh(300, face.actor_shape(1))
    basis = fem.modal_basis(v, f, n_modes=5)
    write_vtu(tmp_path / "modes.vtu", basis)
    assert np.array_equal(meshio.read(tmp_path / "modes.vtu").field_data["frequency_hz"], basis.frequency_hz)
    # VTK's XML reader takes the dataset's field data from FieldData directly under UnstructuredGrid (not inside a
    # Piece): one array, one component, a tuple per mode.
    grid = ET.parse(tmp_path / "modes.vtu").getroot().find("UnstructuredGrid")
    fields = grid.findall("FieldData")
    assert len(fields) == 1 and not grid.findall("Piece/FieldData")
    (array,) = fields[0].findall("DataArray")
    assert array.get("Name") == "frequency_hz" and array.get("type") == "Float64"
    assert int(array.get("NumberOfTuples")) == basis.n_modes and array.get("NumberOfComponents", "1") == "1"
    assert np.array_equal(np.array(array.text.split(), float), basis.frequency_hz)


def test_meshios_vtu_writer_still_leaves_field_data_out(tmp_path):
    """Why write_vtu adds the FieldData element itself. When this fails, meshio writes field data: check its layout
    (above) and precision, and let write_vtu hand the frequencies to meshio instead."""
    mesh = meshio.Mesh(np.eye(3), [("triangle", np.array([[0, 1, 2]]))],
                       field_data={"frequency_hz": np.array([1.0, 2.0])})
    meshio.write(tmp_path / "plain.vtu", mesh)
    assert ET.parse(tmp_path / "plain.vtu").getroot().find("UnstructuredGrid/FieldData") is None


# ---------------------------------------------------------------- the viewer page

THREE = Path(viewer.__file__).resolve().parents[1] / "data" / "three"


def test_the_page_inlines_the_vendored_threejs_and_holds_the_glb(glb, tmp_path):
    viewer.write_viewer(tmp_path / "avatar.html", glb, "actor 1")
    page = (tmp_path / "avatar.html").read_text(encoding="utf-8")
    assert f"<script>{viewer.three_js()}</script>" in page
    assert read_viewer_page(tmp_path / "avatar.html") == ("actor 1", glb)
    assert viewer.viewer_html(glb, "actor 1") == page  # the same bytes each time
    # three.js's own page: no module loader, no other script or stylesheet.
    assert page.count("<script") == 3 and "<link" not in page and "import(" not in page and 'src="' not in page
    # Nothing from a network: the one URL is the XHTML namespace three.js names elements in, not a load.
    assert set(re.findall(r"https?://[^\s\"'`<>]*", page)) == {"http://www.w3.org/1999/xhtml"}
    # three.js and the page, not a whole unminified three.js build.
    assert len(page.encode()) - len(glb) * 4 / 3 < 1_000_000


def test_the_vendored_threejs_is_the_version_its_readme_names_with_its_licence():
    bundle = viewer.three_js()
    readme = (THREE / "README.md").read_text()
    (version,) = set(re.findall(r"three@(\d+\.\d+\.\d+)", readme))
    revision = version.split(".")[1]  # three.js's r188 is the npm package's 0.188.0
    assert f"three.js r{revision} (the npm package three@{version})" in bundle.splitlines()[0]  # the banner
    # THREE.REVISION, as esbuild's minified export of it: REVISION:()=>x, and x="188".
    name = re.search(r"REVISION:\(\)=>([\w$]+)", bundle).group(1)
    assert re.search(rf'[,; ]{re.escape(name)}="{revision}"', bundle)
    assert "Copyright 2010-" in bundle and "SPDX-License-Identifier: MIT" in bundle  # three.js's @license headers
    licence = (THREE / "LICENSE").read_text()
    assert licence.startswith("The MIT License") and "three.js authors" in licence


def test_the_page_uses_only_what_the_bundle_exports():
    """The bundle holds what entry.js exports and nothing else: a THREE.X the page's own script uses that entry.js
    does not export is undefined in the browser (rebuild the bundle, data/three/README.md)."""
    exported = set(re.findall(r"\b[A-Z]\w+\b", re.sub(r"//[^\n]*", "", (THREE / "entry.js").read_text())))
    used = set(re.findall(r"THREE\.(\w+)", viewer.PAGE))
    assert used and used <= exported, used - exported
    bundle = viewer.three_js()
    assert bundle.rstrip().endswith(";") and "var THREE=" in bundle  # the global the page's script reads
