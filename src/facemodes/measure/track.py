"""Tracking a take: the neutral's material points found again in the take's images (3D image correlation).

For every measured neutral point, its subset of the neutral left image is found in the take's left image
(temporal IC-GN, seeded by a dense optical flow: OpenCV's DIS, which follows 10 mm motions) and in the take's
right image (stereo IC-GN, started from the temporal warp moved by the neutral's disparity); each match is affine
first, then quadratic; triangulation; displacement = take point - neutral point. Points whose correlation failed
or is far less certain than the take's others, or whose motion departs from its neighbours' (the normalised
median test), are masked, not guessed. All in rectified images; results in the
left camera's frame, mm. Accuracy and time on the phantom: docs/benchmarks.md (`python bench/track.py`). The take
file: docs/measurement-files.md.

A sequence (track_sequence) is tracked frame by frame against the neutral, never against the frame before (so
no drift adds up); each point starts from the earlier frame's matches (the quadratic stage only) where that frame
tracked it, and a point they lose is re-seeded from the flow in the same frame (live: from the points about it
that this frame tracked, the flow only where none is near). The Tracker holds what every frame shares: the
rectified neutral, its subsets, their reference spline.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import cv2
import numpy as np

from . import correlation
from ..config import default
from ..progress import progress
from ..io.neutral import MeasurementError, Reconstruction, read_neutral
from ..io.take import Track, write_sequence_track, write_track
from ..io.rig import Rig
from .validity import (EDGE_OPENING_AREA, EDGE_ROW_DRIFT_PX, REFINE_ITERATIONS, REFINE_ITERATIONS_SHARP,
                       TAKE_OPENING_AREA, UNCERTAINTY_FACTOR, UNCERTAINTY_FLOOR_PX, across_opening, correlation_outliers,
                       displacement_outliers, landed_off_skin, nanmedian_last, sharp_pair, skin_pixels, skin_subsets,
                       untextured_lines, wide_untextured)
from .stereo import rectification, rectify, rectify_window, triangulate

@dataclasses.dataclass
class _Subsets:
    """The neutral's valid points as tracking matches them: their subsets as in the neutral (moved onto the skin, or
    truncated to it, at its edge) about centres `p` (k, 2 rectified left px), each point `at` (k, 2) from its
    centre, and the reference image's spline shared by the four matches."""

    idx: np.ndarray  # (k,) the neutral grid points tracked: its valid ones
    radius: int
    p: np.ndarray
    at: np.ndarray
    truncated: np.ndarray  # (k,) bool
    masks: np.ndarray | None  # (truncated, pixels) bool: the truncated subsets' skin (skin_subsets)
    weights: np.ndarray | None  # (k, pixels): 1, or a truncated subset's mask
    reference: np.ndarray  # the neutral's rectified left image
    spline: np.ndarray
    knots: tuple
    cached: dict | None = None  # shape -> correlation.ReferenceTerms of every subset (compiled)
    sample: object = None  # the deformed images' sampler: None, scipy's (correlation.icgn's default)
    iterate: object = None  # IC-GN's iterations: None, numpy's (correlation.icgn's default)
    hessians: object = None  # the reference's Hessians: None, numpy's (correlation.reference_terms' default)
    tol: float = 1e-3  # px, correlation.icgn's convergence (Tracker.for_live)
    sparse: bool = False  # correlation.icgn's: the subsets' checkerboard pixels only (weights in that order)

    @classmethod
    def of(cls, neutral: Reconstruction, n_left: np.ndarray, radius: int, sparse: bool = False) -> "_Subsets":
        idx = np.flatnonzero(neutral.valid)
        p = neutral.subset_centres()[idx]
        truncated = np.zeros(len(idx), bool) if neutral.truncated is None else np.asarray(neutral.truncated, bool)[idx]
        weights = masks = None
        if truncated.any():  # truncated the same way as in the neutral (the same neutral image)
            masks = skin_subsets(*skin_pixels(untextured_lines(n_left)), p[truncated], radius)
            kept = correlation.subset_pixel_rows(radius, sparse)  # the whole subset's masks, on its pixels
            weights = np.ones((len(idx), len(kept)))
            weights[truncated] = masks[:, kept]
        spline = correlation.spline(n_left)
        return cls(idx, radius, p, neutral.pixels[idx] - p, truncated, masks, weights, n_left, spline,
                   correlation.knots_of(spline), sparse=sparse)

    def icgn(self, deformed, start, shape, iterations, among=slice(None)):
        """IC-GN of these subsets (or those `among` them) in the `deformed` image (a _Frame) from `start`."""
        terms = None
        if self.cached is not None:  # the reference side once per shape, for every frame (compiled)
            self.prepare(shape)
            terms = self.cached[shape].rows(among)
        return correlation.icgn(self.reference, deformed.image, self.p[among], start, radius=self.radius,
                                shape=shape, max_iterations=iterations, tol=self.tol, reference_spline=self.spline,
                                deformed_spline=deformed.spline, reference_knots=self.knots, at=self.at[among],
                                weights=None if self.weights is None else self.weights[among],
                                reference_terms=terms, sample=self.sample, iterate=self.iterate,
                                sparse=self.sparse)

    def prepare(self, shape: str) -> None:
        """The reference side of `shape`'s matches, kept for every frame (after compiled())."""
        if shape not in self.cached:
            self.cached[shape] = correlation.reference_terms(self.spline, self.p, self.radius, shape, self.knots,
                                                             self.weights, self.hessians, self.sparse)

    def compiled(self) -> None:
        """From now on: the reference side of every match computed once and kept (memory: 8 (2 radius + 1)^2 x 6
        bytes a subset with numba, x 24 without), and the deformed images sampled and IC-GN iterated by the
        compiled kernels (measure.compiled) when numba is there."""
        from . import compiled

        self.cached = {}
        if compiled.available():
            self.sample, self.iterate, self.hessians = compiled.sample, compiled.iterate, compiled.hessians

    def quadratic(self, deformed, affine, among=None):
        """The quadratic stage (of the subsets `among`, default all), with the neutral's rule for slow matches
        (validity.sharp_pair): on a pair where few are slow, those that did not converge within REFINE_ITERATIONS
        go on to REFINE_ITERATIONS_SHARP (noise and low contrast slow IC-GN down; the uncertainty tests judge what
        they reach)."""
        rows = np.arange(len(self.p)) if among is None else np.asarray(among)
        match = self.icgn(deformed, affine, "quadratic", REFINE_ITERATIONS, rows)
        slow = np.flatnonzero(~match.converged)
        if len(slow) and sharp_pair(match.converged):
            part = _rows(match, slow)
            more = self.icgn(deformed, part, "quadratic", REFINE_ITERATIONS_SHARP - REFINE_ITERATIONS, rows[slow])
            more.iterations += REFINE_ITERATIONS
            _put(match, slow, more)
        return match

    def landed_centres(self, m: correlation.Match) -> np.ndarray:
        """Where each subset's centre landed in a match's image."""
        return self.p + m.parameters[:, [0, m.parameters.shape[1] // 2]]


def _rows(match: correlation.Match, rows) -> correlation.Match:
    return correlation.Match(*(getattr(match, f.name)[rows] for f in dataclasses.fields(match)))


def _put(match: correlation.Match, rows, part: correlation.Match) -> None:
    for f in dataclasses.fields(match):
        getattr(match, f.name)[rows] = getattr(part, f.name)


@dataclasses.dataclass
class _Frame:
    """A take's rectified image, its spline and its untextured pixels (validity.untextured_lines, and those in
    regions wider than 5 px), computed once for every match and test in it."""

    image: np.ndarray
    spline: np.ndarray
    untextured: np.ndarray
    wide: np.ndarray
    window: tuple = (slice(None), slice(None))  # (rows, cols) prepared: the whole image, or windowed()'s

    @classmethod
    def of(cls, image: np.ndarray) -> "_Frame":
        untextured = untextured_lines(image)
        return cls(image, correlation.spline(image), untextured, wide_untextured(untextured))

    @classmethod
    def windowed(cls, rect, image: np.ndarray, side: str, window: tuple, remap=None) -> "_Frame":
        """of() the rectified image's `window` (rows, cols slices) only, the rest 0 and untextured: where no
        subset of this frame reaches (Tracker.for_live)."""
        rows, cols = window
        shape = rect.maps_left[0].shape
        part = rectify_window(rect, image, side, rows, cols, remap)
        rectified, spline = np.zeros(shape, np.float32), np.zeros(shape, np.float32)
        rectified[rows, cols] = part
        spline[rows, cols] = correlation.spline(part)
        untextured = np.ones(shape, bool)
        untextured[rows, cols] = untextured_lines(part)
        return cls(rectified, spline, untextured, wide_untextured(untextured), window)


def _across_opening(subsets: _Subsets, temporal, stereo, t_left: _Frame, t_right: _Frame,
                    radius: int) -> np.ndarray:
    """A neutral subset that the take's opening mouth or closing eye cuts in two (in either image) follows two
    surfaces at once: masked, as in the neutral (validity.across_opening); a truncated subset by its skin pixels
    alone, where they landed in either image."""
    s = subsets
    open_left, open_right, wide_left, wide_right = t_left.untextured, t_right.untextured, t_left.wide, t_right.wide
    across = (across_opening(open_left, s.landed_centres(temporal), radius, TAKE_OPENING_AREA, wide_left)
              | across_opening(open_right, s.landed_centres(stereo), radius, TAKE_OPENING_AREA, wide_right))
    if s.truncated.any():
        landed = lambda opened, wide, m: landed_off_skin(skin_pixels(opened, wide)[1], s.p[s.truncated],
                                                         m.parameters[s.truncated], s.masks, radius)
        across[s.truncated] = ((landed(open_left, wide_left, temporal) >= EDGE_OPENING_AREA)
                               | (landed(open_right, wide_right, stereo) >= EDGE_OPENING_AREA))
    return across


def _matched(subsets: _Subsets, neutral: Reconstruction, temporal, stereo, zncc_min: float) -> np.ndarray:
    """Which points both matches found: converged, correlated, on the row, and about as certain as the take's
    other points."""
    q_left, q_right = temporal.position, stereo.position
    matched = (temporal.converged & stereo.converged & (temporal.zncc >= zncc_min) & (stereo.zncc >= zncc_min)
               & (np.abs(q_right[:, 1] - q_left[:, 1]) < 1.0))
    # A moved subset's two warps extrapolated to its point: their rows part there no more than at the subset's
    # centre (validity.EDGE_ROW_DRIFT_PX).
    row_gap = lambda a, b: a[:, 1] - b[:, 1]
    drift = np.abs(row_gap(q_right, q_left) - row_gap(subsets.landed_centres(stereo), subsets.landed_centres(temporal)))
    matched &= (drift <= EDGE_ROW_DRIFT_PX) | ~np.any(subsets.at != 0, axis=1)
    # As in reconstruct: uncertain against the take's own noise (both axes of either match), and the displacement's
    # disparity (the take's, from both matches, less the neutral's), whose error is the displacement's along the
    # ray: the neutral keeps steep points its surface test vouches for whose row uncertainty is large, and a
    # displacement is no more certain than both its ends.
    neutral_sigma = 0.0 if neutral.uncertainty is None else np.asarray(neutral.uncertainty, float)[subsets.idx]
    along = np.sqrt(temporal.uncertainty[:, 0] ** 2 + stereo.uncertainty[:, 0] ** 2 + neutral_sigma ** 2)
    for spread in (np.linalg.norm(temporal.uncertainty, axis=1), np.linalg.norm(stereo.uncertainty, axis=1), along):
        if matched.any():
            matched &= spread <= max(UNCERTAINTY_FACTOR * np.median(spread[matched]), UNCERTAINTY_FLOOR_PX)
    return matched


@dataclasses.dataclass
class Matches:
    """A frame's two quadratic matches of the tracked subsets (_Subsets.idx order), and which points were tracked:
    where the next frame of a sequence starts."""

    temporal: correlation.Match
    stereo: correlation.Match
    tracked: np.ndarray  # (k,) bool


class Tracker:
    """The neutral prepared once for tracking its takes, or a sequence's frames: its rectified left image, its
    subsets and their reference spline. track() and track_sequence() share it. sparse: the subsets' checkerboard
    pixels matched, half of them (correlation.icgn's; the live reader's choice)."""

    def __init__(self, rig: Rig, neutral: Reconstruction, neutral_left: np.ndarray,
                 radius: int = default("measure.subset_radius_px"), zncc_min: float = default("measure.zncc_min"),
                 sparse: bool = False):
        self.rig, self.neutral, self.radius, self.zncc_min = rig, neutral, radius, zncc_min
        self.rect = rectification(rig)
        self.n_left = rectify(self.rect, neutral_left, "left")
        self.subsets = _Subsets.of(neutral, self.n_left, radius, sparse)
        self.dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        idx = self.subsets.idx
        self.disparity = neutral.pixels[idx] - neutral.matched[idx]
        self.remap = None  # stereo.rectify's default resampling
        self.grown = False  # re-seeded points start from the optical flow (for_live: from their neighbours)
        self.margin_px = None  # for_live: a frame's images prepared only within this of where its subsets reach
        self.lines = None  # for_live: the grid's rows and columns in the neutral's, where unevenly spaced
        self.plane_test = None  # for_live: the median test's compiled planes (measure.compiled.plane_test)

    def compiled(self) -> None:
        """For many frames: the reference side computed once and the compiled kernels (_Subsets.compiled, and
        rectification by measure.compiled.remap) when numba is there. The same matches as numpy's steps to
        rounding (tests/test_correlation.py), not bit for bit."""
        from . import compiled

        self.subsets.compiled()
        self.remap = compiled.remap if compiled.available() else None

    def for_live(self, tol_px: float, margin_px: float | None = None, lines: tuple | None = None) -> None:
        """A live stream's settings: compiled(); IC-GN stopped when an update moves no pixel by more than `tol_px`
        (the default's 1e-3 px costs a live frame more iterations), and lost points re-seeded from their
        neighbours (_grown), a match's ZNSSD from its last iteration's sampling, the median test's planes fitted
        by a compiled kernel (the same points), the reference terms of both shapes prepared now. Matches agree
        with the default's to about tol_px. With `margin_px`, each frame's images are rectified, prefiltered and
        tested only in the windows its subsets reach, with that margin for the face's motion since the frame
        before (_windows): a point that moves farther is lost and re-seeded.
        lines: the neutral's grid rows and columns where unevenly spaced (a thinned grid: live.reading.thinned),
        for the median test (validity.displacement_outliers)."""
        self.compiled()
        for shape in ("affine", "quadratic"):  # before the stream starts, not in its first frame
            self.subsets.prepare(shape)
        self.margin_px, self.lines = margin_px, lines
        from . import compiled

        if compiled.available():  # a match's ZNSSD from its last iteration's sampling (compiled.iterate)
            self.subsets.iterate = functools.partial(compiled.iterate, resample=False)
            self.plane_test = compiled.plane_test
        from scipy.spatial import cKDTree  # (here: a still take's process need not load scipy.spatial)

        self.subsets.tol = tol_px
        self.grown = True
        p = self.subsets.p
        self.grid_step_px = float(np.median(cKDTree(p).query(p, k=2)[0][:, 1])) if len(p) > 1 else 1.0

    def _grown(self, rows, temporal, among) -> np.ndarray:
        """Starts for the points `among` from this frame's temporal matches of the points `rows` about them: the
        median motion of their tracked neighbours (up to 8, within 3 grid steps), as reliability-guided DIC grows
        its matches from the sure ones; NaN for a point with none. The flow costs a live frame more than this."""
        from scipy.spatial import cKDTree

        p = self.subsets.p
        if not len(rows):
            return np.full((len(among), 2), np.nan)
        moved = temporal.parameters[:, [0, temporal.parameters.shape[1] // 2]]  # each centre's motion
        distance, near = cKDTree(p[rows]).query(p[among], k=min(8, len(rows)),
                                                distance_upper_bound=3 * self.grid_step_px)
        distance, near = distance.reshape(len(among), -1), near.reshape(len(among), -1)
        found = np.isfinite(distance)
        padded = np.vstack([moved, np.full((1, 2), np.nan)])  # cKDTree marks "none" with index len(rows)
        start = np.full((len(among), 2), np.nan)
        some = found.any(axis=1)
        start[some] = p[among][some] + nanmedian_last(np.swapaxes(padded[near[some]], 1, 2))
        return start

    def _windows(self, previous: Matches | None) -> list[tuple]:
        """The rectified images' windows (rows, cols) of a frame, left then right: about where the frame before
        found its tracked subsets (or, with none, where the neutral's are), their radius and margin_px more."""
        s, (w, h) = self.subsets, self.rect.size
        ok = previous.tracked if previous is not None and previous.tracked.sum() >= 3 else None
        out = []
        for side in ("left", "right"):
            if ok is not None:
                centres = s.landed_centres(previous.temporal if side == "left" else previous.stereo)[ok]
            else:
                centres = s.p if side == "left" else s.p - self.disparity
            reach = self.radius + 2 + self.margin_px
            (x0, y0), (x1, y1) = np.floor(centres.min(0) - reach), np.ceil(centres.max(0) + reach) + 1
            out.append((slice(int(max(y0, 0)), int(min(max(y1, 1), h))),
                        slice(int(max(x0, 0)), int(min(max(x1, 1), w)))))
        return out

    def _seeded(self, t_left: _Frame, among, start=None) -> correlation.Match:
        """Temporal affine matches of the subsets `among` from `start` (positions, NaN where there is none) or a
        dense optical flow (DIS) of the neutral to the take: what a take with no earlier frame starts from."""
        p = self.subsets.p[among]
        start = np.full((len(among), 2), np.nan) if start is None else np.array(start, float)
        none = np.isnan(start).any(axis=1)
        if none.any():
            to8 = lambda a: np.clip(a, 0, 255).astype(np.uint8)
            rows, cols = t_left.window  # (live: the flow within the frame's window)
            flow = self.dis.calc(to8(self.n_left[rows, cols]), to8(t_left.image[rows, cols]), None)
            y, x = p[none, 1].astype(int) - (rows.start or 0), p[none, 0].astype(int) - (cols.start or 0)
            inside = (y >= 0) & (y < flow.shape[0]) & (x >= 0) & (x < flow.shape[1])
            seeds = np.full((len(y), 2), np.nan)  # a point outside the window: no start, not matched
            seeds[inside] = p[none][inside] + flow[y[inside], x[inside]]
            start[none] = seeds
        return self.subsets.icgn(t_left, start, "affine", 40, among)

    def frame(self, take_left: np.ndarray, take_right: np.ndarray, previous: Matches | None = None,
              log=None, predicted: Matches | None = None) -> tuple[Track, Matches]:
        """One pair tracked: each subset's temporal and stereo matches, from the earlier frame's (`previous`, or
        as `predicted` from the frames before) where it tracked the point, else from the optical flow (a
        re-seeded point); then the validity tests."""
        say = log or (lambda message: None)
        s, rect = self.subsets, self.rect
        bar = progress(total=5, desc="track", unit="stage")  # the flow, then four correlation passes
        if self.margin_px is None:
            t_left = _Frame.of(rectify(rect, take_left, "left", self.remap))
            t_right = _Frame.of(rectify(rect, take_right, "right", self.remap))
        else:
            left, right = self._windows(previous)
            t_left = _Frame.windowed(rect, take_left, "left", left, self.remap)
            t_right = _Frame.windowed(rect, take_right, "right", right, self.remap)
        k = len(s.idx)
        parts = []  # (rows, temporal, stereo)
        cold = np.arange(k)
        if previous is not None and previous.tracked.any():
            # From the earlier frame's matches: a few iterations where the face moved little. A point they lose
            # (not converged, or poorly correlated) is re-seeded below, in this same frame.
            rows = np.flatnonzero(previous.tracked)
            start_temporal, start_stereo = _rows(previous.temporal, rows), _rows(previous.stereo, rows)
            if predicted is not None:  # where the earlier frames say the point is going
                start_temporal, start_stereo = _rows(predicted.temporal, rows), _rows(predicted.stereo, rows)
            temporal = s.quadratic(t_left, start_temporal, rows)
            stereo = s.quadratic(t_right, start_stereo, rows)
            kept = (temporal.converged & stereo.converged & (temporal.zncc >= self.zncc_min)
                    & (stereo.zncc >= self.zncc_min))
            parts.append((rows[kept], _rows(temporal, kept), _rows(stereo, kept)))
            cold = np.setdiff1d(cold, rows[kept])
        bar.update(2)
        if len(cold):
            start = None
            if self.grown and parts:  # from the neighbours this frame tracked (live)
                start = self._grown(parts[0][0], parts[0][1], cold)
            temporal = s.quadratic(t_left, self._seeded(t_left, cold, start), cold)
            shifted = temporal.parameters.copy()
            shifted[:, [0, 6]] -= self.disparity[cold]
            # Stereo: the same neutral subsets found in the take's right image, from the temporal warp moved by the
            # neutral's disparity. Both matches share one reference (whole-pixel centres), and no interpolated take
            # image serves as a reference.
            stereo = s.icgn(t_right, dataclasses.replace(temporal, parameters=shifted), "affine", 40, cold)
            parts.append((cold, temporal, s.quadratic(t_right, stereo, cold)))
        bar.update(3)
        bar.close()
        if len(parts) == 1:
            temporal, stereo = parts[0][1], parts[0][2]
        else:
            temporal = _merged(k, [(rows, t) for rows, t, _ in parts])
            stereo = _merged(k, [(rows, st) for rows, _, st in parts])
        return self._validated(t_left, t_right, temporal, stereo, say)

    def _validated(self, t_left, t_right, temporal, stereo, say) -> tuple[Track, Matches]:
        neutral, s, idx, disparity = self.neutral, self.subsets, self.subsets.idx, self.disparity
        q_left, q_right = temporal.position, stereo.position
        across = _across_opening(s, temporal, stereo, t_left, t_right, self.radius)
        matched = _matched(s, neutral, temporal, stereo, self.zncc_min)
        # A match far poorer than its neighbours' (the take's steep skin): masked, as in the neutral.
        n = len(neutral.pixels)
        quality = np.zeros(n)
        quality[idx] = np.minimum(temporal.zncc, stereo.zncc)
        flagged = np.zeros(n, bool)
        flagged[idx] = matched & ~across
        poor = correlation_outliers(quality, flagged, neutral.grid_shape)[idx]
        ok = matched & ~across & ~poor
        # The motion in both images (the left point's, and the change of disparity: the displacement along the
        # ray), tested against its neighbours'.
        motion = np.zeros((n, 3))
        motion[idx, :2] = q_left - neutral.pixels[idx]  # the point's, not its subset centre's
        motion[idx, 2] = (q_left[:, 0] - q_right[:, 0]) - disparity[:, 0]
        valid_so_far = np.zeros(n, bool)
        valid_so_far[idx[ok]] = True
        inconsistent = displacement_outliers(motion, valid_so_far, neutral.grid_shape, lines=self.lines,
                                             plane_test=self.plane_test)
        ok &= ~inconsistent[idx]
        vertices = np.full((n, 3), np.nan)
        vertices[idx] = neutral.points[idx]
        displacement = np.zeros((n, 3))
        displacement[idx[ok]] = triangulate(self.rect, q_left[ok], q_right[ok]) - neutral.points[idx[ok]]

        def on_grid(among):
            out = np.zeros(n, bool)
            out[idx[among]] = True
            return out

        valid, masked, outliers = on_grid(ok), on_grid(matched & across), on_grid(matched & ~across & poor)
        say(f"{valid.sum()} of {len(idx)} neutral points tracked (and masked: {masked.sum()} matched across an "
            f"opening, {outliers.sum()} far poorer than their neighbours, {inconsistent.sum()} moving unlike their "
            f"neighbours)")
        return (Track(vertices, displacement, quality, valid, masked, outliers, inconsistent),
                Matches(temporal, stereo, ok))


def _merged(k: int, parts) -> correlation.Match:
    """Matches of disjoint subsets ([(rows, match)], the rows of k) as one, in subset order."""
    first = parts[0][1]
    out = correlation.Match(*(np.empty((k,) + getattr(first, f.name).shape[1:], getattr(first, f.name).dtype)
                              for f in dataclasses.fields(first)))
    for rows, match in parts:
        _put(out, rows, match)
    return out


def track(rig: Rig, neutral: Reconstruction, neutral_left: np.ndarray, take_left: np.ndarray,
          take_right: np.ndarray, radius: int = default("measure.subset_radius_px"),
          zncc_min: float = default("measure.zncc_min"), log=None) -> Track:
    """One take's images tracked from the measured neutral (its left image `neutral_left`): each valid neutral
    point's subset found in the take's left image (temporal) and right image (stereo), triangulated, the
    displacement that from the neutral point (mm); masked where the validity tests fail. By the compiled kernels
    where numba is there (Tracker.compiled), as a sequence's frames are."""
    say = log or (lambda message: None)
    say(f"tracking {int(neutral.valid.sum())} neutral points")
    tracker = Tracker(rig, neutral, neutral_left, radius, zncc_min)
    tracker.compiled()
    return tracker.frame(take_left, take_right, log=say)[0]


def track_sequence(rig: Rig, neutral: Reconstruction, neutral_left: np.ndarray, pairs,
                   radius: int = default("measure.subset_radius_px"), zncc_min: float = default("measure.zncc_min"),
                   log=None):
    """A sequence's frames (`pairs`: an iterable of (left, right) images) tracked from the measured neutral, each
    frame against the neutral itself (no drift), started from the earlier frame's matches where they tracked
    the point (few iterations), the others re-seeded by the optical flow; by the compiled kernels where numba
    is there (Tracker.compiled). Yields each frame's Track."""
    tracker = Tracker(rig, neutral, neutral_left, radius, zncc_min)
    tracker.compiled()
    previous = None
    for left, right in pairs:
        result, previous = tracker.frame(left, right, previous, log)
        yield result


def rig_and_neutral(rig_path, neutral_dir) -> tuple[Rig, Reconstruction, np.ndarray]:
    """The rig file and the measured neutral a take (or a stream) is tracked with: (the rig, the neutral, its left
    image); refused in one line when the neutral was measured with another rig (it records the rig's checksum)."""
    import h5py

    from ..io.rig import RigFileError, read_rig, rig_sha256

    try:
        rig = read_rig(rig_path)
    except RigFileError as exc:
        raise MeasurementError(str(exc)) from exc
    neutral, neutral_left = read_neutral(neutral_dir)
    with h5py.File(Path(neutral_dir) / "neutral.h5", "r") as f:
        recorded = f.attrs.get("rig_sha256")
    if recorded is not None and recorded != rig_sha256(rig):
        raise MeasurementError(f"{rig_path}: not the rig the neutral in {neutral_dir} was measured with (its "
                               f"calibration differs); track with the same rig file")
    return rig, neutral, neutral_left


def measure_take(rig_path, neutral_dir, left_path, right_path, out, radius: int = default("measure.subset_radius_px"),
                 zncc_min: float = default("measure.zncc_min"), attrs: dict | None = None, log=None) -> Track:
    """`facemodes track`: one take's images tracked from the measured neutral to the take file."""
    from ..io.images import read_image_pair

    rig, neutral, neutral_left = rig_and_neutral(rig_path, neutral_dir)
    take_left, take_right = read_image_pair(left_path, right_path, rig, rig_path)
    if neutral_left.shape != take_left.shape:
        raise MeasurementError(f"{left_path}: {take_left.shape[1]}x{take_left.shape[0]} px, but the neutral in "
                               f"{neutral_dir} is {neutral_left.shape[1]}x{neutral_left.shape[0]} px")
    result = track(rig, neutral, neutral_left, take_left, take_right, radius=radius, zncc_min=zncc_min, log=log)
    measured = int(np.isfinite(neutral.points[:, 0]).sum()) if neutral.points.ndim == 2 else 0
    if not result.valid.any():
        raise MeasurementError(f"{left_path}, {right_path}: none of the {measured} measured neutral points of "
                               f"{neutral_dir} was found in the take (another actor's or session's take, or rig?)")
    write_track(out, result, neutral, {"left_image": str(left_path), "right_image": str(right_path),
                                       "neutral": str(neutral_dir), "rig_file": str(rig_path),
                                       "subset_radius_px": radius, "zncc_min": zncc_min, **(attrs or {})})
    return result


def measure_sequence(rig_path, neutral_dir, sequence_dir, out, fps: float | None = None,
                     radius: int = default("measure.subset_radius_px"), zncc_min: float = default("measure.zncc_min"),
                     attrs: dict | None = None, log=None, frames=None, videos=None) -> int:
    """`facemodes track-sequence` and the workflow's track_sequence rule: a sequence take's frames tracked from the
    measured neutral (track_sequence) to the sequence take file, with each frame's time at `fps` frames per second.
    The frames: the pairs of image files `frames` (one pair of video files: those videos), or the two video files
    `videos`, or else what the take's folder holds (left/ and right/ folders of numbered frames,
    io.images.sequence_frames; or left and right video files, io.video.video_pair). A video's frame rate is its
    container's; `fps`, when given as well, must agree with it.
    A frame that cannot be read stops the sequence: the frames before it are written, and the error says so.
    Returns the number of frames written."""
    from ..io.images import ImageFileError, read_image_pair, sequence_frames
    from ..io.video import RATE_TOLERANCE, VIDEO_SUFFIXES, StereoVideo, VideoFileError, video_pair

    rig, neutral, neutral_left = rig_and_neutral(rig_path, neutral_dir)
    if frames is None and videos is None:
        videos = video_pair(sequence_dir)
        if videos is None:
            frames = sequence_frames(sequence_dir)
    elif frames is not None:
        frames = list(frames)
        if len(frames) == 1 and all(Path(f).suffix.lower() in VIDEO_SUFFIXES for f in frames[0]):
            frames, videos = None, tuple(frames[0])  # one pair of videos
    stream = StereoVideo(*videos) if videos is not None else None
    if stream is not None:
        if fps is not None and abs(fps - stream.fps) > RATE_TOLERANCE:
            stream.close()
            raise MeasurementError(f"{videos[0]}: {stream.fps:g} frames/s in the container, but {fps:g} frames/s "
                                   f"given; leave the rate to the videos")
        fps, count = stream.fps, stream.frames
    else:
        count = len(frames)
    if fps is None or not fps > 0:
        raise MeasurementError(f"{sequence_dir}: a frame rate of {fps} frames/s; it must be positive (--fps)")
    stopped = []

    def checked(i, pair, name):
        if (pair[0].shape, pair[1].shape) != (neutral_left.shape,) * 2:
            stopped.append(f"frame {i + 1} of {count}: {name} is {pair[0].shape[1]}x{pair[0].shape[0]} px, the "
                           f"neutral {neutral_left.shape[1]}x{neutral_left.shape[0]} px")
            return False
        return True

    def pairs():
        if stream is not None:
            try:
                for i, pair in enumerate(stream):
                    if not checked(i, pair, videos[0]):
                        return
                    yield pair
            except VideoFileError as exc:
                stopped.append(str(exc))
            return
        for i, (left, right) in enumerate(frames):
            try:
                pair = read_image_pair(left, right, rig, rig_path)
            except ImageFileError as exc:
                stopped.append(f"frame {i + 1} of {count}: {exc}")
                return
            if not checked(i, pair, left):
                return
            yield pair

    tracked = []
    try:
        for i, result in enumerate(track_sequence(rig, neutral, neutral_left, pairs(), radius, zncc_min)):
            if log:
                log(f"frame {i + 1} of {count}: {int(result.valid.sum())} of {int(neutral.valid.sum())} points")
            tracked.append(result)
    finally:
        if stream is not None:
            stream.close()
    if tracked:
        source = {"videos": ", ".join(map(str, videos))} if videos is not None else {}
        write_sequence_track(out, tracked, np.arange(len(tracked)) / fps, neutral, {
            "sequence": str(sequence_dir), **source, "neutral": str(neutral_dir), "rig_file": str(rig_path),
            "fps": fps, "frames_in_sequence": count, "subset_radius_px": radius, "zncc_min": zncc_min,
            **(attrs or {})})
    if stopped:
        kept = f"the {len(tracked)} frames before it are in {out}" if tracked else "nothing was written"
        raise MeasurementError(f"{sequence_dir}: {stopped[0]}; {kept}")
    return len(tracked)
