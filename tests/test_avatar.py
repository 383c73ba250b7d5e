"""Synthesis for an avatar: the semantic route, the surface, its texture from the neutral image, the animation,
the glTF export and the figures."""

import json

import cv2
import h5py
import meshio
import numpy as np
import pytest

from facemodes.capture import expressions, face, phantom
from facemodes.coding import projection as coding
from facemodes.fem import modal_basis as fem
from facemodes.io.avatar import read_avatar_ply, write_avatar_ply, write_avatar_vtu
from facemodes.io.glb import write_glb
from facemodes.io.obj import write_textured_obj
from facemodes.report import avatar, gltf as avatar_gltf


@pytest.fixture(scope="module")
def actor():
    """A small phantom actor: 600 nodes, three expressions of three takes, each take missing 40 random nodes."""
    shape = face.actor_shape(1)
    v, f = face.face_mesh(600, shape)
    basis = fem.modal_basis(v, f, thickness=3.0, n_modes=8)
    M = basis.mass_translational
    rng = np.random.default_rng(0)
    d, valid, takes = [], [], []
    for name in ("smile", "sad", "anger"):
        for t in range(3):
            d.append(expressions.displacement(v, name, shape, actor_seed=1, take=t))
            m = np.ones(len(v), bool)
            m[rng.choice(len(v), 40, replace=False)] = False
            valid.append(m)
            takes.append(f"{name}/take{t + 1}")
    d, valid = np.array(d), np.array(valid)
    names, means = coding.expression_means(d, valid, [t.split("/")[0] for t in takes], basis.shapes, M)
    semantic = coding.semantic_basis(means, basis.shapes, M)
    body = avatar.semantic_avatar(names, means, semantic, M, d, valid, takes)
    rig = phantom.make_rig(0, (320, 256))
    image = phantom.render_face(rig, rig.left, phantom.face_grids(shape), phantom.speckle_texture(shape, 1))
    left = v @ rig.face_R.T + rig.face_t
    uv = avatar.texture_coordinates(left, rig.left.K, rig.left.dist, rig.image_size)
    return dict(v=v, f=f, basis=basis, M=M, d=d, valid=valid, takes=takes, means=means, body=body, rig=rig,
                image=image, left=left, uv=uv, shape=shape)


def test_the_semantic_avatar_keeps_the_measured_expression(actor):
    body, means, basis, M = actor["body"], actor["means"], actor["basis"], actor["M"]
    assert body.n_coordinates == 3 and body.coordinates.shape == (3, 3)
    synthesised = np.linalg.norm(body.displacement, axis=2).max(axis=1)
    measured = np.linalg.norm(means, axis=2).max(axis=1)
    assert np.allclose(synthesised, measured, rtol=0.02)  # the largest motion survives
    assert (body.error < 0.01).all() and (body.max_error_mm < 0.05).all()
    # What the natural route gave: the 8 natural modes' fit of the same means loses most of the motion.
    natural = coding.synthesize(basis.shapes, coding.project(basis.shapes, M, means).coordinates)
    assert (np.linalg.norm(natural, axis=2).max(axis=1) < 0.5 * measured).all()
    # Each take coded with the three coordinates: a few per cent (take-to-take variation), not zero.
    assert 0.01 < np.median(body.take_residual) < 0.15
    # A basis whose first vectors are not the means (one mean the others make up) is refused, not mislabelled.
    twice = np.concatenate([means[:1], 2 * means[:1], means[1:]])
    semantic = coding.semantic_basis(twice, basis.shapes, M)
    with pytest.raises(ValueError, match="does not start with the mean expressions"):
        avatar.semantic_avatar(["smile", "big smile", "sad", "anger"], twice, semantic, M, actor["d"],
                               actor["valid"], actor["takes"])


def test_each_expression_looks_different_from_the_neutral(actor):
    v, f, body = actor["v"], actor["f"], actor["body"]
    grey = avatar.vertex_grey(actor["uv"], actor["image"])
    neutral = avatar.front_view(v, f, grey).astype(float)
    natural = coding.synthesize(actor["basis"].shapes,
                                coding.project(actor["basis"].shapes, actor["M"], actor["means"]).coordinates)
    for e, name in enumerate(body.expressions):
        change = np.abs(avatar.front_view(v, f, grey, body.displacement[e]) - neutral).max(axis=2)
        before = np.abs(avatar.front_view(v, f, grey, natural[e]) - neutral).max(axis=2)
        assert (change > 8).sum() > 100, name  # pixels that changed visibly
        assert (change > 8).sum() > 3 * (before > 8).sum(), name  # far more than the natural route showed
    assert "3 semantic coordinates" in avatar.caption(body, 0) and "error" in avatar.caption(body, 0)


