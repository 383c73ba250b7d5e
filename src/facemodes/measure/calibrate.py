"""Stereo rig calibration from board images: ChArUco or chessboard corners (OpenCV), solved by one of two backends,
and the rig file. Layout of the rig file: docs/rig-file.md.

- opencv: per-camera calibration, then stereo calibration (k1 k2 p1 p2, k3 held at 0); views whose reprojection
  error is an outlier are left out whole.
- mrcal: the same corners fed to mrcal-calibrate-cameras with LENSMODEL_OPENCV8 (k1 k2 p1 p2 k3 k4 k5 k6), mrcal's
  per-corner outlier rejection and its projection uncertainty (facemodes.measure.mrcal_backend: through Debian's
  /usr/bin/python3 and mrcal's tools, never imported here); its .cameramodel files go beside the rig file.

Convention (as the phantom's truth): a point X of the left camera's frame is R X + T in the right camera's frame;
distortion is OpenCV's (5 or 8 coefficients, which OpenCV's functions all accept); units mm (the board's) and px.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..io.board import Board, read_board_json
from ..io.images import IMAGE_SUFFIXES, ImageFileError, read_grey
from ..io.rig import Camera, Rig, write_rig

BACKENDS = ("opencv", "mrcal", "auto")  # auto: mrcal when it is installed, else opencv


class CalibrationError(ValueError):
    """Calibration input that cannot be used; the message names the file and the problem."""


MAX_BOARD_SQUARES = 200


def check_board(board: Board, source: str) -> Board:
    """Refuse a board that no detector can find: sizes that are no lengths, too few squares, a dictionary OpenCV
    lacks or one with fewer markers than the board holds. `source` (the file or the option) starts the message."""
    if board.squares_x < 3 or board.squares_y < 3:
        raise CalibrationError(f"{source}: {board.squares_x}x{board.squares_y} squares; a board needs at least 3x3 "
                               f"squares (2x2 inner corners)")
    if max(board.squares_x, board.squares_y) > MAX_BOARD_SQUARES:
        # Each square must span pixels in the image to be found; a larger count is a typo, and would allocate it.
        raise CalibrationError(f"{source}: {board.squares_x}x{board.squares_y} squares; a board has at most "
                               f"{MAX_BOARD_SQUARES} squares a side")
    if not (np.isfinite(board.square_mm) and board.square_mm > 0):
        raise CalibrationError(f"{source}: square size {board.square_mm} mm; expected a length > 0")
    if board.kind == "charuco":
        if not (np.isfinite(board.marker_mm) and 0 < board.marker_mm < board.square_mm):
            raise CalibrationError(f"{source}: marker size {board.marker_mm} mm; expected a length > 0 and under "
                                   f"the square size {board.square_mm} mm")
        dictionary = getattr(cv2.aruco, str(board.dictionary), None) if str(board.dictionary).startswith("DICT_") \
            else None
        if not isinstance(dictionary, int):
            raise CalibrationError(f"{source}: OpenCV has no ArUco dictionary {board.dictionary!r} (e.g. "
                                   f"DICT_5X5_100, DICT_4X4_50)")
        markers = len(cv2.aruco.getPredefinedDictionary(dictionary).bytesList)
        needed = board.squares_x * board.squares_y // 2
        if needed > markers:
            raise CalibrationError(f"{source}: a {board.squares_x}x{board.squares_y} ChArUco board holds {needed} "
                                   f"markers, but {board.dictionary} has only {markers}")
    return board


def parse_board(spec: str) -> Board:
    """`charuco:9x7:20:15:DICT_5X5_100` (squares, square and marker size in mm, dictionary) or
    `chessboard:9x6:25` (inner corners, square size in mm)."""
    m = re.fullmatch(r"charuco:(\d+)x(\d+):([\d.]+):([\d.]+):(\w+)", spec)
    if m:
        return check_board(Board("charuco", int(m.group(1)), int(m.group(2)), float(m.group(3)),
                                 float(m.group(4)), m.group(5)), f"board {spec!r}")
    m = re.fullmatch(r"chessboard:(\d+)x(\d+):([\d.]+)", spec)
    if m:  # inner corners given: a chessboard of n + 1 squares
        return check_board(Board("chessboard", int(m.group(1)) + 1, int(m.group(2)) + 1, float(m.group(3))),
                           f"board {spec!r}")
    raise CalibrationError(f"board {spec!r}: expected charuco:SXxSY:SQUARE:MARKER:DICT or chessboard:NXxNY:SQUARE")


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
    n_outliers_left: int = 0  # corners the solver rejected (mrcal rejects corners; OpenCV rejects whole views)
    n_outliers_right: int = 0


@dataclass
class Detections:
    """The board corners of a calibration folder, found once, for either backend to solve."""

    folder: Path
    board: Board
    size: tuple[int, int]  # width, height, px
    views: list[View]  # every image pair by name; `used` is False (with the reason) where the board is not usable
    sets: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]  # per usable view: corner ids (n,),
    # board points (n, 3), left and right image points (n, 2), the corners seen by both cameras


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=-1))))


def detect_views(folder, board: Board, log=None) -> Detections:
    """The board's corners in every image pair of `folder`/left and `folder`/right. Views whose board was not found
    on both sides, or with fewer than 6 corners seen by both cameras, are reported (not used)."""
    folder = Path(folder)
    pairs = image_pairs(folder)
    views, sets = [], []
    size = None
    for name, left_path, right_path in pairs:
        try:
            left, right = read_grey(left_path), read_grey(right_path)
        except ImageFileError as exc:
            raise CalibrationError(str(exc)) from exc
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
        sets.append((shared, found[0][2][li], found[0][1][li], found[1][1][ri]))
    used = [v for v in views if v.used]
    if len(used) < 3:
        raise CalibrationError(f"{folder}: the board was found in only {len(used)} image pairs; at least 3 are needed"
                               + "".join(f"\n  {v.name}: {v.reason}" for v in views if not v.used))
    return Detections(folder, board, (int(size[0]), int(size[1])), views, sets)


def _rig(backend: str, size, K1, d1, K2, d2, R, T, rms: float, epipolar: float, board: Board, views) -> Rig:
    return Rig((int(size[0]), int(size[1])), Camera(np.asarray(K1, float), np.asarray(d1, float).ravel()),
               Camera(np.asarray(K2, float), np.asarray(d2, float).ravel()), R, T, backend, float(rms),
               float(epipolar), board.spec(), [vars(v) for v in views])


def calibrate_opencv(folder, board: Board, outlier_factor: float = 4.0, log=None) -> Rig:
    """Calibrate the rig from `folder`/left and `folder`/right with OpenCV. Views whose board was not found on both
    sides, or whose reprojection error is an outlier (over `outlier_factor` times the median), are reported and
    left out."""
    return solve_opencv(detect_views(folder, board, log), outlier_factor, log)


def solve_opencv(detections: Detections, outlier_factor: float = 4.0, log=None) -> Rig:
    """The OpenCV solve of `detections` (which it leaves as they are)."""
    say = log or (lambda message: None)
    size = detections.size
    views = [dataclasses.replace(v) for v in detections.views]
    used = [v for v in views if v.used]
    common = [(obj.astype(np.float32), pl.astype(np.float32), pr.astype(np.float32))
              for _, obj, pl, pr in detections.sets]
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
        for i in np.flatnonzero(outliers):
            v = used[i]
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
    return _rig(f"opencv {cv2.__version__}", size, K1, d1, K2, d2, R, T, rms, epipolar, detections.board, views)


def solve_mrcal(detections: Detections, log=None) -> Rig:
    """The mrcal solve of `detections` (which it leaves as they are; LENSMODEL_OPENCV8). Corners mrcal rejects as
    outliers are counted per view (`n_outliers_left`, `n_outliers_right`) and left out of the figures; a view that
    lost all the corners of one image is reported as not used, with the reason. The rig holds, in memory only, the
    text of mrcal's two .cameramodel files (Rig.cameramodels); write_rig writes them beside the rig file."""
    from . import mrcal_backend

    say = log or (lambda message: None)
    board, size = detections.board, detections.size
    W, H = board.squares_x - 1, board.squares_y - 1
    views = [dataclasses.replace(v) for v in detections.views]
    used = [v for v in views if v.used]
    grids = np.full((len(detections.sets), 2, W * H, 2), np.nan)
    grid_points = np.zeros((W * H, 3))  # mrcal's board: corner (ix, iy) at index iy * W + ix
    grid_points[:, 0], grid_points[:, 1] = np.tile(np.arange(W), H), np.repeat(np.arange(H), W)
    for k, (ids, obj, pl, pr) in enumerate(detections.sets):
        # The detector's corner ids follow mrcal's order (x fastest); the board points say so, up to an offset.
        offset = obj[0] - grid_points[ids[0]] * board.square_mm
        if ids.max() >= W * H or not np.allclose(obj, grid_points[ids] * board.square_mm + offset, atol=1e-6):
            raise CalibrationError(f"{detections.folder}: corner ids of view {used[k].name} do not follow the "
                                   f"{W} x {H} grid of board {board.spec()}")
        grids[k, 0, ids], grids[k, 1, ids] = pl, pr
    focal = []
    for side in (2, 3):
        K = cv2.initCameraMatrix2D([s[1].astype(np.float32) for s in detections.sets],
                                   [s[side].astype(np.float32) for s in detections.sets], size)
        focal.append(float(K[0, 0]) if np.isfinite(K[0, 0]) and K[0, 0] > 0 else float(max(size)))
    try:
        out = mrcal_backend.solve(grids, (W, H), board.square_mm, size, focal, log=say)
    except mrcal_backend.MrcalError as exc:
        raise CalibrationError(f"{detections.folder}: mrcal backend: {exc}") from exc
    inlier, error = out["inlier"], out["error"]
    fed = np.isfinite(grids).all(axis=-1)
    for k, v in enumerate(used):
        v.n_outliers_left, v.n_outliers_right = (int(n) for n in (fed[k] & ~inlier[k]).sum(axis=-1))
        if inlier[k, 0].any():
            v.rms_left_px = _rms(error[k, 0][inlier[k, 0]])
        if inlier[k, 1].any():
            v.rms_right_px = _rms(error[k, 1][inlier[k, 1]])
        if not inlier[k, 0].any() or not inlier[k, 1].any():  # no longer a stereo view
            lost, kept = ("left", "right") if not inlier[k, 0].any() else ("right", "left")
            n_kept = int(inlier[k, ("left", "right").index(kept)].sum())
            v.used, v.reason = False, (f"outlier: mrcal rejected all {v.n_corners} corners of the {lost} image"
                                       + (f" (the {kept} image's {n_kept} stayed in the solve)" if n_kept else ""))
        elif v.n_outliers_left or v.n_outliers_right:
            say(f"view {v.name}: mrcal rejected {v.n_outliers_left} left and {v.n_outliers_right} right corners "
                f"of {v.n_corners} as outliers")
    for v in views:
        if not v.used:
            say(f"view {v.name} left out: {v.reason}")
    intrinsics = np.array(out["intrinsics"])
    Ks = [np.array([[i[0], 0, i[2]], [0, i[1], i[3]], [0, 0, 1]]) for i in intrinsics]
    dists = [i[4:] for i in intrinsics]
    R, T = np.array(out["R"]), np.array(out["T"])
    rms = _rms(error[inlier])
    both = inlier[:, 0] & inlier[:, 1]  # corners kept in both images: the epipolar check
    common = [(None, grids[k, 0][both[k]], grids[k, 1][both[k]]) for k in range(len(grids)) if both[k].any()]
    epipolar = epipolar_error(common, Ks[0], dists[0], Ks[1], dists[1], R, T, size)
    rig = _rig(f"mrcal {out['version']} {out['lensmodel']}", size, Ks[0], dists[0], Ks[1], dists[1], R, T, rms,
               epipolar, board, views)
    rig.mrcal = {
        "lensmodel": out["lensmodel"],
        "n_corners": int(fed.sum()),
        "n_outliers": int((fed & ~inlier).sum()),
        "calobject_warp": out["calobject_warp"],
        "projection_uncertainty": dict(zip(("left", "right"), out["uncertainty"])),
        "cameramodels": None,
    }
    rig.cameramodels = dict(zip(("left", "right"), out["cameramodels"]))
    return rig


