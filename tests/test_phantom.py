"""The phantom capture session: determinism, calibration boards OpenCV can read, speckle attached to the skin."""

import hashlib

import cv2
import h5py
import numpy as np
import pytest

from facemodes import correlation, face, phantom


def digest(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("phantom")
    phantom.write_dataset(out / "a", seed=4, actors=1, takes=2, image_size=(320, 256), n_boards=3,
                          expression_names=("smile", "surprise"))
    return out / "a"


def test_same_seed_gives_byte_identical_files(small_dataset, tmp_path):
    phantom.write_dataset(tmp_path / "b", seed=4, actors=1, takes=2, image_size=(320, 256), n_boards=3,
                          expression_names=("smile", "surprise"))
    first, second = digest(small_dataset), digest(tmp_path / "b")
    assert first == second
    assert "actors/actor1/surprise/take2/right.png" in first and "truth.h5" in first
    assert "calibration/board.json" in first and "calibration_chessboard/left/03.png" in first


def test_truth_file_layout(small_dataset):
    with h5py.File(small_dataset / "truth.h5") as f:
        assert f["rig/left/K"].shape == (3, 3) and f["rig/right/dist"].shape == (5,)
        R, T = f["rig/R"][()], f["rig/T"][()]
        assert np.allclose(R @ R.T, np.eye(3)) and 120 < np.linalg.norm(T) < 250
        assert list(f["rig/image_size"][()]) == [320, 256]
        assert f["board/calibration"].attrs["dictionary"] == "DICT_5X5_100"
        board = f["board"].attrs
        assert board["type"] == "charuco" and board["square_mm"] == 20.0 and board["marker_mm"] == 15.0
        assert f["board/calibration/R"].shape == (3, 3, 3) and f["board/calibration/t"].shape == (3, 3)
        v = f["actors/actor1/neutral/vertices"][()]
        d = f["actors/actor1/smile/take1/displacement"][()]
        assert v.shape == d.shape and 450 < v[:, 2].mean() < 800  # in front of the rig, mm
        assert 2 < np.linalg.norm(d, axis=1).max() < 12
        d2 = f["actors/actor1/smile/take2/displacement"][()]
        assert 0 < np.linalg.norm(d2 - d) < 0.5 * np.linalg.norm(d)  # takes vary, not wildly


def test_charuco_corners_are_found_where_they_truly_project(tmp_path):
    phantom.write_dataset(tmp_path, seed=1, actors=0, n_boards=4, chessboard=False)
    board = phantom.Board()
    detector = cv2.aruco.CharucoDetector(board.opencv())
    with h5py.File(tmp_path / "truth.h5") as f:
        for side in ("left", "right"):
            for i in range(1, 5):
                image = cv2.imread(str(tmp_path / "calibration" / side / f"{i:02d}.png"), cv2.IMREAD_GRAYSCALE)
                corners, ids, _, _ = detector.detectBoard(image)
                assert ids is not None and len(ids) == len(board.corners_mm()), (side, i)  # every corner
                corners = cv2.cornerSubPix(image, corners.astype(np.float32), (5, 5), (-1, -1),
                                           (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4))
                truth = f[f"board/calibration/corners_px/{side}/{i:02d}"][()][ids.ravel()]
                assert np.linalg.norm(corners.reshape(-1, 2) - truth, axis=1).max() < 0.1, (side, i)


def test_speckle_moves_with_the_material_on_a_flat_patch():
    rig = phantom.make_rig(2, image_size=(640, 512))
    shape = face.FaceShape()
    xs, ys = phantom._axes(shape)
    u, v = np.meshgrid(xs, ys)
    zeros = np.zeros(u.shape, np.float32)
    ones = np.ones(u.shape, np.float32)
    shift = np.array([0.25, -0.15, 0.0])  # mm, in the face frame
    flat = phantom.SurfaceGrid(xs[0], ys[0], zeros, u.astype(np.float32), v.astype(np.float32), zeros, zeros, ones)
    moved = phantom.SurfaceGrid(xs[0], ys[0], zeros, (u - shift[0]).astype(np.float32),
                                (v - shift[1]).astype(np.float32), zeros, zeros, ones)
    albedo = phantom.speckle_texture(shape, 9)
    rays = rig.left.rays(rig.image_size)
    a = phantom.render_face(rig, rig.left, flat, albedo, rays, np.random.default_rng(0), noise=1.0)
    b = phantom.render_face(rig, rig.left, moved, albedo, rays, np.random.default_rng(1), noise=1.0)
    # A patch of speckled skin on the cheek (no eyes, brows or lips under it).
    centre = np.array([-40.0, -20.0, 0.0])
    assert face.regions(centre[0], centre[1], shape) == face.REGIONS["skin"]
    to_left = lambda p: p @ rig.face_R.T + rig.face_t
    before, after = rig.left.project(to_left(np.array([centre, centre + shift])))
    grid = np.stack(np.meshgrid(np.arange(-12, 13, 6.0), np.arange(-12, 13, 6.0)), -1).reshape(-1, 2) + before
    match = correlation.icgn(a, b, grid, grid, radius=10)
    assert match.converged.all() and match.zncc.min() > 0.95
    flow = np.median(match.position - grid, axis=0)
    assert np.linalg.norm(after - before) > 0.5  # a real motion, in pixels
    assert np.abs(flow - (after - before)).max() < 0.05, (flow, after - before)


def test_cli_writes_a_session_and_refuses_a_bad_size(tmp_path, capsys):
    from facemodes.cli import main

    assert main(["phantom", "--out", str(tmp_path / "s"), "--actors", "1", "--takes", "1", "--size", "256x200"]) == 0
    image = cv2.imread(str(tmp_path / "s" / "actors" / "actor1" / "anger" / "take1" / "left.png"), cv2.IMREAD_UNCHANGED)
    assert image.shape == (200, 256) and image.dtype == np.uint8
    assert main(["phantom", "--out", str(tmp_path / "t"), "--size", "big"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err


def test_head_motion_is_rigid_and_in_the_truth(tmp_path):
    phantom.write_dataset(tmp_path, seed=3, actors=1, takes=1, image_size=(320, 256), n_boards=3, chessboard=False,
                          expression_names=("sad",), head_motion_deg=2.0, head_motion_mm=3.0)
    with h5py.File(tmp_path / "truth.h5") as f:
        v = f["actors/actor1/neutral/vertices"][()]
        take = f["actors/actor1/sad/take1"]
        R, t, d = take["head_R"][()], take["head_t"][()], take["displacement"][()]
    assert np.isclose(np.degrees(np.arccos((np.trace(R) - 1) / 2)), 2.0)
    # Undo the rigid motion: what is left is the expression, still at the clamped border.
    expression = (v + d - t) @ R - v
    from facemodes.mesh import border_vertices
    import facemodes.face as fc

    _, faces = fc.face_mesh(20000, fc.actor_shape(1))
    assert np.abs(expression[border_vertices(faces)]).max() < 1e-6
    assert np.linalg.norm(d[border_vertices(faces)], axis=1).mean() > 1.0  # the border moved rigidly
