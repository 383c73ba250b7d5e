"""The measured neutral and a tracked take against the phantom's truth: what is reached at the demo's 640 x 512
(shared fixture), and the measurement issue's targets at 1280 x 1024."""

import dataclasses
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from facemodes.io.rig import Camera, Rig, write_rig
from facemodes.capture import face
from facemodes.report import accuracy
from facemodes.measure import reconstruct
from facemodes.io.neutral import grid_mesh, read_neutral
from facemodes.io.take import read_track
from facemodes.io import images
from facemodes.measure import validity


def test_icgn_refines_the_sgbm_seed_on_skin(measured):
    shape = face.actor_shape(1)
    rig, left, right, rec = measured.rig, measured.neutral_left, measured.neutral_right, measured.rec
    R, t = measured.face_R, measured.face_t
    dist, pf = accuracy.distance_to_surface(rec.points[rec.valid], R, t, shape)
    rect = reconstruct.rectification(rig)
    seed = reconstruct.sgbm_seed(reconstruct.rectify(rect, left, "left"), reconstruct.rectify(rect, right, "right"),
                                 rect)
    px = rec.pixels[rec.valid]
    d0 = seed[px[:, 1].astype(int), px[:, 0].astype(int)]
    sgbm_points = reconstruct.triangulate(rect, px, px - np.column_stack([d0, np.zeros(len(d0))]))
    sgbm_dist, _ = accuracy.distance_to_surface(sgbm_points, R, t, shape)
    skin = (face.regions(pf[:, 0], pf[:, 1], shape) == face.REGIONS["skin"]) & np.isfinite(sgbm_dist)
    rms = np.sqrt(np.mean(dist[skin] ** 2))
    rms_sgbm = np.sqrt(np.mean(sgbm_dist[skin] ** 2))
    assert skin.sum() > 3000
    assert rms < 0.5 * rms_sgbm, (rms, rms_sgbm)
    assert np.median(np.abs(dist[skin])) < 0.06
    # The mesh over the grid uses valid points only and leaves the holes open.
    tris = grid_mesh(rec.valid, rec.grid_shape)
    assert len(tris) > 0 and rec.valid[tris].all()


def test_the_neutral_covers_the_skin_both_cameras_see(measured):
    rec = measured.rec
    visible = accuracy.visible_skin(measured.rig, measured.face_R, measured.face_t, face.actor_shape(1),
                                   rec.pixels_left)
    assert visible.sum() > 4000  # the skin fills a good part of the 640 x 512 image
    assert rec.valid[visible].mean() >= 0.9  # the measurement issue's coverage target (94 % measured here)
    # What is valid elsewhere is the skin's rim (the outline, the edges of lips, brows and eyes): little of it.
    assert rec.valid[~visible].sum() < 0.1 * rec.valid.sum()


def test_tracking_a_take_recovers_the_true_displacement(measured):
    from facemodes.capture import expressions

    shape = face.actor_shape(1)
    rec, result, face_R, face_t = measured.rec, measured.take, measured.face_R, measured.face_t
    assert result.valid.sum() > 0.9 * rec.valid.sum()
    assert not result.valid[~rec.valid].any()  # nothing invented where the neutral was not measured
    pf = (result.vertices[result.valid] - face_t) @ face_R
    truth = expressions.displacement(pf, "smile", shape, actor_seed=1, take=0) @ face_R.T
    error = np.linalg.norm(result.displacement[result.valid] - truth, axis=1)
    assert np.linalg.norm(truth, axis=1).max() > 4.0  # a real expression, millimetres
    assert np.sqrt(np.mean(error**2)) < 0.1 and np.median(error) < 0.05, (np.sqrt(np.mean(error**2)), np.median(error))


def test_a_still_take_tracked_by_the_compiled_kernels_is_numpys_to_rounding(measured):
    """track() iterates with the compiled kernels where numba is there; numpy's steps give the same points to
    rounding: the same points valid and masked, displacements within 1e-9 mm."""
    from facemodes.measure import compiled, track

    if not compiled.available():
        pytest.skip("numba is not installed (the fast extra): track iterates with numpy")
    numpys = track.Tracker(measured.rig, measured.rec, measured.neutral_left, 8).frame(
        measured.take_left, measured.take_right)[0]
    fused = measured.take
    for flag in ("valid", "across", "poor", "inconsistent"):
        assert np.array_equal(getattr(fused, flag), getattr(numpys, flag)), flag
    assert fused.valid.sum() > 1000
    assert np.abs(fused.displacement - numpys.displacement).max() < 1e-9


