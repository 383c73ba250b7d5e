"""The COLMAP workspace of a measured neutral (facemodes.measure.colmap_workspace): read back with pycolmap, and fused by
COLMAP's own stereo fusion onto the measured surface. A small phantom (640 x 512, a grid step of 8 px)."""

import json
import re

import cv2
import numpy as np
import pytest

pycolmap = pytest.importorskip("pycolmap")
from scipy.spatial import cKDTree

from facemodes.measure import colmap_workspace as cw
from facemodes.capture import phantom
from facemodes.measure import reconstruct
from facemodes.io.colmap import MARKER, read_colmap_array, read_ply, write_colmap_array
from facemodes.io.neutral import grid_mesh
from facemodes.io.truth import truth_rig

SIDES = ("left", "right")


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    out = tmp_path_factory.mktemp("phantom")
    phantom.write_dataset(out, seed=0, actors=1, takes=0, image_size=(640, 512), n_boards=1, chessboard=False,
                          expression_names=())
    rig = truth_rig(out / "truth.h5")
    images = {side: cv2.imread(str(out / f"actors/actor1/neutral/{side}.png"), cv2.IMREAD_GRAYSCALE) for side in SIDES}
    rec = reconstruct.reconstruct(rig, images["left"], images["right"], step=8, radius=8)
    return rig, images, rec


@pytest.fixture(scope="module")
def workspace(measured, tmp_path_factory):
    rig, images, rec = measured
    return cw.write_workspace(tmp_path_factory.mktemp("colmap") / "neutral", rig, images["left"], images["right"], rec)


def _pose(rig):
    return np.asarray(rig.R, float), np.asarray(rig.T, float)


def _matrix4(rigid):
    m = np.eye(4)
    m[:3] = rigid.matrix()
    return m


def _by_name(model):
    return {image.name: image for image in model.images.values()}


def test_sparse_model_holds_the_rig_and_the_measured_points(measured, workspace):
    rig, _, rec = measured
    R, T = _pose(rig)
    for sub, model_name in (("sparse", "PINHOLE"), ("distorted/sparse", "OPENCV")):
        model = pycolmap.Reconstruction(workspace / sub)
        assert model.num_images() == 2 and model.num_cameras() == 2 and model.num_reg_images() == 2
        assert model.num_rigs() == 1 and model.num_frames() == 1
        assert model.num_points3D() == rec.valid.sum()
        images = _by_name(model)
        assert set(images) == {"left.png", "right.png"}
        for side in SIDES:
            camera = model.camera(images[f"{side}.png"].camera_id)
            K = np.asarray(rig.camera(side).K)
            assert camera.model_name == model_name
            assert camera.focal_length_x == pytest.approx(K[0, 0], rel=1e-12)
            assert camera.focal_length_y == pytest.approx(K[1, 1], rel=1e-12)
        # The left camera is the world frame; the right one sits at R, T from it.
        left, right = (_matrix4(images[f"{side}.png"].cam_from_world()) for side in SIDES)
        np.testing.assert_allclose(left, np.eye(4), atol=1e-12)
        relative = right @ np.linalg.inv(left)
        np.testing.assert_allclose(relative[:3, :3], R, atol=1e-9)
        np.testing.assert_allclose(relative[:3, 3], T, atol=1e-9)
        # Every observation is the point's projection.
        xyz = {pid: p.xyz for pid, p in model.points3D.items()}
        for image in images.values():
            camera = model.camera(image.camera_id)
            observed = [(p.xy, xyz[p.point3D_id]) for p in image.points2D if p.has_point3D()]
            assert len(observed) == rec.valid.sum()
            xy = np.array([o[0] for o in observed])
            X = np.array([o[1] for o in observed])
            M = image.cam_from_world().matrix()
            error = np.linalg.norm(camera.img_from_cam(X @ M[:, :3].T + M[:, 3]) - xy, axis=1)
            assert error.max() < 0.5, (sub, image.name, error.max())
            assert error.max() < 1e-6  # projections (through the undistortion of the observations: 1e-9 px)
    # The measured points themselves, and their left observations where the grid points are in the original image
    # (OpenCV's pixel centres + 0.5; off by the triangulation's residual, a tenth of a pixel).
    distorted = pycolmap.Reconstruction(workspace / "distorted/sparse")
    points = np.array([p.xyz for _, p in sorted(distorted.points3D.items())])
    np.testing.assert_allclose(points, rec.points[rec.valid], atol=1e-9)
    K = np.asarray(rig.left.K)
    camera = distorted.camera(_by_name(distorted)["left.png"].camera_id)
    np.testing.assert_allclose(camera.params, [K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5,
                                               *np.asarray(rig.left.dist)[:4]], rtol=1e-12)
    left_xy = np.array([p.xy for p in _by_name(distorted)["left.png"].points2D])
    assert np.abs(left_xy - (rec.pixels_left[rec.valid] + 0.5)).max() < 0.25


