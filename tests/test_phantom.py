"""The phantom capture session: determinism, calibration boards OpenCV can read, speckle attached to the skin, the
real face's actors, expressions, openings and truth."""

import hashlib
from pathlib import Path

import cv2
import h5py
import numpy as np
import scipy.ndimage as ndi
import pytest

from facemodes.io.rig import write_rig
from facemodes.capture import face, ict_face, phantom
from facemodes.report import accuracy
from facemodes.measure import correlation
from facemodes.io import images
from facemodes.io.truth import truth_rig


def digest(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("phantom")
    phantom.write_dataset(out / "a", seed=4, actors=1, takes=2, image_size=(320, 256), n_boards=3,
                          expression_names=("smile", "surprise"))
    return out / "a"


def assert_speckle_follows(rig, before_image, after_image, point, shift, zncc_min):
    """The speckle around `point` (face frame, mm) moves in the left image as the point moves by `shift`: subsets
    correlated between the two images all converge and their median flow is the projected motion within 0.05 px."""
    to_left = lambda p: p @ rig.face_R.T + rig.face_t
    before, after = rig.left.project(to_left(np.array([point, point + shift])))
    grid = np.stack(np.meshgrid(np.arange(-12, 13, 6.0), np.arange(-12, 13, 6.0)), -1).reshape(-1, 2) + before
    match = correlation.icgn(before_image, after_image, grid, grid, radius=10)
    assert match.converged.all() and match.zncc.min() > zncc_min
    flow = np.median(match.position - grid, axis=0)
    assert np.linalg.norm(after - before) > 0.5  # a real motion, in pixels
    assert np.abs(flow - (after - before)).max() < 0.05, (flow, after - before)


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
        assert 2 < np.linalg.norm(d, axis=1).max() < 25
        d2 = f["actors/actor1/smile/take2/displacement"][()]
        assert 0 < np.linalg.norm(d2 - d) < 0.5 * np.linalg.norm(d)  # takes vary, not wildly
        # The real face: the identity and expression weights behind every actor and take, and the kit's model.
        assert f.attrs["face"] == "ict"
        assert len(f["identity_modes"]) == 30 and len(f["expression_shapes"]) == 53
        w_id = f["actors/actor1/identity_weights"][()]
        assert np.allclose(f["actors/actor1/neutral/vertices_face_frame"][()], ict_face.neutral(w_id))
        assert np.allclose(v, f["actors/actor1/neutral/vertices_face_frame"][()] @ f["rig/face_R"][()].T
                           + f["rig/face_t"][()])
        w = f["actors/actor1/smile/take1/expression_weights"][()]
        names = [n.decode() if isinstance(n, bytes) else n for n in f["expression_shapes"][()]]
        assert w[names.index("mouthSmile_L")] > 0.4 and w[names.index("jawOpen")] == 0
        assert np.allclose(d, ict_face.displacement(w) @ f["rig/face_R"][()].T)
        nominal = f["actors/actor1/smile/actor_weights"][()]
        assert np.array_equal(nominal > 0, w > 0) and not np.allclose(nominal, w)


def test_charuco_corners_are_found_where_they_truly_project(tmp_path):
    phantom.write_dataset(tmp_path, seed=1, actors=0, n_boards=4, image_size=(1280, 1024), chessboard=False)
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
    assert_speckle_follows(rig, a, b, centre, shift, zncc_min=0.95)


def test_cli_writes_a_session_and_refuses_a_bad_size(tmp_path, capsys):
    from facemodes.cli import main

    assert main(["phantom", "--out", str(tmp_path / "s"), "--actors", "1", "--takes", "1", "--size", "256x200"]) == 0
    image = cv2.imread(str(tmp_path / "s" / "actors" / "actor1" / "anger" / "take1" / "left.png"), cv2.IMREAD_UNCHANGED)
    assert image.shape == (200, 256) and image.dtype == np.uint8
    assert main(["phantom", "--out", str(tmp_path / "t"), "--size", "big"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["phantom", "--out", str(tmp_path / "p"), "--actors", "1", "--takes", "1", "--size", "256x200",
                 "--face", "procedural"]) == 0
    with h5py.File(tmp_path / "p" / "truth.h5") as f:
        assert f.attrs["face"] == "procedural" and len(f["actors/actor1/neutral/vertices"]) == 20000


def test_head_motion_is_rigid_and_in_the_truth(tmp_path):
    phantom.write_dataset(tmp_path, seed=3, actors=1, takes=1, image_size=(320, 256), n_boards=3, chessboard=False,
                          expression_names=("sad",), head_motion_deg=2.0, head_motion_mm=3.0, face_model="procedural")
    with h5py.File(tmp_path / "truth.h5") as f:
        v = f["actors/actor1/neutral/vertices"][()]
        take = f["actors/actor1/sad/take1"]
        R, t, d = take["head_R"][()], take["head_t"][()], take["displacement"][()]
    assert np.isclose(np.degrees(np.arccos((np.trace(R) - 1) / 2)), 2.0)
    # Undo the rigid motion: what is left is the expression, still at the clamped border.
    expression = (v + d - t) @ R - v
    from facemodes.io.mesh import border_vertices
    import facemodes.capture.face as fc

    _, faces = fc.face_mesh(20000, fc.actor_shape(1))
    assert np.abs(expression[border_vertices(faces)]).max() < 1e-6
    assert np.linalg.norm(d[border_vertices(faces)], axis=1).mean() > 1.0  # the border moved rigidly


def test_different_seeds_give_different_actors_of_plausible_size():
    k = ict_face.kit()
    a, b = ict_face.identity_weights(0, 1), ict_face.identity_weights(1, 1)
    assert np.array_equal(a, ict_face.identity_weights(0, 1)) and not np.allclose(a, b)
    assert not np.allclose(a, ict_face.identity_weights(0, 2))
    va, vb = ict_face.neutral(a), ict_face.neutral(b)
    assert np.linalg.norm(va - vb, axis=1).max() > 3.0  # mm: a different face, not a jitter
    width = va[:, 0].max() - va[:, 0].min()
    assert 120 < width < 180 and len(k.faces) == 2 * 6560  # a face area in mm, not cm


def test_unknown_expressions_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="frown"):
        phantom.write_dataset(tmp_path / "x", actors=1, takes=1, expression_names=("frown",))
    with pytest.raises(ValueError, match="no shape 'eyeBlink_X'"):
        phantom.write_dataset(tmp_path / "y", actors=1, expression_names=("wink",),
                              expression_shapes={"wink": {"eyeBlink_X": 1.0}})
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
    w = ict_face.expression_weights("wink", 0, 1, 0, custom={"wink": {"eyeBlink_L": 1.0}})
    assert w[ict_face.kit().expression_names.index("eyeBlink_L")] > 0.5 and np.count_nonzero(w) == 1


@pytest.fixture(scope="module")
def real_face():
    rig = phantom.make_rig(0, image_size=(640, 512))
    k = ict_face.kit()
    neutral = ict_face.neutral(ict_face.identity_weights(0, 1))
    speckle = phantom.SolidSpeckle.of(neutral, 1, speckle_mm=4.5 * rig.face_t[2] / rig.left.K[0, 0])
    return rig, k, neutral, speckle, rig.left.rays(rig.image_size)


def test_rays_hit_the_mesh_where_the_pixels_look(real_face):
    rig, k, neutral, _, rays = real_face
    V = neutral @ rig.face_R.T + rig.face_t
    w, h = rig.image_size
    xs, ys = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    pixels = np.column_stack([xs.ravel(), ys.ravel()])
    tri, bary, t, front = phantom.first_hits(rig.left, V, k.faces, rays.reshape(-1, 3), pixels)
    hit = np.flatnonzero(front)
    assert 0.15 < len(hit) / len(pixels) < 0.6
    X = (bary[hit, :, None] * V[k.faces[tri[hit]]]).sum(1)
    assert np.allclose(X, t[hit, None] * rays.reshape(-1, 3)[hit], atol=1e-6)  # on the ray, at t
    assert np.abs(rig.left.project(X) - pixels[hit]).max() < 1e-4  # and it projects to its pixel
    # Nothing nearer along those rays: the closest point of every hit is on the mesh (distance 0).
    d, _, _ = phantom.closest_points((X[::50] - rig.face_t) @ rig.face_R, neutral, k.faces)
    assert np.abs(d).max() < 1e-6


def test_closest_points_on_a_known_surface():
    xs, ys = np.meshgrid(np.arange(5.0), np.arange(4.0))
    V = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    idx = np.arange(20).reshape(4, 5)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    F = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    P = np.array([[1.3, 2.2, 0.7], [2.5, 0.5, -0.4], [-1.0, 1.0, 0.0], [6.0, 5.0, 2.0]])
    dist, tri, bary = phantom.closest_points(P, V, F)
    assert np.allclose(dist, [0.7, -0.4, 1.0, np.sqrt(4 + 4 + 4)])
    foot = (bary[:, :, None] * V[F[tri]]).sum(1)
    assert np.allclose(foot, [[1.3, 2.2, 0], [2.5, 0.5, 0], [0, 1, 0], [4, 3, 0]])


def test_real_face_speckle_moves_with_the_skin(real_face):
    rig, k, neutral, speckle, rays = real_face
    shift = np.array([0.25, -0.15, 0.0])  # mm, face frame: the skin slides, the material goes with it
    still = phantom.MeshSurface.of(neutral, k.faces)
    moved = phantom.MeshSurface(neutral + shift, k.faces, still.material, still.material_normals)
    a = phantom.render_mesh(rig, rig.left, still, speckle, rays, np.random.default_rng(0))
    b = phantom.render_mesh(rig, rig.left, moved, speckle, rays, np.random.default_rng(1))
    cheek = neutral[np.argmin(np.linalg.norm(neutral[:, :2] - [-40.0, -25.0], axis=1))]  # the actor's right cheek
    assert_speckle_follows(rig, a, b, cheek, shift, zncc_min=0.9)


def test_the_real_face_is_averaged_over_each_pixels_area(real_face):
    """render_mesh with 2 x 2 parts per pixel against the same face rendered four times, at each part's centre
    (cameras whose pixel grid is shifted there), and averaged: on the skin they agree within the 8-bit rounding,
    where the centre's sample alone differs by several grey levels (aliasing). Where the nose's outline crosses a
    pixel the parts take the nearer triangle's texture (0.3 % of the skin's pixels here)."""
    from dataclasses import replace

    rig, k, neutral, speckle, rays = real_face
    surface = phantom.MeshSurface.of(neutral, k.faces)
    cam = rig.right  # it sees the face's side steeply: the speckle is compressed there
    area = phantom.render_mesh(rig, cam, surface, speckle, cam.pixel_rays(rig.image_size, 2), noise=0).astype(float)
    parts = []
    for ox in (-0.25, 0.25):
        for oy in (-0.25, 0.25):
            K = cam.K.copy()
            K[0, 2], K[1, 2] = K[0, 2] - ox, K[1, 2] - oy  # its pixel (x, y) is the original's (x + ox, y + oy)
            shifted = replace(cam, K=K)
            parts.append(phantom.render_mesh(rig, shifted, surface, speckle, shifted.rays(rig.image_size), noise=0))
    brute = np.mean(parts, axis=0)
    centre = phantom.render_mesh(rig, cam, surface, speckle, cam.rays(rig.image_size), noise=0).astype(float)
    # Skin: a local mean over 35 grey levels (the background and openings are 13-26), outlines left out.
    skin = ndi.binary_erosion(ndi.uniform_filter(brute, 7) > 35, iterations=4)
    assert skin.mean() > 0.1
    off, aliased = np.abs(area - brute)[skin], np.abs(centre - brute)[skin]
    assert np.percentile(off, 95) <= 1.0  # the 8-bit rounding of five images, and no more
    assert (off > 5).mean() < 0.01  # the outlines
    assert np.percentile(aliased, 95) > 3 * np.percentile(off, 95)


def test_a_blink_closes_the_eyes_and_a_jaw_drop_opens_the_mouth(real_face):
    rig, k, neutral, speckle, rays = real_face
    still = phantom.MeshSurface.of(neutral, k.faces)

    def image(expression):
        d = ict_face.displacement(ict_face.expression_weights(expression, 0, 1, 0))
        surface = phantom.MeshSurface(neutral + d, k.faces, still.material, still.material_normals)
        return phantom.render_mesh(rig, rig.left, surface, speckle, rays, np.random.default_rng(0))

    def skin_at(expression, p):
        d = 0 if expression is None else ict_face.displacement(ict_face.expression_weights(expression, 0, 1, 0))
        X = p @ rig.face_R.T + rig.face_t
        ray = X / np.linalg.norm(X)
        return phantom.first_hits(rig.left, (neutral + d) @ rig.face_R.T + rig.face_t, k.faces, ray[None],
                                  rig.left.project(X))[3][0]

    def patch(img, p, r=4):
        x, y = np.rint(rig.left.project(p @ rig.face_R.T + rig.face_t)[0]).astype(int)
        return img[y - r:y + r + 1, x - r:x + r + 1].astype(float)

    # The openings' centres: the mean of each hole's border loop (the outer border is the longest loop).
    loops = sorted(_border_loops(k.faces), key=len)
    eye = max((neutral[l].mean(0) for l in loops[:2]), key=lambda c: c[0])  # the actor's left eye (+x)
    mouth = neutral[loops[2]].mean(0)
    n, blink, jaw = phantom.render_mesh(rig, rig.left, still, speckle, rays), image("blink"), image("jaw_drop")
    assert patch(n, eye).mean() < 40 and patch(n, eye).std() < 5  # an opening: dark, untextured
    assert not skin_at(None, eye) and skin_at("blink", eye)  # the lid closed over it
    assert patch(blink, eye).mean() > patch(n, eye).mean() + 10 and patch(blink, eye).std() > 2 * patch(n, eye).std()
    # The kit's neutral lips part by a slit; the jaw drop opens the mouth: dark where the lips were.
    opened = (neutral + ict_face.displacement(ict_face.expression_weights("jaw_drop", 0, 1, 0)))[loops[2]].mean(0)
    assert not skin_at("jaw_drop", opened) and patch(jaw, opened).mean() < 40
    assert patch(n, opened).mean() > patch(jaw, opened).mean() + 15 and patch(n, opened).std() > 15


def _border_loops(faces):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.sort(np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    b = u[c == 1]
    n = faces.max() + 1
    _, label = connected_components(coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n)), directed=False)
    on = np.unique(b)
    return [on[label[on] == l] for l in np.unique(label[on])]


