# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import reconstruct
from deformation_morph.core.deformation import edge_matrices
from dmtest import bumpy, uv_sphere


def test_identity_edges_return_the_template():
    V, F = uv_sphere()
    for hold in ("centroid", "anchor"):
        X = reconstruct.Reconstructor(F, len(V)).solve(edge_matrices(V, F), V, hold)
        assert np.abs(X - V).max() < 1e-10


def test_pinned_solution_differs_only_by_translation():
    V, F = uv_sphere()
    W = bumpy(V)
    rec = reconstruct.Reconstructor(F, len(V))
    X = rec.solve(edge_matrices(W, F), V)   # W's shape, V's centroid
    assert np.abs((X - X.mean(0)) - (W - W.mean(0))).max() < 1e-10
    assert np.allclose(X.mean(0), V.mean(0))
    A = rec.solve(edge_matrices(W, F), V, hold="anchor")
    assert np.allclose(A[rec.anchors], V[rec.anchors])


def test_every_component_is_anchored_and_loose_vertices_stay():
    V, F = uv_sphere(10, 8)
    V2 = np.vstack([V, V + [4, 0, 0], [[7, 7, 7]]])
    F2 = np.vstack([F, F + len(V)])
    W2 = bumpy(V2)
    rec = reconstruct.Reconstructor(F2, len(V2))
    assert rec.n_components == 2 and len(rec.anchors) == 2
    X = rec.solve(edge_matrices(W2, F2), W2)
    assert np.abs(X - W2).max() < 1e-10          # each piece's centroid held from the reference
    X = rec.solve(edge_matrices(W2, F2), V2)
    assert np.array_equal(X[-1], V2[-1])          # the loose vertex


def test_batched_solve_equals_single_solves():
    V, F = uv_sphere()
    shapes = [bumpy(V, seed=s) for s in range(4)]
    rec = reconstruct.Reconstructor(F, len(V))
    E = np.stack([edge_matrices(W, F) for W in shapes])
    batch = rec.solve(E, np.stack(shapes))
    for k, W in enumerate(shapes):
        assert np.abs(batch[k] - rec.solve(E[k], W)).max() < 1e-12


def test_factorisation_is_cached_per_topology():
    V, F = uv_sphere()
    reconstruct.clear_cache()
    a = reconstruct.reconstructor_for(F, len(V))
    assert reconstruct.reconstructor_for(F.copy(), len(V)) is a
    assert reconstruct.reconstructor_for(F[::-1].copy(), len(V)) is not a


def test_least_squares_for_inconsistent_edges():
    # Edges scaled by 2 on one triangle only cannot all be met; the solve must
    # satisfy the normal equations D^T D x = D^T e.
    V, F = uv_sphere(8, 6)
    E = edge_matrices(V, F)
    E[0] *= 2
    rec = reconstruct.Reconstructor(F, len(V))
    X = rec.solve(E, V)
    e = E.transpose(0, 2, 1).reshape(-1, 3)
    residual = rec.D.T @ (rec.D @ X - e)
    assert np.abs(residual).max() < 1e-10


def test_shape_errors_are_clear():
    V, F = uv_sphere(8, 6)
    rec = reconstruct.Reconstructor(F, len(V))
    with pytest.raises(ValueError, match="triangles"):
        rec.solve(edge_matrices(V, F)[:-1], V)
    with pytest.raises(ValueError, match="reference"):
        rec.solve(edge_matrices(V, F), V[:-1])


def test_face_weights_leave_triangles_out():
    """A triangle of weight 0 does not pull; a vertex left in none of the
    weighted triangles is copied from the reference, as a loose one."""
    from dmtest import thin_defect

    V, F = uv_sphere()
    V2, F2 = thin_defect(V, F, "t-junction")
    W = bumpy(V2)
    E = edge_matrices(W, F2)
    E[-1] *= 3.0                       # inconsistent edges on the thin fill only
    w = np.ones(len(F2))
    w[-1] = 0.0
    rec = reconstruct.Reconstructor(F2, len(V2), face_weights=w)
    assert np.abs(rec.solve(E, W) - W).max() < 1e-10
    assert np.abs(reconstruct.Reconstructor(F2, len(V2)).solve(E, W) - W).max() > 1e-3
    # Only in left-out triangles: loose.
    w2 = np.ones(len(F2))
    w2[[0, -2, -1]] = 0.0              # every triangle around the new vertex
    X = reconstruct.Reconstructor(F2, len(V2), face_weights=w2).solve(E, W)
    assert np.array_equal(X[-1], W[-1])
    assert reconstruct.edge_weights(V2, F2).tolist() == [1.0] * (len(F2) - 1) + [0.0]
    with pytest.raises(ValueError, match="face weights"):
        reconstruct.Reconstructor(F2, len(V2), face_weights=-w)
    # All ones share the cache entry of no weights.
    reconstruct.clear_cache()
    assert reconstruct.reconstructor_for(F, len(V), face_weights=np.ones(len(F))) \
        is reconstruct.reconstructor_for(F, len(V))
