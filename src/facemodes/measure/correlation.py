"""Subset image correlation refined by inverse-compositional Gauss-Newton (IC-GN), as the 3D-DIC tools do.

Affine or quadratic shape function, zero-normalised sum of squared differences (ZNSSD), bicubic B-spline
interpolation of the images (scipy.ndimage.map_coordinates, order 3). Vectorised over many subsets at once: every
array has a leading subset axis. Pixel coordinates are (x, y) = (column, row), with pixel centres at integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.ndimage as ndi


@dataclass
class Match:
    position: np.ndarray  # (S, 2) matched position in the deformed image of each subset centre (or icgn's `at`)
    warp: np.ndarray  # (S, 3, 3) the affine part of each subset's warp
    znssd: np.ndarray  # (S,) final ZNSSD, 0 (perfect) to 4; the correlation coefficient is 1 - znssd / 2
    iterations: np.ndarray  # (S,)
    converged: np.ndarray  # (S,) bool
    parameters: np.ndarray | None = None  # (S, 2 terms): pu then pv, the shape function's coefficients
    uncertainty: np.ndarray | None = None  # (S, 2) px: the standard uncertainty of `position` (x, y), see _icgn

    @property
    def zncc(self) -> np.ndarray:
        return 1.0 - self.znssd / 2.0


def spline(image: np.ndarray) -> np.ndarray:
    """The image's cubic B-spline coefficients (computed once per image, reused by every lookup). Stored in
    float32, which samples faster than float64 and is exact to 1e-5 grey level; sampling is in float64."""
    return ndi.spline_filter(np.asarray(image, float), order=3, mode="mirror").astype(np.float32)


def _sample(coefficients, x, y):
    return ndi.map_coordinates(coefficients, [y.ravel(), x.ravel()], order=3, mode="mirror", prefilter=False,
                               output=np.float64).reshape(x.shape)


def subset_pixels(radius: int, sparse: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A (2 radius + 1)^2 px subset's pixels as offsets (x, y) from its centre, px, row by row: the order of
    icgn's weights and of every per-pixel array of a subset. `sparse`: its checkerboard's pixels only, those
    whose x + y is even (as wide, half the pixels, each row and column still sampled)."""
    r = np.arange(-radius, radius + 1, dtype=float)
    ex, ey = (v.ravel()[subset_pixel_rows(radius, sparse)] for v in np.meshgrid(r, r))
    return ex, ey


def subset_pixel_rows(radius: int, sparse: bool = False) -> np.ndarray:
    """Which of the whole subset's pixels (subset_pixels(radius)'s order) subset_pixels(radius, sparse) keeps."""
    r = np.arange(-radius, radius + 1)
    total = (r[None, :] + r[:, None]).ravel()  # x + y of each pixel, row by row
    return np.flatnonzero(total % 2 == 0) if sparse else np.arange(total.size)


def shape_basis(ex, ey, terms):
    """Shape-function basis (P, terms): 1, x, y (affine), then x^2/2, xy, y^2/2 (quadratic); a warp's coefficients
    (Match.parameters: pu then pv) times it give the motion of the points (ex, ey) of a subset."""
    columns = [np.ones_like(ex), ex, ey, 0.5 * ex * ex, ex * ey, 0.5 * ey * ey]
    return np.stack(columns[:terms], axis=-1)