def test_skin_the_seed_cannot_follow_comes_out_masked_not_wrong(measured):
    """A 60 x 60 px patch of the take's left image replaced by the skin 40 px beside it: there the tracked texture
    is not where any smooth motion puts it. Those points must be masked, and no valid point be worse than the
    clean run's worst."""
    from facemodes.capture import expressions
    from facemodes.measure import track

    shape = face.actor_shape(1)
    rec, clean, face_R, face_t = measured.rec, measured.take, measured.face_R, measured.face_t
    corrupt = measured.take_left.copy()
    cx, cy = np.median(rec.pixels_left[rec.valid], axis=0).astype(int)  # the middle of the measured face
    corrupt[cy - 30 : cy + 30, cx - 30 : cx + 30] = measured.take_left[cy - 30 : cy + 30, cx + 10 : cx + 70]
    result = track.track(measured.rig, rec, measured.neutral_left, corrupt, measured.take_right, radius=8)
    # Where the clean run put the points in the take's left image: those whose subset lies inside the patch.
    K, dist = np.asarray(measured.rig.left.K), np.asarray(measured.rig.left.dist)
    X = clean.vertices[clean.valid] + clean.displacement[clean.valid]
    px = cv2.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)[0].reshape(-1, 2)
    inside = np.zeros(len(rec.valid), bool)
    inside[np.flatnonzero(clean.valid)] = (np.abs(px - [cx, cy]) < 30 - 8).all(axis=1)
    assert inside.sum() > 50
    assert result.valid[inside].mean() < 0.05  # masked

    def errors(t):
        truth = expressions.displacement((t.vertices[t.valid] - face_t) @ face_R, "smile", shape, actor_seed=1,
                                         take=0) @ face_R.T
        return np.linalg.norm(t.displacement[t.valid] - truth, axis=1)

    assert errors(result).max() <= errors(clean).max() + 0.02  # nothing wrong came out valid
    assert result.valid.sum() > 0.8 * clean.valid.sum()  # and the rest was still tracked


def test_the_neutral_and_take_files_round_trip(measured, tmp_path):
    from facemodes.io import mesh
    from facemodes.measure import track

    reconstruct.write_neutral(tmp_path / "neutral", measured.rec, measured.neutral_left, {"note": "test"})
    rec, left = read_neutral(tmp_path / "neutral")
    assert np.array_equal(rec.valid, measured.rec.valid) and np.array_equal(left, measured.neutral_left)
    assert np.allclose(rec.points[rec.valid], measured.rec.points[measured.rec.valid])
    assert np.array_equal(rec.uncertainty, measured.rec.uncertainty, equal_nan=True)
    vertices, faces = mesh.read_triangles(tmp_path / "neutral" / "neutral.ply")
    assert len(vertices) == rec.valid.sum() and np.allclose(vertices, rec.points[rec.valid])
    track.write_track(tmp_path / "take.h5", measured.take, rec)
    take = read_track(tmp_path / "take.h5")
    assert len(take.displacement) == len(vertices)  # one row per neutral mesh vertex
    assert np.array_equal(take.valid, measured.take.valid[rec.valid])
    with h5py.File(tmp_path / "take.h5") as f:
        assert set(f) == {"vertices", "displacement", "quality", "valid"}
    # A neutral without the uncertainty (as files written before it was stored) reads without it.
    import dataclasses

    # Likewise the subset centres (points at the skin's edge matched with a moved subset): they round-trip, and a
    # file without them reads as every subset centred on its point.
    moved = dataclasses.replace(measured.rec, centres=measured.rec.pixels + [1.0, -2.0])  # as reconstruct(shift=True)
    reconstruct.write_neutral(tmp_path / "moved", moved, measured.neutral_left)
    assert np.array_equal(read_neutral(tmp_path / "moved")[0].subset_centres(), moved.centres)
    # And which subsets were truncated to the skin.
    flags = np.arange(len(measured.rec.valid)) % 7 == 0
    reconstruct.write_neutral(tmp_path / "truncated", dataclasses.replace(measured.rec, truncated=flags),
                              measured.neutral_left)
    assert np.array_equal(read_neutral(tmp_path / "truncated")[0].truncated, flags)
    reconstruct.write_neutral(tmp_path / "old", dataclasses.replace(measured.rec, uncertainty=None, centres=None,
                                                                    truncated=None), measured.neutral_left)
    with h5py.File(tmp_path / "old" / "neutral.h5") as f:
        assert not {"uncertainty", "subset_centres", "subset_truncated"} & set(f)
    old = read_neutral(tmp_path / "old")[0]
    assert old.uncertainty is None and old.centres is None and np.array_equal(old.subset_centres(), old.pixels)
    assert old.truncated is None


def _rig_file(measured, path, size=None):
    write_rig(path, measured.rig if size is None else dataclasses.replace(measured.rig, image_size=tuple(size)))
    return path


