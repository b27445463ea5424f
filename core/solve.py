# SPDX-License-Identifier: GPL-3.0-or-later
"""Factorised sparse symmetric positive-definite solves.

Every solve of the method (reconstruction, the smooth deformation matrices,
each correspondence step) is ``A x = B`` with ``A`` sparse SPD and fixed
while ``B`` changes. So ``A`` is factored once and the factor is reused for
many right-hand sides at once.

Three back-ends, chosen by measurement (``benchmarks/bench_morph.py``,
``benchmarks/bench_correspond.py``):

``"cholespy"``
    CHOLMOD's supernodal Cholesky through the ``cholespy`` wheel: the fastest
    back-substitution, so the default where one factor serves many solves
    (reconstruction, sliders).
``"cvxopt"``
    CHOLMOD through ``cvxopt``, whose wheel links OpenBLAS (cholespy's links
    the reference BLAS) and which keeps the symbolic analysis, so a matrix
    of the same pattern is factored again numerically only
    (:meth:`Factorization.refactor`). Measured on the correspondence matrix
    of SCAPE (37,500 unknowns): first factorisation 0.11 s against 0.44 s,
    a refactorisation 0.05 s, but a 3-column solve 9-10 ms against 6.7 ms.
    So the default where matrices are factored often (:func:`core.correspond`,
    ``default_backend(refactoring=True)``).
``"scipy"``
    SuperLU from scipy with a symmetric ordering. Always available; the
    fallback when neither wheel can be imported.

All give the same solutions to round-off (tests check 1e-8).
"""

import threading

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["Factorization", "factorize", "available_backends", "default_backend"]

try:  # A compiled wheel: absent on a platform it was not built for.
    import cholespy as _cholespy
except ImportError:  # pragma: no cover - depends on the installation
    _cholespy = None
try:  # Another compiled wheel, optional the same way.
    from cvxopt import cholmod as _cvx_cholmod, matrix as _cvx_matrix, spmatrix as _cvx_spmatrix
except ImportError:  # pragma: no cover - depends on the installation
    _cvx_cholmod = None
# cvxopt keeps CHOLMOD's settings and workspace module-wide: one caller at a
# time (threads of ``dmorph correspond --jobs`` off Linux, the modal worker).
_cvx_lock = threading.Lock()


def available_backends():
    """Names of the back-ends importable here, fastest solves first."""
    return ((["cholespy"] if _cholespy is not None else [])
            + (["cvxopt"] if _cvx_cholmod is not None else []) + ["scipy"])


def default_backend(refactoring=False):
    """The back-end :func:`factorize` uses when none is asked for.

    Parameters
    ----------
    refactoring : bool
        The caller factors matrices of one pattern again and again (and
        solves each a few times): prefer ``"cvxopt"``, whose factorisations
        are 4x faster and reuse the symbolic analysis. Otherwise prefer the
        fastest back-substitution, ``"cholespy"``.
    """
    names = available_backends()
    if refactoring and "cvxopt" in names:
        return "cvxopt"
    return names[0]


class Factorization:
    """A factored SPD matrix; call :meth:`solve` as often as needed.

    Parameters
    ----------
    A : (n, n) scipy sparse matrix
        Symmetric positive definite. Only its values are read, never changed.
    backend : {"cholespy", "cvxopt", "scipy"} or None
        None picks :func:`default_backend`.
    """

    def __init__(self, A, backend=None):
        A = sp.csc_matrix(A, dtype=np.float64)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"matrix must be square, got {A.shape}")
        self.n = A.shape[0]
        self.backend = backend or default_backend()
        self._pattern = None
        if self.backend == "cvxopt":
            if _cvx_cholmod is None:
                raise ImportError("cvxopt is not installed")
            self._symbolic = None
            self.refactor(A)
        elif self.backend == "cholespy":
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

    def refactor(self, A):
        """Factor ``A`` in place of the factored matrix.

        With ``"cvxopt"`` and the same sparsity pattern (the same stored
        entries, as a sparse matrix canonical in scipy's sense holds them)
        only the numeric factorisation is redone, on the values poured into
        the cvxopt matrix already built; any other case factors afresh.

        Parameters
        ----------
        A : (n, n) scipy sparse matrix
            Symmetric positive definite, of this factor's size.

        Returns
        -------
        Factorization
            ``self``.
        """
        if self.backend != "cvxopt":
            self.__init__(A, self.backend)
            return self
        A = sp.csc_matrix(A, dtype=np.float64)
        if not A.has_canonical_format:
            A = A.copy()
            A.sum_duplicates()
        if A.shape != (self.n, self.n):
            raise ValueError(f"matrix must be {self.n} x {self.n}, got {A.shape}")
        same = (self._pattern is not None and np.array_equal(A.indptr, self._pattern[0])
                and np.array_equal(A.indices, self._pattern[1]))
        with _cvx_lock:
            self._cvx_factor(A, same)
        return self

    def _cvx_factor(self, A, same):
        """The cvxopt part of :meth:`refactor`, under ``_cvx_lock``."""
        options = dict(_cvx_cholmod.options)
        try:
            # Supernodal; the options are cvxopt-wide, so restored after.
            _cvx_cholmod.options["supernodal"] = 2
            if same:
                # cvxopt stores the lower triangle column by column, rows
                # sorted: the order of those entries in a canonical CSC matrix.
                self._lower_matrix.V = _cvx_matrix(A.data[self._lower])
            else:
                columns = np.repeat(np.arange(self.n), np.diff(A.indptr))
                self._lower = np.flatnonzero(A.indices >= columns)
                self._lower_matrix = _cvx_spmatrix(
                    A.data[self._lower], A.indices[self._lower].astype(np.int64),
                    columns[self._lower], (self.n, self.n))
                self._symbolic = _cvx_cholmod.symbolic(self._lower_matrix, uplo="L")
                self._pattern = (A.indptr.copy(), A.indices.copy())
            _cvx_cholmod.numeric(self._lower_matrix, self._symbolic)
        except ArithmeticError as exc:
            self._pattern = None  # the factor is unusable: the next call starts afresh
            raise np.linalg.LinAlgError(f"matrix is not positive definite: {exc}") from None
        finally:
            _cvx_cholmod.options.clear()
            _cvx_cholmod.options.update(options)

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
        if self.backend == "cvxopt":
            X = _cvx_matrix(B.reshape(self.n, -1))
            with _cvx_lock:
                _cvx_cholmod.solve(self._symbolic, X)
            return np.array(X).reshape(B.shape)
        return self._solver.solve(B)


def factorize(A, backend=None):
    """Factor a sparse SPD matrix. See :class:`Factorization`."""
    return Factorization(A, backend)