def test_take_displacements_are_the_rendered_truth(small_dataset):
    """The coding benchmarks' hook: an actor's fields at any points of its neutral are the truth's."""
    with h5py.File(small_dataset / "truth.h5") as f:
        R = f["rig/face_R"][()]
        v = f["actors/actor1/neutral/vertices_face_frame"][()]
        truth = [f[f"actors/actor1/smile/take{k}/displacement"][()] @ R for k in (1, 2)]
    vertices, faces = ict_face.actor_mesh(4, 1)
    assert np.allclose(vertices, v)
    fields = ict_face.take_displacements(vertices[::7], 4, 1, ["smile"], 2)
    assert fields["smile"].shape == (2, len(vertices[::7]), 3)
    assert np.allclose(fields["smile"], np.array(truth)[:, ::7], atol=1e-9)
    # Between vertices: linear on the triangle, the same as the truth's interpolation.
    centroid = vertices[faces[100]].mean(0)
    assert np.allclose(ict_face.take_displacements(centroid[None], 4, 1, ["smile"], 1)["smile"][0, 0],
                       truth[0][faces[100]].mean(0))


def test_visible_skin_on_the_real_face_is_what_both_cameras_see(real_face):
    rig, k, neutral, _, rays = real_face
    truth = rig.true_rig()
    mesh = phantom.TrueMesh(neutral, k.faces)
    xs, ys = np.meshgrid(np.arange(0, 640, 4.0), np.arange(0, 512, 4.0))
    pixels = np.column_stack([xs.ravel(), ys.ravel()])
    visible = accuracy.visible_skin(truth, rig.face_R, rig.face_t, mesh, pixels)
    V = neutral @ rig.face_R.T + rig.face_t
    tri, bary, t, front = phantom.first_hits(rig.left, V, k.faces, rays[ys.astype(int), xs.astype(int)].reshape(-1, 3),
                                             pixels)
    assert not (visible & ~front).any()  # only skin the left camera sees
    X = (bary[front, :, None] * V[k.faces[tri[front]]]).sum(1)
    both = accuracy.seen_by_both(truth, V, k.faces, X)
    assert np.array_equal(both, visible[front])
    # The nose hides some of what the left camera sees from the right one, not most of it.
    assert 0.8 < both.mean() < 0.995
    angle = accuracy.view_angles(truth, rig.face_R, rig.face_t, mesh, pixels)
    assert np.isnan(angle[tri < 0]).all() and (angle[front] >= 0).all()
    assert (angle[visible] < 90).all() and np.median(angle[visible]) < 50  # seen by both: from the front of both


