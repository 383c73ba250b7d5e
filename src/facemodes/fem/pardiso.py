"""MKL PARDISO through pypardiso: the ctypes binding (an LDL^T of a real symmetric indefinite matrix, its inertia,
block solves) and the environment MKL and OpenBLAS need beside it. The eigen solver (eigen.py) uses it when
pypardiso is installed (the `fast` extra)."""

from __future__ import annotations

import ctypes
import glob
import os
import sys

import numpy as np
import scipy.sparse as sp


class Pardiso:
    """MKL PARDISO's LDL^T of a real symmetric (indefinite) matrix, its inertia, and block solves.

    pypardiso finds and loads MKL; its solve() copies the index arrays and compares the matrix on every call, which
    costs more than a solve here, and hides the inertia, so the library is called directly (phases 12, 33, -1).
    """

    def __init__(self, A: sp.spmatrix):
        pypardiso = _import_pypardiso()
        self._lib = pypardiso.PyPardisoSolver(mtype=-2)
        self.n = A.shape[0]
        iparm = self._lib.iparm
        iparm[:] = 0
        iparm[0] = 1  # these settings, not the defaults
        iparm[1] = 2  # METIS nested dissection
        iparm[9] = 8  # pivot perturbation 1e-8
        iparm[20] = 1  # Bunch-Kaufman pivoting
        iparm[24] = 1  # parallel solve, the same bits every run
        self._ia = None
        try:
            self.refactor(A)
        except np.linalg.LinAlgError:
            self.free()
            raise

    def refactor(self, A: sp.spmatrix):
        """Factor A in place of the matrix before; when A's pattern is the same (K - sigma M for another sigma)
        the ordering and symbolic analysis are kept (phase 22 alone), else all is done again (phase 12)."""
        upper = sp.triu(A, format="csr")  # PARDISO's symmetric types read the upper triangle only
        upper.sort_indices()
        same = (self._ia is not None and len(upper.indices) == len(self._ja)
                and np.array_equal(upper.indptr + 1, self._ia) and np.array_equal(upper.indices + 1, self._ja))
        self._data = np.ascontiguousarray(upper.data, dtype=float)
        if not same:
            if self._ia is not None:
                self.free()
            self._ia = (upper.indptr + 1).astype(np.int32)
            self._ja = (upper.indices + 1).astype(np.int32)
        self._call(22 if same else 12, np.zeros((self.n, 1), order="F"))
        iparm = self._lib.iparm
        self.positive, self.negative = int(iparm[21]), int(iparm[22])
        if self.positive + self.negative != self.n:
            raise np.linalg.LinAlgError(f"{self.n - self.positive - self.negative} zero pivots: the shift is an "
                                        "eigenvalue")

    def _call(self, phase: int, b: np.ndarray) -> np.ndarray:
        lib = self._lib
        x = np.zeros_like(b)
        error = ctypes.c_int32(0)
        i32, f64 = ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_double)
        one = ctypes.byref(ctypes.c_int32(1))
        lib._mkl_pardiso(
            lib.pt.ctypes.data_as(ctypes.POINTER(lib._pt_type[0])), one, one,
            ctypes.byref(ctypes.c_int32(-2)), ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self.n)),
            self._data.ctypes.data_as(f64), self._ia.ctypes.data_as(i32), self._ja.ctypes.data_as(i32),
            lib.perm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(b.shape[1] if b.ndim == 2 else 1)),
            lib.iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(0)),
            b.ctypes.data_as(f64), x.ctypes.data_as(f64), ctypes.byref(error),
        )
        if error.value != 0:
            raise RuntimeError(f"PARDISO phase {phase} failed with error {error.value}")
        return x

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._call(33, np.asfortranarray(b, dtype=float))

    def free(self):
        self._call(-1, np.zeros((self.n, 1), order="F"))


def _import_pypardiso():
    # Before MKL loads: OpenMP threads that sleep at once leave the cores to numpy's BLAS between solves, and MKL's
    # conditional numerical reproducibility makes two runs on one machine give the same bits.
    os.environ.setdefault("KMP_BLOCKTIME", "0")
    os.environ.setdefault("MKL_CBWR", "AUTO")
    # pypardiso looks for MKL by walking the whole environment, for every solver it makes (a solve makes several);
    # the mkl wheel puts it in the environment's lib/, where a look costs nothing.
    if "PYPARDISO_MKL_RT" not in os.environ:
        found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")), key=len)
        if found:
            os.environ["PYPARDISO_MKL_RT"] = found[0]
    import pypardiso

    return pypardiso


def have_pardiso() -> bool:
    try:
        _import_pypardiso()
    except Exception:  # ImportError, or MKL's library not found
        return False
    return True
