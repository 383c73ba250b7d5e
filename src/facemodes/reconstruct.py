"""The measured neutral face: rectify, a dense SGBM seed, IC-GN subset refinement, triangulation, a grid mesh.

Work in progress (the measurement issue): measured on the phantom at 1280 x 1024 (step 8 px), the inner skin
(within 90 % of the outline) is within 0.030 mm RMS of the true surface with 21 px subsets and 0.022 mm with 31 px
subsets, once the second-order shape function removes the curvature bias (affine only: 0.058 mm, biased); lips,
eye and brow borders and the outline are worse, the COLMAP workspace and the CLI are still to come, and a neutral
takes about 30 s (`python bench/reconstruct.py`, and `--affine`).

Points are measured on a regular grid of the rectified left image (every `step` px); each is a subset matched in
the rectified right image, seeded by OpenCV's semi-global block matching and refined by IC-GN (affine, ZNSSD,
bicubic B-spline: facemodes.correlation). A point whose correlation is poor (ZNCC below `zncc_min`), whose
refinement did not converge or that moved far from its seed is masked, not invented. Output in the left camera's
frame, mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from . import correlation


@dataclass
class Rectification:
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    maps_left: tuple
    maps_right: tuple
    size: tuple


def rectification(rig: dict) -> Rectification:
    size = tuple(rig["image_size"])
    K1, d1 = np.array(rig["left"]["K"]), np.array(rig["left"]["dist"])
    K2, d2 = np.array(rig["right"]["K"]), np.array(rig["right"]["dist"])
    R, T = np.array(rig["R"]), np.array(rig["T"]).reshape(3, 1)
    # No zero-disparity constraint: a converging rig keeps the face in view of both rectified images, with
    # different principal points (the disparity then carries their offset, which P2 accounts for).
    R1, R2, P1, P2, *_ = cv2.stereoRectify(K1, d1, K2, d2, size, R, T, flags=0, alpha=0)
    maps_left = cv2.initUndistortRectifyMap(K1, d1, R1, P1, size, cv2.CV_32FC1)
    maps_right = cv2.initUndistortRectifyMap(K2, d2, R2, P2, size, cv2.CV_32FC1)
    return Rectification(R1, R2, P1, P2, maps_left, maps_right, size)


def rectify(rect: Rectification, image: np.ndarray, side: str) -> np.ndarray:
    maps = rect.maps_left if side == "left" else rect.maps_right
    return cv2.remap(image.astype(np.float32), maps[0], maps[1], cv2.INTER_CUBIC, borderMode=cv2.BORDER_CONSTANT)


def disparity_range(rect: Rectification, near_mm: float, far_mm: float) -> tuple[int, int]:
    """(minDisparity, numDisparities) covering depths near..far, as SGBM wants them (a multiple of 16)."""
    fb = -rect.P2[0, 3]  # f * baseline, px mm
    offset = rect.P1[0, 2] - rect.P2[0, 2]  # the principal points' offset: disparity = fb / Z + offset
    lo, hi = fb / far_mm + offset, fb / near_mm + offset
    start = int(np.floor(lo / 16) * 16)
    return start, int(np.ceil((hi - start) / 16) * 16)


@dataclass
class Reconstruction:
    pixels: np.ndarray  # (n, 2) rectified left grid positions
    matched: np.ndarray  # (n, 2) matched positions in the rectified right image
    points: np.ndarray  # (n, 3) mm, left camera frame (NaN where not valid)
    zncc: np.ndarray  # (n,)
    valid: np.ndarray  # (n,) bool
    grid_shape: tuple  # rows, columns of the grid
    pixels_left: np.ndarray  # (n, 2) the grid points in the original (distorted) left image


def sgbm_seed(left_r: np.ndarray, right_r: np.ndarray, rect: Rectification, near_mm=450.0, far_mm=900.0):
    start, count = disparity_range(rect, near_mm, far_mm)
    block = 7
    sgbm = cv2.StereoSGBM_create(minDisparity=start, numDisparities=count, blockSize=block, P1=8 * block**2,
                                 P2=32 * block**2, uniquenessRatio=5, speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM)
    d = sgbm.compute(np.clip(left_r, 0, 255).astype(np.uint8), np.clip(right_r, 0, 255).astype(np.uint8))
    d = d.astype(np.float32) / 16.0
    d[d < start] = np.nan
    return d


def triangulate(rect: Rectification, left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """Points (n, 3) in the left camera's frame from rectified correspondences."""
    X = cv2.triangulatePoints(rect.P1, rect.P2, left_px.T.astype(np.float64), right_px.T.astype(np.float64))
    X = (X[:3] / X[3]).T  # rectified left frame
    return X @ rect.R1  # R1^T X: back to the left camera's frame


