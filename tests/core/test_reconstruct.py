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


def _straightforward(F, n, E, ref, w):
    """Eq. 3 written out: ``min sum_k w_k ||D_k x - e_k||²`` by a dense
    least-squares solve per connected piece, each piece moved to the
    reference's centroid, loose vertices copied. No factor, no folded shift."""
    from deformation_morph.core.mesh import vertex_components

    D = reconstruct.edge_operator(F, n).toarray()
    sw = np.sqrt(np.repeat(w, 2))[:, None]
    e = E.transpose(0, 2, 1).reshape(-1, 3)
    X, *_ = np.linalg.lstsq(sw * D, sw * e, rcond=None)   # minimum norm: each piece's gauge
    used = np.zeros(n, dtype=bool)
    used[F[w > 0].ravel()] = True
    _, labels = vertex_components(F[w > 0], n)
    for c in np.unique(labels[used]):
        piece = used & (labels == c)
        X[piece] += ref[piece].mean(0) - X[piece].mean(0)
    X[~used] = ref[~used]
    return X


def test_solve_matches_the_straightforward_formula_in_every_layout():
    """The folded solve (pinned n x n system, the (n, 2m) right-hand-side
    operator, pieces placed through the right-hand side) against eq. 3 written
    out, for edges laid out by deformed_edges (read in place), C-ordered
    (m, 3, 2) edges (copied), a batch, and two pieces with a loose vertex
    and a left-out triangle."""
    from deformation_morph.core.deformation import deformation_matrices

    V, F = uv_sphere(10, 8)
    V2 = np.vstack([V, V + [4, 0, 0], [[7, 7, 7]]])
    F2 = np.vstack([F, F + len(V)])
    n = len(V2)
    W = bumpy(V2)
    w = np.ones(len(F2))
    w[3] = 0.0
    E_t = edge_matrices(V2, F2)
    Q = deformation_matrices(V2, W, F2, "normal")
    Q[5] *= 1.7                      # incompatible edges: a true least-squares problem
    rec = reconstruct.Reconstructor(F2, n, face_weights=w)
    in_place = reconstruct.deformed_edges(Q, E_t)
    plain = Q @ E_t
    assert np.array_equal(in_place, plain)
    assert in_place.transpose(0, 2, 1).flags.c_contiguous and plain.flags.c_contiguous
    expected = _straightforward(F2, n, plain, W, w)
    scale = np.abs(V2).max()
    for edges in (in_place, plain):
        assert np.abs(rec.solve(edges, W) - expected).max() < 1e-12 * scale
    refs = np.stack([W, V2, 2 * W])
    Qs = np.stack([Q, np.broadcast_to(np.eye(3), Q.shape), 0.5 * Q])
    for edges in (reconstruct.deformed_edges(Qs, E_t), Qs @ E_t):
        batch = rec.solve(edges, refs)
        for j in range(3):
            want = _straightforward(F2, n, Qs[j] @ E_t, refs[j], w)
            assert np.abs(batch[j] - want).max() < 1e-12 * scale
