# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import deformation
from dmtest import bumpy, uv_sphere


@pytest.mark.parametrize("method", ["normal", "smooth"])
def test_matrices_of_a_mesh_to_itself_are_identity(method):
    V, F = uv_sphere()
    Q = deformation.deformation_matrices(V, V, F, method)
    assert np.abs(Q - np.eye(3)).max() < 1e-10


def test_normal_frame_matrices_map_edges_exactly():
    V, F = uv_sphere()
    W = bumpy(V)
    Q = deformation.normal_frame_matrices(V, W, F)
    E, Et = deformation.edge_matrices(V, F), deformation.edge_matrices(W, F)
    assert np.abs(Q @ E - Et).max() < 1e-12


def test_rotation_and_uniform_scale_are_recovered():
    V, F = uv_sphere()
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    Q = deformation.normal_frame_matrices(V, 2.5 * V @ R.T + 4.0, F)
    assert np.abs(Q - 2.5 * R).max() < 1e-10


def test_degenerate_triangles_give_finite_matrices():
    V, F = uv_sphere(8, 6)
    V = V.copy()
    V[F[0, 1]] = V[F[0, 0]]          # a collapsed edge in the source
    W = bumpy(V)
    W[F[5]] = W[F[5, 0]]             # a triangle collapsed to a point in the target
    for method in ("normal", "smooth"):
        Q = deformation.deformation_matrices(V, W, F, method)
        assert np.isfinite(Q).all()
        assert np.abs(Q).max() < 1e3


def test_smooth_matrices_fit_edges_and_vary_smoothly():
    V, F = uv_sphere()
    W = bumpy(V)
    E, Et = deformation.edge_matrices(V, F), deformation.edge_matrices(W, F)
    loose = deformation.smooth_matrices(V, W, F, w_s=1e-4)
    stiff = deformation.smooth_matrices(V, W, F, w_s=10.0)
    fit = lambda Q: np.linalg.norm(Q @ E - Et) / np.linalg.norm(Et)
    from deformation_morph.core.mesh import face_adjacency
    pairs = face_adjacency(F)
    rough = lambda Q: np.linalg.norm(Q[pairs[:, 0]] - Q[pairs[:, 1]])
    assert fit(loose) < 0.01
    assert fit(stiff) > fit(loose)
    assert rough(stiff) < rough(loose)


def test_smooth_matrices_per_part_do_not_smooth_across_parts():
    V, F = uv_sphere()
    # the upper half rotates 90 degrees about z, the lower half stays
    W = V.copy()
    up = V[:, 2] > 0
    W[up] = V[up] @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]).T
    parts = (V[F, 2].mean(axis=1) > 0).astype(int)
    inside = np.all((V[F, 2] > 0) == (parts[:, None] == 1), axis=1)
    Qw = deformation.smooth_matrices(V, W, F, w_s=50.0)
    Qp = deformation.smooth_matrices(V, W, F, w_s=50.0, face_parts=parts)
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    err_parts = np.abs(Qp[inside & (parts == 1)] - R).max()
    err_whole = np.abs(Qw[inside & (parts == 1)] - R).max()
    assert err_parts < 0.05
    assert err_whole > 2 * err_parts


def test_mismatched_meshes_are_refused():
    V, F = uv_sphere()
    with pytest.raises(ValueError, match="correspondence"):
        deformation.deformation_matrices(V, V[:-1], F)


def test_smoothness_weight_must_be_positive():
    V, F = uv_sphere(8, 6)
    with pytest.raises(ValueError, match="positive"):
        deformation.smooth_matrices(V, V, F, w_s=0)


@pytest.mark.parametrize("method, options", [("normal", {}), ("smooth", {"w_s": 2.0})])
def test_matrices_to_many_models_equal_one_at_a_time(method, options):
    V, F = uv_sphere()
    A, B = bumpy(V, seed=1), bumpy(V, seed=2)
    Q = deformation.matrices_to_models(V, np.stack([A, B, A]), F, method, **options)
    assert Q.shape == (3, len(F), 3, 3)
    for k, M in enumerate((A, B, A)):
        expected = deformation.deformation_matrices(V, M, F, method, **options)
        assert np.abs(Q[k] - expected).max() < 1e-12
    assert np.array_equal(Q[0], Q[2])
    with pytest.raises(ValueError, match="correspondence"):
        deformation.matrices_to_models(V, np.stack([A[:-1]]), F)


@pytest.mark.parametrize("kind", ["t-junction", "sliver", "needle", "zero-edge"])
def test_thin_template_triangles_take_their_neighbours_matrices(kind):
    """A T-junction's fill, a sliver, a needle, a zero-length edge in the
    template: the thin triangle is found, its matrix is its neighbours'
    (bounded, where a 1e-6 needle opened by the model used to give 1e6), and
    every other triangle's stays exact."""
    from dmtest import thin_defect

    V, F = uv_sphere()
    V2, F2 = thin_defect(V, F, kind)
    thin = deformation.thin_triangles(V2, F2)
    # The fill; with p at (or a hair from) a, the triangle (a, p, c) too.
    expected = [0, len(F2) - 1] if kind in ("needle", "zero-edge") else [len(F2) - 1]
    assert np.flatnonzero(thin).tolist() == expected
    W = bumpy(V2)                      # the model opens the thin triangle
    Q = deformation.normal_frame_matrices(V2, W, F2)
    E, Et = deformation.edge_matrices(V2, F2), deformation.edge_matrices(W, F2)
    assert np.abs(Q[~thin] @ E[~thin] - Et[~thin]).max() < 1e-9
    assert np.abs(Q).max() < 10
    for method, options in (("smooth", {"w_s": 0.1}), ("normal", {})):
        Qm = deformation.matrices_to_models(V2, W[None], F2, method, **options)[0]
        assert np.abs(Qm).max() < 10, (method, np.abs(Qm).max())


def test_thin_measure_does_not_depend_on_size_or_place():
    V, F = uv_sphere()
    from dmtest import thin_defect

    V2, F2 = thin_defect(V, F, "sliver")
    for scale, shift in ((1e-4, 0.0), (1e4, 1e5)):
        assert np.array_equal(deformation.thin_triangles(V2 * scale + shift, F2),
                              deformation.thin_triangles(V2, F2))
    assert not deformation.thin_triangles(V, F).any()
