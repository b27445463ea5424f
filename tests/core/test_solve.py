# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest
import scipy.sparse as sp

from deformation_morph.core import solve
from deformation_morph.core.reconstruct import edge_operator
from dmtest import uv_sphere


def _spd():
    V, F = uv_sphere()
    D = edge_operator(F, len(V))
    return (D.T @ D + sp.identity(len(V)) * 1e-3).tocsc()


def test_scipy_backend_is_always_there():
    assert "scipy" in solve.available_backends()
    assert solve.default_backend() == solve.available_backends()[0]


@pytest.mark.parametrize("backend", solve.available_backends())
def test_backends_solve_many_right_hand_sides(backend):
    A = _spd()
    B = np.random.default_rng(1).normal(size=(A.shape[0], 5))
    X = solve.factorize(A, backend).solve(B)
    assert np.abs(A @ X - B).max() < 1e-8
    x = solve.factorize(A, backend).solve(B[:, 0])
    assert x.shape == (A.shape[0],) and np.allclose(x, X[:, 0])


def test_backends_agree_to_1e8():
    backends = solve.available_backends()
    if len(backends) < 2:
        pytest.skip("only one solver back-end is installed")
    A = _spd()
    B = np.random.default_rng(2).normal(size=(A.shape[0], 3))
    ref = solve.factorize(A, "scipy").solve(B)
    for backend in backends:
        assert np.abs(solve.factorize(A, backend).solve(B) - ref).max() < 1e-8


def test_bad_right_hand_side_and_backend():
    A = _spd()
    with pytest.raises(ValueError, match="rows"):
        solve.factorize(A).solve(np.zeros(3))
    with pytest.raises(ValueError, match="unknown"):
        solve.factorize(A, "magic")


@pytest.mark.parametrize("backend", solve.available_backends())
def test_refactor_takes_the_new_values_and_any_new_pattern(backend):
    A = _spd()
    B = np.random.default_rng(3).normal(size=(A.shape[0], 3))
    factor = solve.factorize(A, backend)
    # Same pattern, other values: what the correspondence does between levels.
    A2 = A.copy()
    A2.data = A2.data * 2.0
    A2 = A2 + sp.diags(np.linspace(0.0, 1.0, A.shape[0]))
    assert factor.refactor(A2) is factor
    assert np.abs(A2 @ factor.solve(B) - B).max() < 1e-8
    # Another pattern: analysed afresh, not solved with the old one.
    A3 = (A + sp.eye(A.shape[0], k=7) + sp.eye(A.shape[0], k=-7) + 20 * sp.identity(A.shape[0])).tocsc()
    factor.refactor(A3)
    assert np.abs(A3 @ factor.solve(B) - B).max() < 1e-8


def test_refactoring_callers_get_the_back_end_that_keeps_its_analysis():
    names = solve.available_backends()
    want = "cvxopt" if "cvxopt" in names else names[0]
    assert solve.default_backend(refactoring=True) == want


@pytest.mark.skipif("cvxopt" not in solve.available_backends(), reason="cvxopt is not installed")
def test_cvxopt_refuses_a_matrix_that_is_not_positive_definite():
    A = _spd()
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        solve.factorize(A - 10.0 * sp.identity(A.shape[0]), "cvxopt")
