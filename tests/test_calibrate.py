"""Rig calibration (OpenCV and mrcal backends) against the phantom's truth and on a real stereo set; bad input."""

import copy
import json
import shutil
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from facemodes.io.rig import Camera, Rig, RigFileError, read_rig
from facemodes.capture import phantom
from facemodes.measure import calibrate, mrcal_backend, reconstruct
from facemodes.cli import main
from facemodes.io.truth import truth_rig

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-stereo-chessboard"
MRCAL_MISSING = calibrate.mrcal_unavailable()
needs_mrcal = pytest.mark.skipif(MRCAL_MISSING is not None, reason=f"mrcal backend unavailable: {MRCAL_MISSING}")
BACKENDS = ["opencv", pytest.param("mrcal", marks=needs_mrcal)]


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibration")
    phantom.write_dataset(out, seed=0, actors=0, n_boards=18, image_size=(1280, 1024), chessboard=False)  # 1 grey level
    return out


@pytest.fixture(scope="module")
def phantom_detections(session):
    folder = session / "calibration"
    return calibrate.detect_views(folder, calibrate.read_board_json(folder / "board.json"))


def check_against_truth(rig, truth_path):
    truth = truth_rig(truth_path)
    for side in ("left", "right"):
        K, K_true = np.array(rig.camera(side).K), truth.camera(side).K
        assert abs(K[0, 0] / K_true[0, 0] - 1) < 5e-4 and abs(K[1, 1] / K_true[1, 1] - 1) < 5e-4
    baseline, true_baseline = np.linalg.norm(rig.T), np.linalg.norm(truth.T)
    assert abs(baseline / true_baseline - 1) < 5e-4
    assert np.degrees(np.arccos((np.trace(np.array(rig.R).T @ truth.R) - 1) / 2)) < 0.02


def test_the_epipolar_error_is_the_row_error_in_the_measurements_own_rectified_pixels():
    """On a converging rig with lens distortion, corners with 0.1 px of noise per coordinate in each image give
    rows 0.1 sqrt(2) px apart in the rectification the measurement uses (the cameras' own focal length), whatever
    OpenCV's alpha=0 cameras would zoom; exact corners give 0."""
    import cv2

    from facemodes.measure import stereo

    K = np.array([[1200.0, 0, 330], [0, 1200.0, 250], [0, 0, 1]])
    d1, d2 = np.array([-0.06, 0.07, 0.0, 0.0, 0.0]), np.array([-0.05, 0.05, 0.0, 0.0, 0.0])
    R = cv2.Rodrigues(np.array([0.0, np.radians(14.0), 0.0]))[0]
    T = np.array([-130.0, 0.0, 20.0])
    size = (640, 512)
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(-120, 120, 4000), rng.uniform(-100, 100, 4000), rng.uniform(500, 700, 4000)])
    pl = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, d1)[0].reshape(-1, 2)
    pr = cv2.projectPoints(X, cv2.Rodrigues(R)[0], T, K, d2)[0].reshape(-1, 2)
    inside = lambda p: np.all((p > 0) & (p < size), axis=1)
    pl, pr = pl[inside(pl) & inside(pr)], pr[inside(pl) & inside(pr)]
    assert len(pl) > 1000
    assert calibrate.epipolar_error([(None, pl, pr)], K, d1, K, d2, R, T, size) < 1e-4
    noisy = [(None, pl + 0.1 * rng.standard_normal(pl.shape), pr + 0.1 * rng.standard_normal(pr.shape))]
    e = calibrate.epipolar_error(noisy, K, d1, K, d2, R, T, size)
    assert abs(e / (0.1 * np.sqrt(2)) - 1) < 0.1, e
    # The same rows as the measurement's rectified images: its cameras share this focal length and one row.
    rect = stereo.rectification(Rig(size, Camera(K, d1), Camera(K, d2), R, T))
    rows = lambda p, Kk, d, Rk, P: cv2.undistortPoints(p.reshape(-1, 1, 2), Kk, d, R=Rk, P=P).reshape(-1, 2)[:, 1]
    dy = rows(noisy[0][1], K, d1, rect.R1, rect.P1) - rows(noisy[0][2], K, d2, rect.R2, rect.P2[:, :3])
    assert abs(np.sqrt(np.mean(dy**2)) / e - 1) < 0.02


def test_phantom_rig_is_recovered(session, tmp_path):
    assert main(["calibrate", str(session / "calibration"), "--out", str(tmp_path / "rig.json")]) == 0
    rig = read_rig(tmp_path / "rig.json")
    assert rig.backend.startswith("opencv")
    assert rig.rms_px <= 0.05
    assert all(v["used"] for v in rig.views) and len(rig.views) == 18
    assert rig.epipolar_rms_px < 0.05  # in the pixels the measurement rectifies to
    check_against_truth(rig, session / "truth.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.json"]


