"""Lowest eigenpairs of the sparse symmetric pencil (K, M): shift-invert block Lanczos.

Why not ARPACK (scipy's eigsh): for 200 modes of a 60,000-DOF face shell it spends most of its time in
one-vector-at-a-time reorthogonalisation (127 s against 76 s here with the same factorisation,
`python bench/modes.py --no-ccx --arpack`). A block Krylov space with full reorthogonalisation in BLAS-3 does the
same job faster, though the shell's crowded spectrum near its ring frequency still needs a space of many times
the number of modes. The factorisation is CHOLMOD through cholespy when installed, else SuperLU with the MMD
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


def _orthonormal_block(W, M, V, rng):
    """Q, MQ, R with W = Q R and Q^T M Q = I, through the Gram matrix so that rank loss is seen. Directions that W
    lacks (the Krylov space found an invariant subspace) are filled with random vectors M-orthogonal to the basis V
    and to the rest; their rows of R are zero."""
    MW = M @ W
    G = W.T @ MW
    s, U = np.linalg.eigh((G + G.T) / 2)
    keep = s > 1e-12 * max(s.max(), np.finfo(float).tiny)
    scale = U[:, keep] / np.sqrt(s[keep])
    Q, MQ = W @ scale, MW @ scale
    R = np.zeros_like(G)
    R[: keep.sum()] = np.sqrt(s[keep])[:, None] * U[:, keep].T
    if not keep.all():
        fill = rng.standard_normal((W.shape[0], int((~keep).sum())))
        for _ in range(2):
            Mfill = M @ fill
            fill -= V @ (V.T @ Mfill) + Q @ (Q.T @ Mfill)
        fill_Q, fill_MQ, _ = _orthonormal_block(fill, M, V[:, :0], rng)
        Q, MQ = np.hstack([Q, fill_Q]), np.hstack([MQ, fill_MQ])
    return Q, MQ, R


def lowest_modes(K, M, n_modes, shift=0.0, block=16, tol=1e-10, max_dim=None, seed=0, log=None):
    """The `n_modes` lowest eigenpairs of K x = lambda M x (K symmetric positive semi-definite, M SPD).

    Block Lanczos on the shift-inverted operator S = (K - shift M)^-1 M, which is self-adjoint in the M inner
    product, with full reorthogonalisation; convergence is read off the block tridiagonal matrix as ARPACK does
    (|S x - mu x|_M <= tol |mu|). shift: below the lowest eigenvalue, so that K - shift M is positive definite (a
    small negative one when rigid-body modes exist). Returns (lambda (k,), X (ndof, k), info dict).
    """
    n = K.shape[0]
    if n_modes >= n // 2:
        # Small problems: a dense solve is exact and quicker than any Krylov method.
        lam, X = scipy.linalg.eigh(K.toarray(), M.toarray(), subset_by_index=(0, n_modes - 1))
        return lam, X, {"method": "dense eigh", "factorization": "LAPACK", "krylov_dim": n}
    solve, factorization = factorize(K - shift * M)
    rng = np.random.default_rng(seed)
    # Clustered spectra (a curved shell's modes crowd near its ring frequency) need Krylov spaces of many times
    # n_modes: 1,712 for 200 modes of the 10,000-node face (bench/modes.py).
    max_dim = min(max_dim or 12 * n_modes + 20 * block, n - block)
    V = np.empty((n, max_dim + block))
    T = np.zeros((max_dim + block, max_dim + block))
    W = solve(M @ rng.standard_normal((n, block)))
    dim, check_at = 0, n_modes + block
    while True:
        Q, MQ, R = _orthonormal_block(W, M, V[:, :dim], rng)
        if dim:
            # B_j couples the previous block to this one, S V_j = ... + V_{j+1} B_j; its transpose above the
            # diagonal comes from the next block's reorthogonalisation coefficients.
            T[dim : dim + block, dim - block : dim] = R
        V[:, dim : dim + block] = Q
        dim += block
        W = solve(MQ)
        # Full reorthogonalisation, classical Gram-Schmidt twice; the coefficients are T's new column block.
        for _ in range(2):
            H = V[:, :dim].T @ (M @ W)
            W -= V[:, :dim] @ H
            T[:dim, dim - block : dim] += H
        if dim >= check_at or dim + block > max_dim:
            # T is block tridiagonal (its couplings B are full blocks, so the bandwidth is 2 block - 1; what full
            # reorthogonalisation leaves outside the band is round-off): the banded eigen solver costs
            # O(dim^2 block) instead of O(dim^3).
            width = 2 * block - 1
            band = np.zeros((width + 1, dim))
            for offset in range(width + 1):
                band[width - offset, offset:] = np.diagonal(T[:dim, :dim], offset)
            mu, Y = scipy.linalg.eig_banded(band, select="i", select_range=(dim - n_modes, dim - 1))
            mu, Y = mu[::-1], Y[:, ::-1]
            # The residual of a Ritz pair is the next block's coupling times the Ritz vector's last block;
            # with W = Q_next B, |B y|^2 = y^T (W^T M W) y.
            last = Y[dim - block :]
            G = W.T @ (M @ W)
            residual = np.sqrt(np.abs(np.einsum("ik,ij,jk->k", last, G, last))) / np.abs(mu)
            converged = int(np.sum(residual <= tol))
            if log:
                log(f"krylov dimension {dim}: {converged}/{n_modes} converged, worst residual {residual.max():.2e}")
            if converged == n_modes or dim + block > max_dim:
                break
            # Checks cost O(dim^2 block): space them geometrically.
            check_at = dim + max(block, dim // 10)
    if converged < n_modes:
        raise RuntimeError(
            f"eigen solve: only {converged} of {n_modes} modes converged to {tol:g} within a Krylov space of {dim}"
        )
    # Ritz vectors, then a Rayleigh-Ritz step on (K, M) itself: exact M-orthonormality and the pencil's values.
    X = V[:, :dim] @ Y
    Kr = X.T @ (K @ X)
    Mr = X.T @ (M @ X)
    lam, Z = scipy.linalg.eigh((Kr + Kr.T) / 2, (Mr + Mr.T) / 2)
    return lam, X @ Z, {"method": "block Lanczos, shift-invert", "factorization": factorization,
                        "krylov_dim": dim, "block": block, "max_residual": float(residual.max())}
