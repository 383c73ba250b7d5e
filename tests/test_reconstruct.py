"""The measured neutral and a tracked take against the phantom's truth (work in progress: the 0.02 mm targets are
not met yet; these tests guard what is reached, at 640 x 512)."""

import cv2
import h5py
import numpy as np
import pytest

from facemodes import face, phantom, reconstruct


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("neutral")
    phantom.write_dataset(out, seed=0, actors=1, takes=1, image_size=(640, 512), n_boards=3, chessboard=False,
                          expression_names=("smile",))
    return out


def test_icgn_refines_the_sgbm_seed_on_skin(session):
    shape = face.actor_shape(1)
    with h5py.File(session / "truth.h5") as f:
        rig = phantom.truth_rig(session / "truth.h5")
        left = cv2.imread(str(session / "actors/actor1/neutral/left.png"), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(session / "actors/actor1/neutral/right.png"), cv2.IMREAD_GRAYSCALE)
        rec = reconstruct.reconstruct(rig, left, right, step=4, radius=8)
        dist, pf = phantom.distance_to_surface(rec.points[rec.valid], f["rig/face_R"][()], f["rig/face_t"][()], shape)
        rect = reconstruct.rectification(rig)
        seed = reconstruct.sgbm_seed(reconstruct.rectify(rect, left, "left"), reconstruct.rectify(rect, right, "right"),
                                     rect)
        px = rec.pixels[rec.valid]
        d0 = seed[px[:, 1].astype(int), px[:, 0].astype(int)]
        sgbm_points = reconstruct.triangulate(rect, px, px - np.column_stack([d0, np.zeros(len(d0))]))
        sgbm_dist, _ = phantom.distance_to_surface(sgbm_points, f["rig/face_R"][()], f["rig/face_t"][()], shape)
    skin = (face.regions(pf[:, 0], pf[:, 1], shape) == face.REGIONS["skin"]) & np.isfinite(sgbm_dist)
    rms = np.sqrt(np.mean(dist[skin] ** 2))
    rms_sgbm = np.sqrt(np.mean(sgbm_dist[skin] ** 2))
    assert skin.sum() > 3000
    assert rms < 0.5 * rms_sgbm, (rms, rms_sgbm)
    assert np.median(np.abs(dist[skin])) < 0.06
    # The mesh over the grid uses valid points only and leaves the holes open.
    tris = reconstruct.grid_mesh(rec.valid, rec.grid_shape)
    assert len(tris) > 0 and rec.valid[tris].all()


def test_tracking_a_take_recovers_the_true_displacement(session):
    from facemodes import expressions, track

    shape = face.actor_shape(1)
    read = lambda p: cv2.imread(str(session / p), cv2.IMREAD_GRAYSCALE)
    with h5py.File(session / "truth.h5") as f:
        rig = phantom.truth_rig(session / "truth.h5")
        face_R, face_t = f["rig/face_R"][()], f["rig/face_t"][()]
    neutral_left = read("actors/actor1/neutral/left.png")
    rec = reconstruct.reconstruct(rig, neutral_left, read("actors/actor1/neutral/right.png"), step=8, radius=8)
    result = track.track(rig, rec, neutral_left, read("actors/actor1/smile/take1/left.png"),
                         read("actors/actor1/smile/take1/right.png"), radius=8)
    assert result.valid.sum() > 0.9 * rec.valid.sum()
    assert not result.valid[~rec.valid].any()  # nothing invented where the neutral was not measured
    pf = (result.vertices[result.valid] - face_t) @ face_R
    truth = expressions.displacement(pf, "smile", shape, actor_seed=1, take=0) @ face_R.T
    error = np.linalg.norm(result.displacement[result.valid] - truth, axis=1)
    assert np.linalg.norm(truth, axis=1).max() > 4.0  # a real expression, millimetres
    assert np.sqrt(np.mean(error**2)) < 0.1 and np.median(error) < 0.05, (np.sqrt(np.mean(error**2)), np.median(error))
