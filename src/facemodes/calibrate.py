"""Stereo rig calibration from board images (OpenCV path): ChArUco or chessboard corners, per-camera calibration,
stereo calibration; the rig file. Layout of the rig file: docs/rig-file.md.

Convention (as the phantom's truth): a point X of the left camera's frame is R X + T in the right camera's frame;
distortion is OpenCV's k1 k2 p1 p2 k3; units mm (the board's) and px.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .atomic import replacing
from .phantom import Board

RIG_FORMAT = "facemodes-rig"
RIG_VERSION = 1
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".tif", ".tiff"}


class CalibrationError(ValueError):
    """Calibration input that cannot be used; the message names the file and the problem."""


def parse_board(spec: str) -> Board:
    """`charuco:9x7:20:15:DICT_5X5_100` (squares, square and marker size in mm, dictionary) or
    `chessboard:9x6:25` (inner corners, square size in mm)."""
    m = re.fullmatch(r"charuco:(\d+)x(\d+):([\d.]+):([\d.]+):(\w+)", spec)
    if m:
        if not hasattr(cv2.aruco, m.group(5)):
            raise CalibrationError(f"board {spec!r}: OpenCV has no dictionary {m.group(5)}")
        return Board("charuco", int(m.group(1)), int(m.group(2)), float(m.group(3)), float(m.group(4)), m.group(5))
    m = re.fullmatch(r"chessboard:(\d+)x(\d+):([\d.]+)", spec)
    if m:  # inner corners given: a chessboard of n + 1 squares
        return Board("chessboard", int(m.group(1)) + 1, int(m.group(2)) + 1, float(m.group(3)))
    raise CalibrationError(f"board {spec!r}: expected charuco:SXxSY:SQUARE:MARKER:DICT or chessboard:NXxNY:SQUARE")


def read_board_json(path: Path) -> Board:
    try:
        d = json.loads(Path(path).read_text())
        if d["type"] == "charuco":
            return Board("charuco", int(d["squares_x"]), int(d["squares_y"]), float(d["square_mm"]),
                         float(d["marker_mm"]), d["dictionary"])
        if d["type"] == "chessboard":
            return Board("chessboard", int(d["squares_x"]), int(d["squares_y"]), float(d["square_mm"]))
        raise KeyError(f"type {d['type']!r}")
    except (OSError, ValueError, KeyError) as exc:
        raise CalibrationError(f"{path}: not a usable board description ({exc})") from exc


def read_grey(path: Path) -> np.ndarray:
    """An 8-bit grey image from PNG, JPEG or TIFF, 8 or 16 bit (16-bit scaled to its own range)."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise CalibrationError(f"{path}: missing or not a readable image")
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if image.dtype == np.uint16:
        image = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise CalibrationError(f"{path}: {image.dtype} pixels; expected 8 or 16 bit")
    return image


def image_pairs(folder: Path) -> list[tuple[str, Path, Path]]:
    """(name, left, right) for every image name present on both sides; a name on one side only is an error."""
    folder = Path(folder)
    sides = {}
    for side in ("left", "right"):
        d = folder / side
        if not d.is_dir():
            raise CalibrationError(f"{d}: no such folder (expected {folder}/left and {folder}/right)")
        sides[side] = {p.stem: p for p in sorted(d.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES}
    only = sorted(set(sides["left"]) ^ set(sides["right"]))
    if only:
        raise CalibrationError(f"{folder}: images without a partner on the other side: {', '.join(only[:5])}")
    if not sides["left"]:
        raise CalibrationError(f"{folder}: no images in left/ and right/")
    return [(name, sides["left"][name], sides["right"][name]) for name in sorted(sides["left"])]


def detect(image: np.ndarray, board: Board):
    """Board corners in one image: (ids (n,), image points (n, 2), board points (n, 3)), or None."""
    objects = board.corners_mm()
    if board.kind == "charuco":
        corners, ids, _, _ = cv2.aruco.CharucoDetector(board.opencv()).detectBoard(image)
        if ids is None or len(ids) < 6:
            return None
        ids = ids.ravel()
    else:
        size = (board.squares_x - 1, board.squares_y - 1)
        ok, corners = cv2.findChessboardCornersSB(image, size, cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
        if not ok:
            return None
        ids = np.arange(len(objects))
    corners = cv2.cornerSubPix(image, corners.astype(np.float32).reshape(-1, 1, 2), (5, 5), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4))
    return ids, corners.reshape(-1, 2).astype(np.float64), objects[ids]


@dataclass
class View:
    name: str
    used: bool
    reason: str = ""
    n_corners: int = 0
    rms_left_px: float = float("nan")
    rms_right_px: float = float("nan")


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=-1))))