@needs_mrcal
def test_phantom_rig_is_recovered_by_mrcal(session, tmp_path, capsys):
    out = tmp_path / "rig.json"
    assert main(["calibrate", str(session / "calibration"), "--out", str(out), "--backend", "mrcal"]) == 0
    assert "mrcal: 0 of 1728 corners rejected" in capsys.readouterr().err
    # The models beside the rig file, nothing else (no temporary files left behind).
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.json", "rig.left.cameramodel", "rig.right.cameramodel"]
    rig = read_rig(out)
    assert rig.backend.startswith("mrcal ") and rig.backend.endswith("LENSMODEL_OPENCV8")
    assert rig.rms_px <= 0.05
    assert all(v["used"] and v["n_outliers_left"] == v["n_outliers_right"] == 0 for v in rig.views)
    assert len(rig.views) == 18 and rig.epipolar_rms_px < 0.05
    check_against_truth(rig, session / "truth.h5")
    assert len(rig.left.dist) == len(rig.right.dist) == 8
    m = rig.mrcal
    assert m["lensmodel"] == "LENSMODEL_OPENCV8" and m["n_corners"] == 2 * 18 * 48 and m["n_outliers"] == 0
    assert m["cameramodels"] == {"left": "rig.left.cameramodel", "right": "rig.right.cameramodel"}
    assert set(json.loads(out.read_text())) == set(rig.as_json())  # the models' texts stay out of the rig file
    for side in ("left", "right"):
        text = (tmp_path / m["cameramodels"][side]).read_text()
        assert "'lensmodel':  'LENSMODEL_OPENCV8'" in text and "optimization_inputs" in text
        u = m["projection_uncertainty"][side]
        assert 500 < u["distance"] < 800  # mm: the boards' distance
        assert 0 < u["at_distance_px"] < 0.05 and 0 < u["at_infinity_px"] < 0.2
    # OpenCV takes the 8 coefficients: the rectification of the reconstruction stage works with this rig, and
    # rectifies the true corners onto common rows.
    rect = reconstruct.rectification(rig)
    with h5py.File(session / "truth.h5") as f:
        dy = []
        for name in ("01", "09", "18"):
            rows = [cv2.undistortPoints(f[f"board/calibration/corners_px/{side}/{name}"][()].reshape(-1, 1, 2),
                                        np.array(rig.camera(side).K), np.array(rig.camera(side).dist), R=R, P=P)[:, 0, 1]
                    for side, R, P in (("left", rect.R1, rect.P1), ("right", rect.R2, rect.P2))]
            dy.append(rows[0] - rows[1])
    assert np.sqrt(np.mean(np.concatenate(dy) ** 2)) < 0.05
    mapx, mapy = rect.maps_left
    assert mapx.shape == (1024, 1280) and np.isfinite(mapx).all() and np.isfinite(mapy).all()


@needs_mrcal
def test_mrcal_outliers_are_reported_not_dropped(phantom_detections):
    detections = copy.deepcopy(phantom_detections)
    detections.sets[3][2][:3] += [2.0, -1.5]  # three bad corners in view 04 (left)
    detections.sets[7][3][:] += np.random.default_rng(1).normal(0, 3, detections.sets[7][3].shape)  # 08 (right)
    messages = []
    rig = calibrate.solve_mrcal(detections, log=messages.append)
    views = {v["name"]: v for v in rig.views}
    assert views["04"]["used"] and views["04"]["n_outliers_left"] == 3 and views["04"]["n_outliers_right"] == 0
    assert not views["08"]["used"] and views["08"]["n_outliers_right"] == 48
    assert "rejected all 48 corners of the right image" in views["08"]["reason"]
    assert rig.mrcal["n_outliers"] == 51 and len(rig.views) == 18
    assert any("04" in m and "3 left" in m for m in messages) and any("08 left out" in m for m in messages)
    assert rig.rms_px <= 0.05  # the outliers are out of the solve
    assert all(v.used for v in phantom_detections.views)  # the module's detections are untouched


@pytest.fixture(scope="module")
def real_detections():
    if not REAL.is_dir():
        pytest.skip(f"the real stereo set ({REAL}) is not in this clone")
    return calibrate.detect_views(REAL, calibrate.parse_board("chessboard:9x6:1"))


@pytest.mark.parametrize("backend", BACKENDS)
def test_real_stereo_chessboard_calibrates_with_every_pair(real_detections, backend):
    solve = calibrate.solve_mrcal if backend == "mrcal" else calibrate.solve_opencv
    rig = solve(real_detections)
    assert rig.backend.startswith(backend)
    assert len(rig.views) == 25 and all(v["used"] for v in rig.views)
    assert rig.rms_px < 0.5 and rig.epipolar_rms_px < 0.25
    assert max(max(v["rms_left_px"], v["rms_right_px"]) for v in rig.views) < 1.0
    assert rig.image_size == (640, 512)
    assert all(v.used for v in real_detections.views)  # the solve leaves the detections as they are


