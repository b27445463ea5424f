# SPDX-License-Identifier: GPL-3.0-or-later
"""Closest points on triangles and on a whole surface, against brute force."""

import numpy as np
import pytest

from deformation_morph.core.closest import SurfaceQuery, closest_points_on_triangles
from deformation_morph.core.primitives import CAT, creature, icosphere


def sampled_distance(P, A, B, C, steps=200):
    """Smallest distance from each P to a dense barycentric sampling of its triangle."""
    u, v = np.meshgrid(np.linspace(0, 1, steps + 1), np.linspace(0, 1, steps + 1))
    keep = u + v <= 1
    u, v = u[keep], v[keep]
    S = A[:, None] + (B - A)[:, None] * u[None, :, None] + (C - A)[:, None] * v[None, :, None]
    return np.linalg.norm(S - P[:, None], axis=2).min(axis=1)


def test_pairwise_closest_points_match_dense_sampling():
    rng = np.random.default_rng(1)
    P, A, B, C = (rng.normal(size=(400, 3)) for _ in range(4))
    X = closest_points_on_triangles(P, A, B, C)
    d = np.linalg.norm(X - P, axis=1)
    ds = sampled_distance(P, A, B, C)
    # Never farther than a sample point, and no closer than the true minimum
    # (the sampling is within about an edge/200 of it).
    assert np.all(d <= ds + 1e-12)
    edge = np.max(np.linalg.norm(np.stack([B - A, C - A, C - B]), axis=2), axis=0)
    assert np.all(ds - d <= edge / 100)
    # The answers lie on their triangles: barycentric coordinates in [0, 1].
    T = np.stack([B - A, C - A], axis=2)
    uv = np.linalg.lstsq(T[0], (X - A)[0], rcond=None)[0]
    assert np.all(uv >= -1e-9) and uv.sum() <= 1 + 1e-9


def test_each_voronoi_region_of_a_triangle():
    A, B, C = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    cases = {
        (0.2, 0.2, 3.0): (0.2, 0.2, 0.0),     # above the face
        (-1.0, -1.0, 0.5): (0.0, 0.0, 0.0),   # beyond corner A
        (2.0, -0.5, 0.0): (1.0, 0.0, 0.0),    # beyond corner B
        (-0.5, 2.0, 0.0): (0.0, 1.0, 0.0),    # beyond corner C
        (0.5, -1.0, 0.0): (0.5, 0.0, 0.0),    # off edge AB
        (-1.0, 0.5, 0.0): (0.0, 0.5, 0.0),    # off edge AC
        (1.0, 1.0, 0.0): (0.5, 0.5, 0.0),     # off edge BC
    }
    P = np.array(list(cases))
    X = closest_points_on_triangles(P, *(np.broadcast_to(c, P.shape) for c in (A, B, C)))
    assert np.allclose(X, np.array(list(cases.values())))


def test_degenerate_triangles_give_finite_points():
    P = np.array([[0.3, 1.0, 0.0], [5.0, 5.0, 5.0]])
    A = np.zeros((2, 3))
    B = np.array([[1.0, 0, 0], [0.0, 0, 0]])  # a segment, then a point
    C = np.array([[2.0, 0, 0], [0.0, 0, 0]])
    X = closest_points_on_triangles(P, A, B, C)
    assert np.isfinite(X).all()
    assert np.allclose(X[1], 0.0)
    assert np.isclose(X[0, 1], 0.0) and 0.0 <= X[0, 0] <= 2.0


@pytest.mark.parametrize("spread", [0.01, 0.2])
def test_surface_query_is_exact_against_brute_force(spread):
    V, F = creature(CAT, resolution=1)
    rng = np.random.default_rng(2)
    P = V[rng.integers(0, len(V), 300)] + rng.normal(scale=spread, size=(300, 3))
    points, faces, dist = SurfaceQuery(V, F).query(P)
    T = V[F]
    brute = np.array([np.linalg.norm(closest_points_on_triangles(
        np.broadcast_to(p, (len(F), 3)), T[:, 0], T[:, 1], T[:, 2]) - p, axis=1).min() for p in P])
    assert np.allclose(dist, brute, atol=1e-12)
    assert np.allclose(np.linalg.norm(points - P, axis=1), dist)
    assert np.all(faces >= 0)


def test_normal_test_picks_the_compatible_side():
    # Two parallel sheets 0.1 apart facing away from each other (a thin plate).
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0],
                  [0, 0, 0.1], [1, 0, 0.1], [0, 1, 0.1], [1, 1, 0.1]], dtype=float)
    F = np.array([[0, 2, 1], [1, 2, 3],      # bottom, normal -z
                  [4, 5, 6], [5, 7, 6]])     # top, normal +z
    q = SurfaceQuery(V, F)
    P = np.array([[0.4, 0.4, 0.03]])         # nearer the bottom sheet
    _, faces, dist = q.query(P)
    assert faces[0] in (0, 1) and np.isclose(dist[0], 0.03)
    _, faces, dist = q.query(P, normals=np.array([[0.0, 0.0, 1.0]]))
    assert faces[0] in (2, 3) and np.isclose(dist[0], 0.07)
    # Nothing faces sideways within 45 degrees: no valid point.
    points, faces, dist = q.query(P, normals=np.array([[1.0, 0.0, 0.0]]), max_angle=45)
    assert faces[0] == -1 and np.isinf(dist[0]) and np.allclose(points, P)