def test_bad_measurement_input_names_the_file_and_writes_nothing(measured, tmp_path):
    from facemodes.cli import main

    rig = _rig_file(measured, tmp_path / "rig.json")
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), measured.neutral_right[:256, :320])
    left = tmp_path / "left.png"
    cv2.imwrite(str(left), measured.neutral_left)
    (tmp_path / "broken.png").write_bytes(b"not an image")
    cases = [
        ([str(rig), str(left), str(tmp_path / "missing.png")], "missing.png: missing or not a readable image"),
        ([str(rig), str(left), str(tmp_path / "broken.png")], "broken.png: missing or not a readable image"),
        ([str(rig), str(left), str(small)], "left.png is 640x512 px but .*small.png is 320x256 px"),
        ([str(_rig_file(measured, tmp_path / "rig1280.json", [1280, 1024])), str(left), str(left)],
         "calibrated at 1280x1024"),
    ]
    for args, message in cases:
        with pytest.raises(images.ImageFileError, match=message):
            reconstruct.measure_neutral(*args, tmp_path / "out")
        assert main(["reconstruct", *args, "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()  # nothing half-written
    with pytest.raises(reconstruct.MeasurementError, match="neutral.h5: not a readable neutral file"):
        read_neutral(tmp_path)


@pytest.mark.slow
def test_the_measurement_issue_targets_at_1280x1024():
    """The measurement issue's accuracy targets on its own terms: 1280 x 1024, 1 grey level of noise, the true rig
    (calibration error kept out), grid step 8 px, 21 px subsets (the figures: python bench/reconstruct.py and
    python bench/track.py)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from _session import one_take

    from facemodes.capture import expressions
    from facemodes.measure import track

    shape = face.actor_shape(1)
    images, rig, R, t = one_take((1280, 1024))
    rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=8, radius=10)
    dist, _ = accuracy.distance_to_surface(rec.points[rec.valid], R, t, shape)
    visible = accuracy.visible_skin(rig, R, t, shape, rec.pixels_left)
    # Neutral: RMS over every valid point, and over the inner skin. The first is above the 0.02 mm target since the
    # rectified images keep the cameras' focal length (OpenCV's alpha=0 had zoomed this pair in a little; the
    # figures before and after: docs/benchmarks.md).
    assert np.sqrt(np.mean(dist**2)) <= 0.022
    _, pf = accuracy.distance_to_surface(rec.points[rec.valid], R, t, shape)
    v, ax = face.outline_scale(pf[:, 1], shape)
    inner = (face.regions(pf[:, 0], pf[:, 1], shape) == face.REGIONS["skin"]) & (np.hypot(pf[:, 0] / ax, v) < 0.9)
    assert np.sqrt(np.mean(dist[inner] ** 2)) <= 0.015
    assert rec.valid[visible].mean() >= 0.9  # of the skin both cameras see
    result = track.track(rig, rec, images["neutral_left"], images["take_left"], images["take_right"], radius=10)
    assert result.valid.sum() >= 0.95 * rec.valid.sum()
    pf = (result.vertices[result.valid] - t) @ R
    truth = expressions.displacement(pf, "smile", shape, actor_seed=1, take=0) @ R.T
    error = np.linalg.norm(result.displacement[result.valid] - truth, axis=1)
    assert np.sqrt(np.mean(error**2)) <= 0.02 and error.max() <= 0.2


def _speckle(shape, seed=0):
    """A speckle image like the phantom's (blobs about 4.5 px, 1 grey level of noise)."""
    rng = np.random.default_rng(seed)
    field = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), 1.8)
    return 255 * (0.5 + 0.38 * np.tanh(1.5 * field / field.std())) + rng.standard_normal(shape)


def test_a_subset_across_a_thin_untextured_slit_is_masked_and_plain_speckle_is_not():
    image = _speckle((200, 300))
    image[99:103, 40:260] = 20 + np.random.default_rng(1).standard_normal((4, 220))  # a 4 px dark slit, no texture
    untextured = validity.untextured_lines(image)
    radius = 8
    on = np.column_stack([np.arange(60, 241, 8), np.full(23, 101)])
    off = np.column_stack([np.arange(60, 241, 8), np.full(23, 101 + radius + 6)])
    assert validity.across_opening(untextured, on, radius).all()
    assert not validity.across_opening(untextured, off, radius).any()
    # On speckle alone (its flat dark and bright cores) almost nothing is masked.
    plain = validity.untextured_lines(_speckle((400, 400), seed=2))
    ys, xs = np.mgrid[20:380:8, 20:380:8]
    masked = validity.across_opening(plain, np.column_stack([xs.ravel(), ys.ravel()]), radius)
    assert masked.mean() < 0.01, masked.mean()
    # A subset a third over a wide untextured region (the outline's background) is masked; at the default area
    # share, not one only a tenth over it.
    edge = _speckle((200, 300), seed=3)
    edge[:, 150:] = 20 + np.random.default_rng(4).standard_normal((200, 150))
    u = validity.untextured_lines(edge)
    assert validity.across_opening(u, np.array([[150 - radius + 5, 100]]), radius).all()  # 6 of 17 columns dark
    assert not validity.across_opening(u, np.array([[150 - radius, 100]]), radius).any()  # 1 of 17 columns


def test_a_match_far_poorer_than_its_neighbours_is_an_outlier_and_a_noisier_camera_is_not():
    grid_shape = (10, 12)
    zncc = np.full(120, 0.998)
    zncc[55] = 0.96
    valid = np.ones(120, bool)
    valid[3] = False
    out = validity.correlation_outliers(zncc, valid, grid_shape)
    assert out[55] and out.sum() == 1
    # Every ZNCC lower (a noisier camera): nothing is an outlier.
    noisy = np.random.default_rng(0).uniform(0.93, 0.96, 120)
    assert not validity.correlation_outliers(noisy, valid, grid_shape).any()
    assert not validity.correlation_outliers(zncc, valid, grid_shape)[~valid].any()


