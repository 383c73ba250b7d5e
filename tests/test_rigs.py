"""Reconstruction on rigs unlike the demo's, and the coverage report: what a converging, wide or narrow rig gives
(small images, so that the tests stay fast; bench/rigs.py measures 20 seeds at full sizes), and the coverage floor's
error naming the cause it sees."""

import dataclasses

import cv2
import numpy as np
import pytest

from facemodes.io.rig import read_rig, write_rig
from facemodes.capture import face, phantom
from facemodes.report import accuracy
from facemodes.measure import reconstruct
from facemodes.io import images
from facemodes.io.truth import truth_rig


def _neutral_pair(rig, seed=0):
    shape = face.actor_shape(1)
    grid = phantom.face_grids(shape)
    albedo = phantom.speckle_texture(shape, seed, speckle_mm=4.5 * rig.face_t[2] / rig.left.K[0, 0])
    rng = np.random.default_rng(seed)
    return [phantom.render_face(rig, cam, grid, albedo, rng=rng) for cam in (rig.left, rig.right)]


@pytest.mark.parametrize("vergence, baseline, distance, floor", [(25.0, 300.0, 640.0, 0.55), (0.0, 60.0, 1000.0, 0.75),
                                                                 (14.7, 157.0, 420.0, 0.7)])
def test_rigs_across_the_range_reconstruct(vergence, baseline, distance, floor):
    """The issue's range on small images (320 x 256, so that the test is fast): 25 degrees of vergence on a
    300 mm baseline, a parallel 60 mm pair at 1 m, a converging pair close to the face. Before, OpenCV's
    rectification (alpha=0) zoomed a converging pair's images in several times over and the disparity range
    outgrew the image: SGBM crashed or measured a sliver. What each reaches here is the floor asserted; the
    full-size figures over 20 seeds: bench/rigs.py, docs/benchmarks.md."""
    rig = phantom.make_rig(1, (320, 256), baseline_mm=baseline, vergence_deg=vergence, distance_mm=distance)
    rig_file = rig.true_rig()
    left, right = _neutral_pair(rig)
    rec = reconstruct.reconstruct(rig_file, left, right, step=3, radius=6)
    rect = reconstruct.rectification(rig_file)
    assert np.isclose(rect.P1[0, 0], np.mean([rig.left.K[0, 0], rig.right.K[1, 1]]), rtol=0.02)  # no zoom
    shape = face.actor_shape(1)
    visible = accuracy.visible_skin(rig_file, rig.face_R, rig.face_t, shape, rec.pixels_left)
    assert visible.sum() > 1500
    assert rec.valid[visible].mean() >= floor, rec.valid[visible].mean()
    assert abs(rec.coverage["coverage"] - rec.valid[visible].mean()) < 0.06  # the package's own figure agrees
    # Accuracy in the rig's own terms: the depth one pixel of disparity spans at the face, Z^2 / (f b).
    dist, _ = accuracy.distance_to_surface(rec.points[rec.valid], rig.face_R, rig.face_t, shape)
    depth_per_px = rig.face_t[2] ** 2 / (rect.P1[0, 0] * baseline)
    assert np.median(np.abs(dist)) < 0.05 * depth_per_px, (np.median(np.abs(dist)), depth_per_px)


def test_sgbm_searches_a_working_volume_wider_than_the_image():
    """A disparity range of several image widths (a wide rig close to the face): searched downscaled, then
    over the face's own range at full resolution; every column is searched (the padding)."""
    rig = phantom.make_rig(1, (320, 256), baseline_mm=300.0, vergence_deg=25.0, distance_mm=640.0)
    rect = reconstruct.rectification(rig.true_rig())
    lo, hi = reconstruct.disparity_range(rect, 100.0, 5000.0)
    assert hi - lo > 2 * 320
    left, right = _neutral_pair(rig)
    report = {}
    d = reconstruct.sgbm_seed(reconstruct.rectify(rect, left, "left"), reconstruct.rectify(rect, right, "right"),
                              rect, 100.0, 5000.0, report=report)
    assert report["working_scale"] >= 4 and report["face_scale"] == 1
    a, b = report["face_range_px"]
    assert b - a < 0.25 * (hi - lo)
    assert np.isfinite(d).mean() > 0.2


def _measure(measured, tmp_path, rig=None, left=None, right=None, **kw):
    from test_reconstruct import _rig_file

    path = _rig_file(measured, tmp_path / "rig.json")
    if rig is not None:
        write_rig(path, dataclasses.replace(read_rig(path), **rig))
    cv2.imwrite(str(tmp_path / "l.png"), measured.neutral_left if left is None else left)
    cv2.imwrite(str(tmp_path / "r.png"), measured.neutral_right if right is None else right)
    return reconstruct.measure_neutral(path, tmp_path / "l.png", tmp_path / "r.png", tmp_path / "out", colmap=False,
                                       **kw)


def test_the_neutral_file_reports_its_coverage(measured, tmp_path):
    import h5py

    rec = _measure(measured, tmp_path, min_coverage=0.8)
    with h5py.File(tmp_path / "out" / "neutral.h5") as f:
        assert np.isclose(f.attrs["face_coverage"], rec.coverage["coverage"]) and f.attrs["face_coverage"] > 0.85
        assert f.attrs["face_region_points"] > 0.8 * rec.valid.sum() and f.attrs["min_coverage"] == 0.8
        assert abs(f.attrs["row_misalignment_px"]) < 0.5


