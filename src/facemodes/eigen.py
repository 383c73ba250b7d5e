"""Lowest eigenpairs of the sparse symmetric pencil (K, M): ARPACK's shift-invert Lanczos (scipy's eigsh) on a
sparse Cholesky factorisation, then a Rayleigh-Ritz step that makes the modes M-orthonormal to round-off.

The factorisation is CHOLMOD through cholespy when installed, else SuperLU with the MMD ordering on A^T + A (the
faster of SuperLU's orderings measured here). A block Lanczos with BLAS-3 reorthogonalisation was tried and
measured no faster (85.9 s against ARPACK's 84.9 s for 200 modes of the 10,000-node face, with 2.7 times the
memory; commit 1c052b4 has it and `bench/modes.py --arpack` to compare), so ARPACK it is.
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


def lowest_modes(K, M, n_modes, shift=0.0, tol=0.0):
    """The `n_modes` lowest eigenpairs of K x = lambda M x (K symmetric positive semi-definite, M SPD).

    shift: below the lowest eigenvalue, so that K - shift M is positive definite (a small negative one when
    rigid-body modes exist). Returns (lambda (k,), X (ndof, k), info dict), X M-orthonormal.
    """
    n = K.shape[0]
    if n_modes >= n // 2:
        # Small problems: a dense solve is exact and quicker than any Krylov method.
        lam, X = scipy.linalg.eigh(K.toarray(), M.toarray(), subset_by_index=(0, n_modes - 1))
        return lam, _fix_signs(X), {"method": "dense eigh", "factorization": "LAPACK"}
    solve, factorization = factorize(K - shift * M)
    op = spla.LinearOperator(K.shape, matvec=solve, matmat=solve, dtype=float)
    # A fixed starting vector: the same model gives the same modes, run after run.
    v0 = np.random.default_rng(0).standard_normal(n)
    _, X = spla.eigsh(K, k=n_modes, M=M, sigma=shift, which="LM", OPinv=op, tol=tol, v0=v0)
    # Rayleigh-Ritz on (K, M): exact M-orthonormality, and clean separation of (nearly) repeated modes.
    Kr = X.T @ (K @ X)
    Mr = X.T @ (M @ X)
    lam, Z = scipy.linalg.eigh((Kr + Kr.T) / 2, (Mr + Mr.T) / 2)
    return lam, _fix_signs(X @ Z), {"method": "ARPACK shift-invert Lanczos (scipy eigsh)",
                                    "factorization": factorization}


def _fix_signs(X: np.ndarray) -> np.ndarray:
    """A mode's sign is arbitrary: make each one's largest entry positive, so that coordinates are comparable."""
    largest = np.argmax(np.abs(X), axis=0)
    return X * np.sign(X[largest, np.arange(X.shape[1])])