def copy_calibration(session, tmp_path, n=4):
    for side in ("left", "right"):
        (tmp_path / side).mkdir(parents=True)
        for i in range(1, n + 1):
            shutil.copy(session / "calibration" / side / f"{i:02d}.png", tmp_path / side / f"{i:02d}.png")
    shutil.copy(session / "calibration" / "board.json", tmp_path / "board.json")
    return tmp_path


def test_bad_input_is_named(session, tmp_path, capsys):
    folder = copy_calibration(session, tmp_path / "a")
    (folder / "right" / "04.png").unlink()
    with pytest.raises(calibrate.CalibrationError, match="without a partner.*04"):
        calibrate.calibrate_opencv(folder, calibrate.read_board_json(folder / "board.json"))
    folder = copy_calibration(session, tmp_path / "b")
    (folder / "left" / "02.png").write_bytes(b"not a png")
    with pytest.raises(calibrate.CalibrationError, match="02.png: missing or not a readable image"):
        calibrate.calibrate_opencv(folder, calibrate.read_board_json(folder / "board.json"))
    folder = copy_calibration(session, tmp_path / "c")
    small = cv2.resize(cv2.imread(str(folder / "right" / "03.png")), (640, 512))
    cv2.imwrite(str(folder / "right" / "03.png"), small)
    with pytest.raises(calibrate.CalibrationError, match="right/03.png: 640x512 px, but .*left/03.png is 1280x1024"):
        calibrate.calibrate_opencv(folder, calibrate.read_board_json(folder / "board.json"))
    folder = copy_calibration(session, tmp_path / "d")
    blank = np.full((1024, 1280), 128, np.uint8)
    for side in ("left", "right"):
        for p in (folder / side).glob("*.png"):
            cv2.imwrite(str(p), blank)
    out = tmp_path / "rig.json"
    assert main(["calibrate", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "found in only 0 image pairs" in err and "board not found in the left image" in err
    assert not out.exists()
    assert main(["calibrate", str(folder), "--out", str(out), "--backend", "auto"]) == 2
    assert "found in only 0 image pairs" in capsys.readouterr().err and not any(tmp_path.glob("rig*"))
    with pytest.raises(calibrate.CalibrationError, match="expected charuco"):
        calibrate.parse_board("charuco:9x7")
    with pytest.raises(calibrate.CalibrationError, match="backend 'colmap': expected one of opencv, mrcal, auto"):
        calibrate.resolve_backend("colmap")
    rig_file = tmp_path / "broken.json"
    rig_file.write_text(json.dumps({"format": "facemodes-rig", "format_version": 1, "image_size": [640, 512],
                                    "left": {"K": np.eye(3).tolist(), "dist": [0.1, 0.2, 0.0]}}))
    with pytest.raises(RigFileError, match=r"broken.json: left.dist is \[0.1, 0.2, 0.0\]; expected"):
        read_rig(rig_file)
    rig_file.write_text("{")
    with pytest.raises(RigFileError, match="broken.json: not a readable rig file"):
        read_rig(rig_file)


def test_without_mrcal_the_mrcal_backend_is_refused_and_auto_falls_back(session, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(calibrate, "mrcal_unavailable", lambda: "mrcal-calibrate-cameras not found (a test)")
    folder = copy_calibration(session, tmp_path / "a", n=5)
    out = tmp_path / "rig.json"
    assert main(["calibrate", str(folder), "--out", str(out), "--backend", "mrcal"]) == 2
    assert "mrcal backend: mrcal-calibrate-cameras not found (a test)" in capsys.readouterr().err
    assert not out.exists()
    assert main(["calibrate", str(folder), "--out", str(out), "--backend", "auto"]) == 0
    assert read_rig(out).backend.startswith("opencv") and not any(tmp_path.glob("*.cameramodel"))


def test_a_failing_mrcal_is_named(phantom_detections, monkeypatch):
    monkeypatch.setattr(mrcal_backend, "unavailable", lambda: None)
    monkeypatch.setattr(mrcal_backend, "_tool", lambda: shutil.which("false"))
    with pytest.raises(calibrate.CalibrationError, match=r"calibration: mrcal backend: mrcal-calibrate-cameras "
                                                         r"failed \(exit 1\)"):
        calibrate.solve_mrcal(phantom_detections)




@pytest.mark.parametrize("backend", BACKENDS)
def test_a_view_without_the_board_is_reported_not_dropped_silently(session, tmp_path, backend):
    folder = copy_calibration(session, tmp_path / "e", n=6)
    cv2.imwrite(str(folder / "left" / "05.png"), np.full((1024, 1280), 90, np.uint8))
    rig = calibrate.calibrate(folder, calibrate.read_board_json(folder / "board.json"), backend=backend)
    assert rig.backend.startswith(backend)
    view = next(v for v in rig.views if v["name"] == "05")
    assert not view["used"] and "not found in the left image" in view["reason"]
    assert sum(v["used"] for v in rig.views) == 5 and len(rig.views) == 6
    json.dumps(rig.as_json())  # the rig file is plain JSON
