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