def test_figures_are_written(actor, tmp_path):
    v, f, body = actor["v"], actor["f"], actor["body"]
    grey = avatar.vertex_grey(actor["uv"], actor["image"])
    avatar.plot_avatars(tmp_path / "avatar.png", v, f, body, grey)
    avatar.plot_fields(tmp_path / "fields.png", v, f, body, actor["d"], actor["valid"])
    avatar.write_front_view(tmp_path / "smile.png", v, f, grey, body.displacement[0])
    assert cv2.imread(str(tmp_path / "fields.png")).shape[1] > 1000
    assert cv2.imread(str(tmp_path / "avatar.png")).shape[0] > 500
    assert cv2.imread(str(tmp_path / "smile.png")).shape == (600, 480, 3)


def test_avatar_ply_keeps_its_displacement(actor, tmp_path):
    v, f, d = actor["v"], actor["f"], actor["body"].displacement[1]
    write_avatar_ply(tmp_path / "sad.ply", v, f, d)
    points, faces, back = read_avatar_ply(tmp_path / "sad.ply")
    assert np.allclose(back, d, rtol=0, atol=1e-12) and np.allclose(points, v + d, rtol=0, atol=1e-9)
    assert np.array_equal(faces, f)
    assert "property double displacement_x" in (tmp_path / "sad.ply").read_bytes()[:1000].decode("ascii", "replace")


def test_the_expression_vtu_is_a_take_that_paraview_sees_and_project_reads(actor, tmp_path):
    """What VTK's reader sees (one 3-component DataArray named displacement on the neutral's points) and what
    facemodes reads of it as a take."""
    import xml.etree.ElementTree as ET

    from facemodes.io.displacements import read_displacements_files

    v, f, d = actor["v"], actor["f"], actor["body"].displacement[1]
    write_avatar_vtu(tmp_path / "sad.vtu", v, f, d)
    piece = ET.parse(tmp_path / "sad.vtu").getroot().find("UnstructuredGrid/Piece")
    arrays = piece.find("PointData").findall("DataArray")
    assert [(a.get("Name"), a.get("NumberOfComponents")) for a in arrays] == [("displacement", "3")]
    takes = read_displacements_files([tmp_path / "sad.vtu"], len(v))
    assert np.allclose(takes.displacement[0], d, rtol=0, atol=1e-12) and takes.valid.all()


def test_textured_obj_and_animation(tmp_path):
    rig = phantom.make_rig(0, (320, 256))
    shape = face.actor_shape(1)
    v, f = face.face_mesh(500, shape)
    d = expressions.displacement(v, "smile", shape, actor_seed=1)
    image = phantom.render_face(rig, rig.left, phantom.face_grids(shape), phantom.speckle_texture(shape, 1))
    left = v @ rig.face_R.T + rig.face_t
    uv = avatar.texture_coordinates(left, rig.left.K, rig.left.dist, rig.image_size)
    assert uv.min() > 0 and uv.max() < 1  # the whole face is in the image
    avatar.write_texture(tmp_path / "texture.png", image)
    write_textured_obj(tmp_path / "smile.obj", left + d @ rig.face_R.T, f, uv, tmp_path / "texture.png")
    text = (tmp_path / "smile.obj").read_text()
    assert text.count("\nv ") == len(v) and text.count("\nvt ") == len(v) and text.count("\nf ") == len(f)
    assert "map_Kd texture.png" in (tmp_path / "smile.mtl").read_text()
    assert cv2.imread(str(tmp_path / "texture.png"), cv2.IMREAD_GRAYSCALE).shape == (256, 320)
    # The nose tip's texture coordinate points at the nose tip in the image.
    tip = np.argmax(v[:, 2])
    px = rig.left.project(left[tip : tip + 1])[0]
    assert np.allclose([uv[tip, 0] * 320 - 0.5, (1 - uv[tip, 1]) * 256 - 0.5], px, atol=1e-6)

    paths = avatar.write_animation(tmp_path / "anim", v, f, d, frames=5, name="smile")
    assert paths["gif"].stat().st_size > 1000
    with meshio.xdmf.TimeSeriesReader(paths["xdmf"]) as reader:
        points, cells = reader.read_points_cells()
        times = [reader.read_data(k)[0] for k in range(reader.num_steps)]
        _, last, _ = reader.read_data(reader.num_steps - 1)
    assert times == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert np.allclose(last["displacement"], d) and np.allclose(points, v)
    # The heavy data is a documented facemodes file: format attributes, the layout docs/avatar-files.md gives.
    with h5py.File(paths["h5"]) as h5:
        assert h5.attrs["format"] == "facemodes-animation" and h5.attrs["format_version"] == 1
        assert h5.attrs["xdmf_file"] == "smile.xdmf"
        assert sorted(h5) == [f"data{i}" for i in range(2 + 5)] or sorted(h5, key=lambda k: int(k[4:])) == [
            f"data{i}" for i in range(2 + 5)]
        assert np.allclose(h5["data0"][()], v) and np.array_equal(h5["data1"][()], f)
        assert np.allclose(h5["data6"][()], d)
    assert not list((tmp_path / "anim").glob(".*"))  # no temporary left