def reconstruct(rig: dict, left: np.ndarray, right: np.ndarray, step: int = 4, radius: int = 10,
                zncc_min: float = 0.9, max_seed_change_px: float = 2.0, second_order: bool = True,
                log=None) -> Reconstruction:
    say = log or (lambda message: None)
    rect = rectification(rig)
    left_r, right_r = rectify(rect, left, "left"), rectify(rect, right, "right")
    seed = sgbm_seed(left_r, right_r, rect)
    h, w = left_r.shape
    margin = radius + 2
    ys, xs = np.mgrid[margin : h - margin : step, margin : w - margin : step]
    grid_shape = ys.shape
    pixels = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    d0 = seed[ys.ravel(), xs.ravel()]
    # Texture: a subset with no contrast cannot be matched (eyes, brows, background): skip it from the start.
    local_std = cv2.blur(left_r**2, (2 * radius + 1,) * 2) - cv2.blur(left_r, (2 * radius + 1,) * 2) ** 2
    textured = np.sqrt(np.maximum(local_std[ys.ravel(), xs.ravel()], 0)) > 8.0
    todo = np.flatnonzero(np.isfinite(d0) & textured)
    say(f"{len(todo)} of {len(pixels)} grid points seeded by SGBM")
    matched = np.full_like(pixels, np.nan)
    zncc = np.zeros(len(pixels))
    ok = np.zeros(len(pixels), bool)
    fs, gs = correlation.spline(left_r), correlation.spline(right_r)
    for chunk in np.array_split(todo, max(1, len(todo) // 4000)):
        guess = pixels[chunk] - np.column_stack([d0[chunk], np.zeros(len(chunk))])
        m = correlation.icgn(left_r, right_r, pixels[chunk], guess, radius=radius, reference_spline=fs,
                             deformed_spline=gs)
        if second_order:
            m = correlation.refine_second_order(left_r, right_r, pixels[chunk], m, radius=radius,
                                                reference_spline=fs, deformed_spline=gs)
        matched[chunk] = m.position
        zncc[chunk] = m.zncc
        moved = np.linalg.norm(m.position - guess, axis=1)
        ok[chunk] = m.converged & (m.zncc >= zncc_min) & (moved <= max_seed_change_px) & (np.abs(m.position[:, 1] - pixels[chunk, 1]) < 1.0)
    points = np.full((len(pixels), 3), np.nan)
    points[ok] = triangulate(rect, pixels[ok], matched[ok])
    # Where each grid point lies in the original left image (the tracking stage works there).
    mapx, mapy = rect.maps_left
    pixels_left = np.column_stack([mapx[ys.ravel(), xs.ravel()], mapy[ys.ravel(), xs.ravel()]]).astype(float)
    say(f"{ok.sum()} points valid (ZNCC >= {zncc_min})")
    return Reconstruction(pixels, matched, points, zncc, ok, grid_shape, pixels_left)


def grid_mesh(valid: np.ndarray, grid_shape: tuple) -> np.ndarray:
    """Triangles (m, 3) over the grid, indices into the grid's points, using only valid corners; holes stay open."""
    rows, cols = grid_shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    return tris[valid[tris].all(axis=1)]