def test_a_displacement_unlike_its_neighbours_fails_the_median_test_and_a_steep_smooth_field_does_not():
    """The normalised median test on smooth motions with matching noise (0.02 px): 15 points moved 0.4 px off a
    bent field of up to 0.5 px per grid step (the real face's worst displacement, 0.33 mm, was 0.28 px of disparity
    off its neighbours) are all found, and almost nothing else; a steep field (3 px per grid step, a jaw's stretch)
    with the same noise loses nothing, and a spike on it is found as on the gentle one."""
    from facemodes.measure import track

    rng = np.random.default_rng(1)
    grid_shape = (40, 50)
    y, x = np.mgrid[:40, :50].astype(float)
    field = lambda a: np.stack([a * x + 0.004 * (y - 20) ** 2, 0.3 * y - 0.005 * x * y, 0.4 * np.sin(x / 8)],
                               -1).reshape(-1, 3)
    noise = lambda: rng.normal(0, 0.02, (len(x.ravel()), 3))
    valid = rng.random(x.size) > 0.05  # some points already masked
    spikes = rng.choice(np.flatnonzero(valid), 15, replace=False)
    offsets = np.zeros((x.size, 3))
    offsets[spikes, rng.integers(0, 3, 15)] = rng.choice([-0.4, 0.4], 15)
    motion = field(0.5) + noise() + offsets
    out = validity.displacement_outliers(motion, valid, grid_shape)
    assert out[spikes].all()
    assert out.sum() - 15 < 0.01 * valid.sum(), out.sum()
    assert not out[~valid].any()
    steep = field(3.0) + noise()
    assert not validity.displacement_outliers(steep, valid, grid_shape).any()
    assert validity.displacement_outliers(steep + offsets, valid, grid_shape)[spikes].all()
    # A point with fewer than three valid neighbours in its 3 x 3 is judged by its 5 x 5 (the realistic camera's
    # worst take point, 3 mm off, had fewer); one with fewer there too is not judged.
    sparse = valid & (x.ravel() % 2 == 0) & (y.ravel() % 2 == 0)  # no valid point among any one's 8 nearest
    lone = rng.choice(np.flatnonzero(sparse), 15, replace=False)
    offsets = np.zeros((x.size, 3))
    offsets[lone, rng.integers(0, 3, 15)] = rng.choice([-0.4, 0.4], 15)
    out = validity.displacement_outliers(field(0.5) + noise() + offsets, sparse, grid_shape)
    assert out[lone].all()
    assert out.sum() - 15 < 0.02 * sparse.sum(), out.sum()
    alone = np.zeros(x.size, bool)
    alone[[0, 1]] = True
    spiked = motion.copy()
    spiked[0] += 5.0
    assert not validity.displacement_outliers(spiked, alone, grid_shape).any()


def test_the_compiled_median_test_judges_and_masks_the_same_points_as_numpys():
    """measure.compiled.plane_test (the live reader's) against validity._plane_test: on a bent field with noise,
    spikes and masked points, on an even grid and on a thinned one's uneven rows and columns, both neighbourhoods:
    the same points judged and the same outliers."""
    from facemodes.measure import compiled

    if not compiled.available():
        pytest.skip("numba is not installed (the live extra)")
    rng = np.random.default_rng(3)
    grid_shape = (30, 40)
    y, x = np.mgrid[:30, :40].astype(float)
    motion = np.stack([0.5 * x + 0.004 * (y - 15) ** 2, 0.3 * y - 0.005 * x * y, 0.4 * np.sin(x / 8)], -1)
    motion = motion.reshape(-1, 3) + rng.normal(0, 0.05, (x.size, 3))
    motion[rng.choice(x.size, 30, replace=False), rng.integers(0, 3, 30)] += rng.choice([-0.5, 0.5], 30)
    valid = rng.random(x.size) > 0.3
    thinned_lines = lambda n, stride: np.unique(np.floor(np.arange(n) * stride).astype(int))
    uneven = (thinned_lines(30, 1.95), thinned_lines(40, 1.3))  # a thinned grid's rows and columns
    for lines in (None, uneven):
        for half in (1, 2):
            outlier, judged = validity._plane_test(motion, valid, grid_shape, half, 2.0, 0.1, lines)
            fast_outlier, fast_judged = compiled.plane_test(motion, valid, grid_shape, half, 2.0, 0.1, lines)
            assert np.array_equal(fast_judged, judged) and np.array_equal(fast_outlier, outlier), (half, lines)
            assert 10 <= outlier.sum() and judged.sum() > 0.6 * valid.sum()
    assert np.array_equal(validity.displacement_outliers(motion, valid, grid_shape, lines=uneven),
                          validity.displacement_outliers(motion, valid, grid_shape, lines=uneven,
                                                         plane_test=compiled.plane_test))


