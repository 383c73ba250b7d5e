"""Subset image correlation refined by inverse-compositional Gauss-Newton (IC-GN), as the 3D-DIC tools do.

Affine shape function, zero-normalised sum of squared differences (ZNSSD), bicubic B-spline interpolation of the
deformed image (scipy.ndimage.map_coordinates, order 3). Vectorised over many subsets at once: every array has a
leading subset axis. Pixel coordinates are (x, y) = (column, row), with pixel centres at integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.ndimage as ndi


@dataclass
class Match:
    position: np.ndarray  # (S, 2) matched position in the deformed image of each subset centre
    warp: np.ndarray  # (S, 3, 3) affine warp of each subset
    znssd: np.ndarray  # (S,) final ZNSSD, 0 (perfect) to 4; the correlation coefficient is 1 - znssd / 2
    iterations: np.ndarray  # (S,)
    converged: np.ndarray  # (S,) bool

    @property
    def zncc(self) -> np.ndarray:
        return 1.0 - self.znssd / 2.0


def spline(image: np.ndarray) -> np.ndarray:
    """The image's cubic B-spline coefficients (computed once per image, reused by every lookup). Stored in
    float32, which samples 20-40 % faster than float64 and is exact to 1e-5 grey level; sampling is in float64."""
    return ndi.spline_filter(np.asarray(image, float), order=3, mode="mirror").astype(np.float32)


def _sample(coefficients, x, y):
    return ndi.map_coordinates(coefficients, [y.ravel(), x.ravel()], order=3, mode="mirror", prefilter=False,
                               output=np.float64).reshape(x.shape)


def icgn(reference, deformed, centres, initial, radius=10, max_iterations=40, tol=1e-4,
         reference_spline=None, deformed_spline=None) -> Match:
    """Refine subset matches: `centres` (S, 2) in `reference`, `initial` (S, 2) guesses of where they are in
    `deformed` (e.g. from SGBM or a coarse flow). Subsets are (2 radius + 1)^2 pixels. Converged when the warp
    update moves the subset's corners by less than `tol` px."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    S = len(centres)
    f_coef = spline(reference) if reference_spline is None else reference_spline
    g_coef = spline(deformed) if deformed_spline is None else deformed_spline
    r = np.arange(-radius, radius + 1, dtype=float)
    ex, ey = np.meshgrid(r, r)
    ex, ey = ex.ravel(), ey.ravel()  # (P,) local coordinates
    fx_pts, fy_pts = centres[:, :1] + ex, centres[:, 1:] + ey
    f = _sample(f_coef, fx_pts, fy_pts)
    # Gradients of the reference, differentiating its spline (a central difference far below a pixel).
    h = 1e-3
    dfx = (_sample(f_coef, fx_pts + h, fy_pts) - _sample(f_coef, fx_pts - h, fy_pts)) / (2 * h)
    dfy = (_sample(f_coef, fx_pts, fy_pts + h) - _sample(f_coef, fx_pts, fy_pts - h)) / (2 * h)
    f_mean = f.mean(axis=1, keepdims=True)
    f0 = f - f_mean
    f_norm = np.sqrt((f0**2).sum(axis=1, keepdims=True))
    # Steepest-descent images for p = (u, ux, uy, v, vx, vy).
    J = np.stack([dfx, dfx * ex, dfx * ey, dfy, dfy * ex, dfy * ey], axis=-1)  # (S, P, 6)
    H = np.swapaxes(J, 1, 2) @ J
    H_inv = np.linalg.inv(H + 1e-12 * np.eye(6))
    W = np.tile(np.eye(3), (S, 1, 1))
    W[:, :2, 2] = np.asarray(initial, float).reshape(-1, 2) - centres
    iterations = np.zeros(S, int)
    active = np.ones(S, bool)
    corner = radius * np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], float)
    for it in range(max_iterations):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        Wa = W[idx]
        wx = Wa[:, 0, 0, None] * ex + Wa[:, 0, 1, None] * ey + Wa[:, 0, 2, None] + centres[idx, :1]
        wy = Wa[:, 1, 0, None] * ex + Wa[:, 1, 1, None] * ey + Wa[:, 1, 2, None] + centres[idx, 1:]
        g = _sample(g_coef, wx, wy)
        g0 = g - g.mean(axis=1, keepdims=True)
        g_norm = np.sqrt((g0**2).sum(axis=1, keepdims=True))
        error = f0[idx] - f_norm[idx] / np.maximum(g_norm, 1e-12) * g0
        dp = -(H_inv[idx] @ (np.swapaxes(J[idx], 1, 2) @ error[..., None]))[..., 0]
        dW = np.tile(np.eye(3), (len(idx), 1, 1))
        dW[:, 0, :] = np.stack([1 + dp[:, 1], dp[:, 2], dp[:, 0]], 1)
        dW[:, 1, :] = np.stack([dp[:, 4], 1 + dp[:, 5], dp[:, 3]], 1)
        W[idx] = Wa @ np.linalg.inv(dW)
        iterations[idx] += 1
        # Converged when the update moves every subset corner by less than tol.
        moved = np.abs(np.einsum("sij,cj->sci", dW[:, :2, :2] - np.eye(2), corner) + dp[:, None, [0, 3]]).max(axis=(1, 2))
        active[idx[moved < tol]] = False
    wx = W[:, 0, 0, None] * ex + W[:, 0, 1, None] * ey + W[:, 0, 2, None] + centres[:, :1]
    wy = W[:, 1, 0, None] * ex + W[:, 1, 1, None] * ey + W[:, 1, 2, None] + centres[:, 1:]
    g = _sample(g_coef, wx, wy)
    g0 = g - g.mean(axis=1, keepdims=True)
    znssd = (((f0 / np.maximum(f_norm, 1e-12)) - g0 / np.maximum(np.sqrt((g0**2).sum(1, keepdims=True)), 1e-12)) ** 2).sum(1)
    position = centres + W[:, :2, 2]
    return Match(position, W, znssd, iterations, ~active)


