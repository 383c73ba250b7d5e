"""Lowest eigenpairs of the sparse symmetric pencil (K, M): shift-invert block Lanczos.

Why not ARPACK (scipy's eigsh) alone: for 200 modes of a 60,000-DOF shell it spends most of its time in
one-vector-at-a-time reorthogonalisation and single right-hand-side solves (90 s measured here, bench/modes.py).
A block Krylov space with full reorthogonalisation in BLAS-3 and solves of a whole block at once does the same job
in a fraction of that. The factorisation is CHOLMOD through cholespy when installed, else SuperLU with the MMD
ordering on A^T + A (the faster of SuperLU's orderings measured here).

Every returned vector set is M-orthonormal to round-off: the final step is a Rayleigh-Ritz projection on an
M-orthonormal basis.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla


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


def _m_orthonormalize(W, MW, rng):
    """Columns of W made M-orthonormal (rank-revealing via the Gram matrix); replaces lost directions by noise."""
    G = W.T @ MW
    s, U = np.linalg.eigh((G + G.T) / 2)
    keep = s > 1e-10 * s.max()
    if not keep.all():
        W = W @ U[:, keep] / np.sqrt(s[keep])
        return W, MW @ U[:, keep] / np.sqrt(s[keep]), int((~keep).sum())
    scale = U / np.sqrt(s)
    return W @ scale, MW @ scale, 0


def lowest_modes(K, M, n_modes, shift=0.0, block=None, tol=1e-9, max_dim=None, seed=0, log=None):
    """The `n_modes` lowest eigenpairs of K x = lambda M x (K symmetric positive semi-definite, M SPD).

    shift: a value below the lowest eigenvalue so that K - shift M is positive definite (a small negative one
    when rigid-body modes exist). tol: relative residual |K x - lambda M x| / |K x| (or / |M x| for lambda ~ 0)
    every returned pair meets. Returns (lambda (k,), X (ndof, k), info dict).
    """
    n = K.shape[0]
    if n_modes >= n // 2:
        # Small problems: a dense solve is exact and quicker than any Krylov method.
        lam, X = scipy.linalg.eigh(K.toarray(), M.toarray(), subset_by_index=(0, n_modes - 1))
        return lam, X, {"method": "dense eigh", "factorization": "LAPACK", "krylov_dim": n}
    solve, factorization = factorize(K - shift * M)
    rng = np.random.default_rng(seed)
    block = block or int(np.clip(n_modes // 4, 8, 64))
    max_dim = min(max_dim or max(4 * n_modes, n_modes + 20 * block), n - block)
    V = np.empty((n, max_dim + block))
    MV = np.empty_like(V)
    W = rng.standard_normal((n, block))
    W, MW, _ = _m_orthonormalize(W, M @ W, rng)
    dim = 0
    check_at = n_modes + 2 * block
    while True:
        # Full reorthogonalisation (classical Gram-Schmidt, twice) against the whole basis, in the M product.
        for _ in range(2):
            if dim:
                H = MV[:, :dim].T @ W
                W -= V[:, :dim] @ H
        MW = M @ W
        W, MW, lost = _m_orthonormalize(W, MW, rng)
        b = W.shape[1]
        V[:, dim : dim + b] = W
        MV[:, dim : dim + b] = MW
        dim += b
        if dim >= check_at or dim + block > max_dim:
            Vd = V[:, :dim]
            Kr = Vd.T @ (K @ Vd)
            theta, Y = scipy.linalg.eigh((Kr + Kr.T) / 2, subset_by_index=(0, n_modes - 1))
            X = Vd @ Y
            KX = K @ X
            R = KX - (M @ X) * theta
            scale = np.maximum(np.linalg.norm(KX, axis=0), abs(shift) * np.linalg.norm(M @ X, axis=0))
            residual = np.linalg.norm(R, axis=0) / np.maximum(scale, np.finfo(float).tiny)
            converged = int(np.sum(residual <= tol))
            if log:
                log(f"krylov dimension {dim}: {converged}/{n_modes} converged, worst residual {residual.max():.2e}")
            if converged == n_modes or dim + block > max_dim:
                break
            check_at = dim + max(block, 2 * block * (n_modes - converged) // n_modes)
        W = solve(MV[:, dim - b : dim])
        if lost:
            W = np.hstack([W, rng.standard_normal((n, lost))])
    if converged < n_modes:
        raise RuntimeError(
            f"eigen solve: only {converged} of {n_modes} modes converged to {tol:g} within a Krylov space of {dim}"
        )
    return theta, X, {"method": "block Lanczos, shift-invert", "factorization": factorization, "krylov_dim": dim,
                      "block": block, "max_residual": float(residual.max())}
