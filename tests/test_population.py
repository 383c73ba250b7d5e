"""The population route: registration of the template onto an actor's face (against the face model's true
correspondence), takes carried onto the template, the population's face, its statistics and leave-one-actor-out
recognition, and the command line's doors with their refusals."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from facemodes.capture import ict_face
from facemodes.cli import main
from facemodes.coding import population as coding_population
from facemodes.io import mesh as meshlib
from facemodes.io.correspondence import Correspondence, read_correspondence, surface_path
from facemodes.io.displacements import Displacements, read_displacements, write_displacements
from facemodes.io.fe_surface import read_filled_flags, write_fe_surface
from facemodes.io.modes import mesh_sha256
from facemodes.surface import facekit, population, registration, repair

KIT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" / "face.npz"
NODES = 1500  # template and actor surfaces: enough to judge a registration, quick to remesh


def _camera_frame(vertices):
    """A face as the left camera sees it (up -y, front -z, 600 mm away), turned by a few degrees."""
    turn = Rotation.from_euler("xyz", np.radians([4.0, -6.0, 3.0])).as_matrix() @ np.diag([1.0, -1.0, -1.0])
    return vertices @ turn.T + np.array([10.0, -5.0, 600.0]), turn


@pytest.fixture(scope="module")
def surfaces(tmp_path_factory):
    """The default template, and actor 2 of seed 0 (the real face's identity modes) remeshed and cropped as a
    measured FE surface is, in a camera's frame, with its true neutral vertices in the model's order."""
    out = tmp_path_factory.mktemp("population")
    template = registration.template_file(out / "template.ply", NODES)
    true_vertices, faces = ict_face.actor_mesh(0, 2)
    true_camera, turn = _camera_frame(true_vertices)
    actor = repair.repair(true_camera, faces, target_nodes=NODES, crop_radius_mm=80.0)
    write_fe_surface(out / "actor.ply", actor.vertices, actor.faces, actor.in_filled_hole, {})
    return out, template, actor, true_camera, turn


def _true_points(template_vertices, true_vertices):
    """Each template node's true corresponding point: its barycentric place on the model's neutral, on the
    actor's true neutral; and whether the node lies on the model's surface (not in a filled opening)."""
    kit = ict_face.kit()
    face_index, weights, distance = meshlib.closest_points(kit.neutral, kit.faces, template_vertices)
    return np.einsum("nj,njc->nc", weights, true_vertices[kit.faces[face_index]]), distance < 0.5


def _inside(actor, points, depth_mm=10.0):
    """Whether each point lies more than `depth_mm` from the actor surface's border (as the bench judges)."""
    border = actor.vertices[meshlib.border_vertices(actor.faces)]
    return np.linalg.norm(points[:, None] - border[None], axis=2).min(axis=1) > depth_mm


def test_the_template_registered_onto_a_real_face_finds_its_true_correspondence(surfaces):
    out, template, actor, true_camera, turn = surfaces
    reg = registration.register_file(out / "template.ply", out / "actor.ply", out / "reg.h5")
    true, on_model = _true_points(template.vertices, true_camera)
    depth = meshlib.closest_points(actor.vertices, actor.faces, true)[2]  # all on the actor's surface
    inside = _inside(actor, true)
    judged = on_model & reg.valid & inside & (depth < 1.0)
    errors = np.linalg.norm(reg.vertices - true, axis=1)[judged]
    assert judged.sum() > 0.3 * len(template.vertices)
    assert np.median(errors) < 1.0 and np.percentile(errors, 95) < 2.5, (np.median(errors), np.percentile(errors, 95))
    assert np.median(reg.distance_mm[reg.valid]) < 0.1
    # The rigid alignment found the camera's turn (template frame = the model's face frame).
    angle = np.degrees(np.arccos(np.clip((np.trace(reg.similarity.rotation.T @ turn) - 1) / 2, -1, 1)))
    assert angle < 3.0, angle
    # Nodes the measured face does not reach (the template's forehead and ears) are past its border.
    assert 0.1 < reg.past_border.mean() < 0.7
    c = read_correspondence(out / "reg.h5")
    assert np.array_equal(c.face_index, reg.face_index) and c.attrs["actor_nodes"] == len(actor.vertices)
    back, _ = meshlib.read_surface(surface_path(out / "reg.h5"))
    assert np.allclose(back, reg.vertices)


def test_without_the_face_models_shapes_registration_still_lands_on_the_surface(surfaces):
    """A template of one's own has no face model: non-rigid ICP alone (its correspondence is looser; the bench
    prints both)."""
    out, template, actor, true_camera, _ = surfaces
    reg = registration.register(template.vertices, template.faces, actor.vertices, actor.faces,
                                template.in_filled_hole, actor.in_filled_hole)
    true, on_model = _true_points(template.vertices, true_camera)
    judged = on_model & reg.valid
    errors = np.linalg.norm(reg.vertices - true, axis=1)[judged]
    assert np.median(reg.distance_mm[reg.valid]) < 0.1 and np.median(errors) < 2.0


@pytest.mark.skipif(not KIT.is_file(), reason="the ICT-FaceKit data (../shared/data) is absent")
def test_a_face_beyond_the_face_models_modes_is_registered_closer_with_them_than_without(surfaces):
    """A person the vendored face model does not span: weights on all the kit's 100 identity modes, of which the
    package has the first 30 (the phantom's actors lie in their span). The modes still bring the template closer
    to the true correspondence than non-rigid ICP alone."""
    out, template, _, _, _ = surfaces
    weights = np.random.default_rng(5).standard_normal(100)
    true_vertices, _ = _camera_frame(ict_face.kit().neutral + np.tensordot(weights, facekit.load_identity(KIT), 1))
    actor = repair.repair(true_vertices, ict_face.kit().faces, target_nodes=NODES, crop_radius_mm=80.0)
    true, on_model = _true_points(template.vertices, true_vertices)
    inside = _inside(actor, true)
    medians = []
    for modes in (registration.template_shape_modes(template.vertices, 30), None):
        reg = registration.register(template.vertices, template.faces, actor.vertices, actor.faces,
                                    template.in_filled_hole, actor.in_filled_hole, shape_modes=modes)
        errors = np.linalg.norm(reg.vertices - true, axis=1)[on_model & reg.valid & inside]
        medians.append(np.median(errors))
        assert np.median(reg.distance_mm[reg.valid]) < 0.1
    assert medians[0] < 1.5 and medians[0] < 0.8 * medians[1], medians


def test_a_take_carried_onto_the_template_is_the_actors_field_in_the_templates_frame():
    """On an identity correspondence (the template is the actor's surface, turned), a carried take is the
    actor's field turned back; a node is valid only where all three corners were measured."""
    vertices, faces = meshlib.structured_plate(100.0, 120.0, 10, 12)
    turn = Rotation.from_euler("xyz", [20.0, -30.0, 10.0], degrees=True).as_matrix()
    n = len(vertices)
    face_index = np.array([np.flatnonzero((faces == i).any(axis=1))[0] for i in range(n)])
    weights = (faces[face_index] == np.arange(n)[:, None]).astype(float)
    c = Correspondence(vertices @ turn.T, faces, face_index, weights, np.zeros(n), np.zeros(n, bool),
                       np.zeros(n, bool), turn, np.zeros(3))
    rng = np.random.default_rng(0)
    field = rng.normal(size=(2, n, 3))
    valid = np.ones((2, n), bool)
    valid[1, 5] = False
    on, ok = population.carry(c, faces, field @ turn.T, valid)
    assert np.allclose(on[0], field[0])
    assert not ok[1, 5] and ok[1].sum() < n - 1  # the node, and others whose triangle holds it
    assert np.allclose(on[1][ok[1]], field[1][ok[1]])


def _population_coordinates(rng, actors=5, expressions=4, takes=3, person=1.0, take_noise=0.3, k=12):
    """Coordinates made as a population's are: an expression's mean, each actor's own offset from it (`person`),
    each take's noise (`take_noise`)."""
    means = rng.normal(scale=3.0, size=(expressions, k))
    rows, names = [], []
    for a in range(actors):
        offsets = rng.normal(scale=person, size=(expressions, k))
        for e in range(expressions):
            for t in range(takes):
                rows.append(means[e] + offsets[e] + rng.normal(scale=take_noise, size=k))
                names.append(f"actor{a + 1}/e{e}/take{t + 1}")
    return np.array(rows), names


def test_the_person_share_of_an_expressions_spread_is_what_made_it():
    rng = np.random.default_rng(1)
    coords, takes = _population_coordinates(rng, actors=40, person=1.0, take_noise=1.0)
    s = coding_population.spread(coords, takes)
    assert s.expressions == ["e0", "e1", "e2", "e3"] and (s.actors == 40).all() and (s.takes == 120).all()
    # between = k * (person^2 + noise^2 / takes), within = k * noise^2: share (1 + 1/3) / (2 + 1/3) = 0.571
    assert np.allclose(s.person_share, 0.571, atol=0.08), s.person_share
    coords, takes = _population_coordinates(rng, actors=40, person=0.0, take_noise=1.0)
    assert (coding_population.spread(coords, takes).person_share < 0.25 + 0.08).all()  # (1/3) / (4/3)


def test_leave_one_actor_out_reads_a_new_persons_expressions_from_the_others():
    rng = np.random.default_rng(2)
    coords, takes = _population_coordinates(rng, person=0.5)
    accuracy, confusion, order, per_actor = coding_population.leave_one_actor_out(coords, takes)
    assert accuracy == 1.0 and confusion.sum() == len(takes) and set(per_actor) == {f"actor{a}" for a in range(1, 6)}
    # People whose own ways outweigh what tells the expressions apart are not recognised: the test can fail.
    coords, takes = _population_coordinates(rng, person=6.0)
    assert coding_population.leave_one_actor_out(coords, takes)[0] < 0.8


def test_population_takes_name_their_actor_or_are_refused():
    coords = np.zeros((2, 3))
    with pytest.raises(ValueError, match="names no actor"):
        coding_population.spread(coords, ["smile/take1", "smile/take2"])


def test_the_commands_write_the_correspondence_the_carried_takes_and_the_population(surfaces, capsys):
    out, template, actor, _, _ = surfaces
    sha = mesh_sha256(actor.vertices, actor.faces)
    n = len(actor.vertices)
    field = np.zeros((2, n, 3))
    field[:, :, 1] = [[1.0], [2.0]]  # 1 and 2 mm along the camera's y: down the face (up is -y)
    write_displacements(out / "takes.h5", Displacements(field, np.ones((2, n), bool), ["smile/take1", "sad/take1"],
                                                        {"fe_mesh_sha256": sha}))
    assert main(["register", str(out / "template.ply"), str(out / "actor.ply"), "--out", str(out / "a.h5")]) == 0
    assert main(["carry", str(out / "a.h5"), str(out / "actor.ply"), str(out / "takes.h5"), "--actor", "ann",
                 "--out", str(out / "ann.h5")]) == 0
    carried = read_displacements(out / "ann.h5")
    assert carried.takes == ["ann/smile/take1", "ann/sad/take1"] and carried.expressions == ["smile", "sad"]
    moved = carried.displacement[1][carried.valid[1]]
    assert np.allclose(moved[:, 1], -2.0, atol=0.15)  # down the face is -y in the template's frame
    assert main(["info", str(out / "a.h5")]) == 0
    assert "registered onto an actor's surface" in capsys.readouterr().out
    # Two actors (the same face twice, the second under another name) make a population.
    assert main(["carry", str(out / "a.h5"), str(out / "actor.ply"), str(out / "takes.h5"), "--actor", "bob",
                 "--out", str(out / "bob.h5")]) == 0
    assert main(["population-face", str(out / "template.ply"), "--correspondences", str(out / "a.h5"),
                 str(out / "a.h5"), "--out", str(out / "pop" / "face.ply")]) == 0
    assert main(["population-takes", str(out / "template.ply"), str(out / "pop" / "face.ply"), "--takes",
                 str(out / "ann.h5"), str(out / "bob.h5"), "--out", str(out / "pop" / "takes.h5")]) == 0
    face, faces = meshlib.read_surface(out / "pop" / "face.ply")
    assert np.array_equal(faces, template.faces)
    assert np.array_equal(read_filled_flags(out / "pop" / "face.ply"), template.in_filled_hole)
    takes = read_displacements(out / "pop" / "takes.h5", len(face), mesh_sha256(face, faces))
    assert len(takes.takes) == 4


def test_an_actor_surface_in_metres_is_refused_in_one_line_and_nothing_is_written(surfaces, capsys):
    out, _, actor, _, _ = surfaces
    meshlib.write_surface(out / "metres.ply", actor.vertices / 1000.0, actor.faces)
    assert main(["register", str(out / "template.ply"), str(out / "metres.ply"), "--out", str(out / "m.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert "metres.ply" in err and "in metres?" in err and len(err.splitlines()) == 1
    assert not (out / "m.h5").exists() and not (out / "m.ply").exists()


def test_a_template_that_is_no_open_face_surface_is_refused(surfaces, capsys, tmp_path):
    out = surfaces[0]
    sphere = meshlib.structured_plate(150.0, 150.0, 8, 8)  # a flat plate: open, face-sized, but no face
    meshlib.write_surface(tmp_path / "plate.ply", *sphere)
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.create_sphere(radius=80.0, subdiv=3)
    meshlib.write_surface(tmp_path / "ball.ply", ms.current_mesh().vertex_matrix(), ms.current_mesh().face_matrix())
    assert main(["register", str(tmp_path / "ball.ply"), str(out / "actor.ply"), "--out", str(tmp_path / "b.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert "ball.ply" in err and "closed surface" in err and len(err.splitlines()) == 1
    # A plate has a frame but is no face: the registration does not converge, and says so.
    assert main(["register", str(tmp_path / "plate.ply"), str(out / "actor.ply"), "--out", str(tmp_path / "p.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert "plate.ply" in err and len(err.splitlines()) == 1
    assert not list(tmp_path.glob("*.h5"))
    # Nor is such a mesh made into a template.
    assert main(["template", "--from", str(tmp_path / "ball.ply"), "--out", str(tmp_path / "t.ply")]) == 2
    err = capsys.readouterr().err.strip()
    assert "ball.ply" in err and "closed surface" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "t.ply").exists()


@pytest.mark.slow  # about 20 s: a second remesh and registration
def test_a_template_of_ones_own_is_remeshed_and_registered_without_the_face_models_modes(surfaces, tmp_path):
    """Another person's face (the model's actor 5, uncropped) as a lab's template: remeshed to the node count,
    its report naming the file and no face model, so that the registration fits no shape modes; it still
    registers onto the actor."""
    out = surfaces[0]
    vertices, faces = ict_face.actor_mesh(0, 5)
    meshlib.write_surface(tmp_path / "lab.obj", vertices, faces)
    assert main(["template", "--from", str(tmp_path / "lab.obj"), "--nodes", str(NODES),
                 "--out", str(tmp_path / "lab_template.ply")]) == 0
    from facemodes.io.fe_surface import read_repair_report

    report = read_repair_report(tmp_path / "lab_template.ply")
    assert report["template"] == str(tmp_path / "lab.obj") and "shape_model" not in report
    v, _ = meshlib.read_surface(tmp_path / "lab_template.ply")
    assert abs(len(v) - NODES) < 0.1 * NODES
    reg = registration.register_file(tmp_path / "lab_template.ply", out / "actor.ply", tmp_path / "r.h5")
    assert read_correspondence(tmp_path / "r.h5").attrs["shape_modes"] == 0
    assert np.median(reg.distance_mm[reg.valid]) < 0.1 and reg.valid.mean() > 0.3


def test_a_populations_many_takes_are_softened_along_their_largest_directions_found_without_their_gram_matrix():
    """More takes than modes.softening_directions: the randomised range finder keeps the same largest principal
    directions and variances as the exact eigendecomposition of the takes' Gram matrix."""
    import scipy.sparse as sp

    from facemodes.fem.modal_basis import principal_directions

    rng = np.random.default_rng(0)
    mass = rng.uniform(0.5, 2.0, 900)
    Mt = sp.diags(mass).tocsr()
    takes = (rng.normal(size=(600, 20)) * np.geomspace(10, 0.1, 20)) @ rng.normal(size=(20, 900))
    takes += 1e-3 * rng.normal(size=takes.shape)
    exact, exact_var = principal_directions(takes, Mt, True, None)
    fast, fast_var = principal_directions(takes, Mt, True, 15)
    order = np.argsort(exact_var)[::-1][:15]
    assert len(fast) == 15 and np.allclose(np.sort(fast_var)[::-1], exact_var[order], rtol=1e-6)
    assert np.allclose(fast @ (mass * fast).T, np.eye(15), atol=1e-10)  # unit mass norm, mass-orthogonal
    overlap = np.linalg.svd(exact[order] @ (mass * fast).T, compute_uv=False)
    assert overlap.min() > 0.999  # the same subspace
    # Fewer takes than the limit: nothing changes.
    few, few_var = principal_directions(takes[:10], Mt, True, 15)
    assert np.allclose(few_var, principal_directions(takes[:10], Mt, True, None)[1])


def test_one_actors_expression_transferred_onto_another_face_is_written_as_avatar_files(surfaces, tmp_path,
                                                                                         capsys):
    """A take's coordinates in the population's basis (a free shell: its rigid modes code a uniform shift
    exactly), rebuilt on the template and carried onto a face through its correspondence: a 2 mm shift down the
    face stays 2 mm down that face, in its own frame."""
    from facemodes import config as cfg
    from facemodes.coding.projection import project_file
    from facemodes.fem.modal_basis import modes_file
    from facemodes.io.avatar import read_avatar_ply
    from facemodes.io.glb import read_glb

    out, template, actor, _, _ = surfaces
    n = len(actor.vertices)
    field = np.zeros((1, n, 3))
    field[0, :, 1] = 2.0  # down the face in the camera's frame
    write_displacements(tmp_path / "takes.h5", Displacements(field, np.ones((1, n), bool), ["sad/take1"],
                                                             {"fe_mesh_sha256": mesh_sha256(actor.vertices,
                                                                                            actor.faces)}))
    reg = registration.register_file(out / "template.ply", out / "actor.ply", tmp_path / "a.h5")
    population.carry_file(tmp_path / "a.h5", out / "actor.ply", tmp_path / "takes.h5", tmp_path / "ann.h5", "ann")
    population.population_face_file(out / "template.ply", [tmp_path / "a.h5"], tmp_path / "face.ply")
    population.population_takes_file(out / "template.ply", tmp_path / "face.ply", [tmp_path / "ann.h5"],
                                     tmp_path / "pop.h5")
    config = cfg.validate({"modes": {"n_modes": 12, "boundary": "free"}})
    modes_file(tmp_path / "face.ply", tmp_path / "modes.h5", config)
    project_file(tmp_path / "modes.h5", [tmp_path / "pop.h5"], tmp_path / "x.h5", config)
    assert main(["transfer-expression", str(tmp_path / "modes.h5"), str(tmp_path / "x.h5"), str(tmp_path / "a.h5"),
                 str(out / "actor.ply"), "--expression", "ann/sad", "--out", str(tmp_path / "t")]) == 0
    surface, faces, moved = read_avatar_ply(tmp_path / "t" / "ann_sad.ply")  # the expression's surface
    assert np.allclose(surface - moved, actor.vertices, atol=1e-4) and np.array_equal(faces, actor.faces)
    covered = reg.valid.mean() > 0.3
    under = np.linalg.norm(moved - [0.0, 2.0, 0.0], axis=1)
    assert covered and np.median(under) < 0.05, np.median(under)
    gltf, _ = read_glb(tmp_path / "t" / "transfer.glb")
    assert [t for t in gltf["meshes"][0]["extras"]["targetNames"]] == ["ann_sad"]
    assert (tmp_path / "t" / "transfer.html").stat().st_size > 100000  # the page holds three.js and the .glb
    # Coded again with another actor's takes as the prior (their shifts of 1.8 and 2.2 mm): still 2 mm down.
    pop = read_displacements(tmp_path / "pop.h5")
    both = Displacements(np.concatenate([pop.displacement, 0.9 * pop.displacement, 1.1 * pop.displacement]),
                         np.concatenate([pop.valid] * 3), ["ann/sad/take1", "bob/sad/take1", "bob/sad/take2"],
                         pop.attrs)
    write_displacements(tmp_path / "both.h5", both)
    project_file(tmp_path / "modes.h5", [tmp_path / "both.h5"], tmp_path / "both_x.h5", config)
    assert main(["transfer-expression", str(tmp_path / "modes.h5"), str(tmp_path / "both_x.h5"), str(tmp_path / "a.h5"),
                 str(out / "actor.ply"), "--expression", "ann/sad", "--takes", str(tmp_path / "both.h5"),
                 "--out", str(tmp_path / "p")]) == 0
    _, _, with_prior = read_avatar_ply(tmp_path / "p" / "ann_sad.ply")
    assert np.median(np.linalg.norm(with_prior - [0.0, 2.0, 0.0], axis=1)) < 0.05
    # With no other actor's takes there is no prior: one line says so, and nothing is written.
    assert main(["transfer-expression", str(tmp_path / "modes.h5"), str(tmp_path / "x.h5"), str(tmp_path / "a.h5"),
                 str(out / "actor.ply"), "--expression", "ann/sad", "--takes", str(tmp_path / "pop.h5"),
                 "--out", str(tmp_path / "q")]) == 2
    assert "other actors' takes than ann's" in capsys.readouterr().err
    assert not (tmp_path / "q").exists() or not list((tmp_path / "q").iterdir())
    # A take that is not in the coordinates is named, with what there is.
    assert main(["transfer-expression", str(tmp_path / "modes.h5"), str(tmp_path / "x.h5"), str(tmp_path / "a.h5"),
                 str(out / "actor.ply"), "--expression", "bob/smile", "--out", str(tmp_path / "u")]) == 2
    err = capsys.readouterr().err
    assert "no take 'bob/smile'" in err and "ann/sad/take1" in err
    assert not (tmp_path / "u").exists() or not list((tmp_path / "u").iterdir())


def test_a_registration_that_does_not_converge_is_refused_in_one_line_and_nothing_is_written(surfaces, capsys,
                                                                                              monkeypatch, tmp_path):
    """The check after the non-rigid ICP, reached here by asking for a median distance no registration makes."""
    out = surfaces[0]
    monkeypatch.setattr(registration, "CONVERGED_MEDIAN_MM", 1e-9)
    assert main(["register", str(out / "template.ply"), str(out / "actor.ply"), "--out", str(tmp_path / "r.h5"),
                 "--figure", str(tmp_path / "r.png")]) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if "error" in line]  # after its progress
    assert len(err) == 1 and "did not converge" in err[0] and "template.ply" in err[0] and "actor.ply" in err[0]
    assert list(tmp_path.iterdir()) == []
