"""The compiled kernel of the live reader's hot loop: a cubic B-spline image sampled at many points, as
scipy.ndimage.map_coordinates(order=3, mode="mirror", prefilter=False) samples it, in parallel over the points
(numba). Optional: without numba, `available()` is False and correlation samples with scipy. The offline stages
(reconstruct, track, track-sequence) keep scipy's sampler, so their results stay exactly as they were; the two
agree to rounding (tests/test_correlation.py)."""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # the live extra is not installed: scipy samples
    numba = None
else:
    import os

    # numba's own choice tries TBB first and warns where the system's TBB is too old; the workqueue layer is
    # always there and serves one parallel loop at a time, as here. NUMBA_THREADING_LAYER still decides.
    if "NUMBA_THREADING_LAYER" not in os.environ:
        numba.config.THREADING_LAYER = "workqueue"


def available() -> bool:
    return numba is not None


if numba is not None:

    @numba.njit(cache=True, inline="always")
    def _mirror(j, n):
        # scipy's 'mirror': reflected about the first and last pixel centres, period 2 (n - 1).
        if n == 1:
            return 0
        period = 2 * (n - 1)
        j = abs(j) % period
        return period - j if j > n - 1 else j

    @numba.njit(cache=True, inline="always")
    def _weights(t):
        # The cubic B-spline's four weights at fraction t of a pixel (products, not powers: no pow calls).
        t2 = t * t
        t3 = t2 * t
        u = 1.0 - t
        return u * u * u / 6.0, (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0, (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0, t3 / 6.0

    @numba.njit(cache=True, inline="always")
    def _at(coefficients, x, y, rows, cols):
        fx, fy = np.floor(x), np.floor(y)
        wx0, wx1, wx2, wx3 = _weights(x - fx)
        wy0, wy1, wy2, wy3 = _weights(y - fy)
        ix, iy = int(fx) - 1, int(fy) - 1
        if ix >= 0 and iy >= 0 and ix + 3 < cols and iy + 3 < rows:
            total = 0.0
            for b in range(4):
                wy = wy0 if b == 0 else wy1 if b == 1 else wy2 if b == 2 else wy3
                row = coefficients[iy + b]
                total += wy * (wx0 * row[ix] + wx1 * row[ix + 1] + wx2 * row[ix + 2] + wx3 * row[ix + 3])
            return total
        c0, c1, c2, c3 = _mirror(ix, cols), _mirror(ix + 1, cols), _mirror(ix + 2, cols), _mirror(ix + 3, cols)
        total = 0.0
        for b in range(4):
            wy = wy0 if b == 0 else wy1 if b == 1 else wy2 if b == 2 else wy3
            row = coefficients[_mirror(iy + b, rows)]
            total += wy * (wx0 * row[c0] + wx1 * row[c1] + wx2 * row[c2] + wx3 * row[c3])
        return total

    @numba.njit(cache=True, parallel=True)
    def _sample_points(coefficients, x, y, out):
        rows, cols = coefficients.shape
        for p in numba.prange(x.size):
            out[p] = _at(coefficients, x[p], y[p], rows, cols)

    @numba.njit(cache=True, parallel=True)
    def _sample_inside(coefficients, x, y, out):
        # mode="constant" with cval 0: a point outside the image is 0; inside, its taps mirror at the edges.
        rows, cols = coefficients.shape
        for p in numba.prange(x.size):
            if 0.0 <= x[p] <= cols - 1 and 0.0 <= y[p] <= rows - 1:
                out[p] = _at(coefficients, x[p], y[p], rows, cols)
            else:
                out[p] = 0.0


def remap(coefficients: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The spline `coefficients` at the points (x, y) px as map_coordinates(order=3, mode="constant", cval=0,
    prefilter=False) gives it (stereo.rectify's resampling): float32, the points' shape."""
    xs, ys = np.ascontiguousarray(x, np.float64).ravel(), np.ascontiguousarray(y, np.float64).ravel()
    out = np.empty(xs.size)
    _sample_inside(np.ascontiguousarray(coefficients), xs, ys, out)
    return out.reshape(np.shape(x)).astype(np.float32)


def sample(coefficients: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The spline `coefficients` (rows, columns; correlation.spline) at the points (x, y) px, any shape: float64."""
    xs, ys = np.ascontiguousarray(x, np.float64).ravel(), np.ascontiguousarray(y, np.float64).ravel()
    out = np.empty(xs.size)
    _sample_points(coefficients, xs, ys, out)
    return out.reshape(np.shape(x))
