# SPDX-License-Identifier: GPL-3.0-or-later
"""Closest points on a triangle surface, vectorised.

The correspondence step (DESIGN §3.8) pulls every template vertex towards
the closest *valid* point of the target surface, where valid means the
surface normal there is within a given angle of the query's own normal.
Points on triangles fit better than the target's vertices alone: with
vertices only, a template denser than the target snaps into clusters.

A :class:`SurfaceQuery` is built once per target (k-d trees of its vertices
and of its triangle centroids, and a vertex-to-triangle incidence) and
answers any number of queries. For each query point the candidates are the
``neighbours`` triangles with the nearest centroids and every triangle around
the nearest vertex; the exact closest point on each candidate is computed
(Ericson, *Real-Time Collision Detection*, §5.1.5) and the nearest compatible
one wins. The ring catches large triangles whose centroid is far away. It
is a candidate search, not a proof: a point near the middle of a long sliver
whose corners and centroid are all far can miss it and get a slightly
farther point; on the test meshes the answers equal brute force over every
triangle.
"""

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .mesh import face_normals

__all__ = ["closest_points_on_triangles", "SurfaceQuery"]


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def closest_points_on_triangles(P, A, B, C):
    """Closest point of each triangle to each point, pairwise.

    Parameters
    ----------
    P, A, B, C : (q, 3) float arrays
        Query points and the corners of the triangle paired with each.

    Returns
    -------
    X : (q, 3) float64 array
        Closest point on triangle ``(A[i], B[i], C[i])`` to ``P[i]``.
        Degenerate triangles give their closest corner or edge point.
    """
    P, A, B, C = (np.asarray(a, dtype=np.float64) for a in (P, A, B, C))
    ab, ac, ap = B - A, C - A, P - A
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = P - B
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = P - C
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        # The answer is A + v ab + w ac; each Voronoi region of the triangle
        # gives its own (v, w). Ericson's tests are applied from the last to
        # the first, so the first region that holds has the last word, as in
        # his if-chain; only the scalars go through np.where.
        denom = va + vb + vc
        v, w = vb / denom, vc / denom
        bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        v, w = np.where(on_bc, 1.0 - bc, v), np.where(on_bc, bc, w)
        on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        v, w = np.where(on_ac, 0.0, v), np.where(on_ac, d2 / (d2 - d6), w)
        at_c = (d6 >= 0) & (d5 <= d6)
        v, w = np.where(at_c, 0.0, v), np.where(at_c, 1.0, w)
        on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        v, w = np.where(on_ab, d1 / (d1 - d3), v), np.where(on_ab, 0.0, w)
        at_b = (d3 >= 0) & (d4 <= d3)
        v, w = np.where(at_b, 1.0, v), np.where(at_b, 0.0, w)
        at_a = (d1 <= 0) & (d2 <= 0)
        v, w = np.where(at_a, 0.0, v), np.where(at_a, 0.0, w)
        X = A + ab * v[:, None] + ac * w[:, None]
    bad = ~np.isfinite(X).all(axis=1)
    if bad.any():
        # Zero-length edges of a degenerate triangle: fall back to its
        # nearest corner, which is finite and at worst a little farther.
        corners = np.stack([A[bad], B[bad], C[bad]], axis=1)
        d = np.linalg.norm(corners - P[bad][:, None], axis=2)
        X[bad] = corners[np.arange(bad.sum()), np.argmin(d, axis=1)]
    return X


