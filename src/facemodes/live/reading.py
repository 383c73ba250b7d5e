"""One stereo frame read: tracked against the actor's neutral, carried onto its FE surface, coded in its modes
and recognised among its expressions. What every frame shares is prepared once (FrameReader): the neutral's grid
thinned to keep the frame rate, the tracker, the FE nodes' closest points on the thinned mesh."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..coding import projection
from ..config import default
from ..io.modes import ModalBasis
from ..io.neutral import Reconstruction, neutral_mesh
from ..io.rig import Rig
from ..io.statistics import ExpressionStatistics
from ..measure.track import Tracker
from ..surface.repair import carry, transfer_weights

# IC-GN stops when an update moves no subset pixel by more than this (px); the offline stages' 1e-3 px costs a
# live frame more iterations for a change below the matches' own uncertainty.
TOL_PX = 1e-2
# A frame's start predicted from the two before moves a point by this much at most (px): about as far as IC-GN
# converges from with the default subsets.
PREDICTED_PX = 2.0
# A frame's images are prepared only where its subsets can reach: this far (px) about where the frame before
# found them (measure.track.Tracker.for_live). The face moves less than this between the frames a live reader
# keeps up with; a point that moves farther is lost and re-seeded.
WINDOW_MARGIN_PX = 32.0


# Thinning tries strides from 1 up by this step: a grid of about any number of points, not only 1/4, 1/9, ...
STRIDE_STEP = 0.05


def thinned(neutral: Reconstruction, max_points: int) -> tuple[Reconstruction, float, tuple]:
    """The neutral's grid taken at every s-th row and column (s fractional: rows floor(0, s, 2 s, ...)), with the
    smallest stride s that leaves at most `max_points` measured points: (that grid, s, (its rows, its columns) in
    the neutral's grid: unevenly spaced where s is fractional, as its validity tests know). Tracking a frame
    costs about its points."""
    rows, cols = neutral.grid_shape
    for step in range(0, int(max(rows, cols) / STRIDE_STEP) + 1):
        stride = 1.0 + step * STRIDE_STEP
        lines = lambda n: np.unique(np.minimum(np.floor(np.arange(int(np.ceil(n / stride))) * stride + 1e-9), n - 1)
                                    .astype(int))
        r, c = lines(rows), lines(cols)
        idx = (r[:, None] * cols + c[None, :]).ravel()
        if neutral.valid[idx].sum() <= max_points:
            break
    pick = lambda a: None if a is None else np.asarray(a)[idx].copy()
    grid = dataclasses.replace(
        neutral, pixels=pick(neutral.pixels), matched=pick(neutral.matched), points=pick(neutral.points),
        zncc=pick(neutral.zncc), valid=pick(neutral.valid), grid_shape=(len(r), len(c)),
        pixels_left=pick(neutral.pixels_left), status=pick(neutral.status), uncertainty=pick(neutral.uncertainty),
        centres=pick(neutral.centres), truncated=pick(neutral.truncated))
    return grid, float(stride), (r, c)


@dataclasses.dataclass
class Reading:
    """What one frame says: its coordinates in the actor's modes, the expression recognised (None without
    statistics) and its posterior, how many neutral points were tracked and the share of FE nodes measured."""

    coordinates: np.ndarray  # (k,)
    expression: str | None
    confidence: float
    tracked: int
    measured_share: float


def predicted(t1: float, m1, t2: float, m2, t: float):
    """The matches at time t (s) extrapolated from those at t1 < t2 (track.Matches), at constant velocity: each warp's
    coefficients moved on as far as they moved from t1 to t2, the centre by PREDICTED_PX at most, for the points
    both frames tracked; the others as at t2. Tracking starts from it (Tracker.frame): IC-GN then needs fewer
    iterations where the face moves steadily, and a face that stops is started no farther from its match than
    IC-GN converges from. None when the times do not increase."""
    if not (t2 > t1 and t > t2):
        return None
    ratio = min((t - t2) / (t2 - t1), 2.0)  # a long gap (frames dropped) extrapolates no farther than this
    both = m1.tracked & m2.tracked

    def moved(a, b):
        step = ratio * (b.parameters - a.parameters)
        terms = step.shape[1] // 2
        shift = np.hypot(step[:, 0], step[:, terms])
        step *= np.minimum(1.0, PREDICTED_PX / np.maximum(shift, 1e-12))[:, None]
        return dataclasses.replace(b, parameters=np.where(both[:, None], b.parameters + step, b.parameters))

    return dataclasses.replace(m2, temporal=moved(m1.temporal, m2.temporal), stereo=moved(m1.stereo, m2.stereo))


class FrameReader:
    """The actor's neutral, FE surface and modes prepared for reading frames one after another; each frame starts
    from the one before (measure.track.Tracker)."""

    def __init__(self, rig: Rig, neutral: Reconstruction, neutral_left: np.ndarray, basis: ModalBasis,
                 in_filled_hole: np.ndarray, statistics: ExpressionStatistics | None = None,
                 max_points: int = default("live.points"), n_modes: int = default("live.n_modes"),
                 energy: float = default("coding.energy"), radius: int = default("measure.subset_radius_px"),
                 zncc_min: float = default("measure.zncc_min"),
                 max_distance_mm: float = default("repair.max_distance_mm"),
                 sparse: bool = default("live.sparse_subsets")):
        self.grid, self.stride, lines = thinned(neutral, max_points)
        vertices, faces = neutral_mesh(self.grid)  # (points in no triangle of the thinned grid: not tracked)
        if not len(faces):
            raise ValueError(f"the neutral thinned to {max_points} points (its grid's rows and columns at stride "
                             f"{self.stride:.2f}) has no triangle left: allow more points")
        self.measured = self.grid.valid.copy()
        self.through = transfer_weights(vertices, faces, basis.vertices, in_filled_hole, max_distance_mm)
        k = basis.shapes.shape[0] if not n_modes else min(n_modes, basis.shapes.shape[0])
        self.shapes, self.mass = basis.shapes[:k], basis.mass_translational
        self.frequency_hz = basis.frequency_hz[:k]
        self.statistics, self.energy = statistics, energy
        self.tracker = Tracker(rig, self.grid, neutral_left, radius, zncc_min, sparse)
        self.tracker.for_live(TOL_PX, WINDOW_MARGIN_PX, lines)
        self.previous, self.previous_at = None, None
        self.earlier = None  # (time_s, Matches) of the two frames before: where the next starts (predicted)

    @property
    def points(self) -> int:
        return int(self.measured.sum())

    @property
    def n_coordinates(self) -> int:
        return len(self.shapes)

    def read(self, left: np.ndarray, right: np.ndarray, time_s: float | None = None) -> Reading:
        """One pair read, started from the pair before it; with the frames' times (s), from where the two pairs
        before it say each point is going (predicted)."""
        guess = None
        if time_s is not None and self.earlier is not None and self.previous is not None:
            guess = predicted(*self.earlier, *self.previous_at, time_s)
        track, matches = self.tracker.frame(left, right, self.previous, predicted=guess)
        if time_s is not None and self.previous is not None:
            self.earlier = self.previous_at
        self.previous, self.previous_at = matches, (time_s, matches)
        d, ok = carry(self.through, track.displacement[self.measured], track.valid[self.measured])
        c = projection.project(self.shapes, self.mass, d, ok, energy=self.energy,
                               frequency_hz=self.frequency_hz if self.energy else None).coordinates
        label, confidence = None, float("nan")
        if self.statistics is not None:
            labels, confidences = projection.recognize_frames(c, self.statistics)
            label, confidence = str(labels[0]), float(confidences[0])
        return Reading(c[0], label, confidence, int(track.valid.sum()), float(ok.mean()))
