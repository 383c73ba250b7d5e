"""The measured neutral face: rectify, a dense SGBM seed, IC-GN subset refinement, triangulation, a grid mesh.

The quadratic shape function removes the curvature bias an affine one leaves. Accuracy against the phantom's
truth: docs/benchmarks.md, with the command that prints it. The files (neutral.h5, neutral.ply, left.png) and
the COLMAP workspace: docs/measurement-files.md, docs/colmap-workspace.md.

Points are measured on a regular grid of the rectified left image (every `step` px); each is a subset matched in
the rectified right image, seeded by OpenCV's semi-global block matching and refined by IC-GN (affine, then
quadratic; ZNSSD; bicubic B-spline: facemodes.measure.correlation). A point whose subset has an untextured quarter, whose
correlation is poor (ZNCC below `zncc_min`), whose refinement did not converge, that moved far from its seed or
whose surface point is far less certain than the pair's others (UNCERTAINTY_FACTOR, surface_uncertainty) is
masked, not invented. Points SGBM left unseeded or whose match failed are matched again from a valid neighbour's
warp, growing outward (reliability-guided, Pan 2009). A point on the skin whose centred subset reaches past the
skin's edge (the outline, eyes, brows, lips) is matched with that subset truncated to the skin (truncate=True, the
default; skin_subsets). With shift=True (off by default: on the real face it
measured points in the lips' slit, docs/benchmarks.md), a point on textured skin whose subset reaches past the
skin's edge (the outline, eyes, brows, lips) is matched with a subset moved onto the skin, its position that
subset's warp evaluated at the point (edge_centres). Output in the left camera's frame, mm.
"""

from __future__ import annotations

import dataclasses
import pathlib

import cv2
import numpy as np
import scipy.ndimage as ndi

from . import correlation
from .stereo import Rectification, disparity_range, rectification, rectify, triangulate
from ..config import default
from ..io.neutral import MeasurementError, Reconstruction, write_neutral


# Disparities one SGBM pass searches at most: SGBM's time grows with the range (its memory too), so a wider range
# is searched on images downscaled by a power of 2 until it fits.
SGBM_MAX_DISPARITIES = 256
SGBM_BLOCK = 7
# Grey-level standard deviation below which a subset's quarter counts as untextured (8-bit images).
TEXTURE_MIN = 8.0


