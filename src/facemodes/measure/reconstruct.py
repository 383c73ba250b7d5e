"""The measured neutral face: rectify, a dense SGBM seed, IC-GN subset refinement, triangulation, a grid mesh.

The quadratic shape function removes the curvature bias an affine one leaves. Accuracy against the phantom's
truth: docs/benchmarks.md, with the command that prints it. The files (neutral.h5, neutral.ply, left.png) and
the COLMAP workspace: docs/measurement-files.md, docs/colmap-workspace.md.

Points are measured on a regular grid of the rectified left image (every `step` px); each is a subset matched in
the rectified right image, seeded by OpenCV's semi-global block matching and refined by IC-GN (affine, then
quadratic; ZNSSD; bicubic B-spline: facemodes.measure.correlation). A point whose subset has an untextured quarter, whose
correlation is poor (ZNCC below `zncc_min`), whose refinement did not converge, that moved far from its seed or
whose surface point is far less certain than the pair's others is masked, not invented
(the tests: facemodes.measure.validity). Points SGBM left unseeded or whose match failed are matched again from a valid neighbour's
warp, growing outward (reliability-guided, Pan 2009). A point on the skin whose centred subset reaches past the
skin's edge (the outline, eyes, brows, lips) is matched with that subset truncated to the skin (truncate=True, the
default; skin_subsets). With shift=True (off by default: on the real face it
measured points in the lips' slit, docs/benchmarks.md), a point on textured skin whose subset reaches past the
skin's edge (the outline, eyes, brows, lips) is matched with a subset moved onto the skin, its position that
subset's warp evaluated at the point (edge_centres). Output in the left camera's frame, mm.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import scipy.ndimage as ndi

from . import correlation, validity
from .stereo import Rectification, disparity_range, rectification, rectify, triangulate
from .validity import EDGE_OPENING_AREA, STATUS, TEXTURE_MIN, across_opening, wide_untextured
from ..config import default
from ..io.images import read_image_pair
from ..io.neutral import MeasurementError, Reconstruction, write_neutral
from ..io.rig import Rig
from ..progress import progress


# Disparities one SGBM pass searches at most: SGBM's time grows with the range (its memory too), so a wider range
# is searched on images downscaled by a power of 2 until it fits.
SGBM_MAX_DISPARITIES = 256
SGBM_BLOCK = 7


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


class PairMatching:
    """The matching of one rectified pair's grid points, step by step (reconstruct runs the steps in order): what
    each grid point's subset is (centred, moved onto the skin, or truncated to it), where its match landed, how well
    and, once judged, whether it is valid and why not (STATUS). Arrays per grid point, in grid order."""

    def __init__(self, rect: Rectification, left_r: np.ndarray, right_r: np.ndarray, seed: np.ndarray, step: int,
                 radius: int, zncc_min: float, max_seed_change_px: float, second_order: bool):
        self.rect, self.left_r, self.right_r, self.seed = rect, left_r, right_r, seed
        self.radius, self.zncc_min, self.max_seed_change_px = radius, zncc_min, max_seed_change_px
        self.second_order = second_order
        h, w = left_r.shape
        margin = radius + 2
        ys, xs = np.mgrid[margin : h - margin : step, margin : w - margin : step]
        self.grid_shape, self.ys, self.xs = ys.shape, ys.ravel(), xs.ravel()
        self.pixels = np.column_stack([self.xs, self.ys]).astype(float)
        n = len(self.pixels)
        # Texture: a subset with no contrast cannot be matched (eyes, brows, background), and one whose quarter has
        # none straddles the edge of such a region (the outline, eyes, brows), where its warp does not fit either
        # (errors several times the skin's): skip both from the start.
        self.half = radius // 2 + 1
        self.quarter_std = validity.local_std(left_r, radius + 1)
        # The same in the right image where a subset landed: there the face's outline (and what the right camera
        # sees past its side, at a steep angle) cuts subsets that the left image shows whole.
        self.right_std = validity.local_std(right_r, radius + 1)
        self.open_left, self.open_right = validity.untextured_lines(left_r), validity.untextured_lines(right_r)
        # Opened once: every match (a chunk, a growth round, a moved subset's offset) tests against them.
        self.wide_left = validity.wide_untextured(self.open_left)
        self.wide_right = validity.wide_untextured(self.open_right)
        (self.skin_left, self.off_left), (_, self.off_right) = (validity.skin_pixels(self.open_left, self.wide_left),
                                                                validity.skin_pixels(self.open_right, self.wide_right))
        # Each point's truncated subset (skin_subsets), if it has one: its row in mask_table, else -1.
        self.mask_row = np.full(n, -1)
        self.mask_table = np.zeros((0, (2 * radius + 1) ** 2), bool)
        self.centres = self.pixels.copy()  # each point's subset centre: the point, or one moved onto the skin
        textured = np.ones(n, bool)
        for dy in (-self.half, self.half):
            for dx in (-self.half, self.half):
                textured &= self.quarter_std[self.ys + dy, self.xs + dx] > validity.TEXTURE_MIN
        self.d0 = seed[self.ys, self.xs]
        self.seeded = np.flatnonzero(np.isfinite(self.d0) & textured)
        self.status = np.where(textured, np.where(np.isfinite(self.d0), 0, 2), 1)
        self.matched = np.full_like(self.pixels, np.nan)
        self.uncertainty = np.full(n, np.inf)
        self.zncc = np.zeros(n)
        self.parameters = np.zeros((n, 12))
        self.ok = np.zeros(n, bool)
        self.guesses = np.full_like(self.pixels, np.nan)  # where each point's start put it: the seed change is against it
        self.fs, self.gs = correlation.spline(left_r), correlation.spline(right_r)
        self.fk = correlation.knots_of(self.fs)  # shared by every chunk and step (the grid's centres are whole pixels)
        # The seed's slope starts the affine warp: a converging rig sees the face's sides much foreshortened in one
        # image against the other, far from a pure translation.
        self.slope = _seed_slope(seed, self.xs, self.ys, radius)
        self.iterations = validity.REFINE_ITERATIONS
        self.limit = np.inf  # the uncertainty test's, once judge_uncertainty has set it

    def _weights(self, chunk):
        """The truncated subsets' pixel weights for the points `chunk` (None when none of them is truncated)."""
        rows = self.mask_row[chunk]
        truncated = np.flatnonzero(rows >= 0)
        if not len(truncated):
            return truncated, None
        weights = np.ones((len(chunk), self.mask_table.shape[1]))
        weights[truncated] = self.mask_table[rows[truncated]]
        return truncated, weights

    def match(self, chunk, start, quadratic_terms=None, iterations=None, keep_guess=False):
        """Match the grid points `chunk` from affine coefficients `start` (k, 6), the quadratic stage from the
        affine match plus `quadratic_terms` (k, 2, 3) when given; their results and status set. keep_guess: the
        seed change is checked against the point's earlier guess, not this start."""
        if not keep_guess:
            self.guesses[chunk] = self.centres[chunk] + start[:, [0, 3]]
        c, at = self.centres[chunk], self.pixels[chunk] - self.centres[chunk]
        truncated, weights = self._weights(chunk)
        initial = correlation.Match(self.guesses[chunk], None, None, None, None, start)
        common = dict(radius=self.radius, reference_spline=self.fs, deformed_spline=self.gs,
                      reference_knots=self.fk, at=at, weights=weights)
        m = correlation.icgn(self.left_r, self.right_r, c, initial, **common)
        if self.second_order:
            if quadratic_terms is not None:
                p = np.zeros((len(chunk), 2, 6))
                p[:, :, :3] = m.parameters.reshape(-1, 2, 3)
                p[:, :, 3:] = quadratic_terms
                m = dataclasses.replace(m, parameters=p.reshape(-1, 12))
            m = correlation.icgn(self.left_r, self.right_r, c, m, shape="quadratic",
                                 max_iterations=validity.REFINE_ITERATIONS if iterations is None else iterations,
                                 **common)
        self.matched[chunk] = m.position
        self.uncertainty[chunk] = m.uncertainty[:, 0]
        self.zncc[chunk] = m.zncc
        p = m.parameters.reshape(len(chunk), 2, -1)
        self.parameters[chunk] = 0.0
        self.parameters[chunk, : p.shape[2]] = p[:, 0]
        self.parameters[chunk, 6 : 6 + p.shape[2]] = p[:, 1]
        self._judge_match(chunk, m, truncated)

    def _judge_match(self, chunk, m: correlation.Match, truncated) -> None:
        """The tests of one match of the points `chunk` (m: its result; truncated: which of them have a truncated
        subset): each point's status the first test it failed, in STATUS's order."""
        c, at = self.centres[chunk], self.pixels[chunk] - self.centres[chunk]
        h, w = self.left_r.shape
        found = c + self.parameters[chunk][:, [0, 6]]  # where the subset's centre landed (m.position: the point's)
        with np.errstate(over="ignore"):  # a diverged match is inf away: refused as moved too far
            moved = np.linalg.norm(found - self.guesses[chunk], axis=1)
        right_textured = np.ones(len(chunk), bool)
        landed = np.rint(np.clip(np.nan_to_num(found, nan=-1e6), -1e6, 1e6)).astype(int)
        for dy in (-self.half, self.half):
            for dx in (-self.half, self.half):
                x, y = landed[:, 0] + dx, landed[:, 1] + dy
                inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
                right_textured &= inside & (self.right_std[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)]
                                            > validity.TEXTURE_MIN)
        across = validity.across_opening
        whole = ~(across(self.open_left, c, self.radius, wide=self.wide_left)
                  | across(self.open_right, found, self.radius, wide=self.wide_right))
        moved_off = np.flatnonzero(np.any(at != 0, axis=1))  # moved subsets stay on the skin in both images
        edge_area = validity.EDGE_OPENING_AREA
        whole[moved_off] &= ~(across(self.open_left, c[moved_off], self.radius, edge_area, self.wide_left)
                              | across(self.open_right, found[moved_off], self.radius, edge_area, self.wide_right))
        if len(truncated):  # a truncated subset is judged by its skin pixels alone, where they landed
            right_textured[truncated] = True
            rows = self.mask_row[chunk[truncated]]
            whole[truncated] = validity.landed_off_skin(self.off_right, c[truncated],
                                                        self.parameters[chunk[truncated]], self.mask_table[rows],
                                                        self.radius) < edge_area
        checks = {"not converged": m.converged, "low correlation": m.zncc >= self.zncc_min,
                  "far from its seed": moved <= self.max_seed_change_px,
                  "off the epipolar row": np.abs(found[:, 1] - c[:, 1]) < 1.0,
                  "untextured in the right image": right_textured, "across an opening": whole}
        failed = np.zeros(len(chunk), int)
        for name, passed in reversed(checks.items()):  # the first failed in this order is the one named
            failed[~passed] = STATUS.index(name)
        ok = failed == 0
        # A subset moved off its point: its warp extrapolated to the point drifts off the row (EDGE_ROW_DRIFT_PX).
        drift = (np.abs((m.position[:, 1] - self.pixels[chunk, 1]) - (found[:, 1] - c[:, 1]))
                 > validity.EDGE_ROW_DRIFT_PX)
        failed[ok & drift] = STATUS.index("off the row at the edge")
        self.ok[chunk] = ok & ~drift
        self.status[chunk] = failed

    def _start_from_seed(self, points) -> np.ndarray:
        """Affine starts (k, 6) of `points` from the SGBM seed and its slope."""
        start = np.zeros((len(points), 6))
        start[:, 0], start[:, 1:3] = -self.d0[points], -self.slope[points]
        return start

    def match_seeded(self, say) -> None:
        """Every textured grid point SGBM seeded, then, on a sharp pair (sharp_pair), the slow ones on from where
        they stopped up to REFINE_ITERATIONS_SHARP; `iterations` is then the cap the later steps give."""
        todo = self.seeded
        chunks = np.array_split(todo, max(1, len(todo) // 4000)) if len(todo) else []
        for chunk in progress(chunks, desc="reconstruct", unit="chunk"):
            self.match(chunk, self._start_from_seed(chunk))
        first = validity.REFINE_ITERATIONS
        self.iterations = first
        slow = self.status[todo] == STATUS.index("not converged")
        if self.second_order and validity.sharp_pair(~slow):
            self.iterations = validity.REFINE_ITERATIONS_SHARP
            again = todo[slow]
            if len(again):
                p = self.parameters[again]
                self.match(again, p[:, [0, 1, 2, 6, 7, 8]], p.reshape(-1, 2, 6)[:, :, 3:], self.iterations - first,
                           keep_guess=True)
        say(f"{100 * slow.mean() if len(todo) else 0:.0f} % of the seeded matches needed more than {first} "
            f"iterations: up to {self.iterations} given")

    def match_from_seed(self, points) -> None:
        """Match grid points (indices) again, from the SGBM seed and its slope at their subset centres; those with
        no seed there are left to the growth."""
        ex, ey = self.centres[points, 0].astype(int), self.centres[points, 1].astype(int)
        self.d0[points], self.slope[points] = self.seed[ey, ex], _seed_slope(self.seed, ex, ey, self.radius)
        self.status[points] = STATUS.index("no disparity seed")
        seeded = points[np.isfinite(self.d0[points])]
        if len(seeded):
            self.match(seeded, self._start_from_seed(seeded), iterations=self.iterations)

    def _at_edge(self) -> np.ndarray:
        """The points whose subset failed for reaching past the skin's edge (_EDGE)."""
        return np.isin(self.status, [STATUS.index(name) for name in _EDGE])

    def move_onto_skin(self, say) -> None:
        """A point on textured skin whose subset reaches past the skin's edge (untextured in either image, or across
        an opening), matched again with a subset moved onto the skin (edge_centres); its position is that subset's
        warp evaluated at the point. One without a seed there is left to the growth."""
        edge = np.flatnonzero(self._at_edge() & (self.quarter_std[self.ys, self.xs] > validity.TEXTURE_MIN))
        self.centres[edge] = edge_centres(self.pixels[edge], self.radius, self.quarter_std, self.right_std,
                                          self.open_left, self.open_right, self.seed)
        edge = edge[np.any(self.centres[edge] != self.pixels[edge], axis=1)]
        self.match_from_seed(edge)
        say(f"{len(edge)} grid points at the skin's edge matched with a subset moved onto it")

    def truncate_to_skin(self, say) -> None:
        """A point on the skin whose centred subset reaches past the skin's edge, matched again with its subset
        truncated to the skin (skin_subsets) where enough of it is skin with texture. One without a seed there is
        left to the growth, which keeps the truncation."""
        radius = self.radius
        edge = np.flatnonzero(self._at_edge() & (self.mask_row < 0) & np.all(self.centres == self.pixels, axis=1))
        masks = validity.skin_subsets(self.skin_left, self.off_left, self.centres[edge], radius)
        ex, ey = (v.astype(int) for v in correlation.subset_pixels(radius))
        cx, cy = self.centres[edge, 0].astype(int)[:, None], self.centres[edge, 1].astype(int)[:, None]
        window = lambda image: image[cy + ey, cx + ex]
        # Truncated by a wide untextured region (at least EDGE_OPENING_AREA of it `off`: the outline's background,
        # an eye, a brow; not the flat lines a blurred pair has inside its skin, nor a subset that failed on texture
        # alone), and textured as the centred quarter test asks, over its skin: each quadrant mostly skin.
        fit = (masks.mean(1) >= validity.MASKED_MIN_SHARE) & (window(self.off_left).mean(1)
                                                              >= validity.EDGE_OPENING_AREA)
        grey = window(self.left_r)
        for quadrant in ((ex <= 0) & (ey <= 0), (ex >= 0) & (ey <= 0), (ex <= 0) & (ey >= 0), (ex >= 0) & (ey >= 0)):
            inside = masks & quadrant
            kept = np.maximum(inside.sum(1), 1)
            mean = (grey * inside).sum(1) / kept
            spread = np.sqrt(np.maximum((grey**2 * inside).sum(1) / kept - mean**2, 0))
            fit &= (inside.sum(1) < 0.5 * quadrant.sum()) | (spread > validity.TEXTURE_MIN)
        edge, masks = edge[fit], masks[fit]
        self.mask_row[edge] = len(self.mask_table) + np.arange(len(edge))
        self.mask_table = np.concatenate([self.mask_table, masks])
        self.match_from_seed(edge)
        say(f"{len(edge)} grid points at the skin's edge matched with their subset truncated to the skin")

    def _surface_uncertainty(self) -> np.ndarray:
        return validity.surface_uncertainty(self.rect, self.pixels, self.matched, self.uncertainty, self.ok,
                                            self.grid_shape)

    def _judge_uncertainty(self, points) -> None:
        """The uncertainty test on `points` (indices) that passed the other tests, against `limit`."""
        sigma = self._surface_uncertainty()
        uncertain = np.zeros(len(self.pixels), bool)
        uncertain[points] = self.ok[points] & (sigma[points] > self.limit)
        self.ok[uncertain] = False
        self.status[uncertain] = STATUS.index("uncertain")

    def judge_uncertainty(self) -> None:
        """Against the pair's own noise: UNCERTAINTY_FACTOR times the median over the points that passed the other
        tests (which sets the limit the growth judges by)."""
        if self.ok.any():
            self.limit = validity.UNCERTAINTY_FACTOR * np.median(self._surface_uncertainty()[self.ok])
            self._judge_uncertainty(np.flatnonzero(self.ok))

    def grow(self, say) -> None:
        """Reliability-guided growth: points that failed for their start (_REGROW) next to valid ones matched again
        from their best valid neighbour's warp, ring by ring, at most GROWTH_ROUNDS rounds."""
        regrow = np.isin(self.status, [STATUS.index(name) for name in _REGROW])
        tried = np.zeros(len(self.pixels), bool)  # each point is started from a neighbour once
        grown = 0
        for _ in range(GROWTH_ROUNDS):
            source = _grow_from(self.ok, regrow & ~tried, self.zncc, self.grid_shape)
            chunk = np.flatnonzero(source >= 0)
            if not len(chunk):
                break
            tried[chunk] = True
            nb = source[chunk]
            shifted = _shifted_warp(self.parameters[nb], self.centres[chunk, 0] - self.centres[nb, 0],
                                    self.centres[chunk, 1] - self.centres[nb, 1])
            self.match(chunk, shifted[:, [0, 1, 2, 6, 7, 8]], shifted.reshape(-1, 2, 6)[:, :, 3:], self.iterations)
            self._judge_uncertainty(chunk)
            new = int(self.ok[chunk].sum())
            grown += new
            if not new:
                break
        say(f"{grown} grid points grown from their valid neighbours")

    def judge_neighbours(self) -> None:
        """Matches far poorer than their grid neighbours' (correlation_outliers), and truncated subsets whose
        disparity departs from their neighbours' (the normalised median test that takes get, with its 5 x 5
        fallback): at the skin's edge what is left of a subset can fit other texture with a high ZNCC."""
        name = STATUS.index("poor correlation for its neighbours")
        outliers = validity.correlation_outliers(self.zncc, self.ok, self.grid_shape)
        self.ok &= ~outliers
        self.status[outliers] = name
        if (self.ok & (self.mask_row >= 0)).any():
            odd = validity.displacement_outliers((self.matched - self.pixels)[:, :1], self.ok, self.grid_shape)
            odd &= self.mask_row >= 0
            self.ok &= ~odd
            self.status[odd] = name

    def reconstruction(self, seed_report: dict) -> Reconstruction:
        """The valid points triangulated, with each grid point's place in the original left image (the tracking
        stage works there)."""
        ok = self.ok
        points = np.full((len(self.pixels), 3), np.nan)
        points[ok] = triangulate(self.rect, self.pixels[ok], self.matched[ok])
        mapx, mapy = self.rect.maps_left
        pixels_left = np.column_stack([mapx[self.ys, self.xs], mapy[self.ys, self.xs]]).astype(float)
        moved = np.any(self.centres != self.pixels, axis=1)
        truncated = self.mask_row >= 0
        return Reconstruction(self.pixels, self.matched, points, self.zncc, ok, self.grid_shape, pixels_left,
                              self.status, seed_report, uncertainty=self.uncertainty,
                              centres=self.centres if moved.any() else None,
                              truncated=truncated if truncated.any() else None)


def reconstruct(rig: Rig, left: np.ndarray, right: np.ndarray, step: int = default("measure.step_px"),
                radius: int = default("measure.subset_radius_px"), zncc_min: float = default("measure.zncc_min"),
                max_seed_change_px: float = 2.0, second_order: bool = True,
                near_mm: float = default("measure.near_mm"), far_mm: float = default("measure.far_mm"),
                grow: bool = True, shift: bool = False, truncate: bool = True, log=None) -> Reconstruction:
    """The neutral's surface from one stereo pair (grey images as the rig file calibrated them): a grid point every
    `step` px of the rectified left image, its subset (2 radius + 1 px square) matched in the right one from the
    SGBM seed (disparities of the working volume near_mm to far_mm), the steps of PairMatching in order (`shift`,
    `truncate`, `grow` switch theirs), triangulated where valid. Its `coverage`: face_coverage."""
    say = log or (lambda message: None)
    rect = rectification(rig)
    left_r, right_r = rectify(rect, left, "left"), rectify(rect, right, "right")
    seed_report = {}
    seed = sgbm_seed(left_r, right_r, rect, near_mm, far_mm, report=seed_report)
    pair = PairMatching(rect, left_r, right_r, seed, step, radius, zncc_min, max_seed_change_px, second_order)
    say(f"{len(pair.seeded)} of {len(pair.pixels)} grid points seeded by SGBM")
    pair.match_seeded(say)
    was_untextured = pair.status == STATUS.index("untextured")
    if shift:
        pair.move_onto_skin(say)
    if truncate:
        pair.truncate_to_skin(say)
    pair.judge_uncertainty()
    if grow and pair.ok.any():
        pair.grow(say)
    # A point whose moved subset failed too stays untextured: the face region (face_region) is the same with or
    # without moved subsets.
    pair.status[was_untextured & ~pair.ok] = STATUS.index("untextured")
    pair.judge_neighbours()
    rec = pair.reconstruction(seed_report)
    say(f"{rec.valid.sum()} points valid (ZNCC >= {zncc_min})")
    say(f"{int((rec.valid & np.any(pair.centres != pair.pixels, axis=1)).sum())} of them matched with a subset "
        f"moved onto the skin at its edge, {int((rec.valid & (pair.mask_row >= 0)).sum())} with one truncated to "
        f"the skin")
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
