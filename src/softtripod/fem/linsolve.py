"""Direct solvers for the integrators' Newton matrix (private).

The Newton matrix keeps one sparsity pattern for the life of an integrator, so its reordering and
its scatter into solver storage are computed once. Two factorisations:

- :class:`BandedCholesky`: reverse Cuthill-McKee ordering, then LAPACK's banded Cholesky
  (``dpbtrf``/``dpbtrs`` through SciPy) for symmetric positive definite matrices. On the plate
  meshes of ``benchmarks/bench_fem_core.py`` it factorised 8-9x faster than SuperLU (1.0 ms
  against 8.8 ms at 675 DOFs, 7.9 ms against 69 ms at 2280 DOFs) with solves 10-20 % faster.
- :class:`SparseLU`: SciPy's SuperLU, for matrices that may be indefinite.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..errors import ParameterError

__all__ = ["BandedCholesky", "SparseLU", "NotPositiveDefinite"]

_DPBTRF = sla.get_lapack_funcs("pbtrf", dtype=np.float64)
_DPBTRS = sla.get_lapack_funcs("pbtrs", dtype=np.float64)


class NotPositiveDefinite(ArithmeticError):
    """The banded Cholesky factorisation met a non-positive pivot."""


class BandedCholesky:
    """Banded Cholesky of SPD matrices sharing one CSR pattern (indptr, indices).

    Parameters
    ----------
    indptr, indices : numpy.ndarray
        The CSR pattern (square, symmetric, sorted columns) of every matrix to be factorised.
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray) -> None:
        n = indptr.size - 1
        pattern = sp.csr_matrix((np.ones(indices.size), indices, indptr), shape=(n, n))
        perm = np.asarray(reverse_cuthill_mckee(pattern, symmetric_mode=True), dtype=np.int64)
        inverse = np.empty_like(perm)
        inverse[perm] = np.arange(n)
        rows = np.repeat(np.arange(n), np.diff(indptr))
        new_rows, new_cols = inverse[rows], inverse[indices]
        lower = new_rows >= new_cols
        self.bandwidth = int((new_rows - new_cols)[lower].max()) if n else 0
        self._entries = np.flatnonzero(lower)
        # Lower banded storage: ab[i - j, j] = A[i, j] for i >= j (LAPACK's 'L' layout).
        self._flat = (new_rows[lower] - new_cols[lower]) * n + new_cols[lower]
        self._shape = (self.bandwidth + 1, n)
        self._perm = perm
        self._inverse = inverse
        self._factor = None

    def factorize(self, data: np.ndarray) -> None:
        """Factorise the matrix with CSR values ``data``; raises NotPositiveDefinite."""
        ab = np.zeros(self._shape)
        ab.reshape(-1)[self._flat] = data[self._entries]
        # LAPACK called directly: SciPy's cholesky_banded / cho_solve_banded wrappers cost
        # ~30 us of argument checks per call, as much as the solve itself on the coarse tripod.
        factor, info = _DPBTRF(ab, lower=1, overwrite_ab=1)
        if info != 0:
            self._factor = None
            if info > 0:
                raise NotPositiveDefinite(f"{info}-th leading minor not positive definite")
            raise ParameterError(f"illegal value in {-info}-th argument of internal pbtrf")
        self._factor = factor

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve A y = rhs with the last factorisation."""
        y, info = _DPBTRS(self._factor, rhs[self._perm], lower=1, overwrite_b=1)
        if info != 0:
            raise ParameterError(f"illegal value in {-info}-th argument of internal pbtrs")
        return y[self._inverse]


class SparseLU:
    """SuperLU of matrices sharing one CSR pattern (symmetric mode, MMD ordering of A^T + A).

    Parameters
    ----------
    indptr, indices : numpy.ndarray
        The CSR pattern of every matrix to be factorised.
    pivot_threshold : float
        SuperLU's diagonal pivoting threshold (0: no pivoting, for SPD matrices).
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, pivot_threshold: float) -> None:
        self._indptr = indptr
        self._indices = indices
        self._threshold = pivot_threshold
        self._lu = None

    def factorize(self, data: np.ndarray) -> None:
        """Factorise the matrix with CSR values ``data``; raises RuntimeError if singular."""
        n = self._indptr.size - 1
        # A symmetric CSR matrix is its own CSC transpose: no conversion needed.
        matrix = sp.csc_matrix((data, self._indices, self._indptr), shape=(n, n))
        self._lu = spla.splu(matrix, permc_spec="MMD_AT_PLUS_A",
                             diag_pivot_thresh=self._threshold,
                             options={"SymmetricMode": True})

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve A y = rhs with the last factorisation."""
        return self._lu.solve(rhs)
