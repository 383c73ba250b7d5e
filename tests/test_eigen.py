"""The eigen solver against a dense solve of the same pencil, on each of its paths."""

import builtins

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from facemodes.fem import eigen
from facemodes.fem import shell_model
from facemodes.io.mesh import border_vertices, structured_plate

needs_pardiso = pytest.mark.skipif(not eigen.have_pardiso(), reason="pypardiso (MKL) not installed")


def curved_plate_pencil(n=16, rotary_inertia=False):
    # Without rotary inertia (the default) M is zero on the rotations; with it, positive definite.
    v, f = structured_plate(100.0, 80.0, n, n)
    v[:, 2] = 2e-3 * (v[:, 0] - 50) ** 2 - 1e-3 * (v[:, 1] - 40) ** 2
    K, M = shell_model.assemble(v, f, 1.0, rotary_inertia=rotary_inertia)
    free = np.setdiff1d(np.arange(K.shape[0]), shell_model.fixed_dofs(len(v), border_vertices(f), "clamped"))
    return K[free][:, free], M[free][:, free]


def dense_eigenvalues(K, M, count=None):
    """The pencil's (finite) eigenvalues by LAPACK, the massless DOFs condensed out densely when M has them."""
    K, M = K.toarray(), M.toarray()
    m = np.flatnonzero(np.abs(M).sum(axis=1) > 0)
    r = np.setdiff1d(np.arange(len(K)), m)
    Kc = K[np.ix_(m, m)] - K[np.ix_(m, r)] @ np.linalg.solve(K[np.ix_(r, r)], K[np.ix_(r, m)])
    subset = None if count is None else (0, count - 1)
    return scipy.linalg.eigh(Kc, M[np.ix_(m, m)], eigvals_only=True, subset_by_index=subset)


def hide(monkeypatch, *modules):
    real_import = builtins.__import__

    def without(name, *args, **kwargs):
        if name in modules:
            raise ImportError("hidden for this test")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", without)


def assert_modes_of(K, M, lam, X, rtol):
    assert np.allclose(lam, dense_eigenvalues(K, M, len(lam)), rtol=rtol)
    assert np.abs(X.T @ (M @ X) - np.eye(len(lam))).max() < 1e-10
    residual = np.linalg.norm(K @ X - (M @ X) * lam, axis=0) / np.linalg.norm(K @ X, axis=0)
    assert residual.max() < 1e-8


@needs_pardiso
@pytest.mark.parametrize("window, rotary_inertia", [(8, False), (20, False), (40, False), (20, True)])
def test_spectrum_slicing_finds_every_mode_of_a_dense_solve(window, rotary_inertia):
    # Small windows force many shifts inside the spectrum, each with its own indefinite factorisation and count.
    K, M = curved_plate_pencil(16, rotary_inertia)
    messages = []
    lam, X, info = eigen.lowest_modes(K, M, 60, window=window, log=messages.append)
    assert info["method"].startswith("spectrum slicing"), messages
    shifts = int(info["method"].split(" at ")[1].split()[0])
    assert shifts >= 60 // window
    assert_modes_of(K, M, lam, X, rtol=1e-9)


@needs_pardiso
def test_the_inertia_counts_the_eigenvalues_below_the_shift():
    # With M zero on the rotations, K - sigma M still counts the pencil's eigenvalues below sigma: K_rr is
    # positive definite, so the negative pivots are those of the condensed pencil (Haynsworth's inertia formula).
    K, M = curved_plate_pencil(10)
    dense = dense_eigenvalues(K, M)
    for sigma in (0.0, dense[7] * 0.5 + dense[8] * 0.5, dense[40] * 0.5 + dense[41] * 0.5):
        factor = eigen.Pardiso(K - sigma * M)
        assert factor.negative == int(np.sum(dense < sigma))
        b = np.random.default_rng(1).standard_normal((K.shape[0], 3))
        assert np.allclose((K - sigma * M) @ factor.solve(b), b, atol=1e-9 * np.abs(b).max())
        factor.free()


@needs_pardiso
def test_one_pardiso_refactors_a_new_shift_and_a_new_pattern():
    K, M = curved_plate_pencil(10)
    dense = dense_eigenvalues(K, M)
    n = K.shape[0]
    coupling = sp.csr_matrix(([1e-3, 1e-3], ([0, n - 1], [n - 1, 0])), shape=(n, n))  # an entry K lacks
    b = np.random.default_rng(2).standard_normal((n, 2))
    factor = eigen.Pardiso(K - 0.5 * (dense[3] + dense[4]) * M)
    phases, call = [], factor._call
    factor._call = lambda phase, x: (phases.append(phase), call(phase, x))[1]
    try:
        assert factor.negative == 4
        for A, below, phase in [(K - 0.5 * (dense[20] + dense[21]) * M, 21, [22]),  # the same pattern
                                (K + coupling, 0, [-1, 12])]:  # another pattern: freed, all again
            phases.clear()
            factor.refactor(A)
            assert phases == phase
            assert factor.negative == below
            assert np.allclose(A @ factor.solve(b), b, atol=1e-9 * np.abs(b).max())
    finally:
        factor.free()


