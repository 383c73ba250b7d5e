"""The compiled kernels of tracking's hot loop (numba, in parallel over the points or subsets): a cubic B-spline
image sampled at many points, as scipy.ndimage.map_coordinates(order=3, mode="mirror", prefilter=False) samples it;
the reference subsets' Gauss-Newton Hessians; and IC-GN's iterations, each subset's sampling, zero-normalised
error, update and composition in one loop (correlation._icgn's numpy steps, fused); and the live reader's median
test (validity._plane_test's plane fits, point by point). Optional: without numba,
`available()` is False and correlation runs with numpy and scipy. Tracking uses them (measure.track.Tracker.compiled:
a still take, a sequence, the live reader); reconstruct keeps numpy and scipy. The two agree to rounding
(tests/test_correlation.py), not bit for bit."""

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


def limit_threads(n: int) -> None:
    """Run the parallel kernels on at most `n` threads: a workflow job's share of the cores (Snakemake sets the
    BLAS and OpenMP thread counts to the rule's threads, not numba's)."""
    if numba is not None:
        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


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


    @numba.njit(cache=True, inline="always")
    def _basis_at(x, y, terms, out):
        # correlation.shape_basis at one point: 1, x, y, then x^2/2, xy, y^2/2.
        out[0], out[1], out[2] = 1.0, x, y
        if terms == 6:
            out[3], out[4], out[5] = 0.5 * x * x, x * y, 0.5 * y * y

    @numba.njit(cache=True, inline="always")
    def _inside(coefficients, x, y):
        # _at for a point whose 4 x 4 taps all lie in the image: no edge tests and no row views, fewer steps a pixel.
        fx, fy = np.floor(x), np.floor(y)
        wx0, wx1, wx2, wx3 = _weights(x - fx)
        wy0, wy1, wy2, wy3 = _weights(y - fy)
        ix, iy = int(fx) - 1, int(fy) - 1
        r0 = wx0 * coefficients[iy, ix] + wx1 * coefficients[iy, ix + 1] + wx2 * coefficients[iy, ix + 2] \
            + wx3 * coefficients[iy, ix + 3]
        r1 = wx0 * coefficients[iy + 1, ix] + wx1 * coefficients[iy + 1, ix + 1] \
            + wx2 * coefficients[iy + 1, ix + 2] + wx3 * coefficients[iy + 1, ix + 3]
        r2 = wx0 * coefficients[iy + 2, ix] + wx1 * coefficients[iy + 2, ix + 1] \
            + wx2 * coefficients[iy + 2, ix + 2] + wx3 * coefficients[iy + 2, ix + 3]
        r3 = wx0 * coefficients[iy + 3, ix] + wx1 * coefficients[iy + 3, ix + 1] \
            + wx2 * coefficients[iy + 3, ix + 2] + wx3 * coefficients[iy + 3, ix + 3]
        return wy0 * r0 + wy1 * r1 + wy2 * r2 + wy3 * r3

    @numba.njit(cache=True, inline="always", fastmath={"reassoc", "contract", "nsz", "arcp"})
    def _subset(coefficients, cx0, cy0, pu, pv, ex, ey, basis, weights, weighted, row, g, xs, ys):
        # The deformed subset sampled under the warp (pu, pv), zero-mean over the pixels kept: g, and its norm.
        # The pixels' positions first (xs, ys), then their samples: where every tap of the subset is in the image
        # (the usual case), by the branchless _inside.
        rows, cols = coefficients.shape
        terms = basis.shape[1]
        inside = True
        for j in range(g.size):
            x, y = cx0 + ex[j], cy0 + ey[j]
            for t in range(terms):
                x += pu[t] * basis[j, t]
                y += pv[t] * basis[j, t]
            xs[j], ys[j] = x, y
            # Every tap in the image (NaN and inf fail these comparisons, and go the checked way below).
            inside = inside and x >= 1.0 and y >= 1.0 and x < cols - 3.0 and y < rows - 3.0
        if inside:
            for j in range(g.size):
                g[j] = _inside(coefficients, xs[j], ys[j])
        else:
            for j in range(g.size):
                # A diverged subset (inf, NaN) samples NaN and never converges, as in numpy.
                x, y = xs[j], ys[j]
                g[j] = _at(coefficients, x, y, rows, cols) if abs(x) < 1e9 and abs(y) < 1e9 else np.nan
        total, count = 0.0, 0.0
        for j in range(g.size):
            w = weights[row, j] if weighted else 1.0
            total += w * g[j]
            count += w
        mean = total / max(count, 1.0)
        norm = 0.0
        for j in range(g.size):
            g[j] = (g[j] - mean) * (weights[row, j] if weighted else 1.0)
            norm += g[j] * g[j]
        return np.sqrt(norm), count

    @numba.njit(cache=True, parallel=True)
    def _hessians(gx, gy, weights, basis, H):
        # Each subset's Gauss-Newton Hessian J0^T J0, J0 the steepest-descent images (the gradients times the
        # shape basis) less their mean over the pixels kept: two passes, the mean first, as numpy's steps.
        S, P = gx.shape
        terms = basis.shape[1]
        n = 2 * terms
        weighted = weights.shape[0] == S
        for s in numba.prange(S):
            mean = np.zeros(n)
            J = np.empty(n)
            count = 0.0
            for j in range(P):
                w = weights[s, j] if weighted else 1.0
                for t in range(terms):
                    mean[t] += w * gx[s, j] * basis[j, t]
                    mean[terms + t] += w * gy[s, j] * basis[j, t]
                count += w
            for i in range(n):
                mean[i] /= max(count, 1.0)
            for j in range(P):
                w = weights[s, j] if weighted else 1.0
                if w == 0.0:
                    continue
                for t in range(terms):
                    J[t] = gx[s, j] * basis[j, t] - mean[t]
                    J[terms + t] = gy[s, j] * basis[j, t] - mean[terms + t]
                for i in range(n):
                    for k in range(i, n):
                        H[s, i, k] += J[i] * J[k]
            for i in range(n):
                for k in range(i):
                    H[s, i, k] = H[s, k, i]

    # Sums reordered and multiply-adds fused (vectorised), but NaN and inf kept: a diverged subset must not pass
    # for converged. The steepest-descent images are formed from the reference's gradients pixel by pixel, not
    # read (2 terms doubles a pixel): J0^T e = J^T e, since the error e sums to zero over the pixels kept.
    @numba.njit(cache=True, parallel=True, fastmath={"reassoc", "contract", "nsz", "arcp"})
    def _iterate(coefficients, centres, pu, pv, index, f0, f_norm, gx, gy, H_inv, weights, ex, ey, basis, cx, cy,
                 grid_basis, grid_fit, reach, max_iterations, tol, resample, iterations, converged, znssd,
                 variance):
        S, P = len(centres), f0.shape[1]
        terms = basis.shape[1]
        weighted = weights.shape[0] == S
        for s in numba.prange(S):
            r = index[s]  # the subset's row of the reference terms
            g = np.empty(P)
            xs, ys = np.empty(P), np.empty(P)
            b = np.empty(2 * terms)
            dp = np.empty(2 * terms)
            b1 = np.empty(terms)
            b2 = np.empty(terms)
            nx = np.empty(cx.size)
            ny = np.empty(cx.size)
            norm, count, sampled = 0.0, 0.0, False
            for _ in range(max_iterations):
                norm, count = _subset(coefficients, centres[s, 0], centres[s, 1], pu[s], pv[s], ex, ey, basis,
                                      weights, weighted, s, g, xs, ys)
                sampled = True
                scale = f_norm[r, 0] / max(norm, 1e-12)
                for i in range(2 * terms):
                    b[i] = 0.0
                for j in range(P):
                    e = f0[r, j] - scale * g[j]
                    ux, uy = e * gx[r, j], e * gy[r, j]
                    for t in range(terms):
                        b[t] += ux * basis[j, t]
                        b[terms + t] += uy * basis[j, t]
                for i in range(2 * terms):
                    acc = 0.0
                    for k in range(2 * terms):
                        acc += H_inv[r, i, k] * b[k]
                    dp[i] = -acc
                # The update's inverse to first order, then the current warp on it, refitted on the 5 x 5 grid.
                for q in range(cx.size):
                    bx, by = cx[q], cy[q]
                    for t in range(terms):
                        bx -= dp[t] * grid_basis[q, t]
                        by -= dp[terms + t] * grid_basis[q, t]
                    _basis_at(bx, by, terms, b1)
                    ix, iy = cx[q], cy[q]
                    for t in range(terms):
                        ix -= b1[t] * dp[t]
                        iy -= b1[t] * dp[terms + t]
                    _basis_at(ix, iy, terms, b2)
                    nx[q], ny[q] = ix - cx[q], iy - cy[q]
                    for t in range(terms):
                        nx[q] += b2[t] * pu[s, t]
                        ny[q] += b2[t] * pv[s, t]
                moved = 0.0
                for t in range(terms):
                    u, v = 0.0, 0.0
                    for q in range(cx.size):
                        u += grid_fit[t, q] * nx[q]
                        v += grid_fit[t, q] * ny[q]
                    pu[s, t], pv[s, t] = u, v
                    moved += (abs(dp[t]) + abs(dp[terms + t])) * reach[t]
                iterations[s] += 1
                if moved < tol:
                    converged[s] = True
                    break
            # Where it ended: the ZNSSD and the residual's variance (correlation._icgn's, from the same sums); without
            # `resample`, those of the last iteration's sampling (the warp before its last, smallest update).
            if resample or not sampled:
                norm, count = _subset(coefficients, centres[s, 0], centres[s, 1], pu[s], pv[s], ex, ey, basis,
                                      weights, weighted, s, g, xs, ys)
            norm = max(norm, 1e-12)
            f_scale, scale = 1.0 / max(f_norm[r, 0], 1e-12), f_norm[r, 0] / norm
            z, squares = 0.0, 0.0
            for j in range(P):
                d = f0[r, j] * f_scale - g[j] / norm
                z += d * d
                e = f0[r, j] - scale * g[j]
                squares += e * e
            znssd[s] = z
            variance[s] = squares / max(1.0, count - 2 * terms - 2)


    @numba.njit(cache=True, inline="always")
    def _det3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
        return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)

    @numba.njit(cache=True, parallel=True)
    def _plane_test(motion, valid, rows, cols, half, threshold, eps_px, ry, cx, outlier, judged):
        # validity._plane_test point by point: the plane through the valid neighbours of each valid point, by its
        # 3 x 3 normal equations (Cramer's rule), and the median of their residuals by a sort. In chunks, so that
        # each allocates its scratch once.
        k = motion.shape[1]
        m = (2 * half + 1) ** 2 - 1
        n_points = rows * cols
        chunks = 64
        for chunk in numba.prange(chunks):
            dx, dy = np.empty(m), np.empty(m)
            near = np.empty(m, np.int64)
            residuals = np.empty(m)
            for p in range(chunk * n_points // chunks, (chunk + 1) * n_points // chunks):
                if not valid[p]:
                    continue
                r, c = p // cols, p % cols
                count = 0
                for rr in range(max(r - half, 0), min(r + half + 1, rows)):
                    for cc in range(max(c - half, 0), min(c + half + 1, cols)):
                        q = rr * cols + cc
                        if q == p or not valid[q]:
                            continue
                        dx[count], dy[count], near[count] = cx[cc] - cx[c], ry[rr] - ry[r], q
                        count += 1
                if count < 3:
                    continue
                # The normal equations of the plane 1, dx, dy.
                sx, sy, sxx, sxy, syy = 0.0, 0.0, 0.0, 0.0, 0.0
                for j in range(count):
                    sx += dx[j]
                    sy += dy[j]
                    sxx += dx[j] * dx[j]
                    sxy += dx[j] * dy[j]
                    syy += dy[j] * dy[j]
                det = _det3(count, sx, sy, sx, sxx, sxy, sy, sxy, syy)
                if not abs(det) > 1e-6:
                    continue
                judged[p] = True
                for comp in range(k):
                    b0, b1, b2 = 0.0, 0.0, 0.0
                    for j in range(count):
                        u = motion[near[j], comp]
                        b0 += u
                        b1 += u * dx[j]
                        b2 += u * dy[j]
                    p0 = _det3(b0, sx, sy, b1, sxx, sxy, b2, sxy, syy) / det
                    p1 = _det3(count, b0, sy, sx, b1, sxy, sy, b2, syy) / det
                    p2 = _det3(count, sx, b0, sx, sxx, b1, sy, sxy, b2) / det
                    for j in range(count):  # sorted as they come (at most 24)
                        e = abs(motion[near[j], comp] - (p0 + p1 * dx[j] + p2 * dy[j]))
                        i = j
                        while i > 0 and residuals[i - 1] > e:
                            residuals[i] = residuals[i - 1]
                            i -= 1
                        residuals[i] = e
                    spread = residuals[(count - 1) // 2] if count % 2 == 1 else 0.5 * (
                        residuals[count // 2 - 1] + residuals[count // 2])
                    if abs(motion[p, comp] - p0) / (spread + eps_px) > threshold:
                        outlier[p] = True


def plane_test(motion, valid, grid_shape, half, threshold, eps_px, lines=None):
    """validity._plane_test compiled (its arguments and results): the same points to rounding, from the plane
    fits' 3 x 3 normal equations solved by Cramer's rule rather than LAPACK's."""
    rows, cols = grid_shape
    ry, cx = (np.arange(rows, dtype=float), np.arange(cols, dtype=float)) if lines is None else (
        np.asarray(lines[0], float), np.asarray(lines[1], float))
    outlier, judged = np.zeros(rows * cols, bool), np.zeros(rows * cols, bool)
    _plane_test(np.ascontiguousarray(motion, np.float64), np.ascontiguousarray(valid, bool), rows, cols, int(half),
                float(threshold), float(eps_px), ry, cx, outlier, judged)
    return outlier, judged


def iterate(coefficients, centres, pu, pv, ref, weights, ex, ey, basis, cx, cy, grid_basis, grid_fit, reach,
            max_iterations: int, tol: float, resample: bool = True):
    """IC-GN's iterations of every subset (correlation._icgn's loop, its arguments of the same names; `ref` its
    ReferenceTerms, or ReferenceRows of them, read in place), fused with the sampling where they end: pu, pv
    (S, terms) updated in place; returns (iterations, converged, znssd, variance) per subset, variance the
    residual's (grey levels^2) as _icgn computes it. resample False (the live reader's): the ZNSSD and variance
    of the last iteration's sampling, before its update (under the tolerance where it converged), which saves
    a sampling of every subset (a quarter of a warm-started match's)."""
    S = len(centres)
    iterations, converged = np.zeros(S, np.int64), np.zeros(S, bool)
    znssd, variance = np.empty(S), np.empty(S)
    full = getattr(ref, "terms", ref)
    index = np.arange(S) if getattr(ref, "index", None) is None else ref.index
    c = lambda a: np.ascontiguousarray(a, np.float64)
    w = np.zeros((0, 0)) if weights is None else c(weights)
    _iterate(np.ascontiguousarray(coefficients), c(centres), pu, pv, np.ascontiguousarray(index, np.int64),
             c(full.f0), c(full.f_norm), c(full.gx), c(full.gy), c(full.H_inv), w, c(ex), c(ey), c(basis), c(cx), c(cy),
             c(grid_basis), c(grid_fit), c(reach), int(max_iterations), float(tol), bool(resample), iterations,
             converged, znssd, variance)
    return iterations, converged, znssd, variance


def hessians(gx: np.ndarray, gy: np.ndarray, weights, basis: np.ndarray) -> np.ndarray:
    """The Gauss-Newton Hessians (S, 2 terms, 2 terms) of subsets whose reference gradients at their pixels are
    gx, gy (S, P), weights (S, P) of 0 or 1 or None, and shape basis (P, terms): correlation._reference's, without
    forming the steepest-descent images (correlation.reference_terms' `hessians`)."""
    c = lambda a: np.ascontiguousarray(a, np.float64)
    H = np.zeros((len(gx), 2 * basis.shape[1], 2 * basis.shape[1]))
    _hessians(c(gx), c(gy), np.zeros((0, 0)) if weights is None else c(weights), c(basis), H)
    return H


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