def refine_second_order(reference, deformed, centres, match: Match, radius=10, iterations=8, tol=1e-4,
                        reference_spline=None, deformed_spline=None) -> Match:
    """Refine affine matches with the second-order shape function (12 parameters: the affine ones and
    u_xx, u_xy, u_yy, v_xx, v_xy, v_yy), by forward-additive Gauss-Newton on the ZNSSD criterion. A curved
    surface seen by two cameras maps a subset quadratically; an affine subset then biases its centre, by more the
    larger the subset (about 0.02 mm of depth for 21 px subsets on a face, measured on the phantom)."""
    centres = np.asarray(centres, float).reshape(-1, 2)
    f_coef = spline(reference) if reference_spline is None else reference_spline
    g_coef = spline(deformed) if deformed_spline is None else deformed_spline
    r = np.arange(-radius, radius + 1, dtype=float)
    ex, ey = np.meshgrid(r, r)
    ex, ey = ex.ravel(), ey.ravel()
    basis = np.stack([np.ones_like(ex), ex, ey, 0.5 * ex * ex, ex * ey, 0.5 * ey * ey], axis=-1)  # (P, 6)
    f = _sample(f_coef, centres[:, :1] + ex, centres[:, 1:] + ey)
    f0 = f - f.mean(axis=1, keepdims=True)
    f_norm = np.sqrt((f0**2).sum(axis=1, keepdims=True))
    # Parameters: displacement u(xi) = basis . pu, v(xi) = basis . pv, from the affine warp.
    W = match.warp
    pu = np.zeros((len(centres), 6))
    pv = np.zeros((len(centres), 6))
    pu[:, 0], pu[:, 1], pu[:, 2] = W[:, 0, 2], W[:, 0, 0] - 1, W[:, 0, 1]
    pv[:, 0], pv[:, 1], pv[:, 2] = W[:, 1, 2], W[:, 1, 0], W[:, 1, 1] - 1
    active = np.ones(len(centres), bool)
    iters = match.iterations.copy()
    h = 1e-3
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        wx = centres[idx, :1] + ex + pu[idx] @ basis.T
        wy = centres[idx, 1:] + ey + pv[idx] @ basis.T
        g = _sample(g_coef, wx, wy)
        gx = (_sample(g_coef, wx + h, wy) - _sample(g_coef, wx - h, wy)) / (2 * h)
        gy = (_sample(g_coef, wx, wy + h) - _sample(g_coef, wx, wy - h)) / (2 * h)
        g0 = g - g.mean(axis=1, keepdims=True)
        scale = f_norm[idx] / np.maximum(np.sqrt((g0**2).sum(axis=1, keepdims=True)), 1e-12)
        residual = f0[idx] - scale * g0
        J = scale[..., None] * np.concatenate([gx[..., None] * basis, gy[..., None] * basis], axis=-1)  # (S, P, 12)
        J -= J.mean(axis=1, keepdims=True)  # the zero-mean part of g is what the criterion sees
        Jt = np.swapaxes(J, 1, 2)
        H = Jt @ J
        b = (Jt @ residual[..., None])[..., 0]
        # pinv: a subset whose second-order terms the texture cannot tell apart still gets its best update.
        dp = np.einsum("sij,sj->si", np.linalg.pinv(H, rcond=1e-10, hermitian=True), b)
        pu[idx] += dp[:, :6]
        pv[idx] += dp[:, 6:]
        iters[idx] += 1
        # Converged when the update moves no point of the subset by more than tol.
        moved = np.abs(dp[:, :6]) @ np.abs(basis).max(0) + np.abs(dp[:, 6:]) @ np.abs(basis).max(0)
        active[idx[moved < tol]] = False
    wx = centres[:, :1] + ex + pu @ basis.T
    wy = centres[:, 1:] + ey + pv @ basis.T
    g = _sample(g_coef, wx, wy)
    g0 = g - g.mean(axis=1, keepdims=True)
    znssd = ((f0 / np.maximum(f_norm, 1e-12) - g0 / np.maximum(np.sqrt((g0**2).sum(1, keepdims=True)), 1e-12)) ** 2).sum(1)
    warp = match.warp.copy()
    warp[:, 0, :] = np.stack([1 + pu[:, 1], pu[:, 2], pu[:, 0]], 1)
    warp[:, 1, :] = np.stack([pv[:, 1], 1 + pv[:, 2], pv[:, 0]], 1)
    return Match(centres + np.column_stack([pu[:, 0], pv[:, 0]]), warp, znssd, iters, match.converged & ~active)
