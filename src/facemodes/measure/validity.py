"""Which subset matches to keep: the validity tests of the neutral's reconstruction and of a take's tracking.

A match is kept only where its subset has texture in both images and lies on one surface (untextured_lines,
across_opening; at the skin's edge skin_pixels, skin_subsets, landed_off_skin), where it converged
(REFINE_ITERATIONS, sharp_pair), where it is about as certain as the pair's other matches (UNCERTAINTY_FACTOR,
surface_uncertainty) and where it agrees with its grid neighbours (correlation_outliers, displacement_outliers).
A point that fails is masked, not invented; STATUS names the first test a neutral grid point failed. The values
were measured on the phantom's rigs and on the real face (docs/benchmarks.md).
"""

from __future__ import annotations

import cv2
import numpy as np
import scipy.ndimage as ndi

from . import correlation
from .stereo import Rectification, triangulate


# Grey-level standard deviation below which a subset's quarter counts as untextured (8-bit images).
TEXTURE_MIN = 8.0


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
    not the speckle's flat cores. scipy's binary_opening (5 x 5, nothing past the border), by OpenCV's erosion and
    dilation with the border at 0: the same pixels, faster."""
    square = np.ones((5, 5), np.uint8)
    morph = lambda op, a: op(a, square, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return morph(cv2.dilate, morph(cv2.erode, np.asarray(untextured, np.uint8))).astype(bool)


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
    textured = (~np.asarray(untextured, bool)).astype(np.uint8)
    for i in idx:
        x, y = c[i]
        # The textured parts, 4-connected as ndi.label's default (OpenCV's labelling costs a subset less).
        labelled, labels = cv2.connectedComponents(textured[y - radius : y + radius + 1, x - radius : x + radius + 1],
                                                   connectivity=4)
        if labelled - 1 >= 2:  # (label 0: the untextured pixels)
            out[i] = np.sort(np.bincount(labels.ravel())[1:])[-2] >= OPENING_SHARE * n * n
    return out


# A match whose ZNSSD (1 - ZNCC) is OUTLIER_FACTOR times its 5 x 5 grid neighbours' median and above OUTLIER_FLOOR
# fits a subset its neighbours' texture fits well: skin seen so obliquely (the chin's underside) that the two views
# of the subset differ by more than the shape function follows, and whose match is off by several times the rest.
# Relative to the neighbours, so that a noisier camera, which lowers every ZNCC, keeps its measurement.
OUTLIER_FACTOR = 3.0
OUTLIER_FLOOR = 0.01


def nanmedian_last(a: np.ndarray) -> np.ndarray:
    """np.nanmedian(a, axis=-1), the same values, from one sort (NaN sorts last): numpy's goes through masked
    arrays for the many short rows these tests take medians of. All-NaN rows give NaN."""
    a = np.sort(a, axis=-1)
    count = np.sum(~np.isnan(a), axis=-1)
    lower = np.take_along_axis(a, np.maximum((count - 1) // 2, 0)[..., None], -1)[..., 0]
    upper = np.take_along_axis(a, np.maximum(count // 2, 0)[..., None], -1)[..., 0]
    with np.errstate(invalid="ignore"):
        middle = np.where(count % 2 == 1, lower, (lower + upper) / 2.0)
    return np.where(count > 0, middle, np.nan)


def correlation_outliers(zncc: np.ndarray, valid: np.ndarray, grid_shape: tuple) -> np.ndarray:
    """Valid grid points (n,) whose 1 - ZNCC exceeds OUTLIER_FACTOR times the median over the valid points of
    their 5 x 5 grid neighbourhood, and OUTLIER_FLOOR."""
    from numpy.lib.stride_tricks import sliding_window_view

    bad = np.where(valid, 1.0 - np.asarray(zncc, float), np.nan).reshape(grid_shape)
    windows = sliding_window_view(np.pad(bad, 2, constant_values=np.nan), (5, 5)).reshape(*grid_shape, 25)
    count = np.isfinite(windows).sum(-1)
    median = nanmedian_last(np.where(count[..., None] > 0, windows, 0.0)).ravel()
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
                          threshold: float = MEDIAN_TEST_THRESHOLD, eps_px: float = MEDIAN_TEST_EPS_PX,
                          lines: tuple | None = None, plane_test=None) -> np.ndarray:
    """Valid grid points (n,) whose motion (n, k) px fails the normalised median test in any component, against the
    least-squares plane through the valid points of their 3 x 3 grid neighbourhood (at least 3, not on one line),
    or of their 5 x 5 one where the 3 x 3 holds fewer (a point left almost alone at the edge of what was tracked,
    where gross errors gather); a point with fewer in its 5 x 5 is not judged. lines: (row positions, column
    positions) of a grid whose rows and columns are not evenly spaced (a neutral's grid thinned at a fractional
    stride: live.reading.thinned), the planes then fitted where the neighbours are; None: evenly spaced.
    plane_test: _plane_test's compiled twin (measure.compiled.plane_test), or None for numpy's."""
    test = plane_test or _plane_test
    outlier, judged = test(motion, valid, grid_shape, 1, threshold, eps_px, lines)
    wide, wide_judged = test(motion, valid, grid_shape, 2, threshold, eps_px, lines)
    return outlier | (wide & wide_judged & ~judged)


def _plane_test(motion, valid, grid_shape, half, threshold, eps_px, lines=None):
    """displacement_outliers over the (2 half + 1)^2 neighbourhood: (outliers, judged), both (n,) bool."""
    from numpy.lib.stride_tricks import sliding_window_view

    motion = np.asarray(motion, float)
    k, size = motion.shape[1], 2 * half + 1
    grid = np.where(valid[:, None], motion, np.nan).reshape(*grid_shape, k)
    pad = ((half, half), (half, half), (0, 0))
    windows = sliding_window_view(np.pad(grid, pad, constant_values=np.nan), (size, size), (0, 1))
    centre = size * size // 2
    neighbours = np.delete(windows.reshape(-1, k, size * size), centre, axis=2)  # (n, k, m): those around each
    present = np.isfinite(neighbours[:, 0])  # (n, m)
    if lines is None:
        dy, dx = np.delete(np.mgrid[-half : half + 1, -half : half + 1].reshape(2, -1), centre, axis=1)
        basis = np.column_stack([np.ones(len(dx)), dx, dy])  # a plane about the centre: its value there first
        normal = np.einsum("nj,ja,jb->nab", present, basis, basis)
    else:  # each point's neighbours where its lines put them (grid steps of the unthinned grid)
        ry, cx = (np.pad(np.asarray(v, float), half, mode="linear_ramp",
                         end_values=(v[0] - half, v[-1] + half)) for v in lines)
        r, c = np.arange(grid_shape[0]), np.arange(grid_shape[1])
        offsets = np.delete(np.mgrid[0:size, 0:size].reshape(2, -1), centre, axis=1)  # (2, m) in the window
        dy = (ry[r[:, None] + offsets[0][None]] - ry[r + half][:, None])[:, None, :]  # (rows, 1, m)
        dx = (cx[c[:, None] + offsets[1][None]] - cx[c + half][:, None])[None, :, :]  # (1, cols, m)
        dy, dx = (np.broadcast_to(a, (*grid_shape, len(offsets[0]))).reshape(-1, len(offsets[0])) for a in (dy, dx))
        basis = np.stack([np.ones_like(dx), dx, dy], axis=-1)  # (n, m, 3)
        normal = np.einsum("nj,nja,njb->nab", present, basis, basis)
    judged = valid & (present.sum(1) >= 3) & (np.abs(np.linalg.det(normal)) > 1e-6)
    outlier = np.zeros(len(valid), bool)
    if judged.any():
        u = np.nan_to_num(neighbours[judged])  # (j, k, m)
        b, ma = (basis, "ma") if basis.ndim == 2 else (basis[judged], "jma")  # shared, or each point's
        plane = np.linalg.solve(normal[judged][:, None], np.einsum(f"jkm,{ma}->jka", u, b)[..., None])[..., 0]
        fitted = np.einsum(f"jka,{ma}->jkm", plane, b)
        spread = nanmedian_last(np.where(present[judged][:, None], np.abs(u - fitted), np.nan))
        residual = np.abs(motion[judged] - plane[:, :, 0]) / (spread + eps_px)
        outlier[judged] = (residual > threshold).any(axis=1)
    return outlier, judged



def local_std(image: np.ndarray, size: int) -> np.ndarray:
    """Grey-level standard deviation over a size x size window around every pixel."""
    return np.sqrt(np.maximum(cv2.blur(image**2, (size, size)) - cv2.blur(image, (size, size)) ** 2, 0))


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
# A take's match this certain passes whatever its pair's median (px): a frame identical to the reference (the
# neutral read again, noise and all) matches almost exactly, and a relative test there would mask by rounding.
# A take's own camera noise puts the median far above it.
UNCERTAINTY_FLOOR_PX = 1e-3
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