@pytest.mark.slow  # about 20 s: a calibration and a real-face neutral
def test_the_real_face_at_the_workflows_size_with_its_calibrated_rig():
    """What make demo measures, against the real face's truth: the demo's rig (seed 0) at 640 x 512, calibrated
    from the session's 15 ChArUco views as the calibrate rule does it, grid step 4 px and 17 px subsets (the
    workflow's). The skin both cameras see within 60 degrees of its normal is covered (the rest, seen more
    obliquely, is what a pair loses: most of the lost points); the shape after the rigid fit that takes out the
    calibrated frame's error, and a smile's displacement, are within the figures docs/benchmarks.md states for the
    20 rigs (python bench/rigs.py), and the surface error is a small fraction of a pixel of disparity."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from _session import session

    from facemodes.measure import track

    images, rig, R, t, truth = session((640, 512), ("smile",), face_model="ict", boards=15)
    shape = truth["shape"]
    rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=4, radius=8)
    visible = accuracy.visible_skin(rig, R, t, shape, rec.pixels_left)
    square = accuracy.view_angles(rig, R, t, shape, rec.pixels_left) <= 60.0
    assert rec.valid[visible].mean() >= 0.78  # 83.0 % measured
    assert rec.valid[visible & square].mean() >= 0.9  # 94.1 %
    lost = visible & ~rec.valid
    assert (~square[lost]).mean() > 0.5  # 76 % of the lost skin is seen beyond 60 degrees
    aligned, angle, _ = accuracy.aligned_distance(rec.points[rec.valid], R, t, shape)
    rms = np.sqrt(np.mean(aligned**2))
    assert rms <= 0.1 and angle < 0.2, (rms, angle)  # 0.080 mm, the frame off by 0.046 degrees
    baseline = np.linalg.norm(np.asarray(rig.R).T @ np.asarray(rig.T))
    depth_per_px = t[2] ** 2 / (np.asarray(rig.left.K)[0, 0] * baseline)  # mm per px of disparity
    assert rms / depth_per_px <= 0.05, rms / depth_per_px  # 0.036 px
    result = track.track(rig, rec, images["neutral_left"], images["smile_left"], images["smile_right"], radius=8)
    ok = result.valid
    assert ok.sum() > 0.85 * rec.valid.sum()  # 88.4 %
    error = np.linalg.norm(result.displacement[ok] - truth["fields"]["smile"](result.vertices[ok]), axis=1)
    assert np.sqrt(np.mean(error**2)) <= 0.09 and error.max() <= 0.8, (np.sqrt(np.mean(error**2)), error.max())


@pytest.mark.slow
def test_the_real_face_targets_at_1280x1024():
    """The phantom issue's targets on the real face: 1280 x 1024, the true rig, grid step 8 px, the schema's subset
    radius (8 px): the neutral within 0.03 mm RMS of the true mesh over at least 85 % of the skin both cameras see,
    with no valid point looking through an opening (the lips' slit), and takes tracked within 0.03 mm RMS with none
    above 0.3 mm: smile, and the two that missed it before the texture was averaged over each pixel's area
    (surprise, disgust; the figures: python bench/reconstruct.py, python bench/track.py)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from _session import session

    from facemodes.measure import track

    names = ("smile", "surprise", "disgust")
    images, rig, R, t, truth = session((1280, 1024), names, face_model="ict")
    shape = truth["shape"]
    rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=8, radius=8)
    dist, pf = accuracy.distance_to_surface(rec.points[rec.valid], R, t, shape)
    visible = accuracy.visible_skin(rig, R, t, shape, rec.pixels_left)
    assert rec.valid[visible].mean() >= 0.85
    assert np.sqrt(np.mean(dist**2)) <= 0.03
    assert np.sqrt(np.mean(dist[shape.border_distance(pf) > 5.0] ** 2)) <= 0.03
    angle = accuracy.view_angles(rig, R, t, shape, rec.pixels_left)
    assert not np.isnan(angle[rec.valid]).any()  # every valid point's ray meets the true surface
    for name in names:
        result = track.track(rig, rec, images["neutral_left"], images[f"{name}_left"], images[f"{name}_right"],
                             radius=8)
        ok = result.valid
        # Surprise and disgust track 77 and 87 % of the neutral's points: the opened mouth, the stretched lips.
        assert ok.sum() > (0.85 if name == "smile" else 0.7) * rec.valid.sum(), name
        error = np.linalg.norm(result.displacement[ok] - truth["fields"][name](result.vertices[ok]), axis=1)
        assert np.sqrt(np.mean(error**2)) <= 0.03 and error.max() <= 0.3, (name, np.sqrt(np.mean(error**2)), error.max())


def test_region_growing_measures_what_sgbm_left_unseeded(measured, monkeypatch):
    """SGBM's seed removed over a 60 px wide band across the middle of the face (as steep, foreshortened skin
    leaves it): reliability-guided growth from the valid neighbours measures the band's grid points, as accurately
    against the true surface as the rest; without it they stay unmeasured."""
    shape = face.actor_shape(1)
    rig, R, t = measured.rig, measured.face_R, measured.face_t
    cx = int(np.median(measured.rec.pixels[measured.rec.valid, 0]))
    band = lambda x: np.abs(x - cx) < 30
    seed = reconstruct.sgbm_seed

    def blanked(left_r, right_r, rect, *args, **kwargs):
        d = seed(left_r, right_r, rect, *args, **kwargs)
        d[:, band(np.arange(d.shape[1]))] = np.nan
        return d

    monkeypatch.setattr(reconstruct, "sgbm_seed", blanked)
    grown = reconstruct.reconstruct(rig, measured.neutral_left, measured.neutral_right, step=4, radius=8)
    plain = reconstruct.reconstruct(rig, measured.neutral_left, measured.neutral_right, step=4, radius=8, grow=False)
    visible = accuracy.visible_skin(rig, R, t, shape, grown.pixels_left)
    inside = visible & band(grown.pixels[:, 0])
    assert inside.sum() > 300
    assert not plain.valid[inside].any()
    assert grown.valid[inside].mean() > 0.9, grown.valid[inside].mean()
    dist = lambda rec, sel: accuracy.distance_to_surface(rec.points[sel], R, t, shape)[0]
    rms = lambda d: np.sqrt(np.mean(d**2))
    in_band, rest = dist(grown, grown.valid & inside), dist(grown, grown.valid & visible & ~inside)
    assert rms(in_band) < 1.2 * rms(rest), (rms(in_band), rms(rest))
    assert np.abs(in_band).max() < 0.4