def _sgbm(left8: np.ndarray, right8: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """SGBM disparities lo..hi (px; NaN where none) at every column: both images are padded so that the range
    fits (SGBM itself leaves the first minDisparity + numDisparities columns unsearched, and refuses a range wider
    than the image)."""
    start = int(np.floor(lo / 16) * 16)
    count = max(16, int(np.ceil((hi - start) / 16) * 16))
    block = SGBM_BLOCK
    pad_left, pad_right = max(start + count, 0) + block, max(-start, 0) + block
    pad = lambda a: cv2.copyMakeBorder(a, 0, 0, pad_left, pad_right, cv2.BORDER_CONSTANT, value=0)
    sgbm = cv2.StereoSGBM_create(minDisparity=start, numDisparities=count, blockSize=block, P1=8 * block**2,
                                 P2=32 * block**2, uniquenessRatio=5, speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM)
    d = sgbm.compute(pad(left8), pad(right8))[:, pad_left : pad_left + left8.shape[1]].astype(np.float32) / 16.0
    d[(d < start) | (d < lo - 1) | (d > hi + 1)] = np.nan
    return d


def _sgbm_scaled(left_r: np.ndarray, right_r: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, int]:
    """SGBM over lo..hi (px, full resolution) on images downscaled by the smallest power of 2 that brings the
    range within SGBM_MAX_DISPARITIES; the disparity back at full resolution, and the factor."""
    k = 1
    while (hi - lo) / k > SGBM_MAX_DISPARITIES - 16:
        k *= 2
    to8 = lambda a: np.clip(a, 0, 255).astype(np.uint8)
    h, w = left_r.shape
    if k == 1:
        return _sgbm(to8(left_r), to8(right_r), lo, hi), 1
    small = lambda a: to8(cv2.resize(a, (w // k, h // k), interpolation=cv2.INTER_AREA))
    d = _sgbm(small(left_r), small(right_r), lo / k, hi / k) * k
    # Each coarse pixel covers k x k full pixels; nearest coarse pixel for every full one.
    xs = np.clip(np.rint((np.arange(w) - (k - 1) / 2) / k).astype(int), 0, d.shape[1] - 1)
    ys = np.clip(np.rint((np.arange(h) - (k - 1) / 2) / k).astype(int), 0, d.shape[0] - 1)
    return d[np.ix_(ys, xs)], k


def sgbm_seed(left_r: np.ndarray, right_r: np.ndarray, rect: Rectification, near_mm: float = 300.0,
              far_mm: float = 1200.0, report: dict | None = None) -> np.ndarray:
    """The disparity seed (px, NaN where none) for the face anywhere near_mm..far_mm from the rig: SGBM over
    the whole working volume (downscaled when it is wider than SGBM_MAX_DISPARITIES), then, when that pass was
    downscaled, again over the range the face was found in (its 0.5-99.5 % disparities, widened by a quarter and
    16 px), at the finest scale that range allows. `report` (a dict) receives the ranges and scales used."""
    lo, hi = disparity_range(rect, near_mm, far_mm)
    d, k = _sgbm_scaled(left_r, right_r, lo, hi)
    info = {"working_range_px": (lo, hi), "working_scale": k}
    if k > 1:
        # The face's disparities: where the left image has texture (an untextured background matches anywhere).
        left_std = np.sqrt(np.maximum(cv2.blur(left_r**2, (9, 9)) - cv2.blur(left_r, (9, 9)) ** 2, 0))
        found = d[np.isfinite(d) & (left_std > TEXTURE_MIN)]
        if found.size >= 100:
            a, b = np.percentile(found, [0.5, 99.5])
            margin = 0.25 * (b - a) + 16.0
            lo2, hi2 = max(lo, a - margin), min(hi, b + margin)
            d, k = _sgbm_scaled(left_r, right_r, lo2, hi2)
            info.update(face_range_px=(lo2, hi2), face_scale=k)
    if report is not None:
        report.update(info)
    return d


# Why a grid point is not valid, the first check it failed (Reconstruction.status).
STATUS = ("valid", "untextured", "no disparity seed", "not converged", "low correlation", "far from its seed",
          "off the epipolar row", "untextured in the right image", "across an opening",
          "uncertain", "poor correlation for its neighbours", "off the row at the edge")

# An opening (the slit between parted lips, a closed eye's lid line) is a thin band without texture that a subset's
# quarters miss: its centre then looks through the gap at no surface, and its match bridges the gap with a high
# ZNCC, far off the true lips (docs/benchmarks.md). A pixel is untextured when the grey levels along a
# row or a column of OPENING_LINE_PX pixels through it vary less than OPENING_STD (the camera's noise, no
# texture); a subset is across an opening when those pixels cut it into parts of which the second largest holds
# OPENING_SHARE of the subset (a speckle's flat dark or bright core cuts nothing), or when those of them in regions
# wider than 5 px cover OPENING_AREA of it (the face's outline or an opening's rim inside it: that part of the
# subset follows no skin).
OPENING_LINE_PX = 7
OPENING_STD = 2.0
OPENING_SHARE = 0.1
OPENING_AREA = 0.3
# In a take the untextured part of a subset stays while the skin moves, and pulls its match toward standing still:
# tracking masks at a smaller share.
TAKE_OPENING_AREA = 0.2


def untextured_lines(image: np.ndarray) -> np.ndarray:
    """The pixels (bool image) where a row or a column of OPENING_LINE_PX pixels centred there has a grey-level
    standard deviation under OPENING_STD."""
    a = np.asarray(image, np.float64)
    k = OPENING_LINE_PX
    std = lambda size: np.sqrt(np.maximum(cv2.blur(a**2, size) - cv2.blur(a, size) ** 2, 0))
    return (std((k, 1)) < OPENING_STD) | (std((1, k)) < OPENING_STD)


def wide_untextured(untextured: np.ndarray) -> np.ndarray:
    """The untextured regions (untextured_lines) wider than 5 px: the outline's background, an open eye or mouth,
    not the speckle's flat cores."""
    return ndi.binary_opening(untextured, np.ones((5, 5), bool))


def across_opening(untextured: np.ndarray, centres: np.ndarray, radius: int, area: float = OPENING_AREA,
                   wide: np.ndarray | None = None) -> np.ndarray:
    """Which subsets (centres (n, 2) x, y, rounded; (2 radius + 1)^2 px) untextured pixels (untextured_lines) cut
    in two (their textured pixels fall apart into parts of which the second largest holds OPENING_SHARE of the
    subset), or whose untextured regions wider than 5 px (`wide`: wide_untextured, computed here when not given)
    cover `area` of them. A subset partly outside the image counts as cut."""
    h, w = untextured.shape
    n = 2 * radius + 1
    c = np.rint(np.clip(np.nan_to_num(np.asarray(centres, float), nan=-1e6), -1e6, 1e6)).astype(np.int64)
    inside = (c[:, 0] >= radius) & (c[:, 0] < w - radius) & (c[:, 1] >= radius) & (c[:, 1] < h - radius)
    out = ~inside
    box = lambda mask: cv2.boxFilter(mask.astype(np.float32), -1, (n, n), normalize=False,
                                     borderType=cv2.BORDER_CONSTANT)
    idx = np.flatnonzero(inside)
    covered = box(wide_untextured(untextured) if wide is None else wide)
    out[idx] = covered[c[idx, 1], c[idx, 0]] >= area * n * n
    # Only a subset with at least a band's worth of untextured pixels (its width) can be cut: counted by a box sum.
    count = box(untextured)
    idx = idx[(count[c[idx, 1], c[idx, 0]] >= n) & ~out[idx]]
    for i in idx:
        x, y = c[i]
        labels, parts = ndi.label(~untextured[y - radius : y + radius + 1, x - radius : x + radius + 1])
        if parts >= 2:
            out[i] = np.sort(np.bincount(labels.ravel())[1:])[-2] >= OPENING_SHARE * n * n
    return out


# A match whose ZNSSD (1 - ZNCC) is OUTLIER_FACTOR times its 5 x 5 grid neighbours' median and above OUTLIER_FLOOR
# fits a subset its neighbours' texture fits well: skin seen so obliquely (the chin's underside) that the two views
# of the subset differ by more than the shape function follows, and whose match is off by several times the rest.
# Relative to the neighbours, so that a noisier camera, which lowers every ZNCC, keeps its measurement.
OUTLIER_FACTOR = 3.0
OUTLIER_FLOOR = 0.01


def correlation_outliers(zncc: np.ndarray, valid: np.ndarray, grid_shape: tuple) -> np.ndarray:
    """Valid grid points (n,) whose 1 - ZNCC exceeds OUTLIER_FACTOR times the median over the valid points of
    their 5 x 5 grid neighbourhood, and OUTLIER_FLOOR."""
    from numpy.lib.stride_tricks import sliding_window_view

    bad = np.where(valid, 1.0 - np.asarray(zncc, float), np.nan).reshape(grid_shape)
    windows = sliding_window_view(np.pad(bad, 2, constant_values=np.nan), (5, 5)).reshape(*grid_shape, 25)
    count = np.isfinite(windows).sum(-1)
    median = np.nanmedian(np.where(count[..., None] > 0, windows, 0.0), axis=-1).ravel()
    b = bad.ravel()
    return valid & (b > OUTLIER_FACTOR * median) & (b > OUTLIER_FLOOR)


# The normalised median test of PIV (Westerweel and Scarano 2005, "Universal outlier detection for PIV data") with
# their values: a displacement is an outlier when its image motion departs from what its grid neighbours predict by
# more than MEDIAN_TEST_THRESHOLD times their own spread about that prediction plus MEDIAN_TEST_EPS_PX (the matches'
# noise, px). In px, so the test is the same on any rig. The prediction is the neighbours' plane, not their median:
# skin stretches by px per grid step, and about a median a smooth stretch is spread enough to hide any spike.
MEDIAN_TEST_THRESHOLD = 2.0
MEDIAN_TEST_EPS_PX = 0.1


def displacement_outliers(motion: np.ndarray, valid: np.ndarray, grid_shape: tuple,
                          threshold: float = MEDIAN_TEST_THRESHOLD, eps_px: float = MEDIAN_TEST_EPS_PX) -> np.ndarray:
    """Valid grid points (n,) whose motion (n, k) px fails the normalised median test in any component, against the
    least-squares plane through the valid points of their 3 x 3 grid neighbourhood (at least 3, not on one line),
    or of their 5 x 5 one where the 3 x 3 holds fewer (a point left almost alone at the edge of what was tracked,
    where gross errors gather); a point with fewer in its 5 x 5 is not judged."""
    outlier, judged = _plane_test(motion, valid, grid_shape, 1, threshold, eps_px)
    wide, wide_judged = _plane_test(motion, valid, grid_shape, 2, threshold, eps_px)
    return outlier | (wide & wide_judged & ~judged)


def _plane_test(motion, valid, grid_shape, half, threshold, eps_px):
    """displacement_outliers over the (2 half + 1)^2 neighbourhood: (outliers, judged), both (n,) bool."""
    from numpy.lib.stride_tricks import sliding_window_view

    motion = np.asarray(motion, float)
    k, size = motion.shape[1], 2 * half + 1
    grid = np.where(valid[:, None], motion, np.nan).reshape(*grid_shape, k)
    pad = ((half, half), (half, half), (0, 0))
    windows = sliding_window_view(np.pad(grid, pad, constant_values=np.nan), (size, size), (0, 1))
    centre = size * size // 2
    neighbours = np.delete(windows.reshape(-1, k, size * size), centre, axis=2)  # (n, k, m): those around each
    dy, dx = np.delete(np.mgrid[-half : half + 1, -half : half + 1].reshape(2, -1), centre, axis=1)
    basis = np.column_stack([np.ones(len(dx)), dx, dy])  # a plane over the neighbourhood: its value at the centre first
    present = np.isfinite(neighbours[:, 0])  # (n, m)
    normal = np.einsum("nj,ja,jb->nab", present, basis, basis)
    judged = valid & (present.sum(1) >= 3) & (np.abs(np.linalg.det(normal)) > 1e-6)
    outlier = np.zeros(len(valid), bool)
    if judged.any():
        u = np.nan_to_num(neighbours[judged])  # (j, k, m)
        plane = np.linalg.solve(normal[judged][:, None], np.einsum("jkm,ma->jka", u, basis)[..., None])[..., 0]
        fitted = np.einsum("jka,ma->jkm", plane, basis)
        spread = np.nanmedian(np.where(present[judged][:, None], np.abs(u - fitted), np.nan), axis=2)
        residual = np.abs(motion[judged] - plane[:, :, 0]) / (spread + eps_px)
        outlier[judged] = (residual > threshold).any(axis=1)
    return outlier, judged


def _local_std(image: np.ndarray, size: int) -> np.ndarray:
    """Grey-level standard deviation over a size x size window around every pixel."""
    return np.sqrt(np.maximum(cv2.blur(image**2, (size, size)) - cv2.blur(image, (size, size)) ** 2, 0))


def _seed_slope(seed: np.ndarray, xs: np.ndarray, ys: np.ndarray, radius: int) -> np.ndarray:
    """The seed disparity's gradient (dd/dx, dd/dy) at grid points, by central differences over the subset's
    half-width; 0 where the seed has no value there."""
    h, w = seed.shape
    at = lambda x, y: seed[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)]
    r = max(2, radius // 2)
    gx = (at(xs + r, ys) - at(xs - r, ys)) / (2 * r)
    gy = (at(xs, ys + r) - at(xs, ys - r)) / (2 * r)
    g = np.column_stack([gx, gy])
    g[~np.isfinite(g)] = 0.0
    return np.clip(g, -0.6, 0.6)


# The quadratic stage's iteration cap. From a converged affine match it converges in 3 to 6 iterations; steep,
# foreshortened skin on a converging rig and noisy, low-contrast images take longer, folds and the outline
# longest. What tells them apart is how well the match fixes the subset's centre (its uncertainty, below), not
# the count; the cap stays at 12 because a far out-of-focus pair converges slowly everywhere and comes out
# wrong with a small uncertainty, and the cap is what masks it (docs/benchmarks.md, the rigs).
REFINE_ITERATIONS = 12
# A point whose match's standard uncertainty along the rows (correlation.Match.uncertainty, px) exceeds this many
# times the median over the pair's points is masked: folds, the outline and steep skin that the texture hardly
# fixes, judged against the images' own noise.
UNCERTAINTY_FACTOR = 3.5
# The uncertainty judged is that of the surface point along the measured surface's normal (the row uncertainty
# times how far a pixel of disparity moves the triangulated point along that normal: surface_uncertainty): steep
# skin seen square by the left camera slides its point along the surface, not off it, so its larger row
# uncertainty costs the surface little, while the same row uncertainty on skin facing the rig does.
# A sharp pair's slow matches are the steep skin's (its two views differ most), and they converge when given
# more iterations; a pair in which more than SLOW_PAIR_SHARE of the seeded matches did not converge within
# REFINE_ITERATIONS converges slowly everywhere (focus, docs/benchmarks.md) and gets no more. Otherwise the
# points that did not converge go on to REFINE_ITERATIONS_SHARP, and grown points get as many.
SLOW_PAIR_SHARE = 0.2
REFINE_ITERATIONS_SHARP = 40


def sharp_pair(converged: np.ndarray) -> bool:
    """Whether a pair whose matches converged (bool (n,)) within REFINE_ITERATIONS or not is a sharp one, whose
    slow matches get REFINE_ITERATIONS_SHARP: at most SLOW_PAIR_SHARE of them are slow (none matched: not)."""
    return len(converged) > 0 and float(np.mean(~np.asarray(converged, bool))) <= SLOW_PAIR_SHARE


def surface_uncertainty(rect: Rectification, pixels: np.ndarray, matched: np.ndarray, uncertainty: np.ndarray,
                        measured: np.ndarray, grid_shape: tuple) -> np.ndarray:
    """Each measured grid point's standard uncertainty (mm) along the normal of the surface its measured grid
    neighbours span: the row uncertainty (px) times the projection on that normal of the point's move per px of
    disparity; along the move itself (the left ray) where it has no neighbours to span a surface; inf where not
    measured."""
    out = np.full(len(pixels), np.inf)
    idx = np.flatnonzero(measured)
    if not len(idx):
        return out
    X = np.full((len(pixels), 3), np.nan)
    X[idx] = triangulate(rect, pixels[idx], matched[idx])
    moved = triangulate(rect, pixels[idx], matched[idx] - [1.0, 0.0]) - X[idx]  # per px more disparity
    G = X.reshape(*grid_shape, 3)
    tangents = []
    for axis in (1, 0):  # along the columns, then the rows: central differences, else one-sided
        central = np.full_like(G, np.nan)
        s = lambda a, b: tuple(slice(a, b) if k == axis else slice(None) for k in range(3))
        central[s(1, -1)] = G[s(2, None)] - G[s(None, -2)]
        forward, backward = np.full_like(G, np.nan), np.full_like(G, np.nan)
        forward[s(None, -1)] = G[s(1, None)] - G[s(None, -1)]
        backward[s(1, None)] = G[s(1, None)] - G[s(None, -1)]
        d = np.where(np.isnan(central), forward, central)
        d = np.where(np.isnan(d), backward, d)
        tangents.append(d.reshape(-1, 3)[idx])
    n = np.cross(*tangents)
    length = np.linalg.norm(n, axis=1)
    along = np.linalg.norm(moved, axis=1)
    has = np.isfinite(length) & (length > 0)
    along[has] = np.abs((moved[has] * n[has]).sum(1)) / length[has]
    out[idx] = np.asarray(uncertainty, float)[idx] * along
    return out


# Reliability-guided growth (Pan 2009): grid points with no SGBM seed, or whose match failed, next to valid ones are
# matched again from their best valid neighbour's warp moved by the grid step, outward while it finds new valid
# points, with the same validity tests (the seed change then against the neighbour's guess). SGBM leaves steep,
# foreshortened skin unseeded or seeds it badly; the neighbour's warp carries the foreshortening there. At most
# GROWTH_ROUNDS rounds (a ring of grid points each).
GROWTH_ROUNDS = 40
# Why a point may be matched again from a neighbour: a missing or bad seed, or a match that did not converge or
# drifted from it (its start was wrong). Untextured, across an opening or off the row: the images' fault, not the
# start's.
_REGROW = ("no disparity seed", "not converged", "low correlation", "far from its seed", "uncertain")
# Why a point's subset may be moved onto the skin (edge_centres): it reaches past the skin's edge.
_EDGE = ("untextured", "untextured in the right image", "across an opening")


# A point on textured skin whose subset reaches past the skin's edge (the outline, eyes, brows, lips) is matched
# with a subset moved onto the skin, up to radius - 1 px away (edge_centres), and its position is that subset's
# warp evaluated at the point: an extrapolation. A moved subset is held to stay on the skin: its untextured
# regions wider than 5 px (across_opening) may cover EDGE_OPENING_AREA of it, not OPENING_AREA, in either image
# (a subset partly over the outline's background follows the outline, and its warp at the point is off by up to
# a pixel). Rectified images have no vertical displacement anywhere, so the change of the warp's vertical part
# between the subset's centre and its point is the extrapolation's own error, seen where the truth is known; the
# point is kept when it is under EDGE_ROW_DRIFT_PX (the horizontal one, the disparity, is of the same order:
# docs/benchmarks.md, the rigs).
EDGE_OPENING_AREA = 0.05
EDGE_ROW_DRIFT_PX = 0.015


# A point on the skin whose centred subset reaches past the skin's edge (the outline, eyes, brows, an opening's
# rim) is matched with that subset truncated to the skin (correlation.icgn's weights; Ncorr truncates subsets at its
# region's boundary likewise): the pixels of the subset connected to its point through skin, no extrapolation. Skin:
# not untextured (untextured_lines), and at least SKIN_MARGIN_PX from an untextured region wider than 5 px. The
# margin keeps the outline's own contrast out: an occluding contour lies on other material in the other image. A
# subset is truncated where such a region covers at least EDGE_OPENING_AREA of it, keeps at least
# MASKED_MIN_SHARE of its pixels, and once matched under EDGE_OPENING_AREA of them may land off the skin in the
# right image (docs/benchmarks.md, the rigs, measured these values).
SKIN_MARGIN_PX = 3
MASKED_MIN_SHARE = 0.5


def skin_pixels(untextured: np.ndarray, wide: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """From untextured_lines' image: (skin, off) bool images, `off` the untextured regions wider than 5 px (`wide`:
    wide_untextured, computed here when not given) grown by SKIN_MARGIN_PX, `skin` the rest less every untextured
    pixel."""
    off = wide_untextured(untextured) if wide is None else wide
    off = cv2.dilate(off.astype(np.uint8), cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * SKIN_MARGIN_PX + 1,) * 2)).astype(bool)
    return ~off & ~untextured, off


def skin_subsets(skin: np.ndarray, off: np.ndarray, centres: np.ndarray, radius: int) -> np.ndarray:
    """Each subset's skin (k, (2 radius + 1)^2 bool, row by row; subsets at whole-pixel centres (k, 2) inside the
    image; skin, off: skin_pixels): the skin pixels connected to its centre, with the small holes they enclose (a
    speckle's flat core) but not `off`; all False where the centre itself is not skin."""
    n = 2 * radius + 1
    out = np.zeros((len(centres), n * n), bool)
    for i, (x, y) in enumerate(np.asarray(centres, int)):
        rows, cols = slice(y - radius, y + radius + 1), slice(x - radius, x + radius + 1)
        window = skin[rows, cols]
        if not window[radius, radius]:
            continue
        labels, _ = ndi.label(window)
        out[i] = (ndi.binary_fill_holes(labels == labels[radius, radius]) & ~off[rows, cols]).ravel()
    return out


def landed_off_skin(off: np.ndarray, centres: np.ndarray, parameters: np.ndarray, masks: np.ndarray,
                    radius: int) -> np.ndarray:
    """The share (k,) of each truncated subset's pixels (masks: skin_subsets) that its quadratic warp (parameters
    (k, 12), about `centres` (k, 2)) puts on `off` (skin_pixels) or outside the image."""
    h, w = off.shape
    ex, ey = correlation.subset_pixels(radius)
    basis = correlation.shape_basis(ex, ey, 6)
    x = np.rint(centres[:, :1] + ex + parameters[:, :6] @ basis.T)
    y = np.rint(centres[:, 1:] + ey + parameters[:, 6:] @ basis.T)
    bad = ~np.isfinite(x) | ~np.isfinite(y) | (x < 0) | (x >= w) | (y < 0) | (y >= h)
    xi = np.clip(np.nan_to_num(x), 0, w - 1).astype(int)
    yi = np.clip(np.nan_to_num(y), 0, h - 1).astype(int)
    bad |= off[yi, xi]
    return (bad & masks).sum(1) / np.maximum(masks.sum(1), 1)


def _shifted_warp(parameters: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Quadratic shape-function coefficients (k, 12: u then v, each 1, x, y, x^2/2, xy, y^2/2) re-expanded about a
    centre moved by (dx, dy) px: the same displacement field, written from the new centre."""
    out = parameters.copy()
    for o in (0, 6):
        a = parameters[:, o : o + 6]
        out[:, o] = a[:, 0] + a[:, 1] * dx + a[:, 2] * dy + 0.5 * a[:, 3] * dx**2 + a[:, 4] * dx * dy + 0.5 * a[:, 5] * dy**2
        out[:, o + 1] = a[:, 1] + a[:, 3] * dx + a[:, 4] * dy
        out[:, o + 2] = a[:, 2] + a[:, 4] * dx + a[:, 5] * dy
    return out


def _grow_from(valid: np.ndarray, candidates: np.ndarray, zncc: np.ndarray, grid_shape: tuple):
    """For every candidate grid point (bool (n,)) with a valid 4-neighbour: that neighbour with the highest ZNCC
    (index (n,), -1 where none) and the grid offset to it (rows, columns)."""
    rows, cols = grid_shape
    best = np.full(rows * cols, -1)
    score = np.full(rows * cols, -np.inf)
    idx = np.arange(rows * cols).reshape(rows, cols)
    v = valid.reshape(rows, cols)
    z = np.where(valid, zncc, -np.inf).reshape(rows, cols)
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        # the neighbour of (r, c) at (r + dr, c + dc)
        src = (slice(max(0, dr), rows + min(0, dr)), slice(max(0, dc), cols + min(0, dc)))
        dst = (slice(max(0, -dr), rows + min(0, -dr)), slice(max(0, -dc), cols + min(0, -dc)))
        better = np.zeros((rows, cols), bool)
        better[dst] = v[src] & (z[src] > score.reshape(rows, cols)[dst])
        better &= candidates.reshape(rows, cols)
        sv = score.reshape(rows, cols)
        bv = best.reshape(rows, cols)
        zs = np.full((rows, cols), -np.inf)
        zs[dst] = z[src]
        ns = np.full((rows, cols), -1)
        ns[dst] = idx[src]
        sv[better] = zs[better]
        bv[better] = ns[better]
    return best


def edge_centres(pixels: np.ndarray, radius: int, left_std: np.ndarray, right_std: np.ndarray,
                 open_left: np.ndarray, open_right: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """For grid points (n, 2) whose subsets reach past the skin's edge: the nearest subset centres (n, 2; whole px,
    up to radius - 1 px away along x and y, so that the subset still holds its point) whose subsets stay on the
    skin: every quarter textured (left_std, the local grey-level deviation over radius + 1 px, above TEXTURE_MIN)
    in the left image and, where the SGBM `seed` puts it, in the right one (right_std), and untextured regions
    (open_left, open_right: untextured_lines) covering under EDGE_OPENING_AREA of it in both. A point with no such
    centre keeps its own."""
    h, w = left_std.shape
    half = radius // 2 + 1
    reach = radius - 1  # the farthest move: its point stays inside the subset
    margin = radius + 3  # the moved subset stays in the image, with its spline's margin
    x, y = pixels[:, 0].astype(int), pixels[:, 1].astype(int)
    sample = lambda image, xx, yy: image[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)]
    wide_left, wide_right = wide_untextured(open_left), wide_untextured(open_right)  # once for every offset

    def fits(ox, oy, among):
        cx, cy = x[among] + ox, y[among] + oy
        out = (cx >= margin) & (cx < w - margin) & (cy >= margin) & (cy < h - margin)
        d = sample(seed, cx, cy)
        rx = np.rint(cx - np.nan_to_num(d)).astype(int)
        seeded = np.isfinite(d)
        for dy in (-half, half):
            for dx in (-half, half):
                out &= sample(left_std, cx + dx, cy + dy) > TEXTURE_MIN
                out &= ~seeded | ((rx + dx >= 0) & (rx + dx < w) & (sample(right_std, rx + dx, cy + dy) > TEXTURE_MIN))
        check = np.flatnonzero(out)
        out[check] = ~across_opening(open_left, np.column_stack([cx[check], cy[check]]), radius, EDGE_OPENING_AREA,
                                     wide_left)
        check = check[out[check] & seeded[check]]
        out[check] = ~across_opening(open_right, np.column_stack([rx[check], cy[check]]), radius, EDGE_OPENING_AREA,
                                     wide_right)
        return out

    centres = pixels.copy()
    todo = np.arange(len(pixels))
    offsets = sorted(((ox, oy) for ox in range(-reach, reach + 1) for oy in range(-reach, reach + 1) if ox or oy),
                     key=lambda o: (o[0] ** 2 + o[1] ** 2, o))
    for ox, oy in offsets:  # the nearest first
        if not len(todo):
            break
        hit = fits(ox, oy, todo)
        centres[todo[hit]] += (ox, oy)
        todo = todo[~hit]
    return centres


def reconstruct(rig: dict, left: np.ndarray, right: np.ndarray, step: int = default("measure.step_px"),
                radius: int = default("measure.subset_radius_px"), zncc_min: float = default("measure.zncc_min"),
                max_seed_change_px: float = 2.0, second_order: bool = True,
                near_mm: float = default("measure.near_mm"), far_mm: float = default("measure.far_mm"),
                grow: bool = True, shift: bool = False, truncate: bool = True, log=None) -> Reconstruction:
    say = log or (lambda message: None)
    rect = rectification(rig)
    left_r, right_r = rectify(rect, left, "left"), rectify(rect, right, "right")
    seed_report = {}
    seed = sgbm_seed(left_r, right_r, rect, near_mm, far_mm, report=seed_report)
    h, w = left_r.shape
    margin = radius + 2
    ys, xs = np.mgrid[margin : h - margin : step, margin : w - margin : step]
    grid_shape = ys.shape
    pixels = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    # Texture: a subset with no contrast cannot be matched (eyes, brows, background), and one whose quarter has
    # none straddles the edge of such a region (the outline, eyes, brows), where its warp does not fit either
    # (errors several times the skin's): skip both from the start.
    half = radius // 2 + 1
    quarter_std = _local_std(left_r, radius + 1)
    # The same in the right image where a subset landed: there the face's outline (and what the right camera sees
    # past its side, at a steep angle) cuts subsets that the left image shows whole.
    right_std = _local_std(right_r, radius + 1)
    open_left, open_right = untextured_lines(left_r), untextured_lines(right_r)
    # Opened once: every match below (a chunk, a growth round, a moved subset's offset) tests against them.
    wide_left, wide_right = wide_untextured(open_left), wide_untextured(open_right)
    (skin_left, off_left), (_, off_right) = skin_pixels(open_left, wide_left), skin_pixels(open_right, wide_right)
    # Each point's truncated subset (skin_subsets), if it has one: its row in mask_table, else -1.
    mask_row = np.full(len(pixels), -1)
    mask_table = np.zeros((0, (2 * radius + 1) ** 2), bool)
    centres = pixels.copy()  # each point's subset centre: the point, or one moved onto the skin (below)
    textured = np.ones(len(pixels), bool)
    for dy in (-half, half):
        for dx in (-half, half):
            textured &= quarter_std[ys.ravel() + dy, xs.ravel() + dx] > TEXTURE_MIN
    d0 = seed[ys.ravel(), xs.ravel()]
    todo = np.flatnonzero(np.isfinite(d0) & textured)
    status = np.where(textured, np.where(np.isfinite(d0), 0, 2), 1)
    say(f"{len(todo)} of {len(pixels)} grid points seeded by SGBM")
    matched = np.full_like(pixels, np.nan)
    uncertainty = np.full(len(pixels), np.inf)
    zncc = np.zeros(len(pixels))
    parameters = np.zeros((len(pixels), 12))
    ok = np.zeros(len(pixels), bool)
    fs, gs = correlation.spline(left_r), correlation.spline(right_r)
    fk = correlation.knots_of(fs)  # shared by every chunk and stage (the grid's centres are whole pixels)
    # The seed's slope starts the affine warp: a converging rig sees the face's sides much foreshortened in one
    # image against the other, far from a pure translation.
    slope = _seed_slope(seed, xs.ravel(), ys.ravel(), radius)
    from ..progress import progress

    guesses = np.full_like(pixels, np.nan)  # where each point's start put it: the seed change is against it

    def match(chunk, start, quadratic_terms=None, iterations=REFINE_ITERATIONS, keep_guess=False):
        """Match the grid points `chunk` from affine coefficients `start` (k, 6), the quadratic stage from the
        affine match plus `quadratic_terms` (k, 2, 3) when given; their results and status set. keep_guess: the
        seed change is checked against the point's earlier guess, not this start."""
        if not keep_guess:
            guesses[chunk] = centres[chunk] + start[:, [0, 3]]
        guess = guesses[chunk]
        c, at = centres[chunk], pixels[chunk] - centres[chunk]
        rows = mask_row[chunk]
        truncated = np.flatnonzero(rows >= 0)
        weights = None
        if len(truncated):
            weights = np.ones((len(chunk), mask_table.shape[1]))
            weights[truncated] = mask_table[rows[truncated]]
        initial = correlation.Match(guess, None, None, None, None, start)
        m = correlation.icgn(left_r, right_r, c, initial, radius=radius, reference_spline=fs,
                             deformed_spline=gs, reference_knots=fk, at=at, weights=weights)
        if second_order:
            if quadratic_terms is not None:
                p = np.zeros((len(chunk), 2, 6))
                p[:, :, :3] = m.parameters.reshape(-1, 2, 3)
                p[:, :, 3:] = quadratic_terms
                m = dataclasses.replace(m, parameters=p.reshape(-1, 12))
            m = correlation.icgn(left_r, right_r, c, m, radius=radius, shape="quadratic",
                                 max_iterations=iterations, reference_spline=fs, deformed_spline=gs,
                                 reference_knots=fk, at=at, weights=weights)
        matched[chunk] = m.position
        uncertainty[chunk] = m.uncertainty[:, 0]
        zncc[chunk] = m.zncc
        p = m.parameters.reshape(len(chunk), 2, -1)
        parameters[chunk] = 0.0
        parameters[chunk, : p.shape[2]] = p[:, 0]
        parameters[chunk, 6 : 6 + p.shape[2]] = p[:, 1]
        found = c + parameters[chunk][:, [0, 6]]  # where the subset's centre landed (m.position: the point's)
        moved = np.linalg.norm(found - guess, axis=1)
        right_textured = np.ones(len(chunk), bool)
        landed = np.rint(np.clip(np.nan_to_num(found, nan=-1e6), -1e6, 1e6)).astype(int)
        for dy in (-half, half):
            for dx in (-half, half):
                x, y = landed[:, 0] + dx, landed[:, 1] + dy
                inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
                right_textured &= inside & (right_std[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)] > TEXTURE_MIN)
        whole = ~(across_opening(open_left, c, radius, wide=wide_left)
                  | across_opening(open_right, found, radius, wide=wide_right))
        moved_off = np.flatnonzero(np.any(at != 0, axis=1))  # moved subsets stay on the skin in both images
        whole[moved_off] &= ~(across_opening(open_left, c[moved_off], radius, EDGE_OPENING_AREA, wide_left)
                              | across_opening(open_right, found[moved_off], radius, EDGE_OPENING_AREA, wide_right))
        if len(truncated):  # a truncated subset is judged by its skin pixels alone, where they landed
            right_textured[truncated] = True
            whole[truncated] = landed_off_skin(off_right, c[truncated], parameters[chunk[truncated]],
                                               mask_table[rows[truncated]], radius) < EDGE_OPENING_AREA
        checks = [m.converged, m.zncc >= zncc_min, moved <= max_seed_change_px,
                  np.abs(found[:, 1] - c[:, 1]) < 1.0, right_textured, whole]
        ok[chunk] = np.logical_and.reduce(checks)
        failed = np.zeros(len(chunk), int)
        for code, passed in zip(range(len(checks) + 2, 2, -1), checks[::-1]):
            failed[~passed] = code
        # A subset moved off its point: its warp extrapolated to the point drifts off the row (EDGE_ROW_DRIFT_PX).
        drift = np.abs((m.position[:, 1] - pixels[chunk, 1]) - (found[:, 1] - c[:, 1])) > EDGE_ROW_DRIFT_PX
        failed[ok[chunk] & drift] = STATUS.index("off the row at the edge")
        ok[chunk] &= ~drift
        status[chunk] = failed

    chunks = np.array_split(todo, max(1, len(todo) // 4000)) if len(todo) else []
    for chunk in progress(chunks, desc="reconstruct", unit="chunk"):
        start = np.zeros((len(chunk), 6))
        start[:, 0], start[:, 1:3] = -d0[chunk], -slope[chunk]
        match(chunk, start)
    iterations = REFINE_ITERATIONS
    slow = status[todo] == STATUS.index("not converged")
    if second_order and sharp_pair(~slow):
        iterations = REFINE_ITERATIONS_SHARP
        again = todo[slow]
        if len(again):  # on from where they stopped
            p = parameters[again]
            match(again, p[:, [0, 1, 2, 6, 7, 8]], p.reshape(-1, 2, 6)[:, :, 3:],
                  iterations - REFINE_ITERATIONS, keep_guess=True)
    say(f"{100 * slow.mean() if len(todo) else 0:.0f} % of the seeded matches needed more than {REFINE_ITERATIONS} "
        f"iterations: up to {iterations} given")
    was_untextured = status == STATUS.index("untextured")

    def match_from_seed(points):
        """Match grid points (indices) again, from the SGBM seed and its slope at their subset centres; those with no
        seed there are left to the growth below."""
        ex, ey = centres[points, 0].astype(int), centres[points, 1].astype(int)
        d0[points], slope[points] = seed[ey, ex], _seed_slope(seed, ex, ey, radius)
        status[points] = STATUS.index("no disparity seed")
        seeded = points[np.isfinite(d0[points])]
        if len(seeded):
            start = np.zeros((len(seeded), 6))
            start[:, 0], start[:, 1:3] = -d0[seeded], -slope[seeded]
            match(seeded, start, iterations=iterations)

    if shift:
        # A point on textured skin whose subset reaches past the skin's edge (untextured in either image, or across
        # an opening) is matched again with a subset moved onto the skin (edge_centres); its position is that
        # subset's warp evaluated at the point. One without a seed there is left to the growth below.
        edge = np.flatnonzero(np.isin(status, [STATUS.index(name) for name in _EDGE])
                              & (quarter_std[ys.ravel(), xs.ravel()] > TEXTURE_MIN))
        centres[edge] = edge_centres(pixels[edge], radius, quarter_std, right_std, open_left, open_right, seed)
        edge = edge[np.any(centres[edge] != pixels[edge], axis=1)]
        match_from_seed(edge)
        say(f"{len(edge)} grid points at the skin's edge matched with a subset moved onto it")
    if truncate:
        # A point on the skin whose centred subset reaches past the skin's edge: matched again with its subset
        # truncated to the skin (skin_subsets) where enough of it is skin with texture. One without a seed there is
        # left to the growth below, which keeps the truncation.
        edge = np.flatnonzero(np.isin(status, [STATUS.index(name) for name in _EDGE]) & (mask_row < 0)
                              & np.all(centres == pixels, axis=1))
        masks = skin_subsets(skin_left, off_left, centres[edge], radius)
        ex, ey = (v.astype(int) for v in correlation.subset_pixels(radius))
        cx, cy = centres[edge, 0].astype(int)[:, None], centres[edge, 1].astype(int)[:, None]
        window = lambda image: image[cy + ey, cx + ex]
        # Truncated by a wide untextured region (at least EDGE_OPENING_AREA of it `off`: the outline's background, an
        # eye, a brow; not the flat lines a blurred pair has inside its skin, nor a subset that failed on texture
        # alone), and textured as the centred quarter test asks, over its skin: each quadrant mostly skin.
        fit = (masks.mean(1) >= MASKED_MIN_SHARE) & (window(off_left).mean(1) >= EDGE_OPENING_AREA)
        grey = window(left_r)
        for quadrant in ((ex <= 0) & (ey <= 0), (ex >= 0) & (ey <= 0), (ex <= 0) & (ey >= 0), (ex >= 0) & (ey >= 0)):
            inside = masks & quadrant
            kept = np.maximum(inside.sum(1), 1)
            mean = (grey * inside).sum(1) / kept
            spread = np.sqrt(np.maximum((grey**2 * inside).sum(1) / kept - mean**2, 0))
            fit &= (inside.sum(1) < 0.5 * quadrant.sum()) | (spread > TEXTURE_MIN)
        edge, masks = edge[fit], masks[fit]
        mask_row[edge] = len(mask_table) + np.arange(len(edge))
        mask_table = np.concatenate([mask_table, masks])
        match_from_seed(edge)
        say(f"{len(edge)} grid points at the skin's edge matched with their subset truncated to the skin")
    limit = np.inf

    def judge(points):
        """The uncertainty test on `points` (indices) that passed the other checks, against `limit`."""
        sigma = surface_uncertainty(rect, pixels, matched, uncertainty, ok, grid_shape)
        uncertain = np.zeros(len(pixels), bool)
        uncertain[points] = ok[points] & (sigma[points] > limit)
        ok[uncertain] = False
        status[uncertain] = STATUS.index("uncertain")

    if ok.any():  # against the pair's own noise: the median over the points that passed the other checks
        sigma = surface_uncertainty(rect, pixels, matched, uncertainty, ok, grid_shape)
        limit = UNCERTAINTY_FACTOR * np.median(sigma[ok])
        judge(np.flatnonzero(ok))
    if grow and ok.any():
        regrow = np.isin(status, [STATUS.index(name) for name in _REGROW])
        tried = np.zeros(len(pixels), bool)  # each point is started from a neighbour once
        grown = 0
        for _ in range(GROWTH_ROUNDS):
            source = _grow_from(ok, regrow & ~tried, zncc, grid_shape)
            chunk = np.flatnonzero(source >= 0)
            if not len(chunk):
                break
            tried[chunk] = True
            nb = source[chunk]
            shifted = _shifted_warp(parameters[nb], centres[chunk, 0] - centres[nb, 0], centres[chunk, 1] - centres[nb, 1])
            match(chunk, shifted[:, [0, 1, 2, 6, 7, 8]], shifted.reshape(-1, 2, 6)[:, :, 3:], iterations)
            judge(chunk)
            new = int(ok[chunk].sum())
            grown += new
            if not new:
                break
        say(f"{grown} grid points grown from their valid neighbours")
    # A point whose moved subset failed too stays untextured: the face region (face_region) is the same with or
    # without moved subsets.
    status[was_untextured & ~ok] = STATUS.index("untextured")
    outliers = correlation_outliers(zncc, ok, grid_shape)
    ok &= ~outliers
    status[outliers] = STATUS.index("poor correlation for its neighbours")
    if (ok & (mask_row >= 0)).any():
        # A truncated subset's disparity against its neighbours' (the normalised median test that takes get, with its
        # 5 x 5 fallback): at the skin's edge what is left of a subset can fit other texture with a high ZNCC.
        odd = displacement_outliers((matched - pixels)[:, :1], ok, grid_shape) & (mask_row >= 0)
        ok &= ~odd
        status[odd] = STATUS.index("poor correlation for its neighbours")
    points = np.full((len(pixels), 3), np.nan)
    points[ok] = triangulate(rect, pixels[ok], matched[ok])
    # Where each grid point lies in the original left image (the tracking stage works there).
    mapx, mapy = rect.maps_left
    pixels_left = np.column_stack([mapx[ys.ravel(), xs.ravel()], mapy[ys.ravel(), xs.ravel()]]).astype(float)
    say(f"{ok.sum()} points valid (ZNCC >= {zncc_min})")
    say(f"{int((ok & np.any(centres != pixels, axis=1)).sum())} of them matched with a subset moved onto the skin "
        f"at its edge, {int((ok & (mask_row >= 0)).sum())} with one truncated to the skin")
    rec = Reconstruction(pixels, matched, points, zncc, ok, grid_shape, pixels_left, status, seed_report,
                         uncertainty=uncertainty, centres=centres if np.any(centres != pixels) else None,
                         truncated=mask_row >= 0 if (mask_row >= 0).any() else None)
    rec.coverage = face_coverage(rec, left_r, right_r)
    return rec


def face_region(status: np.ndarray, grid_shape: tuple) -> np.ndarray:
    """The face region on the grid: the largest connected part of the grid points with texture or a valid
    measurement, closed over small gaps and with its holes (eyes, brows, nostrils) filled in. A camera that sees
    the face sharply and a texture that correlates would measure all of it but the holes."""
    mask = (status != STATUS.index("untextured")).reshape(grid_shape)
    mask = ndi.binary_opening(mask, np.ones((3, 3)))  # drops isolated textured noise in the background
    labels, n = ndi.label(ndi.binary_closing(mask, np.ones((3, 3)), iterations=2))
    if n == 0:
        return np.zeros(len(status), bool)
    largest = 1 + int(np.argmax(ndi.sum(np.ones_like(labels), labels, index=np.arange(1, n + 1))))
    return ndi.binary_fill_holes(labels == largest).ravel()


def face_coverage(rec: Reconstruction, left_r: np.ndarray, right_r: np.ndarray) -> dict:
    """How much of the face region (face_region) is valid, why the rest is not (a count per STATUS), and the
    rows' misalignment the images show (px: the vertical shift of their best overall match, 0 for a rig file
    that rectifies them)."""
    region = face_region(rec.status, rec.grid_shape)
    lost = region & ~rec.valid
    report = {"coverage": float(rec.valid[region].mean()) if region.any() else 0.0,
              "face_region_points": int(region.sum()), "valid_points": int(rec.valid.sum()),
              "lost": {STATUS[c]: int((rec.status[lost] == c).sum()) for c in range(1, len(STATUS))}}
    dy = float("nan")
    if region.any():
        x0, y0 = rec.pixels[region].min(axis=0).astype(int)
        x1, y1 = rec.pixels[region].max(axis=0).astype(int) + 1
        a, b = left_r[y0:y1, x0:x1].astype(np.float64), right_r[y0:y1, x0:x1].astype(np.float64)
        if min(a.shape) >= 16:
            window = cv2.createHanningWindow(a.shape[::-1], cv2.CV_64F)
            (_, dy), _ = cv2.phaseCorrelate(a, b, window)
    report["row_misalignment_px"] = dy
    return report


def coverage_cause(report: dict, seed_report: dict | None = None, near_mm=None, far_mm=None) -> str:
    """What the coverage report shows as the main reason the face region was not measured, in words."""
    lost = report["lost"]
    if report["face_region_points"] == 0:
        return ("texture or focus: no textured face region in the left image (black, constant or far out-of-focus "
                "image)")
    total = report["face_region_points"]
    dy = report.get("row_misalignment_px", float("nan"))
    share = lambda *names: sum(lost.get(n, 0) for n in names) / total
    causes = {
        "texture": share("untextured"),
        "disparity": share("no disparity seed"),
        "matching": share("not converged", "low correlation", "far from its seed", "uncertain"),
        "rows": share("off the epipolar row"),
    }
    main = max(causes, key=causes.get)
    if np.isfinite(dy) and abs(dy) > 1.0 or main == "rows":
        return (f"rectification: the images' rows are {abs(dy):.1f} px apart where the face is; the rig file does "
                f"not fit these images (another rig, moved cameras, or left and right swapped)")
    if main == "texture":
        return (f"texture or focus: {100 * causes['texture']:.0f} % of the face region has too little contrast "
                f"to correlate (grey-level deviation under {TEXTURE_MIN:g} in a subset's quarter): low contrast, "
                f"an out-of-focus lens, or skin without a speckle pattern")
    if main == "disparity":
        volume = f" ({near_mm:g}-{far_mm:g} mm, measure.near_mm/far_mm)" if near_mm is not None else ""
        return (f"disparity range: {100 * causes['disparity']:.0f} % of the face region found no match within the "
                f"disparities searched for the working volume{volume}; the face may be outside it")
    return (f"matching (focus, noise or compression): {100 * causes['matching']:.0f} % of the face region matched "
            f"poorly (low ZNCC or no convergence): an out-of-focus lens, sensor noise, JPEG compression, or subsets "
            f"too small for them (measure.subset_radius_px)")


def view_images(folder) -> tuple[pathlib.Path, pathlib.Path]:
    """A view's folder (a take's, the neutral's): its left and right images, each left.* / right.* of any image
    suffix (a multi-page TIFF is a burst of frames, averaged when read); none or several of a side is an error."""
    from .calibrate import IMAGE_SUFFIXES

    folder = pathlib.Path(folder)
    found = []
    for side in ("left", "right"):
        paths = sorted(p for p in folder.glob(f"{side}.*") if p.suffix.lower() in IMAGE_SUFFIXES)
        if len(paths) != 1:
            raise MeasurementError(f"{folder}: {'no' if not paths else 'more than one'} {side} image "
                                   f"({', '.join(p.name for p in paths) or side + '.png, .jpg or .tif'})")
        found.append(paths[0])
    return found[0], found[1]


def read_image_pair(left_path, right_path, rig: dict | None = None, rig_path="rig") -> tuple[np.ndarray, np.ndarray]:
    """Both images of a view, grey 8 bit; refused when missing, unreadable, of different sizes, or of another
    resolution than the rig's."""
    from .calibrate import CalibrationError, read_grey

    images = []
    for path in (left_path, right_path):
        try:
            images.append(read_grey(path))
        except CalibrationError as exc:
            raise MeasurementError(str(exc)) from exc
    for path, image in zip((left_path, right_path), images):
        # A black or constant image has nothing to correlate: say so, not what the matcher makes of it.
        low, high = np.percentile(image[::4, ::4], [1, 99])
        if high - low < 10:
            raise MeasurementError(f"{path}: almost uniform (grey levels {low:.0f} to {high:.0f} on 98 % of it): a "
                                   f"black or constant image has no texture to match (exposure, lens cap, lights?)")
    (h1, w1), (h2, w2) = images[0].shape, images[1].shape
    if (h1, w1) != (h2, w2):
        raise MeasurementError(f"{left_path} is {w1}x{h1} px but {right_path} is {w2}x{h2} px")
    if rig is not None and tuple(rig["image_size"]) != (w1, h1):
        w, h = rig["image_size"]
        raise MeasurementError(f"{left_path} is {w1}x{h1} px but the rig file {rig_path} was calibrated at {w}x{h} px")
    return images[0], images[1]


def measure_neutral(rig_path, left_path, right_path, out_dir, step: int = default("measure.step_px"),
                    radius: int = default("measure.subset_radius_px"), zncc_min: float = default("measure.zncc_min"),
                    colmap: bool = True, attrs: dict | None = None, near_mm: float = default("measure.near_mm"),
                    far_mm: float = default("measure.far_mm"), min_coverage: float = default("measure.min_coverage"),
                    log=None) -> Reconstruction:
    """`facemodes reconstruct`: the rig file and the neutral's two images to DIR/neutral.{h5,ply}, DIR/left.png
    and, with `colmap`, a COLMAP workspace DIR/colmap (docs/colmap-workspace.md)."""
    from ..io.rig import RigFileError, read_rig

    try:
        rig = read_rig(rig_path)
    except RigFileError as exc:
        raise MeasurementError(str(exc)) from exc
    if not 0 < near_mm < far_mm:
        raise MeasurementError(f"measure.near_mm {near_mm} and far_mm {far_mm}: the working volume needs "
                               f"0 < near_mm < far_mm")
    left, right = read_image_pair(left_path, right_path, rig, rig_path)
    say = log or (lambda message: None)
    rec = reconstruct(rig, left, right, step=step, radius=radius, zncc_min=zncc_min, near_mm=near_mm,
                      far_mm=far_mm, log=log)
    cov = rec.coverage
    lost = ", ".join(f"{name} {100 * n / max(1, cov['face_region_points']):.1f} %" for name, n in cov["lost"].items() if n)
    say(f"measured {100 * cov['coverage']:.1f} % of the face region ({cov['face_region_points']} grid points)"
        + (f"; not measured: {lost}" if lost else ""))
    if rec.valid.sum() < 3 or cov["coverage"] < min_coverage:
        raise MeasurementError(
            f"{left_path}, {right_path}: measured {100 * cov['coverage']:.0f} % of the face region, under "
            f"measure.min_coverage {100 * min_coverage:.0f} %; cause: "
            + coverage_cause(cov, rec.seed_report, near_mm, far_mm))
    coverage_attrs = {"face_coverage": cov["coverage"], "face_region_points": cov["face_region_points"],
                      "row_misalignment_px": cov["row_misalignment_px"], "near_mm": near_mm, "far_mm": far_mm,
                      "min_coverage": min_coverage,
                      **{f"lost_{name.replace(' ', '_')}": n for name, n in cov["lost"].items()}}
    also = None
    if colmap:
        from .colmap_workspace import write_workspace

        def also(folder):
            # Made inside the neutral's temporary folder: its messages name the folder it is renamed to.
            write_workspace(folder / "colmap", rig, left, right, rec,
                            log=lambda message: say(message.replace(str(folder), str(out_dir))))
    from ..io.rig import rig_sha256

    write_neutral(out_dir, rec, left, {"left_image": str(left_path), "right_image": str(right_path),
                                       "rig_file": str(rig_path), "rig_sha256": rig_sha256(rig), "step_px": step, "subset_radius_px": radius,
                                       "zncc_min": zncc_min, **coverage_attrs, **(attrs or {})}, also=also)
    return rec
