"""Lowest eigenpairs of the sparse symmetric pencil (K, M), M-orthonormal to round-off.

Two paths, the first whenever MKL's PARDISO is installed (the `fast` extra, through pypardiso):

* Spectrum slicing: one shift-invert Krylov space from zero converges the modes far above the shift slowly (their
  values 1 / (lambda - sigma) crowd together). Instead, shifts are placed along the spectrum and each one's block
  Krylov space finds only the modes near it. PARDISO factors K - sigma M (indefinite inside the spectrum, LDL^T with
  Bunch-Kaufman pivots) and its inertia counts the eigenvalues below sigma (Sylvester's law), so every mode gets its
  global index and none can be missed: a window whose converged values do not fill the count below its shift keeps
  growing, and the lowest `n_modes` are confirmed by one more count above the last.
* Otherwise ARPACK's shift-invert Lanczos (scipy's eigsh) at one shift, on CHOLMOD through cholespy when installed,
  else SuperLU with the MMD ordering on A^T + A.

Degrees of freedom without mass (the shell's rotations: Kirchhoff's mass, the default) are condensed out: the
Krylov vectors hold only the DOFs with mass, and each mode's rest follows from statics (lowest_modes).

Both end in a Rayleigh-Ritz step on (K, M) over the modes found: exact M-orthonormality and clean separation of
(nearly) repeated modes. Figures: `python bench/modes.py` (docs/benchmarks.md).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.linalg.blas
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..threads import openblas_on_one_thread
from .pardiso import Pardiso, have_pardiso

# Spectrum slicing, chosen as the fastest by bench/modes.py (docs/benchmarks.md): modes a window aims for, vectors
# per block solve, a window's largest Krylov space in blocks (a window that needs more is halved, down to BLOCK
# modes, and then the solve falls back to ARPACK), and the residual |S x - theta x|_M /
# |theta| that counts as converged (the final Rayleigh-Ritz step on K and M brings the values to round-off).
WINDOW = 128
BLOCK = 16
MAX_BLOCKS = 60
TOL = 1e-8
# A block that keeps less than this fraction of its size after one Gram-Schmidt pass gets a second one.
REORTHOGONALIZE = 0.1


def factorize(A: sp.spmatrix):
    """A solve function for the symmetric positive definite A, and the name of the factorisation used."""
    try:
        import cholespy
    except ImportError:
        cholespy = None
    if cholespy is not None:
        A = sp.csc_matrix(A)
        solver = cholespy.CholeskySolverD(
            A.shape[0], A.indptr.astype(np.int32), A.indices.astype(np.int32), A.data, cholespy.MatrixType.CSC
        )

        def solve(b):
            b = np.ascontiguousarray(b)
            x = np.empty_like(b)
            solver.solve(b, x)
            return x

        return solve, "CHOLMOD (cholespy)"
    lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
    return lu.solve, "SuperLU (MMD_AT_PLUS_A)"


def lowest_modes(K, M, n_modes, shift=0.0, tol=0.0, window=None, log=None):
    """The `n_modes` lowest eigenpairs of K x = lambda M x (K symmetric positive semi-definite, M positive
    semi-definite).

    shift: below the lowest eigenvalue, so that K - shift M is positive definite (a small negative one when
    rigid-body modes exist). tol: ARPACK's (0: machine precision). window: modes per shift when slicing (WINDOW).
    log: called with progress lines. Returns (lambda (k,), X (ndof, k), info dict), X M-orthonormal.

    Degrees of freedom without mass (M's row zero: the shell's rotations, without rotary inertia) carry no
    inertia, so every mode is fixed by its other ones: K_rr x_r = -K_rm x_m, exactly. The Krylov methods work on
    the DOFs with mass alone (the operator P^T (K - sigma M)^-1 P M_mm, P the padding with zeros), which halves
    every vector, and the rest of each mode comes from that static condensation.
    """
    K, M = sp.csr_matrix(K), sp.csr_matrix(M)
    massive = np.flatnonzero(abs(M).sum(axis=1).A1 > 0)
    n = len(massive)
    Mm = M[massive][:, massive]
    if n_modes >= n // 2:
        # Small problems: a dense solve is exact and quicker than any Krylov method; the massless DOFs r are
        # condensed out densely, and the same solve K_rr^-1 K_rm gives them back.
        Kd = K.toarray()
        rest = np.setdiff1d(np.arange(K.shape[0]), massive)
        statics = scipy.linalg.solve(Kd[np.ix_(rest, rest)], Kd[np.ix_(rest, massive)], assume_a="pos")
        Kc = Kd[np.ix_(massive, massive)] - Kd[np.ix_(massive, rest)] @ statics
        lam, Xm = scipy.linalg.eigh(Kc, Mm.toarray(), subset_by_index=(0, n_modes - 1))
        X = np.empty((K.shape[0], n_modes))
        X[massive], X[rest] = Xm, -statics @ Xm
        return lam, _fix_signs(X), {"method": "dense eigh", "factorization": "LAPACK"}
    complete = _condensation(K, massive)
    window = window or WINDOW
    # Block Krylov on PARDISO, inertia-checked, at one shift or several: faster than ARPACK on the face's bases
    # (bench/modes.py --arpack; docs/benchmarks.md).
    if have_pardiso():
        try:
            with openblas_on_one_thread():
                X, info = _sliced(K, M, Mm, massive, n_modes, shift, window, log or (lambda message: None))
                X = complete(X)
        except (RuntimeError, np.linalg.LinAlgError, ImportError, OSError) as failure:
            # _SlicingFailed, PARDISO's own error, or MKL's library not found where pypardiso is installed
            if log:
                log(f"spectrum slicing gave up ({failure}); ARPACK at one shift instead")
        else:
            return (*_rayleigh_ritz(K, M, X), info)
    solve, factorization = factorize(K - shift * M)
    solve = _on_massive(solve, massive, K.shape[0])
    solves = [0]

    def counted(b):
        solves[0] += 1 if b.ndim == 1 else b.shape[1]
        return solve(b)

    op = spla.LinearOperator((n, n), matvec=counted, matmat=counted, dtype=float)
    # A fixed starting vector: the same model gives the same modes, run after run.
    v0 = np.random.default_rng(0).standard_normal(n)
    _, X = spla.eigsh(K[massive][:, massive], k=n_modes, M=Mm, sigma=shift, which="LM", OPinv=op, tol=tol, v0=v0)
    return (*_rayleigh_ritz(K, M, complete(X)),
            {"method": f"ARPACK shift-invert Lanczos (scipy eigsh, {solves[0]} solves)",
             "factorization": factorization})


def _on_massive(solve, massive, n):
    """b -> the DOFs with mass of (K - sigma M)^-1 b, b given on those DOFs (zero on the rest)."""
    if len(massive) == n:
        return solve

    def restricted(b):
        padded = np.zeros((n,) + b.shape[1:], order="F")
        padded[massive] = b
        return solve(padded)[massive]

    return restricted


def _condensation(K, massive):
    """X on the DOFs with mass -> the whole modes: the massless DOFs r from K_rr x_r = -K_rm x_m.

    Each call factors K_rr (positive definite: a rotation alone always strains the shell), by PARDISO when
    installed, else as factorize() does."""
    n = K.shape[0]
    if len(massive) == n:
        return lambda X: X
    rest = np.setdiff1d(np.arange(n), massive)

    def complete(X):
        full = np.empty((n, X.shape[1]))
        full[massive] = X
        rows = K[rest]
        coupling = np.asfortranarray(rows[:, massive] @ X)
        if have_pardiso():
            factor = Pardiso(rows[:, rest])
            try:
                full[rest] = -factor.solve(coupling)
            finally:
                factor.free()
        else:
            full[rest] = -factorize(rows[:, rest])[0](coupling)
        return full

    return complete


def _rayleigh_ritz(K, M, X):
    Kr = X.T @ (K @ X)
    Mr = X.T @ _mass_product(M)(X)
    lam, Z = scipy.linalg.eigh((Kr + Kr.T) / 2, (Mr + Mr.T) / 2)
    return lam, _fix_signs(X @ Z)


class _SlicingFailed(RuntimeError):
    pass


def _mass_product(M):
    """x -> M x; with a lumped (diagonal) mass a row scaling, much cheaper than the sparse product."""
    if abs(M - sp.diags(M.diagonal())).sum() == 0:
        Md = M.diagonal()[:, None]
        return lambda x: Md * x
    return lambda x: M @ x


def _window(mass, solve, n, sigma, enough, rng, V, known=None):
    """Block shift-invert Lanczos at sigma, grown until enough(lam, converged) holds.

    The operator S = (K - sigma M)^-1 M is self-adjoint in the M product; the Ritz values theta of its projection
    T on the M-orthonormal Krylov basis V give lambda = sigma + 1/theta. With full reorthogonalisation
    (_orthogonalize) the coefficients are T's columns, and S V = V T + R E^T with R the last block's remainder,
    so |S x - theta x|_M = |R y_last|_M costs nothing extra. Returns every Ritz value (ascending), which ones
    converged (that residual <= TOL |theta|), a function giving the Ritz vectors of chosen columns, purified by
    one more application of S, x = S V y / theta = V y + R y_last / theta (with rotary inertia the basis carries
    stiff rotational components that S all but annihilates), and the Krylov space's size. mass: x -> M x. V: the
    basis's storage, n x (MAX_BLOCKS BLOCK) in Fortran order, which the Ritz vector function reads: call it before
    the next window. known: modes already found (M-orthonormal columns), deflated from the space so that it spends
    no vectors on them again. solve: b -> (K - sigma M)^-1 b on the n DOFs with mass.
    """
    if known is not None and known.shape[1]:
        known_mass = mass(known)

        def deflate(x):
            return x - known @ (known_mass.T @ x)
    else:
        def deflate(x):
            return x
    # The space can hold no more than the model's degrees of freedom less the modes deflated.
    size = min(V.shape[1], n - (0 if known is None else known.shape[1]))
    T = np.zeros((size, size))
    W = deflate(rng.standard_normal((n, BLOCK)))
    dim, check_at, fresh = 0, 4 * BLOCK, True
    G = W.T @ mass(W)
    while True:
        try:
            L = np.linalg.cholesky((G + G.T) / 2)
        except np.linalg.LinAlgError:
            if fresh:  # even fresh directions lie in the space: it holds all the model has
                raise _SlicingFailed(f"the window at {sigma:.6g} ran out of directions at {dim} vectors")
            # The space stopped growing (an invariant subspace): go on with fresh directions, which S did not
            # produce, so they couple to nothing before them in T.
            W = deflate(rng.standard_normal((n, BLOCK)))
            G = _orthogonalize(W, V[:, :dim], mass, np.zeros((dim, BLOCK)))  # coefficients of no use in T
            fresh = True
            continue
        if not fresh:
            T[dim : dim + BLOCK, dim - BLOCK : dim] = L.T
        fresh = False
        # V_new = W L^-T, one BLAS call on the block as it lies (solve_triangular would solve on a copy of W.T)
        V[:, dim : dim + BLOCK] = scipy.linalg.blas.dtrsm(1.0, L, np.asfortranarray(W), side=1, lower=1, trans_a=1)
        W = deflate(solve(mass(V[:, dim : dim + BLOCK])))
        dim += BLOCK
        G = _orthogonalize(W, V[:, :dim], mass, T[:dim, dim - BLOCK : dim])
        if dim < check_at and dim + BLOCK <= size:
            continue
        theta, Y = np.linalg.eigh((T[:dim, :dim] + T[:dim, :dim].T) / 2)
        theta, Y = theta[theta != 0], Y[:, theta != 0]
        last = Y[dim - BLOCK :]
        residual = np.sqrt(np.abs(np.einsum("ik,ij,jk->k", last, G, last))) / np.abs(theta)
        lam = sigma + 1 / theta
        order = np.argsort(lam)
        lam, theta, Y, converged = lam[order], theta[order], Y[:, order], residual[order] <= TOL
        if enough(lam, converged):
            def ritz(columns, V=V[:, :dim], W=W, Y=Y, theta=theta):
                # only the modes the caller takes: all of them would cost n dim^2, the largest product here
                return V @ Y[:, columns] + W @ (Y[-BLOCK:, columns] / theta[columns])

            return lam, converged, ritz, dim
        if dim + BLOCK > size:
            raise _SlicingFailed(f"the window at {sigma:.6g} did not converge within {dim} vectors")
        check_at = dim + max(BLOCK, dim // 8)


def _orthogonalize(W, V, mass, H_sum):
    """W -= V V^T M W in place (V M-orthonormal), the coefficients added to H_sum; returns W^T M W.

    Classical Gram-Schmidt, repeated only when the block has lost so much of its size that one pass's rounding
    could show after normalisation (Daniel, Gragg, Kaufman and Stewart's test, on the block's smallest singular
    value): few blocks need it (`python bench/modes.py --no-ccx --profile` counts the passes), so it does far fewer
    products than classical Gram-Schmidt twice.
    """
    MW = mass(W)
    scale = np.einsum("ij,ij->j", W, MW).max()
    for _ in range(2):
        H = V.T @ MW
        W -= V @ H
        H_sum += H
        MW = mass(W)  # for G, and for the second pass if it comes
        G = W.T @ MW
        if np.linalg.eigvalsh((G + G.T) / 2)[0] > REORTHOGONALIZE**2 * scale:
            break
    return G


def _run_above(lam, converged, sigma):
    """Indices of the converged values above sigma, from the nearest up to the first one not converged."""
    above = np.flatnonzero(lam > sigma)
    ok = converged[above]
    return above if ok.all() else above[: np.argmin(ok)]


class _Shifted:
    """K - sigma M for one sigma after another, all by one PARDISO: the pattern stays, so its ordering does."""

    def __init__(self, K, M):
        self.K, self.M, self.pardiso = K, M, None

    def count_below(self, sigma) -> int:
        """Factor K - sigma M; the number of eigenvalues under sigma (Sylvester's law of inertia)."""
        if self.pardiso is None:
            self.pardiso = Pardiso(self.K - sigma * self.M)
        else:
            self.pardiso.refactor(self.K - sigma * self.M)
        return self.pardiso.negative

    def solve(self, b):
        return self.pardiso.solve(b)

    def __enter__(self):
        return self

    def __exit__(self, *_):
        if self.pardiso is not None:
            self.pardiso.free()


def _sliced(K, M, Mm, massive, n_modes, shift, window, log):
    """The lowest modes on the DOFs with mass (`massive`; Mm is M on them), by spectrum slicing."""
    with _Shifted(K, M) as factor:
        return _slice_spectrum(factor, _mass_product(Mm), massive, n_modes, shift, window, log)


def _slice_spectrum(factor: _Shifted, mass, massive, n_modes, shift, window, log):
    rng = np.random.default_rng(0)  # fixed: the same model gives the same modes, run after run
    solve = _on_massive(factor.solve, massive, factor.K.shape[0])  # at the latest shift
    # One basis storage for every window: a fresh one each time would pay for the first touch of every page again.
    basis = np.empty((len(massive), MAX_BLOCKS * BLOCK), order="F")
    values, vectors, n_shifts, krylov = [], [], 0, 0
    covered, top, floor = 0, -np.inf, -np.inf  # modes found so far (the lowest), the highest, where the next start
    sigma, step = shift, None
    want = min(window, n_modes)
    while covered < n_modes:
        for _ in range(4):
            below = factor.count_below(sigma)
            if below - covered <= 3 * want // 4 or step is None:
                break
            # Denser than this window's density promised: move the shift back towards the top.
            step *= 0.5 * want / (below - covered)
            sigma = top + step
        if below < covered:
            raise _SlicingFailed(f"{below} eigenvalues counted under {sigma:.6g}, {covered} found there")
        # A window aims at `want` modes in all: those between the last found and sigma, and the rest above.
        need_above = max(0, min(want - (below - covered), n_modes - below))

        def between(lam):
            return (lam > floor) & (lam < sigma)  # after the last mode found, under this window's shift

        def enough(lam, converged):
            inside = between(lam)
            return (bool(np.all(converged[inside])) and int(inside.sum()) == below - covered
                    and len(_run_above(lam, converged, sigma)) >= need_above)

        try:
            lam, converged, ritz, used = _window(mass, solve, len(massive), sigma, enough, rng, basis,
                                                 np.hstack(vectors) if vectors else None)
        except _SlicingFailed as failure:
            # The spectrum is denser here than a window of `want` modes can take within MAX_BLOCKS: halve the
            # window from here on, and bring the shift back towards the modes already found.
            if want <= BLOCK:
                raise
            log(f"{failure}: windows of {want // 2} modes from here")
            want //= 2
            if step is not None:
                step *= 0.5
                sigma = top + step
            continue
        n_shifts += 1
        krylov += used
        # The converged modes from the last one found upwards, in order: those under sigma, then the run above.
        chain = np.concatenate([np.flatnonzero(between(lam)), _run_above(lam, converged, sigma)])
        count = min(len(chain), n_modes - covered, below - covered + need_above)
        if covered + count < n_modes and count > 4:
            # End the window at the widest gap among its last values, so that a (nearly) repeated pair is never
            # split between two windows' separately computed vectors.
            tail = max(2, count // 4)
            ends = lam[chain[count - tail : count]]
            count = count - tail + 1 + int(np.argmax(np.diff(ends) / np.abs(ends[:-1])))
        take = chain[:count]
        # Where the next window starts: halfway to the next mode up, so that the same mode computed again there
        # (equal to round-off, on either side) is not counted twice.
        following = lam[chain[count]] if len(chain) > count else None
        values.append(lam[take])
        vectors.append(ritz(take))
        log(f"shift {np.sqrt(max(sigma, 0.0)) / (2 * np.pi):.1f} Hz ({below} modes below): modes {covered + 1}-"
            f"{covered + len(take)}")
        covered += len(take)
        top = lam[take][-1]
        floor = 0.5 * (top + following) if following is not None else top + 1e-8 * abs(top)
        # The next shift: half a window above the top, by the density of this window's upper half.
        upper = values[-1][len(values[-1]) // 2 :]
        spread = upper[-1] - upper[0] if len(upper) > 1 else 0.0
        step = (want // 2) * spread / (len(upper) - 1) if spread > 0 else max(top - sigma, abs(top)) * 0.1
        sigma = top + step
    X = np.hstack(vectors)
    # The check that no mode was missed: the count under the point where a next window would start.
    counted = factor.count_below(floor)
    if counted != n_modes:
        raise _SlicingFailed(f"{counted} eigenvalues counted under {floor:.6g}, {n_modes} found there")
    shifts = f"{n_shifts} shift{'s' if n_shifts > 1 else ''}"
    return X, {
        "method": f"spectrum slicing: block shift-invert Krylov at {shifts} ({krylov} vectors, each a solve), "
                  "inertia-checked",
        "factorization": "PARDISO LDL^T (MKL, pypardiso)",
    }


def _fix_signs(X: np.ndarray) -> np.ndarray:
    """A mode's sign is arbitrary: make each one's largest entry positive, so that coordinates are comparable.
    In place (X is the caller's own): a new array of all the modes would cost its first touch again."""
    X *= np.where(X.max(axis=0) >= -X.min(axis=0), 1.0, -1.0)
    return X