@pytest.mark.parametrize("rotary_inertia", [False, True])
def test_arpack_without_pardiso_agrees_with_a_dense_solve(monkeypatch, rotary_inertia):
    K, M = curved_plate_pencil(12, rotary_inertia)
    hide(monkeypatch, "pypardiso")
    lam, X, info = eigen.lowest_modes(K, M, 30)
    assert info["method"].startswith("ARPACK")
    assert_modes_of(K, M, lam, X, rtol=1e-9)


@pytest.mark.parametrize("rotary_inertia", [False, True])
def test_a_small_model_is_solved_densely_rotations_and_all(rotary_inertia):
    K, M = curved_plate_pencil(4, rotary_inertia)  # 9 free nodes: 54 DOFs, 27 of them with mass without rotary inertia
    with_mass = int((M.diagonal() > 0).sum())
    lam, X, info = eigen.lowest_modes(K, M, with_mass // 2 + 1)  # half the modes or more: a dense solve
    assert info["method"] == "dense eigh"
    assert_modes_of(K, M, lam, X, rtol=1e-10)  # the residual covers the rotations the statics gave back


def test_superlu_fallback_gives_the_same_modes(monkeypatch):
    K, M = curved_plate_pencil(10)
    with_default = eigen.lowest_modes(K, M, 12)[0]
    hide(monkeypatch, "cholespy", "pypardiso")
    lam, _, info = eigen.lowest_modes(K, M, 12)
    assert info["factorization"].startswith("SuperLU")
    assert np.allclose(lam, with_default, rtol=1e-10)


@needs_pardiso
def test_a_window_too_dense_for_its_krylov_space_is_halved_not_abandoned(monkeypatch):
    K, M = curved_plate_pencil(16)
    monkeypatch.setattr(eigen, "MAX_BLOCKS", 12)  # 192 vectors: too few for 56 modes a window here
    messages = []
    lam, X, info = eigen.lowest_modes(K, M, 60, window=56, log=messages.append)
    assert any("windows of 28 modes from here" in m for m in messages), messages
    assert info["method"].startswith("spectrum slicing"), messages
    assert_modes_of(K, M, lam, X, rtol=1e-9)


def test_a_block_nearly_inside_the_basis_is_orthogonalised_twice():
    # One Gram-Schmidt pass leaves rounding of the size of what it removed; on a block that loses all but 1e-6 of
    # its size, that rounding would be 1e-10 of what remains, so only the second pass brings it to round-off.
    rng = np.random.default_rng(3)
    n, dim = 400, 48
    mass_diagonal = rng.uniform(0.5, 2.0, n)
    V = rng.standard_normal((n, dim))
    V = np.asfortranarray(V @ np.linalg.inv(np.linalg.cholesky(V.T @ (mass_diagonal[:, None] * V))).T)
    assert np.abs(V.T @ (mass_diagonal[:, None] * V) - np.eye(dim)).max() < 1e-13  # M-orthonormal
    C = rng.standard_normal((dim, eigen.BLOCK))
    W = V @ C + 1e-6 * rng.standard_normal((n, eigen.BLOCK))
    H = np.zeros((dim, eigen.BLOCK))
    G = eigen._orthogonalize(W, V, lambda x: mass_diagonal[:, None] * x, H)
    size = np.sqrt(np.diag(G)).min()
    assert np.abs(V.T @ (mass_diagonal[:, None] * W)).max() / size < 1e-13
    assert np.allclose(H, C, atol=1e-5)
    assert np.allclose(G, W.T @ (mass_diagonal[:, None] * W))


@needs_pardiso
def test_openblas_keeps_to_one_thread_while_pardiso_solves(monkeypatch):
    threadpoolctl = pytest.importorskip("threadpoolctl")

    def openblas_threads():
        return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["internal_api"] == "openblas"]

    before = openblas_threads()
    if not before:
        pytest.skip("numpy does not use OpenBLAS here")
    K, M = curved_plate_pencil(10)
    seen = []
    solve = eigen.Pardiso.solve

    def watched(self, b):
        seen.extend(openblas_threads())
        return solve(self, b)

    monkeypatch.setattr(eigen.Pardiso, "solve", watched)
    lam, X, info = eigen.lowest_modes(K, M, 30, window=10)
    assert info["method"].startswith("spectrum slicing")
    assert seen and set(seen) == {1}
    assert openblas_threads() == before  # given back afterwards
    hide(monkeypatch, "threadpoolctl")  # without it: the same modes, at the threads' mercy
    assert np.allclose(eigen.lowest_modes(K, M, 30, window=10)[0], lam, rtol=1e-12)


@needs_pardiso
def test_a_model_smaller_than_the_krylov_space_falls_back_instead_of_hanging():
    # 40 degrees of freedom: the third block of 16 would be the whole space, and fresh directions can't be found.
    import signal

    class Hung(BaseException):  # not an Exception: the solver's fallback must not catch it
        pass

    def hung(*_):
        raise Hung("lowest_modes did not return within 60 s")

    rng = np.random.default_rng(0)
    A = rng.standard_normal((40, 40))
    K = sp.csr_matrix(A @ A.T + 0.4 * np.eye(40))
    M = sp.diags(rng.uniform(1.0, 2.0, 40)).tocsr()
    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)
    try:
        messages = []
        lam, X, info = eigen.lowest_modes(K, M, 19, window=8, log=messages.append)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert any("spectrum slicing gave up" in m for m in messages), messages
    assert_modes_of(K, M, lam, X, rtol=1e-10)
