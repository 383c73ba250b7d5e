"""The face's own frame (facemodes.surface.face_frame): found from the surface in whatever frame the mesh comes,
so that the CLI (schema defaults) and the workflow (config/config.yaml) build the same model of one surface."""

from pathlib import Path

import numpy as np
import pytest

from facemodes import config as cfg
from facemodes.capture import face, ict_face
from facemodes.fem import modal_basis as fem
from facemodes.fem import shell_model
from facemodes.surface.face_frame import face_frame
from facemodes.io.neutral import neutral_mesh
from facemodes.surface import repair


def rotation(axis, degrees):
    a = np.radians(degrees)
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


CAMERA = np.diag([1.0, -1.0, -1.0])  # a face's own frame seen from a camera in front of it: rows run down


@pytest.mark.parametrize("surface", ["real", "procedural"])
@pytest.mark.parametrize("turn, expected_up, expected_front", [
    (np.eye(3), [0, 1, 0], [0, 0, 1]),
    (CAMERA, [0, -1, 0], [0, 0, -1]),
    (rotation([0, 1, 0], 25) @ CAMERA, [0, -1, 0], [0, 0, -1]),  # the head turned 25 degrees
    (rotation([0, 0, 1], 20) @ rotation([1, 0, 0], 15) @ CAMERA, [0, -1, 0], [0, 0, -1]),  # tilted and nodding
    (rotation([0, 0, 1], 90) @ CAMERA, [1, 0, 0], [0, 0, -1]),  # a portrait camera
])
def test_the_face_frame_is_found_from_the_face_in_any_frame(surface, turn, expected_up, expected_front):
    v, f = ict_face.actor_mesh(0, 2) if surface == "real" else face.face_mesh(1500)
    moved = v @ turn.T + [20.0, -35.0, 640.0]
    for faces in (f, f[:, ::-1]):  # whichever way the triangles turn
        up, front = face_frame(moved, faces)
        assert up.tolist() == expected_up and front.tolist() == expected_front


def test_a_face_turned_between_axes_is_refused_with_its_name():
    v, f = ict_face.actor_mesh(0, 1)
    with pytest.raises(ValueError, match=r"face\.ply: the face looks along .* set thickness.up and thickness.front"):
        face_frame(v @ rotation([0, 1, 0], 50).T, f, name="face.ply")


def test_a_measured_face_gives_the_same_model_through_the_cli_and_the_workflow(measured):
    surface = repair.repair(*neutral_mesh(measured.rec), target_nodes=1500)
    v, f = surface.vertices, surface.faces
    up, front = face_frame(v, f)
    assert up.tolist() == [0, -1, 0] and front.tolist() == [0, 0, -1]  # the left camera's frame
    cli = cfg.validate({"modes": {"n_modes": 8}})  # what `facemodes modes face.ply` uses
    workflow = cfg.load(Path(__file__).parents[1] / "config" / "config.yaml")
    thickness = shell_model.ShellModel.from_config(v, f, cli).thickness
    assert np.array_equal(thickness, shell_model.ShellModel.from_config(v, f, workflow).thickness)
    # The 25 mm region sits about the mouth, below the nose tip as the camera sees it (+y), not above it.
    mouth = thickness < 40.0
    tip = v[np.argmax(v @ front)]
    assert 0.1 < mouth.mean() < 0.4
    assert (v[f[mouth]].mean(axis=(0, 1)) - tip)[1] > 15.0
    a = fem.build_modal_basis(v, f, cli)
    b = fem.build_modal_basis(v, f, workflow | {"modes": workflow["modes"] | {"n_modes": 8}})
    assert np.array_equal(a.frequency_hz, b.frequency_hz)
    assert a.provenance["face_up"] == b.provenance["face_up"] == "[0.0, -1.0, 0.0]"
    assert a.provenance["face_front"] == "[0.0, 0.0, -1.0]" and a.provenance["face_frame"] == "found from the face"
    # Given by hand, the frame is taken as it is: the old defaults (+y, +z) put the region elsewhere.
    wrong = cfg.validate({"thickness": {"up": [0.0, 1.0, 0.0], "front": [0.0, 0.0, 1.0]}})
    assert not np.array_equal(thickness, shell_model.ShellModel.from_config(v, f, wrong).thickness)
