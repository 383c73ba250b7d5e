"""The face's mirror plane, fields mirrored through it, and a model softened along mirrored takes."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from facemodes import config
from facemodes.capture import ict_face
from facemodes.coding import model_fit
from facemodes.fem import modal_basis as fem, symmetry
from facemodes.io.mesh import structured_plate
from facemodes.io.modes import read_modes, write_modes



@pytest.fixture(scope="module")
def face():
    """A real face (the vendored kit's actor 0 of seed 0, an identity that is not exactly symmetric) and its plane
    found in the face frame (x: the face's left-right)."""
    v, f = ict_face.actor_mesh(0, 0)
    return v, f, symmetry.mirror_plane(v, f, [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])


def test_the_mirror_plane_of_a_real_face_is_found_in_any_frame(face):
    v, f, plane = face
    # Near the face frame's x = 0 plane, yet not on it (the identity is not symmetric), and a close mirror.
    assert np.degrees(np.arccos(abs(plane.normal[0]))) < 2.0 and 0.0 < plane.residual_mm < 0.5
    # The same face turned and moved, its up and front given 5 degrees off: the same plane, turned and moved.
    R = Rotation.from_euler("xyz", [20.0, -35.0, 50.0], degrees=True).as_matrix()
    shift = np.array([100.0, -50.0, 400.0])
    off = Rotation.from_euler("z", 5.0, degrees=True).as_matrix()
    moved = symmetry.mirror_plane(v @ R.T + shift, f, R @ off @ [0.0, 1.0, 0.0], R @ off.T @ [0.0, 0.0, 1.0])
    assert np.degrees(np.arccos(min(1.0, abs(moved.normal @ (R @ plane.normal))))) < 0.05
    assert abs((moved.point - (R @ plane.point + shift)) @ moved.normal) < 0.05  # mm, along the normal
    assert moved.residual_mm == pytest.approx(plane.residual_mm, abs=0.02)


def test_a_right_sided_expression_mirrored_is_the_left_sided_one(face):
    v, f, plane = face
    kit = ict_face.kit()
    names = list(kit.expression_names)
    norm = lambda a, ok: np.sqrt((a[ok] ** 2).sum())
    for shape in ("mouthSmile", "browDown", "cheekPuff"):
        left, right = kit.expression[names.index(f"{shape}_L")], kit.expression[names.index(f"{shape}_R")]
        (m,), (ok,) = symmetry.mirrored(v, f, right[None], plane)
        assert ok.mean() > 0.95
        assert norm(m - left, ok) < 0.08 * norm(left, ok)  # the other side, up to the face's own asymmetry
        assert norm(right - left, ok) > 1.0 * norm(left, ok)  # where the unmirrored one is nothing like it
        # Mirrored twice: the field back (interpolation apart), where both mirror points were on the surface.
        (twice,), (ok2,) = symmetry.mirrored(v, f, m[None], plane, ok[None])
        assert norm(twice - right, ok2) < 0.05 * norm(right, ok2)
    # A node's own mask travels: an invalid node makes the nodes mirrored onto it invalid.
    valid = np.ones((1, len(v)), bool)
    valid[0, np.argmax(v[:, 0])] = False
    _, ok = symmetry.mirrored(v, f, right[None], plane, valid)
    assert not ok[0, np.argmin(v[:, 0])] and ok.mean() > 0.99


def test_a_frame_with_no_mirror_plane_is_refused(face):
    v, f, _ = face
    with pytest.raises(ValueError, match="thickness.up and thickness.front are parallel"):
        symmetry.mirror_plane(v, f, [0.0, 1.0, 0.0], [0.0, 2.0, 0.0])
    # up x front along the face's vertical, or its depth: no plane near it is one the face is symmetric about.
    with pytest.raises(ValueError, match=r"not mirror-symmetric .* check thickness.up and thickness.front"):
        symmetry.mirror_plane(v, f, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"reflected nodes lie \d.* mm from it \(median; at most 2 mm"):
        symmetry.mirror_plane(v, f, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])


def test_a_model_softened_along_mirrored_takes_codes_their_other_side(tmp_path):
    """A curved plate symmetric about x = 50 mm; the takes move its left half only (x < 50). Softened along them
    alone, the model's first modes code them but not their mirror images; softened along their mirror images too,
    both."""
    v, f = structured_plate(100.0, 60.0, 16, 10)
    v[:, 2] = 3e-3 * (v[:, 0] - 50) ** 2
    x, y = (v[:, 0] - 25) / 25, (v[:, 1] - 30) / 30
    bubble = np.clip(1 - x**2, 0, None) * (1 - y**2)  # zero on the right half and on the border
    takes = np.stack([bubble[:, None] * np.stack([np.sin(a * x), np.cos(b * y) * x, 0.2 * x * y**a], axis=1)
                      for a, b in [(1, 2), (2, 1), (3, 3)]])
    plane = symmetry.MirrorPlane(np.array([50.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 0.0)
    other_side, _ = symmetry.mirrored(v, f, takes, plane)
    base = {"thickness": {"default_mm": 2.0, "upper_mm": None, "up": [0.0, 1.0, 0.0], "front": [0.0, 0.0, 1.0]},
            "modes": {"boundary": "clamped", "softening": 0.999, "softening_subspace_modes": 120}}
    areas = model_fit.vertex_areas(v, f)
    valid = np.ones(takes.shape[:2], bool)
    errors = {}
    for mirrored in (False, True):
        cfg = config.validate({**base, "modes": {**base["modes"], "softening_mirrored": mirrored}})
        basis = fem.build_modal_basis(v, f, cfg, n_modes=12, solver="scipy", deformations=takes)
        assert basis.provenance["softening_mirrored"] is mirrored
        for name, fields in (("takes", takes), ("other side", other_side)):
            errors[mirrored, name] = model_fit.errors_by_order(basis.shapes, basis.mass_translational, fields, valid,
                                                               areas, [12])[0].max()
        if mirrored:
            normal = np.array(json.loads(basis.provenance["softening_mirror_normal"]))
            assert abs(normal[0]) > 0.9999 and basis.provenance["softening_mirror_residual_mm"] < 0.1
            assert json.loads(basis.provenance["softening_mirror_point_mm"])[0] == pytest.approx(50.0, abs=0.01)
            write_modes(tmp_path / "modes.h5", basis)
            assert read_modes(tmp_path / "modes.h5").provenance["softening_mirrored"]
    assert errors[False, "takes"] < 0.02 and errors[True, "takes"] < 0.02
    assert errors[False, "other side"] > 0.9 and errors[True, "other side"] < 0.06
