# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import mesh
from dmtest import uv_sphere


def test_triangulate_keeps_order_and_maps_polygons():
    # a quad, a triangle and a pentagon
    loops = [0, 1, 2, 3, 3, 2, 4, 4, 2, 5, 6, 7]
    F, poly = mesh.triangulate_polygons(loops, [0, 4, 7], [4, 3, 5])
    assert F.tolist() == [[0, 1, 2], [0, 2, 3], [3, 2, 4], [4, 2, 5], [4, 5, 6], [4, 6, 7]]
    assert poly.tolist() == [0, 0, 1, 2, 2, 2]


def test_triangulate_rejects_two_corner_polygon():
    with pytest.raises(mesh.MeshError, match="fewer than 3"):
        mesh.triangulate_polygons([0, 1], [0], [2])


def test_adjacency_and_edges_of_closed_sphere():
    V, F = uv_sphere()
    E, counts = mesh.edge_face_counts(F)
    assert (counts == 2).all()
    # Euler: V - E + F = 2 for a sphere
    assert len(V) - len(E) + len(F) == 2
    pairs = mesh.face_adjacency(F)
    assert len(pairs) == len(E)
    assert (pairs[:, 0] < pairs[:, 1]).all()


def test_face_adjacency_lists_every_pair_on_nonmanifold_edge():
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert mesh.face_adjacency(F).tolist() == [[0, 1], [0, 2], [1, 2]]


def test_components_and_loose_vertices():
    V, F = uv_sphere(8, 6)
    F2 = np.concatenate([F, F + len(V)])
    V2 = np.concatenate([V, V + 3, [[9, 9, 9]]])
    count, labels = mesh.vertex_components(F2, len(V2))
    assert count == 3
    fcount, flabels = mesh.face_components(F2, len(V2))
    assert fcount == 2 and set(flabels.tolist()) == {0, 1}
    kinds = {p.kind for p in mesh.check_mesh(V2, F2, "Two")}
    assert kinds == {"components", "loose"}


def test_areas_and_normals_of_unit_triangle():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    F = np.array([[0, 1, 2]])
    assert mesh.face_areas(V, F) == pytest.approx([0.5])
    assert mesh.face_normals(V, F).tolist() == [[0, 0, 1]]
    assert np.allclose(mesh.vertex_normals(V, F), [0, 0, 1])


def test_sphere_normals_point_outwards():
    V, F = uv_sphere()
    N = mesh.vertex_normals(V, F)
    assert (np.einsum("ij,ij->i", N, V) > 0.9).all()


@pytest.mark.parametrize("bad, kind, text", [
    ("nan", "non-finite", "NaN"),
    ("index", "index", "outside"),
    ("empty", "empty", "no triangles"),
])
def test_check_names_the_mesh_and_the_error(bad, kind, text):
    V, F = uv_sphere(8, 6)
    if bad == "nan":
        V = V.copy(); V[3, 1] = np.nan
    elif bad == "index":
        F = F.copy(); F[2, 0] = len(V) + 4
    else:
        F = np.zeros((0, 3), dtype=int)
    problems = mesh.check_mesh(V, F, "Horse")
    assert problems[0].kind == kind and problems[0].severity == "error"
    assert problems[0].message.startswith("Horse:") and text in problems[0].message
    with pytest.raises(mesh.MeshError, match="Horse"):
        mesh.require_valid(V, F, "Horse")


def test_check_warns_on_degenerate_and_nonmanifold():
    V, F = uv_sphere(8, 6)
    n = len(V)
    # three collinear new vertices (a zero-area sliver) and a fin on edge F[0, :2]
    V = np.vstack([V, [5, 5, 5], [6, 6, 6], [7, 7, 7], [0, 0, 3]])
    F = np.vstack([F, [n, n + 1, n + 2], [F[0, 0], F[0, 1], n + 3]])
    problems = {p.kind: p for p in mesh.check_mesh(V, F, "Cat")}
    assert problems["degenerate"].severity == "warning" and problems["degenerate"].count == 1
    assert problems["non-manifold"].count == 1
    warnings = mesh.require_valid(V, F, "Cat")
    assert {w.kind for w in warnings} >= {"degenerate", "non-manifold"}
    with pytest.raises(mesh.MeshError, match="non-manifold"):
        mesh.require_valid(V, F, "Cat", forbid=("non-manifold",))


def test_farthest_points_spread_and_start_at_the_x_extreme():
    from deformation_morph.core.mesh import farthest_points

    rng = np.random.default_rng(3)
    V = rng.normal(size=(500, 3))
    picked = farthest_points(V, 12)
    assert picked[0] == np.argmax(V[:, 0]) and len(set(picked.tolist())) == 12
    # Each pick is the farthest from the ones before it.
    for j in range(1, 12):
        d = np.min(np.linalg.norm(V[:, None] - V[picked[:j]][None], axis=2), axis=1)
        assert np.isclose(d[picked[j]], d.max())