KIT = Path(__file__).resolve().parents[2] / "shared" / "data" / "ict-facekit"


@pytest.mark.skipif(not (KIT / "face.npz").exists(), reason="the ICT-FaceKit data (../shared) is not in this clone")
def test_the_vendored_face_is_what_the_script_extracts_from_the_kit(tmp_path):
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[1] / "scripts" / "vendor_ict_face.py"
    subprocess.run([sys.executable, str(script), "--kit", str(KIT), "--out", str(tmp_path / "face.npz")], check=True,
                   capture_output=True)
    with np.load(tmp_path / "face.npz") as new, np.load(ict_face.DATA) as vendored:
        assert sorted(new.files) == sorted(vendored.files)
        for key in new.files:
            assert np.array_equal(new[key], vendored[key]), key
    assert (tmp_path / "LICENSE").read_bytes() == (ict_face.DATA.parent / "LICENSE").read_bytes()
    # And the quantised shapes are the kit's to within their step (cm in the kit, mm here).
    kit = np.load(KIT / "face.npz")
    k = ict_face.kit()
    n = len(k.neutral)
    assert np.abs(k.expression - 10 * kit["expression_deltas"][:, :n]).max() < 1e-3
    assert np.abs(k.identity - 10 * kit["identity_deltas"][: len(k.identity), :n]).max() < 1e-3