def test_images_are_undistorted_for_their_pinhole_cameras(measured, workspace):
    rig, images, _ = measured
    model = pycolmap.Reconstruction(workspace / "sparse")
    for side in SIDES:
        camera = model.camera(_by_name(model)[f"{side}.png"].camera_id)
        fx, fy, cx, cy = camera.params
        P = np.array([[fx, 0, cx - 0.5], [0, fy, cy - 0.5], [0, 0, 1]])  # OpenCV's pixel centres
        maps = cv2.initUndistortRectifyMap(np.asarray(rig.camera(side).K), np.asarray(rig.camera(side).dist), None, P,
                                           (camera.width, camera.height), cv2.CV_32FC1)
        expected = cv2.remap(images[side].astype(np.float32), *maps, cv2.INTER_LINEAR)
        written = cv2.imread(str(workspace / "images" / f"{side}.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
        assert written.shape == (camera.height, camera.width)
        assert np.abs(written - expected)[4:-4, 4:-4].mean() < 0.5  # bilinear both, 8-bit


def test_depth_and_normal_maps_read_back_as_rendered(measured, workspace):
    _, _, rec = measured
    model = pycolmap.Reconstruction(workspace / "sparse")
    triangles = grid_mesh(rec.valid, rec.grid_shape)
    for image in model.images.values():
        camera = model.camera(image.camera_id)
        depth, normal = cw.render_maps(rec.points, triangles, camera.calibration_matrix(),
                                       image.cam_from_world().matrix(), (camera.width, camera.height))
        assert (depth > 0).sum() > 50_000
        depth_path = workspace / "stereo/depth_maps" / f"{image.name}.geometric.bin"
        normal_path = workspace / "stereo/normal_maps" / f"{image.name}.geometric.bin"
        colmap_depth = pycolmap.DepthMap()
        colmap_depth.read(depth_path)
        assert (colmap_depth.width, colmap_depth.height) == (camera.width, camera.height)
        np.testing.assert_array_equal(colmap_depth.to_array(), depth)
        np.testing.assert_array_equal(read_colmap_array(depth_path), depth)
        np.testing.assert_array_equal(read_colmap_array(normal_path), normal)
        # COLMAP's planar layout: the header, then x for every pixel, then y, then z.
        raw = normal_path.read_bytes()
        header = f"{camera.width}&{camera.height}&3&".encode()
        assert raw.startswith(header) and len(raw) == len(header) + 4 * normal.size
        planes = np.frombuffer(raw[len(header):], "<f4").reshape(3, camera.height, camera.width)
        np.testing.assert_array_equal(planes.transpose(1, 2, 0), normal)


def test_maps_hold_the_mesh_at_known_pixels(measured, workspace):
    """At the pixel nearest a triangle's centroid (inside it), the depth is where that pixel's ray meets the
    triangle's plane and the normal is the triangle's, toward the camera; computed here from the points alone."""
    _, _, rec = measured
    model = pycolmap.Reconstruction(workspace / "sparse")
    triangles = grid_mesh(rec.valid, rec.grid_shape)
    picked = triangles[np.random.default_rng(0).choice(len(triangles), 300, replace=False)]
    for image in model.images.values():
        camera = model.camera(image.camera_id)
        depth = read_colmap_array(workspace / "stereo/depth_maps" / f"{image.name}.geometric.bin")
        normal = read_colmap_array(workspace / "stereo/normal_maps" / f"{image.name}.geometric.bin")
        M = image.cam_from_world().matrix()
        K = camera.calibration_matrix()
        checked = agree = 0
        for tri in picked:
            V = rec.points[tri] @ M[:, :3].T + M[:, 3]  # camera frame
            uv = (V @ K.T)[:, :2] / V[:, 2:]
            col, row = np.rint(uv.mean(axis=0)).astype(int)
            # Is image point (col, row) inside the projected triangle?
            a, b, c = uv
            det = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
            l1 = ((col - a[0]) * (c[1] - a[1]) - (row - a[1]) * (c[0] - a[0])) / det
            l2 = ((b[0] - a[0]) * (row - a[1]) - (b[1] - a[1]) * (col - a[0])) / det
            if min(l1, l2, 1 - l1 - l2) < 0.05:
                continue
            n = np.cross(V[1] - V[0], V[2] - V[0])
            n /= np.linalg.norm(n)
            n = -n if n @ V[0] > 0 else n
            ray = np.linalg.solve(K, [col, row, 1.0])
            z = (n @ V[0]) / (n @ ray)
            checked += 1
            if abs(depth[row, col] - z) < 1e-3:  # else hidden behind another triangle (the nose, in the right view)
                agree += 1
                np.testing.assert_allclose(normal[row, col], n, atol=1e-6)
        assert checked > 200
        assert agree >= (checked if image.name == "left.png" else 0.95 * checked), (image.name, agree, checked)


def _distance_to_mesh(X, points, triangles):
    """Distance of points X (left camera frame) to the plane of the mesh triangle that the left camera's ray
    through X meets (inf where none does)."""
    q = points[:, :2] / points[:, 2:]
    a, b, c = (q[triangles[:, i]] for i in range(3))
    n = np.cross(points[triangles[:, 1]] - points[triangles[:, 0]], points[triangles[:, 2]] - points[triangles[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    x = X[:, :2] / X[:, 2:]
    _, candidates = cKDTree((a + b + c) / 3).query(x, k=8)
    best, which = np.full(len(X), np.inf), np.full(len(X), -1)
    for t in candidates.T:
        A, B, C = a[t], b[t], c[t]
        det = (B[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0])
        l1 = ((x[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (x[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0])) / det
        l2 = ((B[:, 0] - A[:, 0]) * (x[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (x[:, 0] - A[:, 0])) / det
        inside = (l1 >= -1e-6) & (l2 >= -1e-6) & (l1 + l2 <= 1 + 1e-6)
        d = np.abs(np.einsum("ij,ij->i", n[t], X - points[triangles[t, 0]]))
        closer = inside & (d < best)
        best[closer], which[closer] = d[closer], t[closer]
    return best, which, n


def test_stereo_fusion_puts_the_fused_points_on_the_measured_surface(measured, workspace):
    _, _, rec = measured
    ply = read_ply(workspace / "fused.ply")
    X = np.column_stack([ply["x"], ply["y"], ply["z"]]).astype(float)
    N = np.column_stack([ply["nx"], ply["ny"], ply["nz"]]).astype(float)
    left_pixels = (read_colmap_array(workspace / "stereo/depth_maps/left.png.geometric.bin") > 0).sum()
    assert len(X) > 0.5 * left_pixels  # about one point per left pixel
    meta = json.loads((workspace / MARKER).read_text())
    assert meta["fused_points"] == len(X) and meta["points"] == rec.valid.sum()
    triangles = grid_mesh(rec.valid, rec.grid_shape)
    distance, which, n = _distance_to_mesh(X, rec.points, triangles)
    near = distance < 0.1
    assert near.sum() > 0.99 * len(X), (near.mean(), np.median(distance))
    assert np.median(distance) < 0.001
    # The fused normals (COLMAP reads them from the normal maps) are the mesh's: the maps' layout is COLMAP's.
    hit = which >= 0
    mesh_normal = n[which[hit]] * -np.sign(np.einsum("ij,ij->i", n[which[hit]], X[hit]))[:, None]
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", mesh_normal, N[hit]), -1, 1)))
    assert np.median(angle) < 0.5 and np.percentile(angle, 90) < 2.0, (np.median(angle), np.percentile(angle, 90))


def test_colmaps_own_lines_stay_off_the_terminal_and_out_of_the_workspace(measured, tmp_path, capfd):
    """COLMAP prints its options and timings (glog information lines, timestamped) while it undistorts and fuses:
    none reaches fd 1 or 2, and no file of the workspace keeps them, so two runs write the same bytes."""
    rig, images, rec = measured
    capfd.readouterr()
    said = []
    ws = cw.write_workspace(tmp_path / "ws", rig, images["left"], images["right"], rec, log=said.append)
    out, err = capfd.readouterr()
    assert any("fused.ply" in m for m in said) and any("COLMAP workspace" in m for m in said)
    glog = re.compile(r"^[IWEF]\d{8} ", re.M)  # glog's line prefix: level, date
    assert not glog.search(out) and not glog.search(err), err[:500]
    assert not any(m.startswith("COLMAP: I") for m in said)  # information lines dropped, not forwarded
    files = sorted(p.relative_to(ws) for p in ws.rglob("*") if p.is_file())
    again = cw.write_workspace(tmp_path / "again", rig, images["left"], images["right"], rec)
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for f in files:
        assert (ws / f).read_bytes() == (again / f).read_bytes(), f


def test_a_workspace_is_replaced_whole_or_not_at_all(measured, tmp_path, monkeypatch):
    rig, images, rec = measured
    write = lambda path, **kw: cw.write_workspace(path, rig, images["left"], images["right"], rec, **kw)
    target = write(tmp_path / "ws", fuse=False)
    assert not (target / "fused.ply").exists()
    write(target)  # an earlier workspace is replaced
    assert (target / "fused.ply").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ws"]  # no temporary left beside it

    def crash(*args, **kwargs):
        raise RuntimeError("crash during fusion")

    monkeypatch.setattr(pycolmap, "stereo_fusion", crash)
    before = sorted(p.relative_to(target) for p in target.rglob("*"))
    with pytest.raises(RuntimeError, match="crash during fusion"):
        write(target)
    assert sorted(p.relative_to(target) for p in target.rglob("*")) == before  # the earlier one, untouched
    with pytest.raises(RuntimeError):
        write(tmp_path / "new")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ws"]  # no half workspace, no temporary
    monkeypatch.undo()

    other = tmp_path / "results"
    other.mkdir()
    (other / "precious.txt").write_text("keep")
    with pytest.raises(FileExistsError, match="not a facemodes COLMAP workspace"):
        write(other)
    assert [p.name for p in other.iterdir()] == ["precious.txt"]


def test_patch_match_needs_cuda(workspace, monkeypatch):
    monkeypatch.setattr(pycolmap, "has_cuda", False)
    with pytest.raises(cw.PatchMatchUnavailable, match="needs CUDA") as error:
        cw.patch_match_seed(workspace)
    assert "pycolmap-cuda12" in str(error.value) and "stereo/depth_maps" in str(error.value)


@pytest.mark.skipif(not getattr(pycolmap, "has_cuda", False), reason="pycolmap built without CUDA")
def test_patch_match_seed_agrees_with_the_measured_depth(workspace):  # pragma: no cover - needs a GPU
    measured_depth = read_colmap_array(workspace / "stereo/depth_maps/left.png.geometric.bin")
    seeds = cw.patch_match_seed(workspace)
    assert set(seeds) == {"left.png", "right.png"}
    seed = seeds["left.png"]
    assert seed.shape == measured_depth.shape
    both = (seed > 0) & (measured_depth > 0)
    assert both.sum() > 0.3 * (measured_depth > 0).sum()
    assert np.median(np.abs(seed[both] - measured_depth[both])) < 1.0
    # The workspace's own maps are left as they were.
    np.testing.assert_array_equal(read_colmap_array(workspace / "stereo/depth_maps/left.png.geometric.bin"),
                                  measured_depth)


def test_colmap_array_files_are_planar(tmp_path):
    a = np.arange(2 * 3 * 4, dtype=np.float32).reshape(2, 3, 4)  # H 2, W 3, 4 channels
    write_colmap_array(tmp_path / "a.bin", a)
    raw = (tmp_path / "a.bin").read_bytes()
    assert raw.startswith(b"3&2&4&")
    data = np.frombuffer(raw[len(b"3&2&4&"):], "<f4")
    assert data[2 * 3 * 1 + 3 * 1 + 2] == a[1, 2, 1]  # channel 1, row 1, column 2
    np.testing.assert_array_equal(read_colmap_array(tmp_path / "a.bin"), a)
    depth = np.random.default_rng(1).uniform(500, 700, (5, 7)).astype(np.float32)
    write_colmap_array(tmp_path / "d.bin", depth)
    colmap_depth = pycolmap.DepthMap()
    colmap_depth.read(tmp_path / "d.bin")
    np.testing.assert_array_equal(colmap_depth.to_array(), depth)
    np.testing.assert_array_equal(read_colmap_array(tmp_path / "d.bin"), depth)


@pytest.mark.parametrize("dist, model", [([-0.08, 0.1, 3e-4, -2e-4], "OPENCV"),
                                          ([-0.08, 0.1, 3e-4, -2e-4, 0.0], "OPENCV"),
                                          ([-0.08, 0.1, 3e-4, -2e-4, 0.02], "FULL_OPENCV"),
                                          ([-0.08, 0.1, 3e-4, -2e-4, 0.02, 0.01, -0.01, 0.005], "FULL_OPENCV")])
def test_cameras_project_as_opencv_does(dist, model):
    K = np.array([[1500.0, 0, 640.3], [0, 1499.2, 511.7], [0, 0, 1]])
    camera = cw.colmap_camera(K, dist, (1280, 1024), 1)
    assert camera.model_name == model
    X = np.random.default_rng(2).uniform([-120, -120, 500], [120, 120, 700], (50, 3))
    expected = cv2.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(dist))[0].reshape(-1, 2)
    np.testing.assert_allclose(camera.img_from_cam(X), expected + 0.5, atol=1e-9)


def test_cameras_outside_colmaps_models_are_refused():
    K = np.array([[1500.0, 0, 640.0], [0, 1500.0, 512.0], [0, 0, 1]])
    with pytest.raises(ValueError, match="4, 5 or 8"):
        cw.colmap_camera(K, np.zeros(14), (1280, 1024), 1)
    with pytest.raises(ValueError, match="skew"):
        cw.colmap_camera(K + np.array([[0, 2.0, 0], [0, 0, 0], [0, 0, 0]]), np.zeros(5), (1280, 1024), 1)