@pytest.mark.parametrize("tilt_deg", [0.0, 60.0, 75.0])
def test_the_surface_uncertainty_is_the_row_uncertainty_along_the_true_normal(measured, tilt_deg):
    """Planes 600 mm away, facing the rig and turned 60 and 75 degrees about the vertical: the uncertainty the test
    judges (validity.surface_uncertainty, from the measured grid neighbours) is the row uncertainty times how
    far a pixel of disparity moves the point along the plane's true normal, which the steep planes make small."""
    rect = reconstruct.rectification(measured.rig)
    P1, P2 = rect.P1, rect.P2
    ys, xs = np.mgrid[200:300:4, 280:360:4]
    pixels = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    a = np.radians(tilt_deg)
    n_rect = np.array([np.sin(a), 0.0, -np.cos(a)])  # the plane's normal, rectified left frame
    rays = np.column_stack([(pixels - P1[:2, 2]) / P1[0, 0], np.ones(len(pixels))])
    X = rays * ((n_rect @ [0, 0, 600.0]) / (rays @ n_rect))[:, None]
    Y = np.column_stack([X, np.ones(len(X))]) @ P2.T
    matched = Y[:, :2] / Y[:, 2:]
    sigma = validity.surface_uncertainty(rect, pixels, matched, np.full(len(pixels), 0.01),
                                            np.ones(len(pixels), bool), xs.shape)
    n_left = n_rect @ rect.R1  # the same normal in the left camera's frame
    move = reconstruct.triangulate(rect, pixels, matched - [1.0, 0.0]) - reconstruct.triangulate(rect, pixels, matched)
    expected = 0.01 * np.abs(move @ n_left)
    assert np.allclose(sigma, expected, rtol=1e-3), (sigma[:3], expected[:3])
    along_ray = 0.01 * np.linalg.norm(move, axis=1)
    assert np.allclose(sigma / along_ray, np.abs(rays / np.linalg.norm(rays, axis=1, keepdims=True) @ n_rect),
                       atol=0.01)


def _parallel_rig(f=400.0, baseline=30.0, size=(240, 160)):
    """A parallel rig (no distortion, no rotation): focal length f px, baseline mm."""
    w, h = size
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    return Rig(size, Camera(K, np.zeros(5)), Camera(K, np.zeros(5)), np.eye(3), [-baseline, 0.0, 0.0])


def _plane_pair(shift_px: float, edge=(40.0, 170.0), size=(240, 160), seed=5):
    """A speckled fronto-parallel plane over a flat, untextured background (1 grey level of noise): the image whose
    pixel x shows the plane's texture at x + shift_px, where that falls inside the plane's columns `edge`."""
    w, h = size
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(rng.standard_normal((h, w + 80)).astype(np.float32), (0, 0), 1.8)
    texture = 255 * (0.5 + 0.38 * np.tanh(1.5 * texture / texture.std()))
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    u = xs + np.float32(shift_px)
    image = cv2.remap(texture, u + 40, ys, cv2.INTER_CUBIC)
    cover = np.clip(np.minimum(u + 0.5, edge[1]) - np.maximum(u - 0.5, edge[0]), 0, 1)  # the pixel's share of plane
    image = cover * image + (1 - cover) * 40.0
    noise = np.random.default_rng([seed, int(round(100 * (shift_px + 100)))]).standard_normal((h, w))
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def test_points_at_the_skins_edge_are_measured_with_subsets_moved_onto_it():
    """A parallel rig (f 400 px, baseline 30 mm) and a speckled plane 588 mm away (20.4 px of disparity) whose columns
    end at a flat background: grid points 2 px inside its edge, whose centred subsets reach past it, are measured
    with subsets moved onto the plane, about as accurately (in px of disparity) as the centred subsets a few px
    further in, and within 3 times the interior's error; without moving them none is; no point on the background
    is. A take moving the plane 2.3 px along x tracks them with their moved subsets, as accurately."""
    from facemodes.measure import track

    f, baseline, d = 400.0, 30.0, 20.4
    rig = _parallel_rig(f, baseline)
    left, right = _plane_pair(0.0), _plane_pair(d)
    kwargs = dict(step=4, radius=8, near_mm=400.0, far_mm=900.0)
    # Truncated subsets (on by default) off, so that the moved ones are seen alone.
    rec = reconstruct.reconstruct(rig, left, right, shift=True, truncate=False, **kwargs)
    plain = reconstruct.reconstruct(rig, left, right, truncate=False, **kwargs)  # moved subsets: off by default
    x = rec.pixels[:, 0]
    from_edge = np.minimum(x - 40.0, 169.0 - x)  # px inside the plane's columns (negative: the background)
    # (Inside, a few points whose subsets a flat speckle core made fail are moved too.)
    moved_any = rec.valid & np.any(rec.subset_centres() != rec.pixels, axis=1)
    moved = moved_any & (from_edge < 8)
    assert moved.sum() >= 20
    assert not plain.valid[moved_any].any()  # their centred subsets reach past the edge
    assert not rec.valid[from_edge < 0].any()  # nothing invented on the background
    near = rec.valid & ~moved_any & (from_edge < 8)  # centred subsets next to the edge
    interior = rec.valid & (from_edge >= 12)
    depth = f * baseline / d
    px = depth**2 / (f * baseline)  # mm per px of disparity
    rms = lambda e: np.sqrt(np.mean(e**2))
    error = lambda sel: (rec.points[sel, 2] - depth) / px
    assert rms(error(moved)) < 1.2 * rms(error(near)), (rms(error(moved)), rms(error(near)))
    assert rms(error(moved)) < 3 * rms(error(interior)) and np.abs(error(moved)).max() < 0.15
    # Tracking uses each point's own subset: the plane moved 2.3 px to the right (2.3 Z / f mm along x).
    s = 2.3
    result = track.track(rig, rec, left, _plane_pair(-s), _plane_pair(d - s), radius=8)
    assert result.valid[moved].mean() >= 0.4  # the take's drift test (two extrapolated warps) masks some: 57 % tracked
    assert not result.inconsistent[moved].any()  # the median test takes the points' motion, not their subsets'
    truth = np.array([s * depth / f, 0.0, 0.0])
    tracked = lambda sel: np.linalg.norm(result.displacement[sel & result.valid] - truth, axis=1) / px
    assert rms(tracked(moved)) < 1.2 * rms(tracked(near)), (rms(tracked(moved)), rms(tracked(near)))
    assert rms(tracked(moved)) < 3 * rms(tracked(interior)), (rms(tracked(moved)), rms(tracked(interior)))


