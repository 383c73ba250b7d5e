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

    @numba.njit(cache=True, parallel=True, fastmath=False)
    def _sample_points(coefficients, x, y, out):
        rows, cols = coefficients.shape
        for p in numba.prange(x.size):
            fx, fy = np.floor(x[p]), np.floor(y[p])
            tx, ty = x[p] - fx, y[p] - fy
            wx0 = (1 - tx) ** 3 / 6.0
            wx1 = (3 * tx**3 - 6 * tx**2 + 4) / 6.0
            wx2 = (-3 * tx**3 + 3 * tx**2 + 3 * tx + 1) / 6.0
            wx3 = tx**3 / 6.0
            wy0 = (1 - ty) ** 3 / 6.0
            wy1 = (3 * ty**3 - 6 * ty**2 + 4) / 6.0
            wy2 = (-3 * ty**3 + 3 * ty**2 + 3 * ty + 1) / 6.0
            wy3 = ty**3 / 6.0
            ix, iy = int(fx) - 1, int(fy) - 1
            inside = ix >= 0 and iy >= 0 and ix + 3 < cols and iy + 3 < rows
            total = 0.0
            for b in range(4):
                r = iy + b if inside else _mirror(iy + b, rows)
                wy = wy0 if b == 0 else wy1 if b == 1 else wy2 if b == 2 else wy3
                c0 = ix if inside else _mirror(ix, cols)
                c1 = ix + 1 if inside else _mirror(ix + 1, cols)
                c2 = ix + 2 if inside else _mirror(ix + 2, cols)
                c3 = ix + 3 if inside else _mirror(ix + 3, cols)
                line = (wx0 * coefficients[r, c0] + wx1 * coefficients[r, c1] + wx2 * coefficients[r, c2]
                        + wx3 * coefficients[r, c3])
                total += wy * line
            out[p] = total


def sample(coefficients: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The spline `coefficients` (rows, columns; correlation.spline) at the points (x, y) px, any shape: float64."""
    xs, ys = np.ascontiguousarray(x, np.float64).ravel(), np.ascontiguousarray(y, np.float64).ravel()
    out = np.empty(xs.size)
    _sample_points(coefficients, xs, ys, out)
    return out.reshape(np.shape(x))
