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
one wins. The ring catches large triangles whose centroid is far away.

That first guess is not a proof: a point near the middle of a long sliver
whose corners and centroid are all far can miss it (0.1 % of the queries on
SCAPE, up to twice the true distance), and a query whose candidates all
face the wrong way gets no point although a compatible one exists a little
farther. An exact query (the default) then proves each answer. Every
triangle lies inside the ball about its centroid through its farthest
corner; a triangle of radius ``r`` whose centroid is farther than ``D``
from the query has no point nearer than ``D - r``. The query asks for the
16 nearest centroids, tests those that could still win, and is proven when
its distance plus a triangle group's largest radius is within the 16th
centroid's distance. Triangles are grouped by radius in factors of two,
each group with a k-d tree of its centroids, so that where the proof fails
the search takes the group's centroids nearest first, in k-nearest queries
of growing k bounded by the distance plus the group's radius (which holds
every triangle that could be nearer), and stops as soon as the next
centroid is too far to beat the best found; a query with nothing
compatible yet searches growing balls, up to the surface's far side or
``max_distance``. An exact query needs no ring: the proof finds what it
is there to catch. The answers equal brute force
over every triangle to the last bit (``tests/core/test_closest.py``); on
the wrap's queries it costs 2-3x the first guess
(``benchmarks/bench_closest.py``). The wrap's own iterations keep the first
guess (``SurfaceQuery(..., exact=False)``): exact points there made the
default wrap 1.3-2.3x slower and fit no better (horse -> camel: 18 pleats
instead of 9, SCAPE's figures within 1 %); its report's distances are exact.
A live wrap's warm starts ask again after every marker change, with every
point moved a little: :mod:`core.closest_tracking` proves the same exact
answers from each point's last neighbourhood, at a few per cent of a search.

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

__all__ = ["closest_points_on_triangles", "packed_triangles", "SurfaceQuery"]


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


def packed_triangles(V, F, normals=None):
    """Per triangle its corners, edges AB and AC and unit normal, one row
    per coordinate, (18, m) float64: one gather brings everything a
    candidate test reads, each coordinate contiguous."""
    corners = V[F]
    if normals is None:
        normals = face_normals(V, F)
    return np.ascontiguousarray(np.concatenate(
        [corners[:, 0], corners[:, 1], corners[:, 2], corners[:, 1] - corners[:, 0],
         corners[:, 2] - corners[:, 0], normals], axis=1).T)


class SurfaceQuery:
    """Closest-point queries against one triangle mesh.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    neighbours : int
        How many triangles with the nearest centroids are tried first per
        query, besides the triangles around the nearest vertex.
    exact : bool
        The default of :meth:`query`: prove every answer (and search on
        where the proof fails), or keep the first guess from the nearest
        candidates, which is 2-3x faster and misses the true closest point
        on a few queries in a thousand.

    Attributes
    ----------
    face_normals : (m, 3) float64 array
        Unit normals of the triangles (zero on degenerate ones).
    """

    def __init__(self, V, F, neighbours=6, exact=True):
        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        m = len(self.F)
        if m == 0:
            raise ValueError("cannot query a surface with no triangles")
        self.neighbours = max(1, min(int(neighbours), m))
        self.exact = bool(exact)
        # Centroids an exact query asks the tree for at once (measured on
        # SCAPE and horse -> camel: 12 and 24 were slower).
        self.proof_neighbours = 16
        self.face_normals = face_normals(self.V, self.F)
        self._packed = packed_triangles(self.V, self.F, self.face_normals)
        corners = self.V[self.F]
        # Vertex -> triangles as CSR: row v lists the triangles using v.
        inc = sp.csr_matrix((np.ones(3 * m), (self.F.ravel(), np.repeat(np.arange(m), 3))),
                            shape=(len(self.V), m))
        inc.sum_duplicates()
        self._ptr, self._faces = inc.indptr.astype(np.int64), inc.indices.astype(np.int64)
        used = np.flatnonzero(np.diff(self._ptr) > 0)
        self._vertex_ids = used
        self._vertex_tree = cKDTree(self.V[used])
        centroids = corners.mean(axis=1)
        self._centroid_tree = cKDTree(centroids)
        # The certificate and the exact search bound a triangle by the ball
        # about its centroid through its farthest corner. Triangles are
        # grouped by that radius in factors of two, each group with a tree
        # of its own: a few long slivers then widen the search of their own
        # group only, not of every query.
        radius = np.sqrt(((corners - centroids[:, None]) ** 2).sum(axis=2).max(axis=1))
        unit = max(float(np.median(radius)), 1e-300)
        group = np.ceil(np.log2(np.maximum(radius, unit) / unit)).astype(np.int64)
        self._groups = []
        for g in np.unique(group):
            ids = np.flatnonzero(group == g)
            self._groups.append((ids, float(radius[ids].max()), cKDTree(centroids[ids])))
        self._radius = radius
        self._radius_max = float(radius.max())
        # Rounding in the bound (a centroid distance less a radius) is far
        # below this; pairs are only skipped when beaten by more than it.
        self._slack = 1e-9 * (float(np.abs(self.V).max()) + self._radius_max)
        low, high = self.V[used].min(axis=0), self.V[used].max(axis=0)
        self._box = (low, high)

    def _candidates(self, P, normals, cos_min, faces, packed=None):
        """Closest points and squared distances (masked by normals) of queries
        against candidate triangles.

        ``faces`` is (q, k) (k candidates per query: the queries broadcast, no
        copies) or (q,) (one per query, the queries already repeated).
        Returns the points' coordinates (3 arrays), squared distances (inf
        where the normals disagree) and squared distances without the normal
        test, each shaped like ``faces``. ``packed`` (18, m), from
        :func:`packed_triangles`, tests the same triangles where they are
        now instead (a surface whose vertices moved).
        """
        # One gather of every candidate's corners and normal, in columns.
        cols = np.take(self._packed if packed is None else packed, faces, axis=1)
        p = [P[:, a, None] if faces.ndim == 2 else P[:, a] for a in range(3)]
        X, raw = _closest_on_triangles(p, cols[0:3], cols[3:6], cols[6:9], cols[9:12],
                                       cols[12:15])
        d2 = raw
        if normals is not None:
            nq = [normals[:, a, None] if faces.ndim == 2 else normals[:, a] for a in range(3)]
            agree = _dot3(cols[15:18], nq)
            d2 = np.where(agree > cos_min, raw, np.inf)
        return X, d2, raw

    def query(self, P, normals=None, max_angle=90.0, unfiltered=False, max_distance=None,
              exact=None):
        """Closest (compatible) surface point of every query point, exactly.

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
            normal test (equal to :meth:`distances`, at the cost of one query
            instead of two).
        max_distance : float, optional
            Compatible points farther than this are not sought: such a query
            gets none (-1), and the search stops there instead of going on
            across the surface. Without it, a query whose only compatible
            triangles are far away tests every triangle in between (one
            compatible triangle in a corner of an 80 x 80 grid seen from
            behind: 107 s for 12,500 queries; with ``max_distance`` 0.05,
            0.18 s); one that no triangle agrees with is settled at once.
        exact : bool, optional
            Prove every answer (default: the surface's ``exact``). Without,
            the answer is the nearest (compatible) of the candidates only,
            and a query with no compatible candidate gets none.

        Returns
        -------
        points : (q, 3) float64 array
            Closest compatible point (the query itself where there is none).
        faces : (q,) int64 array
            Its triangle, -1 where no triangle is compatible (within
            ``max_distance``; without ``exact``, among the candidates).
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
        exact = self.exact if exact is None else bool(exact)
        cos_min = np.cos(np.radians(max_angle))
        rows = np.arange(q)

        # Candidates 1: the triangles with the nearest centroids, (q, k).
        # An exact query asks the tree for more centroids at once: the
        # farther ones tighten its proof below for the cost of a bound each.
        wide = min(max(self.neighbours, self.proof_neighbours if exact else 0), len(self.F))
        all_dist, all_faces = self._centroid_tree.query(P, k=wide)
        all_faces, all_dist = all_faces.reshape(q, -1), all_dist.reshape(q, -1)
        near_faces = all_faces[:, :self.neighbours]
        Xc, d2c, raw_c = self._candidates(P, normals, cos_min, near_faces)
        best_c = np.argmin(d2c, axis=1)
        best_X = np.column_stack([x[rows, best_c] for x in Xc])
        best_d2 = d2c[rows, best_c]
        best_face = near_faces[rows, best_c]

        if exact:
            # The proof below finds what the ring is there to catch.
            raw = best_d2 if normals is None else raw_c.min(axis=1)
        else:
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
            self._keep_nearer(fq, ring[fresh], Xf, d2f, best_X, best_d2, best_face)
            if normals is None:
                raw = best_d2
            else:
                raw = raw_c.min(axis=1)
                np.minimum.at(raw, fq, raw_f)

        # The candidates are a guess; the k-th centroid distance makes it a
        # proof: a triangle of radius r not among the k has no point nearer
        # than that distance minus r. Queries (and radius groups) it does not
        # settle are searched exactly.
        if exact:
            if wide > self.neighbours:
                # The farther centroids of the wide query, as pairs in query order.
                farther = np.s_[:, self.neighbours:]
                self._test_pairs(P, normals, cos_min,
                                 np.repeat(rows, wide - self.neighbours),
                                 all_faces[farther].ravel(), all_dist[farther].ravel(),
                                 best_X, best_d2, best_face, raw)
            reach = all_dist[:, -1] if wide < len(self.F) else np.full(q, np.inf)
            self._search(P, normals, cos_min, reach, max_distance, best_X, best_d2, best_face,
                         raw)

        if max_distance is not None:
            best_d2 = np.where(best_d2 <= float(max_distance) ** 2, best_d2, np.inf)
        ok = np.isfinite(best_d2)
        points = np.where(ok[:, None], best_X, P)
        faces = np.where(ok, best_face, -1).astype(np.int64)
        distances = np.where(ok, np.sqrt(np.where(ok, best_d2, 0.0)), np.inf)
        if not unfiltered:
            return points, faces, distances
        return points, faces, distances, np.sqrt(raw)

    def _any_compatible(self, normals, cos_min, chunk=1 << 22):
        """Whether any triangle's normal is within the angle of each query
        normal (q, 3): one matrix product against every triangle, in chunks."""
        out = np.zeros(len(normals), dtype=bool)
        step = max(1, chunk // max(1, len(self.F)))
        for s in range(0, len(normals), step):
            out[s:s + step] = (normals[s:s + step] @ self.face_normals.T).max(axis=1) > cos_min
        return out

    def _search_group(self, P, normals, cos_min, who, radius, limit, ids, group_radius, tree,
                      best_X, best_d2, best_face, raw, k=16):
        """Test, for each query ``who``, the triangles of one radius group
        whose centroid lies within its search radius plus the group's
        radius, nearest first, in place.

        The centroids come from k-nearest queries bounded by the radius, k
        growing fourfold for the queries that find k inside; a query leaves
        as soon as its k-th centroid is farther than its best so far plus
        the group's radius (nothing farther can beat it), so a query far
        from the surface does not enumerate the whole ball its first guess
        drew.
        """
        # Queries far from the surface can ask for thousands of centroids
        # each: taken in slices so that one slice's arrays stay small.
        slice_size = max(1, (1 << 21) // min(tree.n, max(k, 1) * 64))
        if len(who) > slice_size:
            for s in range(0, len(who), slice_size):
                self._search_group(P, normals, cos_min, who[s:s + slice_size],
                                   radius[s:s + slice_size], limit, ids, group_radius, tree,
                                   best_X, best_d2, best_face, raw, k)
            return
        done = 0
        while len(who):
            k_now = min(k, tree.n)
            dist = np.empty((len(who), k_now))
            near = np.empty((len(who), k_now), dtype=np.int64)
            reach = radius + group_radius
            # The tree takes one bound per call: queries go in bands of radii
            # within a factor of two, so a band's bound is tight for all of it.
            band = np.floor(np.log2(np.maximum(reach, 1e-300))).astype(np.int64)
            for b in np.unique(band):
                rows = np.flatnonzero(band == b)
                d, i = tree.query(P[who[rows]], k=k_now,
                                  distance_upper_bound=float(reach[rows].max()))
                dist[rows], near[rows] = d.reshape(len(rows), k_now), i.reshape(len(rows), k_now)
            rows, column = np.nonzero(dist[:, done:] <= reach[:, None])
            pair_query = who[rows]
            faces = ids[near[:, done:][rows, column]]
            self._test_pairs(P, normals, cos_min, pair_query, faces,
                             dist[:, done:][rows, column], best_X, best_d2, best_face, raw)
            if k_now == tree.n:
                return
            # What a query still needs: its best (compatible, within the
            # limit) and its plain distance, at most the radius it came with.
            need = np.minimum(radius, np.maximum(np.sqrt(np.minimum(best_d2[who], limit ** 2)),
                                                 np.sqrt(raw[who])))
            more = dist[:, -1] <= need + group_radius
            who, radius = who[more], need[more]
            done, k = k_now, 4 * k

    @staticmethod
    def _keep_nearer(pair_query, pair_face, X, d2, best_X, best_d2, best_face):
        """Take each query's nearest of its candidate pairs where it is
        strictly nearer than its best so far (so an answer found before is
        kept to the last bit). Pairs are grouped by query, in query order."""
        if len(pair_query) == 0:
            return
        start = np.flatnonzero(np.r_[True, pair_query[1:] != pair_query[:-1]])
        low = np.minimum.reduceat(d2, start)
        owner = pair_query[start]
        # First pair of each group that reaches the group's minimum.
        group_of = np.repeat(np.arange(len(start)), np.diff(np.r_[start, len(pair_query)]))
        hit = np.flatnonzero(d2 == low[group_of])
        first = hit[np.r_[True, group_of[hit][1:] != group_of[hit][:-1]]]
        take = low < best_d2[owner]
        pick, who = first[take], owner[take]
        best_X[who] = np.column_stack([x[pick] for x in X])
        best_d2[who] = d2[pick]
        best_face[who] = pair_face[pick]

    def _test_pairs(self, P, normals, cos_min, pair_query, faces, centre_distance, best_X,
                    best_d2, best_face, raw):
        """Test the (query, triangle) pairs that could still win, in place:
        those whose bound (the centroid's distance less the triangle's
        radius) beats the query's best so far (compatible pairs) or its
        plain distance (all pairs); most pairs fail that for the price of a
        subtraction. Pairs grouped by query, in query order, as
        :meth:`_keep_nearer` takes them."""
        bound = centre_distance - self._radius[faces] - self._slack
        useful = bound < np.sqrt(raw[pair_query])
        if normals is not None:
            # The agreement summed as _candidates sums it, so a pair skipped
            # here is one it would have found incompatible too.
            agree = _dot3(self.face_normals[faces].T, normals[pair_query].T) > cos_min
            useful |= agree & (bound < np.sqrt(best_d2[pair_query]))
        pair_query, faces = pair_query[useful], faces[useful]
        if len(faces) == 0:
            return
        X, d2, raw_pairs = self._candidates(
            P[pair_query], None if normals is None else normals[pair_query], cos_min, faces)
        self._keep_nearer(pair_query, faces, X, d2, best_X, best_d2, best_face)
        if normals is not None:
            np.minimum.at(raw, pair_query, raw_pairs)

    def _search(self, P, normals, cos_min, reach, max_distance, best_X, best_d2, best_face, raw):
        """Make the candidates' answers exact, in place.

        A query's answer (or, for the plain distance, ``raw``) is proven
        when every triangle that could be nearer was a candidate: for a
        radius group ``r``, when ``distance + r <= reach``. The others test
        the group's triangles whose centroid lies within ``distance + r``
        (:meth:`_search_group`), which holds every triangle within
        ``distance``. A query with no compatible candidate searches balls
        that double until one holds a compatible triangle (then one more
        pass at its distance), the surface's far side, or ``max_distance``.
        """
        limit = np.inf if max_distance is None else float(max_distance)
        low, high = self._box
        # No triangle is farther from a query than the box's farthest corner.
        far = np.sqrt((np.maximum(np.abs(P - low), np.abs(P - high)) ** 2).sum(axis=1))
        want = np.sqrt(np.minimum(best_d2, limit ** 2))
        radius = np.maximum(want, np.sqrt(raw))
        pending = np.flatnonzero(radius + self._radius_max > reach)
        exploring = ~np.isfinite(radius)
        if normals is not None and exploring.any():
            # A query no triangle of the whole surface agrees with has
            # nothing to find: settled now, not after balls across the
            # surface (a flat target seen from behind: every query).
            hopeless = np.flatnonzero(exploring)
            hopeless = hopeless[~self._any_compatible(normals[hopeless], cos_min)]
            pending = np.setdiff1d(pending, hopeless, assume_unique=True)
            exploring[hopeless] = False
        plain = np.sqrt(raw[exploring])
        radius[exploring] = np.maximum(np.minimum(2 * np.maximum(reach[exploring], plain),
                                                  np.minimum(far[exploring], limit)), plain)
        while len(pending):
            r = radius[pending]
            for ids, group_radius, tree in self._groups:
                sel = np.flatnonzero(r + group_radius > reach[pending])
                if len(sel):
                    self._search_group(P, normals, cos_min, pending[sel], r[sel], limit, ids,
                                       group_radius, tree, best_X, best_d2, best_face, raw)
            # Settled: an answer within the searched radius, or nothing
            # compatible within the surface's reach or the limit.
            found = np.sqrt(best_d2[pending])
            again = (found > r) & (r < np.minimum(far[pending], limit))
            pending = pending[again]
            found = found[again]
            radius[pending] = np.where(np.isfinite(found), np.minimum(found, limit),
                                       np.minimum(2 * radius[pending],
                                                  np.minimum(far[pending], limit)))

    def distances(self, P):
        """Unsigned distance (q,) of each point to the surface, no normal test."""
        return self.query(P)[2]