def test_points_at_the_skins_edge_are_measured_with_subsets_truncated_to_it():
    """The same plane over a flat background, 21 px subsets: grid points 3 px inside its edge, whose centred
    subsets reach past it,
    are measured (by default) with their subsets truncated to the plane, within 3 times the interior's error in
    px of disparity; without truncation none is; no point on the background or within SKIN_MARGIN_PX of it is. A
    take moving the plane 2.3 px along x tracks them with the same truncated subsets, within 3 times the
    interior's error."""
    from facemodes.measure import track

    f, baseline, d = 400.0, 30.0, 20.4
    rig = _parallel_rig(f, baseline)
    edge_px = (41.0, 170.0)  # so that grid points (x = 12 + 4 k) lie 3 px inside its left edge
    left, right = _plane_pair(0.0, edge_px), _plane_pair(d, edge_px)
    kwargs = dict(step=4, radius=10, near_mm=400.0, far_mm=900.0)
    rec = reconstruct.reconstruct(rig, left, right, **kwargs)
    whole = reconstruct.reconstruct(rig, left, right, truncate=False, **kwargs)
    x = rec.pixels[:, 0]
    from_edge = np.minimum(x - 41.0, 169.0 - x)  # px inside the plane's columns (negative: the background)
    truncated = rec.valid & rec.truncated
    edge = truncated & (from_edge < 8)
    assert edge.sum() >= 20 and not whole.valid[edge].any()
    assert not rec.valid[from_edge < validity.SKIN_MARGIN_PX - 1].any()  # the margin keeps the outline out
    depth = f * baseline / d
    px = depth**2 / (f * baseline)  # mm per px of disparity
    rms = lambda e: np.sqrt(np.mean(e**2))
    interior = rec.valid & (from_edge >= 12)
    error = lambda sel: (rec.points[sel, 2] - depth) / px
    assert rms(error(edge)) < 3 * rms(error(interior)) and np.abs(error(edge)).max() < 0.15, \
        (rms(error(edge)), rms(error(interior)))
    # The interior is as without truncation.
    assert np.array_equal(rec.valid & (from_edge >= 12), whole.valid & (from_edge >= 12))
    s = 2.3
    result = track.track(rig, rec, left, _plane_pair(-s, edge_px), _plane_pair(d - s, edge_px), radius=10)
    assert result.valid[edge].mean() >= 0.8, result.valid[edge].mean()
    truth = np.array([s * depth / f, 0.0, 0.0])
    tracked = lambda sel: np.linalg.norm(result.displacement[sel & result.valid] - truth, axis=1) / px
    assert rms(tracked(edge)) < 3 * rms(tracked(interior)), (rms(tracked(edge)), rms(tracked(interior)))


def test_a_truncated_subset_keeps_the_skin_connected_to_its_point():
    """skin_subsets: the pixels of a subset on its point's side of a thin untextured slit and outside a wide
    untextured region grown by SKIN_MARGIN_PX, with a speckle's small flat core kept; nothing where the point
    itself is not skin."""
    untextured = np.zeros((60, 60), bool)
    untextured[30, :] = True  # a slit, one px wide, along row 30
    untextured[:, 45:] = True  # a wide region from column 45 on
    untextured[24, 20] = True  # a flat core inside the skin
    skin, off = validity.skin_pixels(untextured)
    masks = validity.skin_subsets(skin, off, np.array([[20, 26], [38, 26], [20, 30]]), radius=6)
    window = lambda i: masks[i].reshape(13, 13)
    rows = np.arange(20, 33)[:, None]
    cols = np.arange(14, 27)[None, :]
    assert np.array_equal(window(0), np.broadcast_to(rows < 30, (13, 13)))  # above the slit, the core included
    cols = np.arange(32, 45)[None, :]
    assert np.array_equal(window(1), (rows < 30) & (cols < 45 - validity.SKIN_MARGIN_PX))
    assert not window(2).any()  # a point in the slit