def test_a_burst_of_frames_differs_by_its_noise_alone_and_its_mean_has_less():
    """phantom.finish with frames: each frame has its own sensor noise, so the mean of N frames is off the
    noise-free image by 1 / sqrt(N) of one frame's (plus the 8-bit rounding)."""
    clean = np.random.default_rng(0).uniform(0.2, 0.8, (120, 160))
    exact = phantom.finish(clean, np.random.default_rng(1), noise=0.0).astype(float)
    burst = phantom.finish(clean, np.random.default_rng(1), noise=3.0, frames=16).astype(float)
    assert burst.shape == (16, 120, 160)
    one = np.sqrt(np.mean((burst[0] - exact) ** 2))
    mean = np.sqrt(np.mean((burst.mean(axis=0) - exact) ** 2))
    assert 2.8 < one < 3.3
    assert 0.6 < mean < 0.95, mean  # 3 / 4 and the rounding of `exact`
    # One frame is the image phantom.finish has always made, draw for draw.
    assert np.array_equal(phantom.finish(clean, np.random.default_rng(1), 3.0, frames=1),
                          phantom.finish(clean, np.random.default_rng(1), 3.0))


def test_a_burst_is_read_as_the_mean_of_all_its_frames_8_and_16_bit(tmp_path):
    """read_grey decodes a burst a few frames at a time: every frame counts, the last partial group too."""
    rng = np.random.default_rng(0)
    n = 2 * images.BURST_CHUNK + 3
    for dtype, top in ((np.uint8, 256), (np.uint16, 65536)):
        pages = [rng.integers(0, top, (48, 64)).astype(dtype) for _ in range(n)]
        cv2.imwritemulti(str(tmp_path / "burst.tif"), pages)
        mean = np.mean(pages, axis=0)
        if dtype == np.uint16:
            mean = 255 * (mean - mean.min()) / (mean.max() - mean.min())
        grey = images.read_grey(tmp_path / "burst.tif")
        assert grey.dtype == np.uint8 and grey.shape == (48, 64)
        assert np.abs(grey - mean).max() <= 0.5 + 1e-9, dtype
        # Without the last frame the mean differs: it was read.
        cv2.imwritemulti(str(tmp_path / "burst.tif"), pages[:-1])
        assert not np.array_equal(images.read_grey(tmp_path / "burst.tif"), grey)