def calibrate_opencv(folder, board: Board, outlier_factor: float = 4.0, log=None) -> dict:
    """Calibrate the rig from `folder`/left and `folder`/right. Views whose board was not found on both sides, or
    whose reprojection error is an outlier (over `outlier_factor` times the median), are reported and left out."""
    say = log or (lambda message: None)
    pairs = image_pairs(folder)
    views, common = [], []
    size = None
    for name, left_path, right_path in pairs:
        left, right = read_grey(left_path), read_grey(right_path)
        if left.shape != right.shape:
            raise CalibrationError(f"{right_path}: {right.shape[1]}x{right.shape[0]} px, but {left_path} is "
                                   f"{left.shape[1]}x{left.shape[0]}")
        if size is None:
            size = left.shape[::-1]
        elif left.shape[::-1] != size:
            raise CalibrationError(f"{left_path}: {left.shape[1]}x{left.shape[0]} px, the first image is {size[0]}x{size[1]}")
        found = detect(left, board), detect(right, board)
        if found[0] is None or found[1] is None:
            side = "left" if found[0] is None else "right"
            views.append(View(name, False, f"board not found in the {side} image"))
            continue
        shared, li, ri = np.intersect1d(found[0][0], found[1][0], return_indices=True)
        if len(shared) < 6:
            views.append(View(name, False, f"only {len(shared)} corners seen by both cameras"))
            continue
        views.append(View(name, True, n_corners=len(shared)))
        common.append((found[0][2][li].astype(np.float32), found[0][1][li].astype(np.float32),
                       found[1][1][ri].astype(np.float32)))
    used = [v for v in views if v.used]
    if len(used) < 3:
        raise CalibrationError(f"{folder}: the board was found in only {len(used)} image pairs; at least 3 are needed"
                               + "".join(f"\n  {v.name}: {v.reason}" for v in views if not v.used))
    flags = cv2.CALIB_FIX_K3  # k3 trades off against k1, k2 at these fields of view; mrcal has richer models

    def solve(sets):
        obj = [s[0] for s in sets]
        rms_l, K1, d1, _, _ = cv2.calibrateCamera(obj, [s[1] for s in sets], size, None, None, flags=flags)
        rms_r, K2, d2, _, _ = cv2.calibrateCamera(obj, [s[2] for s in sets], size, None, None, flags=flags)
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 200, 1e-12)
        rms, K1, d1, K2, d2, R, T, _, _ = cv2.stereoCalibrate(
            obj, [s[1] for s in sets], [s[2] for s in sets], K1, d1, K2, d2, size,
            flags=cv2.CALIB_USE_INTRINSIC_GUESS | flags, criteria=criteria)
        return rms, K1, d1.ravel(), K2, d2.ravel(), R, T.ravel()

    def per_view(sets, K1, d1, K2, d2, R, T):
        out = []
        for obj, pl, pr in sets:
            ok, rvec, tvec = cv2.solvePnP(obj, pl, K1, d1, flags=cv2.SOLVEPNP_ITERATIVE)
            Rl = cv2.Rodrigues(rvec)[0]
            el = cv2.projectPoints(obj, rvec, tvec, K1, d1)[0].reshape(-1, 2) - pl
            rvec_r = cv2.Rodrigues(R @ Rl)[0]
            tvec_r = R @ tvec.ravel() + T
            er = cv2.projectPoints(obj, rvec_r, tvec_r, K2, d2)[0].reshape(-1, 2) - pr
            out.append((_rms(el), _rms(er)))
        return out

    rms, K1, d1, K2, d2, R, T = solve(common)
    errors = per_view(common, K1, d1, K2, d2, R, T)
    worst = np.array([max(e) for e in errors])
    outliers = worst > outlier_factor * np.median(worst)
    if outliers.any() and (~outliers).sum() >= 3:
        names = [v.name for v in used]
        for i in np.flatnonzero(outliers):
            v = next(v for v in views if v.name == names[i])
            v.used, v.reason = False, f"outlier: {worst[i]:.3f} px against a median of {np.median(worst):.3f} px"
        common = [c for c, o in zip(common, outliers) if not o]
        rms, K1, d1, K2, d2, R, T = solve(common)
        errors = per_view(common, K1, d1, K2, d2, R, T)
    for v, (el, er) in zip([v for v in views if v.used], errors):
        v.rms_left_px, v.rms_right_px = el, er
    for v in views:
        if not v.used:
            say(f"view {v.name} left out: {v.reason}")
    epipolar = epipolar_error(common, K1, d1, K2, d2, R, T, size)
    return {
        "format": RIG_FORMAT,
        "format_version": RIG_VERSION,
        "backend": f"opencv {cv2.__version__}",
        "image_size": [int(size[0]), int(size[1])],
        "left": {"K": K1.tolist(), "dist": d1.tolist()},
        "right": {"K": K2.tolist(), "dist": d2.tolist()},
        "R": R.tolist(),
        "T": T.tolist(),
        "rms_px": float(rms),
        "epipolar_rms_px": epipolar,
        "board": board.spec(),
        "views": [vars(v) for v in views],
    }


def epipolar_error(sets, K1, d1, K2, d2, R, T, size) -> float:
    """RMS vertical disparity (px) of the corners after rectification: 0 for a perfect rig."""
    R1, R2, P1, P2, *_ = cv2.stereoRectify(K1, d1, K2, d2, size, R, np.reshape(T, (3, 1)), alpha=0)
    dy = []
    for _, pl, pr in sets:
        ul = cv2.undistortPoints(pl.reshape(-1, 1, 2), K1, d1, R=R1, P=P1).reshape(-1, 2)
        ur = cv2.undistortPoints(pr.reshape(-1, 1, 2), K2, d2, R=R2, P=P2).reshape(-1, 2)
        dy.append(ul[:, 1] - ur[:, 1])
    return float(np.sqrt(np.mean(np.concatenate(dy) ** 2)))


def write_rig(path, rig: dict) -> None:
    with replacing(path) as tmp:
        tmp.write_text(json.dumps(rig, indent=2) + "\n")


def read_rig(path) -> dict:
    path = Path(path)
    try:
        rig = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CalibrationError(f"{path}: not a readable rig file ({exc})") from exc
    if rig.get("format") != RIG_FORMAT or rig.get("format_version") != RIG_VERSION:
        raise CalibrationError(f"{path}: not a facemodes rig file of version {RIG_VERSION}")
    return rig