def test_the_glb_holds_the_neutral_its_texture_and_one_morph_target_per_expression(actor, tmp_path):
    import pygltflib

    body, left, f, rig = actor["body"], actor["left"], actor["f"], actor["rig"]
    targets = body.targets @ rig.face_R.T  # into the left camera's frame, as the workflow's meshes are
    weights = {name: body.coordinates[e] for e, name in enumerate(body.expressions)}
    write_glb(tmp_path / "a.glb", avatar_gltf.glb_bytes(left, f, actor["uv"], actor["image"], targets,
                                                        body.expressions, weights, avatar.gltf_extras(body)))
    gltf = pygltflib.GLTF2().load(str(tmp_path / "a.glb"))
    assert gltf.asset.version == "2.0"
    primitive = gltf.meshes[0].primitives[0]
    assert len(primitive.targets) == len(body.expressions) == 3
    assert gltf.meshes[0].extras["targetNames"] == body.expressions
    assert [a.name for a in gltf.animations] == body.expressions
    blob = gltf.binary_blob()
    # What the glTF 2.0 spec requires of the layout: aligned views inside the one buffer, accessors inside their
    # views, min/max on every POSITION accessor (the morph targets' too), indices within the vertices.
    assert gltf.buffers[0].byteLength == len(blob) and len(gltf.buffers) == 1
    for view in gltf.bufferViews:
        assert view.byteOffset % 4 == 0 and view.byteOffset + view.byteLength <= len(blob)
    sizes = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}
    for acc in gltf.accessors:
        itemsize = {5126: 4, 5123: 2, 5125: 4}[acc.componentType]
        assert acc.count * sizes[acc.type] * itemsize <= gltf.bufferViews[acc.bufferView].byteLength
    for index in [primitive.attributes.POSITION] + [t["POSITION"] for t in primitive.targets]:
        assert gltf.accessors[index].min is not None and gltf.accessors[index].max is not None
    assert gltf.meshes[0].weights == [0.0] * 3

    def read(index, width):
        acc = gltf.accessors[index]
        view = gltf.bufferViews[acc.bufferView]
        dtype = {5126: "<f4", 5123: "<u2", 5125: "<u4"}[acc.componentType]
        data = np.frombuffer(blob, dtype, acc.count * width, view.byteOffset + (acc.byteOffset or 0))
        return data.reshape(acc.count, width) if width > 1 else data

    position = read(primitive.attributes.POSITION, 3)
    assert np.allclose(position, left, atol=1e-3)
    assert np.allclose(gltf.accessors[primitive.attributes.POSITION].min, left.min(axis=0), atol=1e-3)
    assert np.array_equal(read(primitive.indices, 1).reshape(-1, 3), f)
    # Neutral + sum of weight x target is the synthesised expression, for every expression.
    for e, name in enumerate(body.expressions):
        moved = position + sum(w * read(t["POSITION"], 3) for w, t in zip(weights[name], primitive.targets))
        assert np.allclose(moved, left + body.displacement[e] @ rig.face_R.T, atol=2e-3), name
        anim = gltf.animations[e]
        keys = read(anim.samplers[0].output, 1).reshape(2, 3)
        assert np.allclose(keys[0], 0) and np.allclose(keys[1], weights[name])
    # The texture is a PNG of the face's part of the image, and the UVs land on the same pixels.
    image = gltf.images[gltf.textures[gltf.materials[0].pbrMetallicRoughness.baseColorTexture.index].source]
    view = gltf.bufferViews[image.bufferView]
    png = cv2.imdecode(np.frombuffer(blob[view.byteOffset: view.byteOffset + view.byteLength], np.uint8),
                       cv2.IMREAD_GRAYSCALE)
    assert image.mimeType == "image/png" and png.shape[0] < actor["image"].shape[0]
    uv = read(primitive.attributes.TEXCOORD_0, 2)
    tip = np.argmax(actor["v"][:, 2])
    h, w = png.shape
    assert abs(float(cv2.getRectSubPix(png, (1, 1), (uv[tip, 0] * w - 0.5, uv[tip, 1] * h - 0.5))[0, 0])
               - float(cv2.getRectSubPix(actor["image"], (1, 1), tuple(rig.left.project(left[tip:tip + 1])[0]))[0, 0])
               ) < 2
    facts = gltf.extras["facemodes"]
    assert facts["n_coordinates"] == 3 and json.dumps(facts["expressions"])


