"""Calibration accuracy, both backends on the same detected corners: the phantom against its truth, and the real
stereo set. The mrcal backend is measured when mrcal is installed (Debian: mrcal python3-mrcal mrgingham).

    python bench/calibrate.py [--boards 18] [--backend opencv mrcal]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from facemodes.capture import phantom
from facemodes.measure import calibrate
from facemodes.io.truth import truth_rig

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-stereo-chessboard"


def solve(detections, backend):
    t = time.perf_counter()
    rig = calibrate.solve_mrcal(detections) if backend == "mrcal" else calibrate.solve_opencv(detections)
    return rig, time.perf_counter() - t


def extras(rig) -> str:
    """Outliers and projection uncertainty, for mrcal's rigs."""
    if rig.mrcal is None:
        return ""
    m = rig.mrcal
    u = m["projection_uncertainty"]
    return (f"; {m['n_outliers']} of {m['n_corners']} corners rejected as outliers; projection uncertainty at the "
            f"image centre {u['left']['at_distance_px']:.4f} / {u['right']['at_distance_px']:.4f} px (left / right) "
            f"at the boards' distance, {u['left']['at_infinity_px']:.3f} / {u['right']['at_infinity_px']:.3f} px "
            f"at infinity")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--boards", type=int, default=18)
    p.add_argument("--backend", nargs="+", choices=["opencv", "mrcal"], default=["opencv", "mrcal"])
    args = p.parse_args()
    backends = list(args.backend)
    if "mrcal" in backends and calibrate.mrcal_unavailable():
        print(f"mrcal backend skipped: {calibrate.mrcal_unavailable()}")
        backends.remove("mrcal")
    with tempfile.TemporaryDirectory() as tmp:
        phantom.write_dataset(tmp, seed=0, actors=0, n_boards=args.boards, image_size=(1280, 1024), chessboard=False)
        folder = Path(tmp) / "calibration"
        detections = calibrate.detect_views(folder, calibrate.read_board_json(folder / "board.json"))
        truth = truth_rig(Path(tmp) / "truth.h5")
        for backend in backends:
            rig, seconds = solve(detections, backend)
            focal = [100 * abs(np.array(rig.camera(s).K)[i, i] / truth.camera(s).K[i, i] - 1)
                     for s in ("left", "right") for i in (0, 1)]
            baseline = 100 * abs(np.linalg.norm(rig.T) / np.linalg.norm(truth.T) - 1)
            print(f"phantom, {args.boards} ChArUco views at 1280x1024 ({rig.backend}, {seconds:.1f} s): "
                  f"RMS {rig.rms_px:.3f} px, epipolar RMS {rig.epipolar_rms_px:.3f} px, focal error at most "
                  f"{max(focal):.4f} %, baseline error {baseline:.4f} %{extras(rig)}")
    if REAL.is_dir():
        detections = calibrate.detect_views(REAL, calibrate.parse_board("chessboard:9x6:1"))
        for backend in backends:
            rig, seconds = solve(detections, backend)
            used = sum(v["used"] for v in rig.views)
            print(f"real set, 9x6 chessboard, 640x512 ({rig.backend}, {seconds:.1f} s): {used} of "
                  f"{len(rig.views)} pairs used, RMS {rig.rms_px:.3f} px, epipolar RMS "
                  f"{rig.epipolar_rms_px:.3f} px{extras(rig)}")
    else:
        print(f"real set: {REAL} absent")


if __name__ == "__main__":
    main()