def test_frames_write_each_image_as_a_multi_page_tiff_that_measurement_averages(tmp_path, capsys):
    from facemodes.cli import main
    from facemodes.measure import calibrate

    assert main(["phantom", "--out", str(tmp_path / "s"), "--actors", "1", "--takes", "1", "--size", "320x256",
                 "--face", "procedural", "--frames", "3"]) == 0
    actor = tmp_path / "s" / "actors" / "actor1"
    left, right = images.view_images(actor / "smile" / "take1")
    assert (left.name, right.name) == ("left.tif", "right.tif") and not list((tmp_path / "s").rglob("*.png"))
    assert [p.name for p in calibrate.image_pairs(tmp_path / "s" / "calibration")[0][1:]] == ["01.tif", "01.tif"]
    ok, pages = cv2.imreadmulti(str(left), flags=cv2.IMREAD_UNCHANGED)
    assert ok and len(pages) == 3 and pages[0].shape == (256, 320)
    # The frames are one view: they differ by two frames' noise (1 grey level each, 8-bit rounded), no more.
    difference = np.std(pages[0].astype(float) - pages[1])
    assert 1.2 < difference < 1.8, difference
    assert np.abs(images.read_grey(left).astype(float) - np.mean(pages, axis=0)).max() <= 0.5
    with h5py.File(tmp_path / "s" / "truth.h5") as f:
        assert f.attrs["frames"] == 3
    # The CLI finds a take's burst in its folder and measures it.
    write_rig(tmp_path / "rig.json", truth_rig(tmp_path / "s" / "truth.h5"))
    neutral_left, neutral_right = images.view_images(actor / "neutral")
    assert main(["reconstruct", str(tmp_path / "rig.json"), str(neutral_left), str(neutral_right), "--out",
                 str(tmp_path / "neutral"), "--no-colmap"]) == 0
    assert main(["track", str(tmp_path / "rig.json"), str(tmp_path / "neutral"), str(actor / "smile" / "take1"),
                 "--out", str(tmp_path / "smile.h5")]) == 0
    assert "points tracked" in capsys.readouterr().err
    assert main(["phantom", "--out", str(tmp_path / "z"), "--frames", "0"]) == 2
    assert "frames" in capsys.readouterr().err