@pytest.mark.slow
def test_the_real_face_targets_at_1280x1024_with_a_calibrated_rig():
    """The phantom issue's targets with the rig calibrated (OpenCV) from the session's 15 ChArUco views, as the
    workflow's calibrate rule has it: coverage and the smile's displacement as with the true rig; the surface within
    0.03 mm RMS once the rigid motion that best fits it to the true mesh is removed. In the calibrated frame itself
    it is about 0.07 mm: that frame is turned by about 0.04 degrees from the true one (docs/benchmarks.md), which
    moves the sides of a face by tens of micrometres and which no subset match can see."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    from _session import session

    from facemodes.measure import track

    images, rig, R, t, truth = session((1280, 1024), ("smile",), face_model="ict", boards=15)
    shape = truth["shape"]
    rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=8, radius=8)
    visible = accuracy.visible_skin(rig, R, t, shape, rec.pixels_left)
    assert rec.valid[visible].mean() >= 0.85
    aligned, angle, _ = accuracy.aligned_distance(rec.points[rec.valid], R, t, shape)
    assert np.sqrt(np.mean(aligned**2)) <= 0.03 and angle < 0.1, (np.sqrt(np.mean(aligned**2)), angle)
    result = track.track(rig, rec, images["neutral_left"], images["smile_left"], images["smile_right"], radius=8)
    ok = result.valid
    error = np.linalg.norm(result.displacement[ok] - truth["fields"]["smile"](result.vertices[ok]), axis=1)
    assert np.sqrt(np.mean(error**2)) <= 0.03 and error.max() <= 0.3, (np.sqrt(np.mean(error**2)), error.max())


def test_the_wide_untextured_regions_are_scipys_binary_opening():
    """validity.wide_untextured opens with OpenCV (fast): the same pixels as scipy's binary_opening, at the image's
    border too, on masks from sparse to dense."""
    import scipy.ndimage as ndi

    from facemodes.measure.validity import wide_untextured

    rng = np.random.default_rng(0)
    for share in (0.2, 0.5, 0.8):
        mask = ndi.binary_dilation(rng.random((61, 83)) < share)
        opened = wide_untextured(mask)
        assert opened.any() and not opened.all()
        assert np.array_equal(opened, ndi.binary_opening(mask, np.ones((5, 5), bool)))


def test_the_validity_tests_median_is_numpys_nanmedian():
    """validity.nanmedian_last: numpy's nanmedian over the last axis, the same values (NaN where a row has none)."""
    import warnings

    rng = np.random.default_rng(3)
    for shape in [(400, 3, 8), (300, 25), (5, 24), (6, 1)]:
        a = rng.normal(size=shape)
        a[rng.random(shape) < 0.4] = np.nan
        a[0] = np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # (numpy's, of the all-NaN row)
            expected = np.nanmedian(a, axis=-1)
        assert np.array_equal(validity.nanmedian_last(a), expected, equal_nan=True)


def test_the_median_test_on_an_unevenly_spaced_grid_fits_where_its_rows_and_columns_are():
    """displacement_outliers with `lines` (a grid thinned at a fractional stride): a steep smooth field on rows and
    columns 1 and 2 steps apart passes, and a spike in it fails, where the planes fitted by grid index alone
    flag the smooth field; on evenly spaced lines it is the plain test."""
    rng = np.random.default_rng(1)
    rows = np.unique(np.floor(np.arange(0, 48, 1.6)).astype(int))
    cols = np.unique(np.floor(np.arange(0, 64, 1.6)).astype(int))
    Y, X = np.meshgrid(rows, cols, indexing="ij")
    field = np.stack([0.8 * X + 0.2 * Y, -0.4 * X + 1.0 * Y], -1).reshape(-1, 2)
    field += rng.normal(size=field.shape) * 0.02
    valid, shape = np.ones(len(field), bool), X.shape
    assert validity.displacement_outliers(field, valid, shape).sum() > 20
    assert not validity.displacement_outliers(field, valid, shape, lines=(rows, cols)).any()
    spiked = field.copy()
    spiked[200] += 2.0
    assert np.flatnonzero(validity.displacement_outliers(spiked, valid, shape, lines=(rows, cols))).tolist() == [200]
    noise = rng.normal(size=(30 * 40, 2)) * 0.02
    noise[rng.choice(len(noise), 12, replace=False)] += 3.0
    some = rng.random(len(noise)) > 0.15
    plain = validity.displacement_outliers(noise, some, (30, 40))
    assert plain.sum() >= 10
    assert np.array_equal(validity.displacement_outliers(noise, some, (30, 40), lines=(np.arange(30), np.arange(40))),
                          plain)
