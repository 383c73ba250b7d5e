"""Stereo geometry of a calibrated rig: the rectification (rotations and rectified cameras), images resampled on
it, the disparities of a depth range, and triangulation back to the left camera's frame (mm). Used by the
neutral's reconstruction and by tracking."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import scipy.ndimage as ndi

from ..io.rig import Rig


@dataclass
class Rectification:
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    maps_left: tuple
    maps_right: tuple
    size: tuple


def rectification(rig: Rig) -> Rectification:
    """Rectifying rotations from OpenCV (stereoRectify), and rectified cameras of our own: the original cameras'
    focal length (no zoom) and image size, each camera's principal point placed so that its whole view is centred
    in its rectified image. OpenCV's own choice (alpha=0: only pixels both views fill) zooms a converging pair
    with lens distortion in several times over, which pushed the face out of view and the disparity range past
    the image's width (docs/benchmarks.md, the rigs)."""
    size = tuple(int(v) for v in rig.image_size)
    K1, d1 = np.array(rig.left.K, float), np.array(rig.left.dist, float)
    K2, d2 = np.array(rig.right.K, float), np.array(rig.right.dist, float)
    R, T = np.array(rig.R, float), np.array(rig.T, float).reshape(3, 1)
    R1, R2, *_ = cv2.stereoRectify(K1, d1, K2, d2, size, R, T, flags=0, alpha=-1)
    f = float(np.mean([K1[0, 0], K1[1, 1], K2[0, 0], K2[1, 1]]))
    w, h = size
    t = np.linspace(0.0, 1.0, 64)
    border = np.vstack([np.column_stack([t * (w - 1), np.zeros_like(t)]),
                        np.column_stack([t * (w - 1), np.full_like(t, h - 1)]),
                        np.column_stack([np.zeros_like(t), t * (h - 1)]),
                        np.column_stack([np.full_like(t, w - 1), t * (h - 1)])])
    unit = np.array([[f, 0, 0], [0, f, 0], [0, 0, 1.0]])
    centres = []
    for K, d, Rk in ((K1, d1, R1), (K2, d2, R2)):
        # Where the image's border lands on the rectified plane (principal point at 0): its box's middle.
        b = cv2.undistortPoints(border.reshape(-1, 1, 2), K, d, None, Rk, unit,
                                    (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-8)).reshape(-1, 2)
        centres.append(0.5 * (b.min(axis=0) + b.max(axis=0)))
    cy = (h - 1) / 2 - 0.5 * (centres[0][1] + centres[1][1])  # one row for both: epipolar lines are rows
    P1 = np.array([[f, 0, (w - 1) / 2 - centres[0][0], 0], [0, f, cy, 0], [0, 0, 1, 0]])
    K2r = np.array([[f, 0, (w - 1) / 2 - centres[1][0]], [0, f, cy], [0, 0, 1]])
    P2 = K2r @ np.hstack([np.eye(3), R2 @ T])
    maps_left = cv2.initUndistortRectifyMap(K1, d1, R1, P1, size, cv2.CV_32FC1)
    maps_right = cv2.initUndistortRectifyMap(K2, d2, R2, P2, size, cv2.CV_32FC1)
    return Rectification(R1, R2, P1, P2, maps_left, maps_right, size)


def rectify(rect: Rectification, image: np.ndarray, side: str, remap=None) -> np.ndarray:
    """The image resampled on the rectified grid by cubic B-spline interpolation (0 outside). Not cv2.remap: its
    cubic kernel and its subpixel positions quantised to 1/32 px bias every match by up to a few hundredths of a
    pixel, enough to double the neutral's error (docs/benchmarks.md). remap: the same resampling by another
    kernel (measure.compiled.remap, the live reader's; it gives the same pixels)."""
    maps = rect.maps_left if side == "left" else rect.maps_right
    coefficients = ndi.spline_filter(np.asarray(image, np.float64), order=3, mode="mirror")
    if remap is not None:
        return remap(coefficients, maps[0], maps[1])
    return ndi.map_coordinates(coefficients, [maps[1], maps[0]], order=3, mode="constant", cval=0.0,
                               prefilter=False).astype(np.float32)


# A window's source region is prefiltered with this many pixels more on each side: the cubic B-spline's
# prefilter (pole -0.268) forgets its mirrored edge by 0.268^12, about 1e-7, that far in.
SPLINE_PAD_PX = 12


def rectify_window(rect: Rectification, image: np.ndarray, side: str, rows: slice, cols: slice,
                   remap=None) -> np.ndarray:
    """rectify() of the rectified pixels [rows, cols] only, from the part of `image` they read (its spline
    prefiltered there, SPLINE_PAD_PX more each side): the same pixels to float32's rounding
    (tests/test_live.py), at the window's share of the cost (the live reader's)."""
    maps = rect.maps_left if side == "left" else rect.maps_right
    mx, my = maps[0][rows, cols], maps[1][rows, cols]
    h, w = image.shape[:2]
    inside = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
    if not inside.any():
        return np.zeros(mx.shape, np.float32)
    pad = SPLINE_PAD_PX + 2
    x0, x1 = max(int(np.floor(mx[inside].min())) - pad, 0), min(int(np.ceil(mx[inside].max())) + pad + 1, w)
    y0, y1 = max(int(np.floor(my[inside].min())) - pad, 0), min(int(np.ceil(my[inside].max())) + pad + 1, h)
    coefficients = ndi.spline_filter(np.asarray(image[y0:y1, x0:x1], np.float64), order=3, mode="mirror")
    # Shifted onto the crop; a pixel outside the image stays outside it (0), as rectify() leaves it.
    sx, sy = np.where(inside, mx - x0, -1.0), np.where(inside, my - y0, -1.0)
    if remap is not None:
        return remap(coefficients, sx, sy)
    return ndi.map_coordinates(coefficients, [sy, sx], order=3, mode="constant", cval=0.0,
                               prefilter=False).astype(np.float32)


def disparity_range(rect: Rectification, near_mm: float, far_mm: float) -> tuple[float, float]:
    """The disparities (px, rectified) of points near_mm..far_mm in front of the rig: disparity = f b / Z + the
    principal points' offset."""
    fb = -rect.P2[0, 3]  # f * baseline, px mm
    offset = rect.P1[0, 2] - rect.P2[0, 2]
    return fb / far_mm + offset, fb / near_mm + offset


def triangulate(rect: Rectification, left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """Points (n, 3) in the left camera's frame from rectified correspondences."""
    X = cv2.triangulatePoints(rect.P1, rect.P2, left_px.T.astype(np.float64), right_px.T.astype(np.float64))
    X = (X[:3] / X[3]).T  # rectified left frame
    return X @ rect.R1  # R1^T X: back to the left camera's frame