class SurfaceQuery:
    """Closest-point queries against one triangle mesh.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    neighbours : int
        How many triangles with the nearest centroids are searched per query,
        besides the triangles around the nearest vertex.

    Attributes
    ----------
    face_normals : (m, 3) float64 array
        Unit normals of the triangles (zero on degenerate ones).
    """

    def __init__(self, V, F, neighbours=6):
        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        m = len(self.F)
        if m == 0:
            raise ValueError("cannot query a surface with no triangles")
        self.neighbours = max(1, min(int(neighbours), m))
        self.face_normals = face_normals(self.V, self.F)
        # Vertex -> triangles as CSR: row v lists the triangles using v.
        inc = sp.csr_matrix((np.ones(3 * m), (self.F.ravel(), np.repeat(np.arange(m), 3))),
                            shape=(len(self.V), m))
        inc.sum_duplicates()
        self._ptr, self._faces = inc.indptr.astype(np.int64), inc.indices.astype(np.int64)
        used = np.flatnonzero(np.diff(self._ptr) > 0)
        self._vertex_ids = used
        self._vertex_tree = cKDTree(self.V[used])
        self._centroid_tree = cKDTree(self.V[self.F].mean(axis=1))

    def _candidates_distance(self, P, normals, cos_min, faces):
        """Closest points and squared distances (masked by normals) for pairs."""
        P_rep = P if faces.ndim == 1 else np.repeat(P, faces.shape[1], axis=0)
        flat = faces.ravel()
        tri = self.V[self.F[flat]]
        X = closest_points_on_triangles(P_rep, tri[:, 0], tri[:, 1], tri[:, 2])
        d2 = np.sum((X - P_rep) ** 2, axis=1)
        if normals is not None:
            n_rep = normals if faces.ndim == 1 else np.repeat(normals, faces.shape[1], axis=0)
            d2 = np.where(_dot(self.face_normals[flat], n_rep) > cos_min, d2, np.inf)
        return X, d2

    def query(self, P, normals=None, max_angle=90.0):
        """Closest (compatible) surface point of every query point.

        Parameters
        ----------
        P : (q, 3) float array
        normals : (q, 3) float array, optional
            Unit normals of the queries. When given, a triangle is a candidate
            only if the angle between its normal and the query's is below
            ``max_angle`` degrees.
        max_angle : float

        Returns
        -------
        points : (q, 3) float64 array
            Closest compatible point (the query itself where there is none).
        faces : (q,) int64 array
            Its triangle, -1 where no candidate was compatible.
        distances : (q,) float64 array
            Distance to it, ``inf`` where there is none.
        """
        P = np.ascontiguousarray(P, dtype=np.float64)
        q = len(P)
        if q == 0:
            return np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0)
        if normals is not None:
            normals = np.ascontiguousarray(normals, dtype=np.float64)
        cos_min = np.cos(np.radians(max_angle))
        rows = np.arange(q)

        # Candidates 1: the triangles with the nearest centroids, (q, k).
        _, near_faces = self._centroid_tree.query(P, k=self.neighbours)
        near_faces = near_faces.reshape(q, -1)
        Xc, d2c = self._candidates_distance(P, normals, cos_min, near_faces)
        k = near_faces.shape[1]
        best_c = np.argmin(d2c.reshape(q, k), axis=1)
        flat_c = rows * k + best_c
        best_X, best_d2 = Xc[flat_c], d2c[flat_c]
        best_face = near_faces[rows, best_c]

        # Candidates 2: the ring of the nearest vertex, ragged, in query order.
        # It catches large triangles whose centroid is far from the query.
        _, nv = self._vertex_tree.query(P)
        nv = self._vertex_ids[nv]
        starts, counts = self._ptr[nv], self._ptr[nv + 1] - self._ptr[nv]
        group_start = np.cumsum(counts) - counts
        pair_query = np.repeat(rows, counts)
        ring = self._faces[np.repeat(starts, counts) + np.arange(counts.sum())
                           - np.repeat(group_start, counts)]
        Xr, d2r = self._candidates_distance(P[pair_query], None if normals is None
                                            else normals[pair_query], cos_min, ring)
        ring_min = np.minimum.reduceat(d2r, group_start)
        # First pair of each group that reaches the minimum.
        hit = np.flatnonzero(d2r == ring_min[pair_query])
        first_hit = hit[np.r_[True, np.diff(pair_query[hit]) > 0]]
        better = ring_min < best_d2
        qs = pair_query[first_hit]
        take = better[qs]
        best_X[qs[take]] = Xr[first_hit[take]]
        best_d2[qs[take]] = d2r[first_hit[take]]
        best_face[qs[take]] = ring[first_hit[take]]

        ok = np.isfinite(best_d2)
        points = np.where(ok[:, None], best_X, P)
        faces = np.where(ok, best_face, -1).astype(np.int64)
        distances = np.where(ok, np.sqrt(np.where(ok, best_d2, 0.0)), np.inf)
        return points, faces, distances

    def distances(self, P):
        """Unsigned distance (q,) of each point to the surface, no normal test."""
        return self.query(P)[2]
