# SPDX-License-Identifier: GPL-3.0-or-later
"""Factorised sparse symmetric positive-definite solves.

Every solve of the method (reconstruction, the smooth deformation matrices,
each correspondence step) is ``A x = B`` with ``A`` sparse SPD and fixed
while ``B`` changes. So ``A`` is factored once and the factor is reused for
many right-hand sides at once.

Two back-ends, chosen by measurement (``benchmarks/bench_morph.py``):

``"cholespy"``
    CHOLMOD's supernodal Cholesky through the ``cholespy`` wheel. The fast one.
``"scipy"``
    SuperLU from scipy with a symmetric ordering. Always available; the
    fallback when cholespy cannot be imported.

Both give the same solutions to round-off (tests check 1e-8).
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["Factorization", "factorize", "available_backends", "default_backend"]

try:  # A compiled wheel: absent on a platform it was not built for.
    import cholespy as _cholespy
except ImportError:  # pragma: no cover - depends on the installation
    _cholespy = None


def available_backends():
    """Names of the back-ends importable here, fastest first."""
    return (["cholespy"] if _cholespy is not None else []) + ["scipy"]


def default_backend():
    """The back-end :func:`factorize` uses when none is asked for."""
    return available_backends()[0]


class Factorization:
    """A factored SPD matrix; call :meth:`solve` as often as needed.

    Parameters
    ----------
    A : (n, n) scipy sparse matrix
        Symmetric positive definite. Only its values are read, never changed.
    backend : {"cholespy", "scipy"} or None
        None picks :func:`default_backend`.
    """

    def __init__(self, A, backend=None):
        A = sp.csc_matrix(A, dtype=np.float64)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"matrix must be square, got {A.shape}")
        self.n = A.shape[0]
        self.backend = backend or default_backend()
        if self.backend == "cholespy":
            if _cholespy is None:
                raise ImportError("cholespy is not installed")
            coo = A.tocoo()
            self._solver = _cholespy.CholeskySolverD(
                self.n,
                np.ascontiguousarray(coo.row, dtype=np.int32),
                np.ascontiguousarray(coo.col, dtype=np.int32),
                np.ascontiguousarray(coo.data, dtype=np.float64),
                _cholespy.MatrixType.COO,
            )
        elif self.backend == "scipy":
            # SYMMETRIC mode with a symmetric ordering keeps SuperLU close to a
            # Cholesky: the diagonal pivots of an SPD matrix are taken as they come.
            self._solver = spla.splu(
                A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        else:
            raise ValueError(f"unknown solver backend {self.backend!r}")

    def solve(self, B):
        """Solve ``A X = B``.

        Parameters
        ----------
        B : (n,) or (n, k) float array

        Returns
        -------
        X : float64 array of B's shape
        """
        B = np.asarray(B, dtype=np.float64)
        if B.shape[0] != self.n:
            raise ValueError(f"right-hand side has {B.shape[0]} rows, matrix has {self.n}")
        if B.size == 0:
            return np.zeros(B.shape)
        if self.backend == "cholespy":
            B = np.ascontiguousarray(B)
            X = np.empty_like(B)
            self._solver.solve(B, X)
            return X
        return self._solver.solve(B)


def factorize(A, backend=None):
    """Factor a sparse SPD matrix. See :class:`Factorization`."""
    return Factorization(A, backend)