def icgn(reference, deformed, centres, initial, radius=10, max_iterations=40, tol=1e-3, shape="affine",
         reference_spline=None, deformed_spline=None, reference_knots=None, at=None, weights=None,
         reference_terms=None, sample=None, iterate=None, sparse=False) -> Match:
    """Refine subset matches: `centres` (S, 2) in `reference`, `initial` (S, 2) guesses of where they are in
    `deformed` (e.g. from SGBM or a coarse flow), or an earlier Match of the same centres to go on from. Subsets
    are (2 radius + 1)^2 pixels.

    shape: "affine" (6 parameters) or "quadratic" (12: the affine ones and u_xx, u_xy, u_yy, v_xx, v_xy, v_yy). A
    curved surface seen by two cameras maps a subset quadratically; an affine subset then biases its centre, by
    more the larger the subset (docs/benchmarks.md compares the two on the phantom).

    Inverse compositional: the Jacobian and Hessian come from the reference subset, once; each iteration samples
    the deformed image once. The update warp is inverted and composed with the current one to first order in the
    update and the result refitted to the shape function on a 5 x 5 grid of the subset, which is exact at
    convergence (the update vanishes there). Converged when the update moves no pixel of the subset by more than
    `tol` px. reference_spline, deformed_spline, reference_knots: spline() and knots_of() of the images, for callers
    that match many chunks or stages against the same images and compute them once. at: offsets (S, 2) px from
    the centres of the points whose match `position` and `uncertainty` report (the warp evaluated there: a subset
    off-centre from its point, as at the edge of the skin); `parameters` stay those about the subsets' centres.
    weights: (S, (2 radius + 1)^2) 0 or 1 per subset pixel (subset_pixels' order), or None (every pixel): the
    pixels that count in the criterion, its means and its Hessian (a subset truncated to the skin at the skin's
    edge, as Ncorr truncates subsets at its region's boundary); the shape function still spans the whole subset.
    reference_terms: reference_terms() of these subsets, for a caller that matches the same subsets in many images
    (a live stream's frames). sample: the spline sampler (default scipy's; measure.compiled.sample, the live
    reader's). iterate: the iterations fused in one compiled loop (measure.compiled.iterate, as the live reader
    and track-sequence iterate; default numpy's steps). sparse: the subsets' checkerboard pixels only
    (subset_pixels; weights then in that order): as wide, half the pixels, each match faster and less accurate.
    """
    terms = {"affine": 3, "quadratic": 6}.get(shape)
    if terms is None:
        raise ValueError(f"shape must be 'affine' or 'quadratic', not {shape!r}")
    centres = np.asarray(centres, float).reshape(-1, 2)
    if not len(centres):  # nothing to match (e.g. no point seeded): an empty result, not a reshape error
        return Match(np.zeros((0, 2)), np.zeros((0, 3, 3)), np.zeros(0), np.zeros(0, int), np.zeros(0, bool),
                     np.zeros((0, 2 * terms)), np.zeros((0, 2)))
    start = np.zeros((len(centres), 2, terms))
    if isinstance(initial, Match):  # go on from an earlier (e.g. affine) match: its coefficients, padded
        given = initial.parameters.reshape(len(centres), 2, -1)[:, :, :terms]
        start[:, :, : given.shape[2]] = given
    else:
        start[:, :, 0] = np.asarray(initial, float).reshape(-1, 2) - centres
    f_coef = spline(reference) if reference_spline is None else reference_spline
    g_coef = spline(deformed) if deformed_spline is None else deformed_spline
    knots = None
    if np.array_equal(centres, np.rint(centres)):
        knots = knots_of(f_coef) if reference_knots is None else reference_knots
    # In chunks: the steepest-descent images take 2 terms (2 radius + 1)^2 doubles per subset.
    at = np.zeros_like(centres) if at is None else np.asarray(at, float).reshape(-1, 2)
    if weights is not None:
        weights = np.asarray(weights, float).reshape(len(centres), len(subset_pixels(radius, sparse)[0]))
    chunks = []
    for c in np.array_split(np.arange(len(centres)), max(1, -(-len(centres) // 2000))):
        w = None if weights is None else weights[c]
        ref = (reference_terms.rows(c) if reference_terms is not None
               else _reference(f_coef, centres[c], radius, terms, knots, w, sparse=sparse))
        chunks.append(_icgn(g_coef, centres[c], start[c], radius, max_iterations, tol, terms, ref, at[c], w,
                            sample or _sample, iterate, sparse))
    return Match(*(np.concatenate([getattr(m, k) for m in chunks]) for k in
                   ("position", "warp", "znssd", "iterations", "converged", "parameters", "uncertainty")))


def knots_of(coefficients):
    """The spline's value and exact x and y derivatives at every pixel centre (its knots), as three images: at a
    knot the cubic B-spline weighs its neighbours 1/6, 2/3, 1/6 and its derivative -1/2, 0, 1/2. Subsets centred
    on whole pixels read their reference from these instead of interpolating."""
    c = np.asarray(coefficients, float)
    smooth, slope = np.array([1, 4, 1]) / 6.0, np.array([-0.5, 0.0, 0.5])
    across = lambda a, w, axis: ndi.correlate1d(a, w, axis=axis, mode="mirror")
    value = across(across(c, smooth, 0), smooth, 1)
    dx = across(across(c, smooth, 0), slope, 1)
    dy = across(across(c, slope, 0), smooth, 1)
    return value, dx, dy


def _zero_mean(a, w=None):
    """a (S, P, ...) less its mean over each subset's pixels (axis 1); with weights w (S, P) of 0 or 1, the mean
    over the pixels kept and the others set to 0."""
    if w is None:
        return a - a.mean(axis=1, keepdims=True)
    w = w.reshape(w.shape + (1,) * (a.ndim - 2))
    return (a - (a * w).sum(1, keepdims=True) / np.maximum(w.sum(1, keepdims=True), 1)) * w


@dataclass
class ReferenceTerms:
    """What IC-GN needs of the reference subsets, computed once: their zero-mean grey levels and norms, their
    grey-level gradients, the inverse Hessian (per subset), and the steepest-descent images' transpose for numpy's
    steps (None where only the compiled kernel iterates: it forms them from the gradients, pixel by pixel)."""

    f0: np.ndarray  # (S, P)
    f_norm: np.ndarray  # (S, 1)
    Jt: np.ndarray | None  # (S, 2 terms, P)
    H_inv: np.ndarray  # (S, 2 terms, 2 terms)
    gx: np.ndarray  # (S, P) the reference's x and y derivatives at the subset's pixels, grey levels / px
    gy: np.ndarray

    def rows(self, rows) -> "ReferenceTerms | ReferenceRows":
        """These terms of the subsets `rows` (indices or a slice); all of them in order: these."""
        n = len(self.f0)
        if isinstance(rows, slice) and rows == slice(None) or (
                not isinstance(rows, slice) and len(rows) == n and np.array_equal(rows, np.arange(n))):
            return self
        return ReferenceRows(self, np.arange(n)[rows])


@dataclass
class ReferenceRows:
    """Some subsets' rows of ReferenceTerms, not copied: the compiled iterations (measure.compiled.iterate) read
    them in place; numpy's steps copy them out (the attributes)."""

    terms: ReferenceTerms
    index: np.ndarray  # (S,) rows of `terms`

    f0 = property(lambda self: self.terms.f0[self.index])
    f_norm = property(lambda self: self.terms.f_norm[self.index])
    Jt = property(lambda self: self.terms.Jt[self.index])
    H_inv = property(lambda self: self.terms.H_inv[self.index])

    def rows(self, rows) -> "ReferenceRows":
        return ReferenceRows(self.terms, self.index[rows])


def reference_terms(reference_spline, centres, radius, shape="affine", reference_knots=None,
                    weights=None, hessians=None, sparse=False) -> ReferenceTerms:
    """The reference side of icgn() for these subsets (icgn's arguments of the same names), to pass as its
    `reference_terms` to every match of them. hessians: the compiled Hessians (measure.compiled.hessians), for
    terms only the compiled kernel iterates with: the steepest-descent images (2 terms (2 radius + 1)^2 doubles
    a subset) are then never formed."""
    terms = {"affine": 3, "quadratic": 6}[shape]
    centres = np.asarray(centres, float).reshape(-1, 2)
    knots = None
    if np.array_equal(centres, np.rint(centres)):
        knots = knots_of(reference_spline) if reference_knots is None else reference_knots
    if weights is not None:
        weights = np.asarray(weights, float).reshape(len(centres), len(subset_pixels(radius, sparse)[0]))
    return _reference(reference_spline, centres, radius, terms, knots, weights, hessians, sparse)


def _reference(f_coef, centres, radius, terms, knots=None, weights=None, hessians=None,
               sparse=False) -> ReferenceTerms:
    ex, ey = subset_pixels(radius, sparse)  # (P,) local coordinates
    basis = shape_basis(ex, ey, terms)  # (P, terms)
    fx_pts, fy_pts = centres[:, :1] + ex, centres[:, 1:] + ey
    if knots is not None:
        rows, cols = fy_pts.astype(int), fx_pts.astype(int)
        f, dfx, dfy = (image[rows, cols] for image in knots)
    else:
        f = _sample(f_coef, fx_pts, fy_pts)
        # Gradients of the reference, differentiating its spline (a central difference far below a pixel).
        h = 1e-3
        dfx = (_sample(f_coef, fx_pts + h, fy_pts) - _sample(f_coef, fx_pts - h, fy_pts)) / (2 * h)
        dfy = (_sample(f_coef, fx_pts, fy_pts + h) - _sample(f_coef, fx_pts, fy_pts - h)) / (2 * h)
    # Means and sums over the subset's pixels, or over those the weights keep (0 or 1, so w^2 = w).
    f0 = _zero_mean(f, weights)
    f_norm = np.sqrt((f0**2).sum(axis=1, keepdims=True))
    if hessians is not None:
        H = hessians(dfx, dfy, weights, basis)
        return ReferenceTerms(f0, f_norm, None, np.linalg.pinv(H, rcond=1e-10, hermitian=True), dfx, dfy)
    # Steepest-descent images for p = (pu, pv); their zero-mean part is what the zero-normalised criterion sees.
    J = np.concatenate([dfx[..., None] * basis, dfy[..., None] * basis], axis=-1)  # (S, P, 2 terms)
    J = _zero_mean(J, weights)
    Jt = np.ascontiguousarray(np.swapaxes(J, 1, 2))
    # pinv: a subset whose higher terms its texture cannot tell apart still gets its best update.
    H_inv = np.linalg.pinv(Jt @ J, rcond=1e-10, hermitian=True)
    return ReferenceTerms(f0, f_norm, Jt, H_inv, dfx, dfy)


# A subset whose texture fixes no position (stripes, a flat patch) can iterate off to inf and NaN: it ends not
# converged and is refused by name downstream, so numpy's warnings about it say nothing the result does not.
@np.errstate(invalid="ignore", over="ignore")
def _icgn(g_coef, centres, start, radius, max_iterations, tol, terms, ref: ReferenceTerms, at=None,
          weights=None, sample=_sample, iterate=None, sparse=False) -> Match:
    S = len(centres)
    ex, ey = subset_pixels(radius, sparse)  # (P,) local coordinates
    basis = shape_basis(ex, ey, terms)  # (P, terms)
    cx, cy = (v.ravel() for v in np.meshgrid(*2 * [np.linspace(-radius, radius, 5)]))
    grid_basis = shape_basis(cx, cy, terms)
    grid_fit = np.linalg.pinv(grid_basis)  # (terms, 25): a field's shape-function coefficients from the grid
    reach = np.abs(basis).max(axis=0)  # how far each coefficient moves the subset's farthest pixel
    w = weights
    pu, pv = start[:, 0].copy(), start[:, 1].copy()
    if iterate is not None:  # compiled: the loop and the final sampling below in one kernel
        iterations, converged, znssd, variance = iterate(g_coef, centres, pu, pv, ref, w, ex, ey, basis, cx, cy,
                                                         grid_basis, grid_fit, reach, max_iterations, tol)
        return _ended(centres, pu, pv, znssd, variance, iterations, converged, ref.H_inv, at, terms)
    zero_mean = lambda a, rows=slice(None): _zero_mean(a, None if w is None else w[rows])
    f0, f_norm, Jt, H_inv = ref.f0, ref.f_norm, ref.Jt, ref.H_inv
    iterations = np.zeros(S, int)
    active = np.ones(S, bool)
    # The steepest-descent images of the subsets still iterating, held compacted: copying them out every
    # iteration cost as much as the interpolation; they are re-compacted when a third have converged.
    held, Jt_held = np.arange(S), Jt
    for _ in range(max_iterations):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        if len(idx) < 0.67 * len(held):
            keep = active[held]
            held, Jt_held = held[keep], Jt_held[keep]
        live = active[held]  # held[live] is idx
        g = sample(g_coef, centres[idx, :1] + ex + pu[idx] @ basis.T, centres[idx, 1:] + ey + pv[idx] @ basis.T)
        g0 = zero_mean(g, idx)
        error = np.zeros((len(held), g.shape[1]))
        error[live] = f0[idx] - f_norm[idx] / np.maximum(np.sqrt((g0**2).sum(axis=1, keepdims=True)), 1e-12) * g0
        dp = -np.einsum("sij,sj->si", H_inv[idx], np.einsum("sij,sj->si", Jt_held, error)[live])
        du, dv = dp[:, :terms], dp[:, terms:]
        # The update's inverse, to first order: xi -> xi - d(xi - d(xi)); then the current warp on top of it,
        # refitted to the shape function on a 5 x 5 grid of the subset (enough for a quadratic).
        bx = cx - du @ grid_basis.T
        by = cy - dv @ grid_basis.T
        b1 = shape_basis(bx, by, terms)  # (s, 25, terms)
        ix = cx - np.einsum("spt,st->sp", b1, du)
        iy = cy - np.einsum("spt,st->sp", b1, dv)
        b2 = shape_basis(ix, iy, terms)
        pu[idx] = (ix + np.einsum("spt,st->sp", b2, pu[idx]) - cx) @ grid_fit.T
        pv[idx] = (iy + np.einsum("spt,st->sp", b2, pv[idx]) - cy) @ grid_fit.T
        iterations[idx] += 1
        moved = np.abs(du) @ reach + np.abs(dv) @ reach
        active[idx[moved < tol]] = False
    g = sample(g_coef, centres[:, :1] + ex + pu @ basis.T, centres[:, 1:] + ey + pv @ basis.T)
    g0 = zero_mean(g)
    g_norm = np.maximum(np.sqrt((g0**2).sum(1, keepdims=True)), 1e-12)
    znssd = ((f0 / np.maximum(f_norm, 1e-12) - g0 / g_norm) ** 2).sum(1)
    residual = f0 - f_norm / g_norm * g0
    count = len(ex) if w is None else w.sum(1)
    variance = (residual**2).sum(1) / np.maximum(1, count - 2 * terms - 2)
    return _ended(centres, pu, pv, znssd, variance, iterations, ~active, H_inv, at, terms)


@np.errstate(invalid="ignore", over="ignore")
def _ended(centres, pu, pv, znssd, variance, iterations, converged, H_inv, at, terms) -> Match:
    """The match where IC-GN ended: the warp's coefficients pu, pv (S, terms), ZNSSD and the residual's variance."""
    S = len(centres)
    # The centre's standard uncertainty (px) as least squares gives it: the residual's variance (grey levels^2,
    # both images' noise and what the warp does not fit) times the inverse Hessian's translation terms. It grows
    # with noise, low contrast or blur and on a subset whose shape terms its texture hardly fixes, whatever the
    # iteration count.
    # At an offset from the centre: the shape function's value there, b^T p, whose variance is b^T H^-1 b.
    at = np.zeros((S, 2)) if at is None else at
    b = shape_basis(at[:, 0], at[:, 1], terms)  # (S, terms)
    var_u = np.einsum("si,sij,sj->s", b, H_inv[:, :terms, :terms], b)
    var_v = np.einsum("si,sij,sj->s", b, H_inv[:, terms:, terms:], b)
    uncertainty = np.sqrt(np.maximum(np.column_stack([var_u, var_v]), 0) * variance[:, None])
    warp = np.tile(np.eye(3), (S, 1, 1))
    warp[:, 0, :] = np.stack([1 + pu[:, 1], pu[:, 2], pu[:, 0]], 1)
    warp[:, 1, :] = np.stack([pv[:, 1], 1 + pv[:, 2], pv[:, 0]], 1)
    position = centres + at + np.column_stack([(b * pu).sum(1), (b * pv).sum(1)])
    return Match(position, warp, znssd, iterations, converged, np.concatenate([pu, pv], axis=1), uncertainty)
