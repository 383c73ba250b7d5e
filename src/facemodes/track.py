"""Tracking a take: the neutral's material points found again in the take's images (3D image correlation).

Work in progress (the measurement issue). For every measured neutral point: temporal IC-GN from the neutral left
image to the take's left image, seeded by a dense optical flow (OpenCV's DIS, which follows 10 mm motions), then
stereo IC-GN from the take's left image to its right image, seeded by the neutral's disparity; both with the
second-order shape function; triangulation; displacement = take point - neutral point. Points whose correlation
failed are masked, not guessed. All in rectified images; results in the left camera's frame, mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from . import correlation
from .reconstruct import Reconstruction, rectification, rectify, triangulate


@dataclass
class Track:
    vertices: np.ndarray  # (n, 3) the neutral's measured points (NaN where the neutral is not valid)
    displacement: np.ndarray  # (n, 3) mm
    quality: np.ndarray  # (n,) the worse ZNCC of the two matches
    valid: np.ndarray  # (n,) bool


def _match(reference, deformed, centres, guess, radius, fs=None, gs=None):
    m = correlation.icgn(reference, deformed, centres, guess, radius=radius, reference_spline=fs, deformed_spline=gs)
    return correlation.refine_second_order(reference, deformed, centres, m, radius=radius, reference_spline=fs,
                                           deformed_spline=gs)


def track(rig: dict, neutral: Reconstruction, neutral_left: np.ndarray, take_left: np.ndarray,
          take_right: np.ndarray, radius: int = 10, zncc_min: float = 0.9, log=None) -> Track:
    say = log or (lambda message: None)
    rect = rectification(rig)
    n_left = rectify(rect, neutral_left, "left")
    t_left, t_right = rectify(rect, take_left, "left"), rectify(rect, take_right, "right")
    to8 = lambda a: np.clip(a, 0, 255).astype(np.uint8)
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    flow = dis.calc(to8(n_left), to8(t_left), None)
    idx = np.flatnonzero(neutral.valid)
    p = neutral.pixels[idx]
    seed = p + flow[p[:, 1].astype(int), p[:, 0].astype(int)]
    temporal = _match(n_left, t_left, p, seed, radius)
    q_left = temporal.position
    # Stereo at the take: the neutral's disparity is a good seed for the right image.
    disparity = neutral.pixels[idx] - neutral.matched[idx]
    stereo = _match(t_left, t_right, q_left, q_left - disparity, radius)
    q_right = stereo.position
    ok = (temporal.converged & stereo.converged & (temporal.zncc >= zncc_min) & (stereo.zncc >= zncc_min)
          & (np.abs(q_right[:, 1] - q_left[:, 1]) < 1.0))
    n = len(neutral.pixels)
    vertices = np.full((n, 3), np.nan)
    vertices[idx] = neutral.points[idx]
    displacement = np.zeros((n, 3))
    moved = triangulate(rect, q_left[ok], q_right[ok])
    displacement[idx[ok]] = moved - neutral.points[idx[ok]]
    quality = np.zeros(n)
    quality[idx] = np.minimum(temporal.zncc, stereo.zncc)
    valid = np.zeros(n, bool)
    valid[idx[ok]] = True
    say(f"{valid.sum()} of {len(idx)} neutral points tracked")
    return Track(vertices, displacement, quality, valid)
