"""The eigen solver against a dense solve of the same pencil, with either factorisation."""

import builtins

import numpy as np
import scipy.linalg

from facemodes import eigen, fem
from facemodes.mesh import border_vertices, structured_plate


def curved_plate_pencil(n=16):
    v, f = structured_plate(100.0, 80.0, n, n)
    v[:, 2] = 2e-3 * (v[:, 0] - 50) ** 2 - 1e-3 * (v[:, 1] - 40) ** 2
    K, M = fem.assemble(v, f, 1.0)
    free = np.setdiff1d(np.arange(K.shape[0]), fem.fixed_dofs(len(v), border_vertices(f), "clamped"))
    return K[free][:, free], M[free][:, free]


def test_lowest_modes_agree_with_a_dense_solve():
    K, M = curved_plate_pencil(12)
    lam, X, info = eigen.lowest_modes(K, M, 30)
    assert info["method"].startswith("ARPACK")
    dense = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True, subset_by_index=(0, 29))
    assert np.allclose(lam, dense, rtol=1e-9)
    assert np.abs(X.T @ (M @ X) - np.eye(30)).max() < 1e-10
    residual = np.linalg.norm(K @ X - (M @ X) * lam, axis=0) / np.linalg.norm(K @ X, axis=0)
    assert residual.max() < 1e-8


def test_superlu_fallback_gives_the_same_modes(monkeypatch):
    K, M = curved_plate_pencil(10)
    with_default = eigen.lowest_modes(K, M, 12)[0]
    real_import = builtins.__import__

    def no_cholespy(name, *args, **kwargs):
        if name == "cholespy":
            raise ImportError("hidden for this test")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_cholespy)
    lam, _, info = eigen.lowest_modes(K, M, 12)
    assert info["factorization"].startswith("SuperLU")
    assert np.allclose(lam, with_default, rtol=1e-10)
