"""Calibration accuracy: the phantom against its truth, and the real stereo set.

    python bench/calibrate.py [--boards 18]
"""

import argparse
import tempfile
from pathlib import Path

import h5py
import numpy as np

from facemodes import calibrate, phantom

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-stereo-chessboard"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--boards", type=int, default=18)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        phantom.write_dataset(tmp, seed=0, actors=0, n_boards=args.boards, chessboard=False)
        rig = calibrate.calibrate_opencv(Path(tmp) / "calibration", calibrate.read_board_json(Path(tmp) / "calibration" / "board.json"))
        with h5py.File(Path(tmp) / "truth.h5") as f:
            focal = [100 * abs(np.array(rig[s]["K"])[i, i] / f[f"rig/{s}/K"][()][i, i] - 1)
                     for s in ("left", "right") for i in (0, 1)]
            baseline = 100 * abs(np.linalg.norm(rig["T"]) / np.linalg.norm(f["rig/T"][()]) - 1)
    print(f"phantom, {args.boards} ChArUco views at 1280x1024 ({rig['backend']}): RMS {rig['rms_px']:.3f} px, "
          f"epipolar RMS {rig['epipolar_rms_px']:.3f} px, focal error at most {max(focal):.4f} %, "
          f"baseline error {baseline:.4f} %")
    if REAL.is_dir():
        rig = calibrate.calibrate_opencv(REAL, calibrate.parse_board("chessboard:9x6:1"))
        used = sum(v["used"] for v in rig["views"])
        print(f"real set, 9x6 chessboard, 640x512: {used} of {len(rig['views'])} pairs used, RMS {rig['rms_px']:.3f} px, "
              f"epipolar RMS {rig['epipolar_rms_px']:.3f} px")
    else:
        print(f"real set: {REAL} absent")


if __name__ == "__main__":
    main()