def mrcal_unavailable() -> str | None:
    """Why the mrcal backend cannot run here, or None when it can."""
    from . import mrcal_backend

    return mrcal_backend.unavailable()


def resolve_backend(backend: str) -> str:
    """`opencv` or `mrcal` for `opencv`, `mrcal` or `auto` (mrcal when installed); mrcal missing is an error."""
    if backend not in BACKENDS:
        raise CalibrationError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if backend == "auto":
        return "opencv" if mrcal_unavailable() else "mrcal"
    if backend == "mrcal" and mrcal_unavailable():
        raise CalibrationError(f"mrcal backend: {mrcal_unavailable()}")
    return backend


def calibrate(folder, board: Board, backend: str = "opencv", log=None) -> Rig:
    """Calibrate the rig with the backend named (`opencv`, `mrcal` or `auto`)."""
    backend = resolve_backend(backend)
    detections = detect_views(folder, board, log)
    return solve_mrcal(detections, log) if backend == "mrcal" else solve_opencv(detections, log=log)


def epipolar_error(sets, K1, d1, K2, d2, R, T, size) -> float:
    """RMS vertical disparity (px) of the corners after rectification: 0 for a perfect rig. In the pixels the
    measurement rectifies to (stereo.rectification: OpenCV's rotations, the cameras' own mean focal length, no
    zoom), so that it reads as the row error a match sees. OpenCV's alpha=0 cameras zoom a converging pair several
    times over, and the figure this function gave with them was inflated as much (docs/rig-file.md)."""
    R1, R2, *_ = cv2.stereoRectify(K1, d1, K2, d2, size, R, np.reshape(T, (3, 1)), flags=0, alpha=-1)
    f = float(np.mean([K1[0, 0], K1[1, 1], K2[0, 0], K2[1, 1]]))
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
    rows = lambda p, K, d, Rk: cv2.undistortPoints(np.asarray(p, np.float64).reshape(-1, 1, 2), K, d, R=Rk,
                                                   criteria=criteria).reshape(-1, 2)[:, 1]
    dy = [f * (rows(pl, K1, d1, R1) - rows(pr, K2, d2, R2)) for _, pl, pr in sets]
    return float(np.sqrt(np.mean(np.concatenate(dy) ** 2)))


def calibrate_folder(folder, out, backend: str = "opencv", board: str | None = None, log=None) -> Rig:
    """`facemodes calibrate` and the workflow's calibrate rule: the rig calibrated from the board views in `folder`
    (left/ and right/ images paired by name; the board from `board`, a spec such as chessboard:9x6:25, or from
    the folder's board.json), written to `out` (write_rig). Returns the rig."""
    folder = Path(folder)
    board = parse_board(board) if board else check_board(read_board_json(folder / "board.json"),
                                                         str(folder / "board.json"))
    rig = calibrate(folder, board, backend=backend, log=log)
    write_rig(out, rig)
    return rig