@pytest.mark.parametrize("which", ["procedural", "real"])
def test_the_front_view_looks_at_the_face_right_way_up(which):
    """Figures draw the face from the front, chin down: in the face's own frame (+z toward the viewer, +y up) and
    in a camera's (the face looks back along -z, y down). The real face area wraps round to the cheeks' back edge,
    further behind its centre than the nose tip is in front of it."""
    from facemodes.capture import ict_face
    from facemodes.report.figures import face_frame, front_to_back

    if which == "real":
        v, f = ict_face.actor_mesh(0, 1)
    else:
        v, f = face.face_mesh(2000, face.actor_shape(1))
    frame = face_frame(v)
    assert frame[2] @ [0, 0, 1] > 0.95 and frame[1] @ [0, 1, 0] > 0.95
    camera = np.diag([1.0, -1.0, -1.0])  # the face seen by a camera in front of it
    frame_c = face_frame(v @ camera.T)
    assert frame_c[2] @ [0, 0, -1] > 0.95 and frame_c[1] @ [0, -1, 0] > 0.95
    # Drawn farthest first: the nose tip's triangle comes after (over) every triangle behind it.
    order = front_to_back(v, f, frame)
    depth = v[order].mean(axis=1) @ frame[2]
    assert np.all(np.diff(depth) >= 0) and sorted(map(tuple, order)) == sorted(map(tuple, f))


def test_an_expression_named_as_the_avatars_own_files_is_refused(tmp_path):
    """Its front view would be texture.png (or avatar.png) over the texture (or the figure) of the same set."""
    from facemodes.fem import modal_basis as fem
    from facemodes.io.displacements import Displacements, write_displacements
    from facemodes.io.modes import mesh_sha256, write_modes
    from facemodes.io.semantic import write_semantic

    v, f = face.face_mesh(300, face.actor_shape(1))
    basis = fem.modal_basis(v, f, n_modes=6)
    write_modes(tmp_path / "modes.h5", basis)
    fields = np.stack([basis.shapes[0], basis.shapes[1]])
    write_displacements(tmp_path / "d.h5", Displacements(fields, np.ones((2, len(v)), bool),
                                                         ["texture/take1", "smile/take1"],
                                                         {"mesh_sha256": mesh_sha256(v, f)}))
    write_semantic(tmp_path / "semantic.h5", ["texture", "smile"], fields, basis.shapes[:2])
    out = tmp_path / "avatar"
    with pytest.raises(ValueError, match="expression 'texture' has the name of the avatar folder's own"):
        avatar.avatar_files(tmp_path / "modes.h5", tmp_path / "semantic.h5", tmp_path / "d.h5", tmp_path / "rig.json",
                            tmp_path / "l.png", tmp_path / "r.png", out, out / "avatar.glb", out / "avatar.html",
                            out / "avatar.png", out / "avatar_fields.png")
    assert not out.exists()
