"""Rig calibration (OpenCV path) against the phantom's truth and on a real stereo set; bad input."""

import json
import shutil
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from facemodes import calibrate, phantom
from facemodes.cli import main

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-stereo-chessboard"


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibration")
    phantom.write_dataset(out, seed=0, actors=0, n_boards=18, chessboard=False)  # 1280 x 1024, 1 grey level
    return out


def test_phantom_rig_is_recovered(session, tmp_path):
    assert main(["calibrate", str(session / "calibration"), "--out", str(tmp_path / "rig.json")]) == 0
    rig = calibrate.read_rig(tmp_path / "rig.json")
    assert rig["rms_px"] <= 0.05
    assert all(v["used"] for v in rig["views"]) and len(rig["views"]) == 18
    assert rig["epipolar_rms_px"] < 0.2
    with h5py.File(session / "truth.h5") as f:
        for side in ("left", "right"):
            K, K_true = np.array(rig[side]["K"]), f[f"rig/{side}/K"][()]
            assert abs(K[0, 0] / K_true[0, 0] - 1) < 5e-4 and abs(K[1, 1] / K_true[1, 1] - 1) < 5e-4
        baseline, true_baseline = np.linalg.norm(rig["T"]), np.linalg.norm(f["rig/T"][()])
        assert abs(baseline / true_baseline - 1) < 5e-4
        assert np.degrees(np.arccos((np.trace(np.array(rig["R"]).T @ f["rig/R"][()]) - 1) / 2)) < 0.02


@pytest.mark.skipif(not REAL.is_dir(), reason="the real stereo set (../shared/data) is not in this clone")
def test_real_stereo_chessboard_calibrates_with_every_pair():
    rig = calibrate.calibrate_opencv(REAL, calibrate.parse_board("chessboard:9x6:1"))
    assert len(rig["views"]) == 25 and all(v["used"] for v in rig["views"])
    assert rig["rms_px"] < 0.5 and rig["epipolar_rms_px"] < 0.5
    assert rig["image_size"] == [640, 512]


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
    with pytest.raises(calibrate.CalibrationError, match="expected charuco"):
        calibrate.parse_board("charuco:9x7")


def test_a_view_without_the_board_is_reported_not_dropped_silently(session, tmp_path):
    folder = copy_calibration(session, tmp_path / "e", n=6)
    cv2.imwrite(str(folder / "left" / "05.png"), np.full((1024, 1280), 90, np.uint8))
    rig = calibrate.calibrate_opencv(folder, calibrate.read_board_json(folder / "board.json"))
    view = next(v for v in rig["views"] if v["name"] == "05")
    assert not view["used"] and "not found in the left image" in view["reason"]
    assert sum(v["used"] for v in rig["views"]) == 5
    json.dumps(rig)  # the rig file is plain JSON
