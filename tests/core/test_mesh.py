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


def test_a_mesh_with_no_triangle_of_area_is_an_error():
    """All at one point or on one line: no normal, no matrix, no scale. It
    was a warning, and morph --normalize then failed with a traceback."""
    V, F = uv_sphere(8, 6)
    for flat, where in ((np.zeros_like(V) + 2.0, "at one point"),
                        (V * [1, 0, 0], "on one line")):
        problems, facing = mesh.inspect_mesh(flat, F, "Cat")
        assert [p.kind for p in problems] == ["collapsed"] and facing is None, where
        assert problems[0].severity == "error" and "Cat: every one of its" in problems[0].message
        with pytest.raises(mesh.MeshError, match="zero area"):
            mesh.require_valid(flat, F, "Cat")
    # One triangle with area is enough: the rest are degenerate, a warning.
    n = len(V)
    V, F = np.vstack([np.zeros_like(V), np.eye(3)]), np.vstack([F, [n, n + 1, n + 2]])
    assert {p.kind: p.severity for p in mesh.check_mesh(V, F)}["degenerate"] == "warning"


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


def _flip(F, faces):
    F = F.copy()
    F[faces] = F[faces, ::-1]
    return F


def test_closed_mesh_faces_outward_by_its_volume():
    from scipy.spatial import ConvexHull

    V, F = uv_sphere()
    facing = mesh.piece_orientations(V, F)
    assert len(mesh.winding_conflicts(F)) == 0
    assert facing.closed.tolist() == [True] and facing.doubt.tolist() == [0.0]
    # A convex polyhedron: its hull's volume is its own.
    assert facing.volume[0] == pytest.approx(ConvexHull(V).volume, rel=1e-12)
    assert facing.sign.tolist() == [1] and facing.facing() == "outward"
    flipped = mesh.piece_orientations(V, F[:, ::-1])
    assert flipped.volume[0] == pytest.approx(-facing.volume[0], rel=1e-12)
    assert flipped.sign.tolist() == [-1] and flipped.facing() == "inward"
    assert len(mesh.winding_conflicts(F[:, ::-1])) == 0       # wound the other way, consistently


def test_made_creatures_face_outward_and_their_flips_inward():
    from deformation_morph.core.primitives import CAT, DOG, creature

    for params in (CAT, DOG):
        V, F = creature(params, resolution=1)
        assert mesh.piece_orientations(V, F).facing() == "outward"
        assert mesh.piece_orientations(V, F[:, ::-1]).facing() == "inward"


def test_a_few_flipped_faces_are_found_edge_by_edge():
    V, F = uv_sphere()
    faces = [5, 100, 250]                      # far apart: no two share an edge
    pairs = mesh.face_adjacency(F)
    assert not np.isin(pairs, faces).all(axis=1).any()
    conflicts = mesh.winding_conflicts(_flip(F, faces))
    expected = np.unique(np.sort(np.concatenate([F[faces][:, [0, 1]], F[faces][:, [1, 2]],
                                                 F[faces][:, [2, 0]]]), axis=1), axis=0)
    assert conflicts.tolist() == expected.tolist()
    # Not closed any more, but three small seams cannot turn a sphere's sign.
    facing = mesh.piece_orientations(V, _flip(F, faces))
    assert facing.closed.tolist() == [False] and 0 < facing.doubt[0] < 0.1 * facing.volume[0]
    assert facing.facing() == "outward"
    problems = {p.kind: p for p in mesh.check_mesh(V, _flip(F, faces), "Scan")}
    assert problems["winding"].count == 9 and "Scan: 9 edges with inconsistent winding" in \
        problems["winding"].message and "Recalculate Outside" in problems["winding"].message
    assert "inward" not in problems


def test_half_flipped_and_flat_meshes_have_no_known_sign():
    from deformation_morph.core.primitives import subdivided_grid

    V, F = uv_sphere()
    half = np.flatnonzero(V[F[:, 0], 0] > 0)
    facing = mesh.piece_orientations(V, _flip(F, half))
    assert facing.sign.tolist() == [0] and facing.facing() == "unknown"
    Vg, Fg = subdivided_grid(6, 6)                  # a sheet: open, flat
    sheet = mesh.piece_orientations(Vg, Fg)
    assert sheet.sign.tolist() == [0] and sheet.facing() == "unknown"
    assert not {"inward", "winding"} & {p.kind for p in mesh.check_mesh(Vg, Fg, "Sheet")}


def test_an_open_piece_is_known_when_no_closure_by_cones_changes_its_sign():
    """A sphere with a hole: its volume closed by a cone to any point of its
    box lies within volume +- doubt, and the bound is reached at a corner."""
    import itertools

    V, F = uv_sphere()
    cap = np.flatnonzero((V[F][:, :, 2] > 0.9).all(axis=1))  # the triangles round the top pole
    F_open = np.delete(F, cap, axis=0)
    facing = mesh.piece_orientations(V, F_open)
    assert facing.closed.tolist() == [False] and facing.sign.tolist() == [1]
    E, counts = mesh.edge_face_counts(F_open)
    rim = E[counts == 1]
    # The rim as F_open runs along it, closed by a fan to a corner p.
    directed = np.concatenate([F_open[:, [0, 1]], F_open[:, [1, 2]], F_open[:, [2, 0]]])
    on_rim = np.isin(np.sort(directed, axis=1) @ [1, 10 ** 6], rim @ [1, 10 ** 6])
    loop = directed[on_rim]
    used = V[np.unique(F_open)]                    # the pole is in no triangle now
    lo, hi = used.min(axis=0), used.max(axis=0)
    closed_volumes = []
    for corner in itertools.product(*zip(lo, hi)):
        W = np.vstack([V, corner])
        fan = np.c_[np.full(len(loop), len(V)), loop[:, 1], loop[:, 0]]
        closed = mesh.piece_orientations(W, np.vstack([F_open, fan]))
        assert closed.closed.tolist() == [True]
        closed_volumes.append(closed.volume[0])
    assert min(closed_volumes) == pytest.approx(facing.volume[0] - facing.doubt[0], rel=1e-9)
    assert max(closed_volumes) == pytest.approx(facing.volume[0] + facing.doubt[0], rel=1e-9)
    assert min(closed_volumes) > 0


def test_check_names_the_pieces_that_face_inward():
    V, F = uv_sphere(8, 6)
    V2 = np.vstack([V, V + 3])
    F2 = np.vstack([F, F[:, ::-1] + len(V)])
    facing = mesh.piece_orientations(V2, F2)
    assert facing.sign.tolist() == [1, -1] and facing.facing() == "mixed"
    assert facing.first_vertex.tolist() == [0, len(V)]
    problems = {p.kind: p for p in mesh.check_mesh(V2, F2, "Twins")}
    assert problems["inward"].count == 1
    assert problems["inward"].message.startswith(
        f"Twins: normals point inward on 1 of 2 pieces (the piece of vertex {len(V)})")
    assert "--flip-target" in problems["inward"].message
    only = {p.kind: p for p in mesh.check_mesh(V, F[:, ::-1], "Inside")}
    assert only["inward"].message.startswith("Inside: normals point inward: the signed volume")