def brute_force(V, F, P, N=None, max_angle=90.0):
    """Distances (q,) from each P to every triangle, the nearest compatible
    with N (inf where none is) and the nearest of all."""
    T = V[F]
    agree_min = np.cos(np.radians(max_angle))
    n_f = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    n_f /= np.maximum(np.linalg.norm(n_f, axis=1, keepdims=True), 1e-300)
    best, plain = np.empty(len(P)), np.empty(len(P))
    for i, p in enumerate(P):
        d = np.linalg.norm(closest_points_on_triangles(
            np.broadcast_to(p, (len(F), 3)), T[:, 0], T[:, 1], T[:, 2]) - p, axis=1)
        plain[i] = d.min()
        best[i] = plain[i] if N is None else np.where(n_f @ N[i] > agree_min, d, np.inf).min()
    return best, plain


def test_one_query_gives_the_filtered_answer_and_the_plain_distance():
    """``unfiltered`` adds the distance without the normal test: equal to a
    second query without normals, exact or not."""
    V, F = creature(CAT, resolution=1)
    rng = np.random.default_rng(4)
    P = V[rng.integers(0, len(V), 400)] + rng.normal(scale=0.05, size=(400, 3))
    N = rng.normal(size=(400, 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    q = SurfaceQuery(V, F)
    for exact in (True, False):
        points, faces, dist, plain = q.query(P, N, 60.0, unfiltered=True, exact=exact)
        for got, want in zip((points, faces, dist), q.query(P, N, 60.0, exact=exact)):
            assert np.array_equal(got, want)
        assert np.array_equal(plain, q.query(P, exact=exact)[2])
        assert np.all(np.isfinite(plain)) and np.all(plain <= dist)
        assert np.array_equal(q.query(P, unfiltered=True, exact=exact)[3], plain)
    # Random normals: the candidates alone leave many queries without a
    # compatible point; on a closed surface every query has one.
    assert np.any(q.query(P, N, 60.0, exact=False)[1] < 0)
    assert np.all(q.query(P, N, 60.0)[1] >= 0)
    assert [a.shape for a in q.query(P[:0], N[:0], unfiltered=True)] == [(0, 3), (0,), (0,), (0,)]


@pytest.mark.parametrize("spread", [0.005, 0.05, 0.4])
def test_exact_queries_equal_brute_force_with_and_without_normals(spread):
    """3,000 random queries near and far from a made creature, with random
    normals and the wrap's 60 degree test: every distance equals brute force
    over every triangle, and every point lies at its distance."""
    V, F = creature(CAT, resolution=2)
    rng = np.random.default_rng(7)
    P = V[rng.integers(0, len(V), 3000)] + rng.normal(scale=spread, size=(3000, 3))
    N = rng.normal(size=(3000, 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    points, faces, dist, plain = SurfaceQuery(V, F).query(P, N, 60.0, unfiltered=True)
    want, want_plain = brute_force(V, F, P, N, 60.0)
    assert np.allclose(dist, want, rtol=1e-12, atol=1e-15)
    assert np.allclose(plain, want_plain, rtol=1e-12, atol=1e-15)
    assert np.allclose(np.linalg.norm(points - P, axis=1), dist, rtol=1e-12, atol=1e-15)
    assert np.all(faces >= 0)


def sliver_beside_a_grid():
    """A 20-long sliver in z = 0 and, 0.6 above its left part, a fine grid of
    small triangles facing down: the grid's centroids and vertices are all
    nearer the query (-5, 0, 0.4) than anything of the sliver's."""
    x, y = np.meshgrid(np.linspace(-6, -4, 21), np.linspace(-1, 1, 21))
    grid = np.column_stack([x.ravel(), y.ravel(), np.ones(x.size)])
    i = (np.arange(20)[:, None] * 21 + np.arange(20)[None, :]).ravel()
    quads = np.column_stack([i, i + 1, i + 22, i + 21])
    F_grid = np.vstack([quads[:, [0, 2, 1]], quads[:, [0, 3, 2]]])
    sliver = np.array([[-10.0, 0, 0], [10.0, 0, 0], [10.0, 0.05, 0]])
    V = np.vstack([grid, sliver])
    F = np.vstack([F_grid, [[len(grid), len(grid) + 1, len(grid) + 2]]])
    return V, F


def test_exact_query_finds_the_sliver_the_candidates_miss():
    V, F = sliver_beside_a_grid()
    P = np.array([[-5.0, 0.0, 0.4]])
    guess = SurfaceQuery(V, F, exact=False).query(P)
    assert np.isclose(guess[2][0], 0.6)            # the grid: the candidates' guess
    points, faces, dist = SurfaceQuery(V, F).query(P)
    assert faces[0] == len(F) - 1 and np.isclose(dist[0], 0.4)
    assert np.allclose(points[0], [-5.0, 0.0, 0.0])
    # Upwards, only the sliver's side is compatible; the grid faces down.
    _, faces, dist = SurfaceQuery(V, F).query(P, np.array([[0.0, 0, 1]]), 60.0)
    assert faces[0] == len(F) - 1 and np.isclose(dist[0], 0.4)
    assert SurfaceQuery(V, F, exact=False).query(P, np.array([[0.0, 0, 1]]), 60.0)[1][0] == -1


def test_max_distance_bounds_the_search():
    V, F = sliver_beside_a_grid()
    P = np.array([[-5.0, 0.0, 0.4], [-5.0, 0.0, 3.0]])
    up = np.array([[0.0, 0, 1], [0.0, 0, 1]])
    _, faces, dist = SurfaceQuery(V, F).query(P, up, 60.0, max_distance=1.0)
    assert faces[0] == len(F) - 1 and np.isclose(dist[0], 0.4)
    assert faces[1] == -1 and np.isinf(dist[1])    # the sliver is 3 away
    _, faces, dist = SurfaceQuery(V, F).query(P, up, 60.0, max_distance=5.0)
    assert faces[1] == len(F) - 1 and np.isclose(dist[1], 3.0)
    # Nothing compatible anywhere: the growing search ends at the far side.
    _, faces, dist = SurfaceQuery(V, F).query(P, np.array([[1.0, 0, 0]] * 2), 30.0)
    assert np.all(faces == -1) and np.all(np.isinf(dist))


def test_surface_query_on_a_sphere_gives_radial_distances():
    V, F = icosphere(level=4)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    P = d * rng.uniform(0.5, 1.5, size=(500, 1))
    dist = SurfaceQuery(V, F).distances(P)
    # The polyhedron lies within its chord sag (about 1e-3 here) inside the sphere.
    assert np.allclose(dist, np.abs(np.linalg.norm(P, axis=1) - 1.0), atol=3e-3)


def test_degenerate_triangles_among_a_surfaces_candidates():
    """Zero-area triangles (segments, points) among good ones, as decimated
    and badly exported meshes have: queries near them get finite points, at
    the distances brute force over every triangle finds."""
    rng = np.random.default_rng(5)
    V, F = icosphere(2)
    segments = np.column_stack([F[:20, 0], F[:20, 0], F[:20, 1]])
    points_only = np.column_stack([F[20:40, 2]] * 3)
    F = np.vstack([segments, F, points_only])
    P = np.vstack([V[F[:40, 0]] * 1.02 + 0.01 * rng.normal(size=(40, 3)),
                   1.3 * rng.normal(size=(50, 3))])
    surface = SurfaceQuery(V, F, neighbours=4)
    points, faces, dist = surface.query(P)
    assert np.isfinite(points).all() and np.all(faces >= 0)
    brute = np.min([np.linalg.norm(closest_points_on_triangles(
        P, *(np.broadcast_to(V[F[j, c]], P.shape) for c in range(3))) - P, axis=1)
        for j in range(len(F))], axis=0)
    assert np.allclose(dist, brute, atol=1e-12)
    assert np.allclose(np.linalg.norm(points - P, axis=1), dist)
    # The degenerate triangles themselves give finite answers, pairwise too.
    X = closest_points_on_triangles(P[:40], V[F[:40, 0]], V[F[:40, 1]], V[F[:40, 2]])
    assert np.isfinite(X).all()


def test_a_query_no_triangle_agrees_with_is_settled_without_a_search(monkeypatch):
    """A flat grid seen from behind: no triangle anywhere agrees with the
    queries' normals, so they get none at once, not after searching balls
    across the whole surface (which took 122 s and 2.9 GB for 12,500
    queries on an 80 x 80 grid before)."""
    from deformation_morph.core.primitives import subdivided_grid

    V, F = subdivided_grid(20, 20)                 # faces +z
    rng = np.random.default_rng(8)
    low, high = V[:, :2].min(axis=0), V[:, :2].max(axis=0)
    P = np.c_[rng.uniform(low, high, (500, 2)), rng.uniform(0.0, 0.05, 500)]
    behind = np.tile([0.0, 0.0, -1.0], (500, 1))
    surface = SurfaceQuery(V, F)

    def no_search(*args, **kwargs):
        raise AssertionError("searched for a point no triangle can give")

    monkeypatch.setattr(SurfaceQuery, "_search_group", no_search)
    points, faces, dist, plain = surface.query(P, behind, 60.0, unfiltered=True)
    assert np.all(faces == -1) and np.all(np.isinf(dist)) and np.array_equal(points, P)
    assert np.allclose(plain, P[:, 2], atol=1e-12)  # the plain distance is still exact