@pytest.mark.parametrize("case, cause", [("range", "disparity range"), ("rows", "rectification"),
                                         ("blur", r"matching \(focus")])
def test_coverage_under_the_floor_is_an_error_that_names_the_cause(measured, tmp_path, case, cause):
    from facemodes.cli import main

    kw, rig, left, right = {}, None, None, None
    if case == "range":  # the working volume given misses the face (600 mm away)
        kw = dict(near_mm=1500.0, far_mm=3000.0)
    elif case == "rows":  # a rig file whose right camera is turned by 0.4 degree about the baseline
        R = cv2.Rodrigues(np.array([np.radians(0.4), 0, 0]))[0] @ np.asarray(measured.rig.R)
        rig = {"R": R}
    else:  # an out-of-focus lens
        left, right = (cv2.GaussianBlur(a, (0, 0), 3.0) for a in (measured.neutral_left, measured.neutral_right))
    with pytest.raises(reconstruct.MeasurementError, match=f"face region, under measure.min_coverage 50 %; cause: {cause}"):
        _measure(measured, tmp_path, rig, left, right, min_coverage=0.5, **kw)
    assert not (tmp_path / "out").exists()  # nothing written
    if case == "range":
        assert main(["reconstruct", str(tmp_path / "rig.json"), str(tmp_path / "l.png"), str(tmp_path / "r.png"),
                     "--out", str(tmp_path / "out"), "--no-colmap", "--config", str(_config(tmp_path))]) == 2


def _config(tmp_path):
    path = tmp_path / "config.yaml"
    path.write_text("measure: {near_mm: 1500.0, far_mm: 3000.0, min_coverage: 0.5}\n")
    return path


def test_a_textureless_pair_and_a_backward_working_volume_are_refused(measured, tmp_path):
    rng = np.random.default_rng(0)  # grey with sensor noise only: not constant, but nothing to correlate
    grey = np.clip(128 + 3 * rng.standard_normal(measured.neutral_left.shape), 0, 255).astype(np.uint8)
    with pytest.raises(reconstruct.MeasurementError, match="cause: texture or focus: no textured face region"):
        _measure(measured, tmp_path, left=grey, right=grey, min_coverage=0.5)
    with pytest.raises(reconstruct.MeasurementError, match="measure.near_mm 900.0 and far_mm 400.0"):
        _measure(measured, tmp_path, near_mm=900.0, far_mm=400.0)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_realistic_camera_tracks_within_five_points_of_clean_images_and_a_burst_within_one_and_a_half_times(tmp_path):
    """The issue's camera options (vignetting, gamma, contrast 0.7, lens blur, 3 more grey levels of noise, JPEG
    85) on seed 1's rig at 640 x 512: noise and low contrast slow IC-GN down, and a take whose slow matches got no
    more than the neutral's first 12 quadratic iterations lost 8.7 points of its tracked share (docs/benchmarks.md,
    "Camera options"). Tracked share within 5 points of the clean images', displacement error within what the
    matches' uncertainty allows; with every image a burst of 32 frames (averaged), surface and displacement errors
    within 1.5x of the clean images' (bench/rigs.py --camera-effects [--frames 32] prints them)."""
    import h5py

    from facemodes.capture import camera_effects, expressions
    from facemodes.measure import track

    shape, result = face.actor_shape(1), {}
    for name, camera, frames in (("clean", None, 1), ("realistic", camera_effects.REALISTIC, 1),
                                 ("burst", camera_effects.REALISTIC, 32)):
        out = tmp_path / name
        phantom.write_dataset(out, seed=1, actors=1, takes=1, image_size=(640, 512), n_boards=0, chessboard=False,
                              expression_names=("smile",), camera=camera, face_model="procedural", frames=frames)
        actor = out / "actors" / "actor1"
        nl, nr, tl, tr = (images.read_grey(p) for view in ("neutral", "smile/take1")
                          for p in images.view_images(actor / view))
        rig = truth_rig(out / "truth.h5")
        with h5py.File(out / "truth.h5") as f:
            R, t = f["rig/face_R"][()], f["rig/face_t"][()]
        rec = reconstruct.reconstruct(rig, nl, nr, step=4, radius=8)
        surface, _ = accuracy.distance_to_surface(rec.points[rec.valid], R, t, shape)
        taken = track.track(rig, rec, nl, tl, tr, radius=8)
        truth = expressions.displacement((taken.vertices[taken.valid] - t) @ R, "smile", shape, actor_seed=1, take=0)
        error = np.linalg.norm(taken.displacement[taken.valid] - truth @ R.T, axis=1)
        result[name] = (taken.valid.sum() / rec.valid.sum(), np.sqrt(np.mean(error**2)),
                        np.sqrt(np.mean(surface**2)))
    (clean, clean_rms, clean_surface), (realistic, realistic_rms, _) = result["clean"], result["realistic"]
    assert clean > 0.93 and realistic >= clean - 0.05, result
    assert clean_rms < 0.05 and realistic_rms < 0.25, result
    burst, burst_rms, burst_surface = result["burst"]
    assert burst >= clean - 0.05 and burst_rms <= 1.5 * clean_rms and burst_surface <= 1.5 * clean_surface, result
