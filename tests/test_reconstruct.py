"""The measured neutral against the phantom's true surface (work in progress: the 0.02 mm target is not met yet)."""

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


def true_rig(f):
    return {"image_size": list(f["rig/image_size"][()]),
            "left": {"K": f["rig/left/K"][()], "dist": f["rig/left/dist"][()]},
            "right": {"K": f["rig/right/K"][()], "dist": f["rig/right/dist"][()]},
            "R": f["rig/R"][()], "T": f["rig/T"][()]}


def distance_to_truth(points, f, shape):
    """Signed distance (mm) of measured points to the true surface, and their face-frame coordinates."""
    pf = (points - f["rig/face_t"][()]) @ f["rig/face_R"][()]
    eps = 1e-3
    h = face.height(pf[:, 0], pf[:, 1], shape)
    gx = (face.height(pf[:, 0] + eps, pf[:, 1], shape) - face.height(pf[:, 0] - eps, pf[:, 1], shape)) / (2 * eps)
    gy = (face.height(pf[:, 0], pf[:, 1] + eps, shape) - face.height(pf[:, 0], pf[:, 1] - eps, shape)) / (2 * eps)
    return (pf[:, 2] - h) / np.sqrt(1 + gx**2 + gy**2), pf


def test_icgn_refines_the_sgbm_seed_on_skin(session):
    shape = face.actor_shape(1)
    with h5py.File(session / "truth.h5") as f:
        rig = true_rig(f)
        left = cv2.imread(str(session / "actors/actor1/neutral/left.png"), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(session / "actors/actor1/neutral/right.png"), cv2.IMREAD_GRAYSCALE)
        rec = reconstruct.reconstruct(rig, left, right, step=4, radius=8)
        dist, pf = distance_to_truth(rec.points[rec.valid], f, shape)
        rect = reconstruct.rectification(rig)
        seed = reconstruct.sgbm_seed(reconstruct.rectify(rect, left, "left"), reconstruct.rectify(rect, right, "right"),
                                     rect)
        px = rec.pixels[rec.valid]
        d0 = seed[px[:, 1].astype(int), px[:, 0].astype(int)]
        sgbm_points = reconstruct.triangulate(rect, px, px - np.column_stack([d0, np.zeros(len(d0))]))
        sgbm_dist, _ = distance_to_truth(sgbm_points, f, shape)
    skin = (face.regions(pf[:, 0], pf[:, 1], shape) == face.REGIONS["skin"]) & np.isfinite(sgbm_dist)
    rms = np.sqrt(np.mean(dist[skin] ** 2))
    rms_sgbm = np.sqrt(np.mean(sgbm_dist[skin] ** 2))
    assert skin.sum() > 3000
    assert rms < 0.5 * rms_sgbm, (rms, rms_sgbm)
    assert np.median(np.abs(dist[skin])) < 0.06
    # The mesh over the grid uses valid points only and leaves the holes open.
    tris = reconstruct.grid_mesh(rec.valid, rec.grid_shape)
    assert len(tris) > 0 and rec.valid[tris].all()
