# SPDX-License-Identifier: GPL-3.0-or-later
"""Closest points on a triangle surface, vectorised.

The correspondence step (:mod:`core.correspond`) pulls every template vertex towards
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

Speed: the closest-point test runs on one contiguous array per coordinate
(the triangles' corners, edges and normals stored as rows, gathered in one
``np.take``), the k nearest-centroid candidates of a query meet it by
broadcasting instead of repeating it, and the ring triangles already among
those candidates (two in three on SCAPE) are not tested again. The sums are
done in the order numpy's ``einsum`` does them, so the answers are the same
to the last bit as those of the plain per-pair version; measured on SCAPE
(12,500 queries against the decimated pose) 67 -> 37 ms per query.
"""

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .mesh import face_normals

__all__ = ["closest_points_on_triangles", "SurfaceQuery"]


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _dot3(x, y):
    """Dot products of 3-vectors given as coordinate sequences. The order of
    the sums is einsum's (``(x0 y0 + x2 y2) + x1 y1``), so the answers are
    the same to the last bit as those of ``np.einsum("ij,ij->i")``."""
    return (x[0] * y[0] + x[2] * y[2]) + x[1] * y[1]


def _closest_on_triangles(p, a, b, c, ab, ac):
    """Closest points and squared distances, one coordinate array at a time.

    Each argument is a sequence of the 3 coordinate arrays of the query
    points, the triangles' corners ``A, B, C`` and edges ``AB = B - A``,
    ``AC = C - A``: arrays that broadcast together, so a query meets its k
    candidate triangles as ``(q, 1)`` against ``(q, k)`` without being
    repeated k times, and every array is contiguous, which numpy's
    element-wise loops run fastest on.

    Returns
    -------
    X : tuple of 3 arrays
        Coordinates of the closest points, broadcast shape.
    d2 : array
        Squared distances.
    """
    ap = [p[i] - a[i] for i in range(3)]
    d1, d2 = _dot3(ab, ap), _dot3(ac, ap)
    bp = [p[i] - b[i] for i in range(3)]
    d3, d4 = _dot3(ab, bp), _dot3(ac, bp)
    cp = [p[i] - c[i] for i in range(3)]
    d5, d6 = _dot3(ab, cp), _dot3(ac, cp)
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
        X = tuple(a[i] + ab[i] * v + ac[i] * w for i in range(3))
        dist2 = ((X[0] - p[0]) ** 2 + (X[1] - p[1]) ** 2) + (X[2] - p[2]) ** 2
    bad = ~np.isfinite(dist2)
    if bad.any():
        # Zero-length edges of a degenerate triangle: fall back to its
        # nearest corner, which is finite and at worst a little farther.
        shape = dist2.shape
        flat = np.flatnonzero(bad.ravel())

        def rows(coords):  # (len(flat), 3): the coordinates at the bad places
            return np.stack([np.broadcast_to(x, shape).ravel()[flat] for x in coords], axis=1)

        P = rows(p)
        corners = np.stack([rows(x) for x in (a, b, c)], axis=1)
        pick = np.argmin(np.linalg.norm(corners - P[:, None], axis=2), axis=1)
        Xbad = corners[np.arange(len(flat)), pick]
        X = [np.array(np.broadcast_to(x, shape)) for x in X]
        dist2 = np.array(dist2)
        for i in range(3):
            X[i].ravel()[flat] = Xbad[:, i]
        dist2.ravel()[flat] = np.sum((Xbad - P) ** 2, axis=1)
        X = tuple(X)
    return X, dist2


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
    X, _ = _closest_on_triangles(P.T, A.T, B.T, C.T, (B - A).T, (C - A).T)
    return np.column_stack(X)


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
        # Per triangle, its corners, edges AB and AC and unit normal, one row
        # per coordinate (18, m): one gather brings everything a candidate
        # test reads, each coordinate contiguous.
        corners = self.V[self.F]
        self._packed = np.ascontiguousarray(np.concatenate(
            [corners[:, 0], corners[:, 1], corners[:, 2], corners[:, 1] - corners[:, 0],
             corners[:, 2] - corners[:, 0], self.face_normals], axis=1).T)
        # Vertex -> triangles as CSR: row v lists the triangles using v.
        inc = sp.csr_matrix((np.ones(3 * m), (self.F.ravel(), np.repeat(np.arange(m), 3))),
                            shape=(len(self.V), m))
        inc.sum_duplicates()
        self._ptr, self._faces = inc.indptr.astype(np.int64), inc.indices.astype(np.int64)
        used = np.flatnonzero(np.diff(self._ptr) > 0)
        self._vertex_ids = used
        self._vertex_tree = cKDTree(self.V[used])
        self._centroid_tree = cKDTree(self.V[self.F].mean(axis=1))

    def _candidates(self, P, normals, cos_min, faces):
        """Closest points and squared distances (masked by normals) of queries
        against candidate triangles.

        ``faces`` is (q, k) (k candidates per query: the queries broadcast, no
        copies) or (q,) (one per query, the queries already repeated).
        Returns the points' coordinates (3 arrays), squared distances (inf
        where the normals disagree) and squared distances without the normal
        test, each shaped like ``faces``.
        """
        # One gather of every candidate's corners and normal, in columns.
        cols = np.take(self._packed, faces, axis=1)
        p = [P[:, a, None] if faces.ndim == 2 else P[:, a] for a in range(3)]
        X, raw = _closest_on_triangles(p, cols[0:3], cols[3:6], cols[6:9], cols[9:12],
                                       cols[12:15])
        d2 = raw
        if normals is not None:
            nq = [normals[:, a, None] if faces.ndim == 2 else normals[:, a] for a in range(3)]
            agree = _dot3(cols[15:18], nq)
            d2 = np.where(agree > cos_min, raw, np.inf)
        return X, d2, raw

    def query(self, P, normals=None, max_angle=90.0, unfiltered=False):
        """Closest (compatible) surface point of every query point.

        Parameters
        ----------
        P : (q, 3) float array
        normals : (q, 3) float array, optional
            Unit normals of the queries. When given, a triangle is a candidate
            only if the angle between its normal and the query's is below
            ``max_angle`` degrees.
        max_angle : float
        unfiltered : bool
            Also return each query's distance to the surface without the
            normal test, from the same candidates (so equal to
            :meth:`distances`, at the cost of one query instead of two).

        Returns
        -------
        points : (q, 3) float64 array
            Closest compatible point (the query itself where there is none).
        faces : (q,) int64 array
            Its triangle, -1 where no candidate was compatible.
        distances : (q,) float64 array
            Distance to it, ``inf`` where there is none.
        surface_distances : (q,) float64 array
            Only with ``unfiltered``: the distance to the surface, no normal
            test.
        """
        P = np.ascontiguousarray(P, dtype=np.float64)
        q = len(P)
        if q == 0:
            empty = (np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0))
            return empty + (np.zeros(0),) if unfiltered else empty
        if normals is not None:
            normals = np.ascontiguousarray(normals, dtype=np.float64)
        cos_min = np.cos(np.radians(max_angle))
        rows = np.arange(q)

        # Candidates 1: the triangles with the nearest centroids, (q, k).
        _, near_faces = self._centroid_tree.query(P, k=self.neighbours)
        near_faces = near_faces.reshape(q, -1)
        Xc, d2c, raw_c = self._candidates(P, normals, cos_min, near_faces)
        best_c = np.argmin(d2c, axis=1)
        best_X = np.column_stack([x[rows, best_c] for x in Xc])
        best_d2 = d2c[rows, best_c]
        best_face = near_faces[rows, best_c]

        # Candidates 2: the ring of the nearest vertex, ragged, in query order.
        # It catches large triangles whose centroid is far from the query.
        _, nv = self._vertex_tree.query(P)
        nv = self._vertex_ids[nv]
        starts, counts = self._ptr[nv], self._ptr[nv + 1] - self._ptr[nv]
        group_start = np.cumsum(counts) - counts
        pair_query = np.repeat(rows, counts)
        ring = self._faces[np.repeat(starts - group_start, counts) + np.arange(counts.sum())]
        # Most of the ring (two in three pairs on SCAPE) is among the nearest
        # centroids' triangles already: same point, same distance, and the
        # ring only wins when strictly nearer, so those pairs are skipped.
        fresh = np.flatnonzero(~(near_faces[pair_query] == ring[:, None]).any(axis=1))
        fq = pair_query[fresh]
        Xf, d2f, raw_f = self._candidates(P[fq], None if normals is None else normals[fq],
                                          cos_min, ring[fresh])
        Xr = np.zeros((len(ring), 3))
        Xr[fresh] = np.column_stack(Xf)
        d2r = np.full(len(ring), np.inf)
        d2r[fresh] = d2f
        ring_min = np.minimum.reduceat(d2r, group_start)
        # First pair of each group that reaches the minimum.
        hit = np.flatnonzero(d2r == ring_min[pair_query])
        first_hit = hit[np.r_[True, np.diff(pair_query[hit]) > 0]]
        better = ring_min < best_d2
        qs = pair_query[first_hit]
        take = better[qs]
        pick = first_hit[take]
        best_X[qs[take]] = Xr[pick]
        best_d2[qs[take]] = d2r[pick]
        best_face[qs[take]] = ring[pick]

        ok = np.isfinite(best_d2)
        points = np.where(ok[:, None], best_X, P)
        faces = np.where(ok, best_face, -1).astype(np.int64)
        distances = np.where(ok, np.sqrt(np.where(ok, best_d2, 0.0)), np.inf)
        if not unfiltered:
            return points, faces, distances
        if normals is None:
            return points, faces, distances, distances.copy()
        raw_r = np.full(len(ring), np.inf)
        raw_r[fresh] = raw_f
        # Same candidates, same sums: the minimum a query without normals finds.
        raw = np.minimum(raw_c.min(axis=1), np.minimum.reduceat(raw_r, group_start))
        return points, faces, distances, np.sqrt(raw)

    def distances(self, P):
        """Unsigned distance (q,) of each point to the surface, no normal test."""
        return self.query(P)[2]
