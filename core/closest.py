# SPDX-License-Identifier: GPL-3.0-or-later
"""Closest points on a triangle surface, exact and vectorised.

The correspondence step (:mod:`core.correspond`) pulls every template vertex towards
the closest *valid* point of the target surface, where valid means the
surface normal there is within a given angle of the query's own normal.
Points on triangles fit better than the target's vertices alone: with
vertices only, a template denser than the target snaps into clusters.

A :class:`SurfaceQuery` is built once per target and answers any number of
queries, exactly: every answer is the one brute force over every triangle
gives (tests check it on made meshes of mixed sizes, slivers and big faces,
and on SCAPE, where a candidate search over the nearest centroids and the
nearest vertex's ring missed on 0.15% of queries, by up to 1.9 times the
distance). Two structures prove the answers:

* a uniform grid of cells half a median edge wide, each listing every
  triangle that comes within ``margin`` (0.3 of a cell) of it. Testing the
  triangles of a query's own cell gives an answer; when that answer is
  nearer than the margin it is proven, since every triangle nearer than the
  margin is listed. Queries of a fit nearing the surface are mostly settled
  there, with about ten triangle tests each;
* a tree of the triangles' boxes (Morton order, 8 triangles a leaf, 4
  children a node) for the rest: every triangle whose box is nearer than the
  answer so far is tested.

With normals, the bound also covers the nearest point without the normal
test, and a compatible point is looked for within ``max_distance`` or
``reach`` beyond the nearest point (a query whose nearby surface all faces
away would otherwise search the whole mesh; without limits it does, in
doubling balls).

Each test is Ericson's closest point on a triangle (*Real-Time Collision
Detection*, §5.1.5) on one contiguous array per coordinate: the triangles'
corners, edges and normals are stored as rows and gathered in one
``np.take``.

Length: the grid, the box tree and the exact test are one query's three
steps, each proving what the one before could not; apart, each would need
the others' arrays (the packed triangles, the bounds) passed in.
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
    """Exact closest-point queries against one triangle mesh.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    neighbours : None
        Not used (see the module notes).
    scale : float, optional
        How far from the surface most queries will be, about: the grid's
        cells are at least half this wide (and half a median edge), so that
        queries of a sparser mesh onto a denser one are settled in their
        cell too. Any value gives the same answers.

    Attributes
    ----------
    face_normals : (m, 3) float64 array
        Unit normals of the triangles (zero on degenerate ones).
    """

    def __init__(self, V, F, neighbours=None, scale=None):
        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        m = len(self.F)
        if m == 0:
            raise ValueError("cannot query a surface with no triangles")
        self.face_normals = face_normals(self.V, self.F)
        # Per triangle, its corners, edges AB and AC and unit normal, one row
        # per coordinate (18, m): one gather brings everything a candidate
        # test reads, each coordinate contiguous.
        corners = self.V[self.F]
        self._packed = np.ascontiguousarray(np.concatenate(
            [corners[:, 0], corners[:, 1], corners[:, 2], corners[:, 1] - corners[:, 0],
             corners[:, 2] - corners[:, 0], self.face_normals], axis=1).T)
        lo, hi = corners.min(axis=1), corners.max(axis=1)
        self._grid = _CellLists(lo, hi, corners, self.face_normals, scale)
        # Bounding spheres: a cheap lower bound that spares most exact tests.
        self._centres = np.ascontiguousarray(corners.mean(axis=1))
        self._radius = np.linalg.norm(corners - self._centres[:, None], axis=2).max(axis=1)
        self._centroid_tree = cKDTree(self._centres)
        # Rounding in a distance could make it look a hair shorter than its
        # bound: bounds keep this margin (a few ulps of the mesh's size),
        # which can only cost a test, never an answer.
        self._margin = 1e-12 * max(float(np.ptp(self.V, axis=0).max()), 1e-300)
        self._boxes = _BoxTree(lo, hi, corners.mean(axis=1))
        # Every point of the surface is within this (its box's diagonal) of
        # any other.
        self._extent = float(np.linalg.norm(hi.max(axis=0) - lo.min(axis=0)))

    def _candidates(self, P, normals, cos_min, faces):
        """Closest points and squared distances of flat (query, triangle)
        pairs: the queries ``P`` (k, 3) already repeated, one per triangle of
        ``faces`` (k,). Returns the points' coordinates (3 arrays), squared
        distances (inf where the normals disagree) and squared distances
        without the normal test."""
        cols = np.take(self._packed, faces, axis=1)
        p = [P[:, a] for a in range(3)]
        X, raw = _closest_on_triangles(p, cols[0:3], cols[3:6], cols[6:9], cols[9:12],
                                       cols[12:15])
        d2 = raw
        if normals is not None:
            d2 = np.where(_dot3(cols[15:18], [normals[:, a] for a in range(3)]) > cos_min,
                          raw, np.inf)
        return X, d2, raw

    def query(self, P, normals=None, max_angle=90.0, unfiltered=False, max_distance=None,
              reach=None):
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
        max_distance : float or (q,) float array, optional
            Compatible points farther than this are not looked for: a query
            with none nearer gets none (face -1). Answers within it are exact
            all the same.
        reach : float, optional
            Likewise for compatible points more than ``reach`` farther than the
            nearest point of the surface, compatible or not. It bounds the
            search of a query whose nearby surface all faces the other way.

        Returns
        -------
        points : (q, 3) float64 array
            Closest compatible point (the query itself where there is none).
        faces : (q,) int64 array
            Its triangle, -1 where none is compatible.
        distances : (q,) float64 array
            Distance to it, ``inf`` where there is none.
        surface_distances : (q,) float64 array
            Only with ``unfiltered``: the distance to the surface, no normal
            test.
        """
        P = np.ascontiguousarray(P, dtype=np.float64)
        q = len(P)
        if normals is not None:
            normals = np.ascontiguousarray(normals, dtype=np.float64)
        filtered = normals is not None
        cos_min = np.cos(np.radians(max_angle))
        limit2 = np.broadcast_to(np.inf if max_distance is None else
                                 np.square(np.asarray(max_distance, dtype=np.float64)), (q,))
        best_X = P.copy()
        best_d2 = np.full(q, np.inf)
        best_face = np.full(q, -1, dtype=np.int64)
        raw_d2 = np.full(q, np.inf) if filtered else best_d2

        def need2(rows):
            """Squared distance within which a triangle could still change the
            answer of each query in ``rows``: the compatible answer so far (or
            the limits, while there is none), and the plain distance so far."""
            wanted = np.minimum(best_d2[rows], limit2[rows])
            if filtered:
                if reach is not None:
                    wanted = np.minimum(wanted, np.square(np.sqrt(raw_d2[rows]) + reach))
                wanted = np.maximum(wanted, raw_d2[rows])
            return wanted

        def test(rows, faces):
            """Exact tests of (query, triangle) pairs, grouped by query (rows
            in runs); keep the nearest."""
            if not len(rows):
                return
            X, d2, raw = self._candidates(P[rows], None if normals is None else normals[rows],
                                          cos_min, faces)
            starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
            who = rows[starts]
            low = np.minimum.reduceat(d2, starts)
            # The first pair of each run that reaches its minimum.
            hit = np.flatnonzero(d2 == np.repeat(low, np.diff(np.r_[starts, len(rows)])))
            at = hit[np.r_[True, rows[hit[1:]] != rows[hit[:-1]]]]
            better = d2[at] < best_d2[who]
            win, at = who[better], at[better]
            best_d2[win] = d2[at]
            best_face[win] = faces[at]
            best_X[win] = np.column_stack([x[at] for x in X])
            if filtered:
                raw_d2[who] = np.minimum(raw_d2[who], np.minimum.reduceat(raw, starts))

        def sift(rows, faces):
            """:func:`test` on pairs grouped by query, sparing the costly test
            where it cannot win: first each query's triangle with the nearest
            centroid, then only those whose bounding sphere comes nearer than
            the bound that gave."""
            if not len(rows):
                return
            gap = P[rows] - self._centres[faces]
            centre = np.sqrt(np.einsum("ij,ij->i", gap, gap))
            starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
            low = np.repeat(np.minimum.reduceat(centre, starts), np.diff(np.r_[starts, len(rows)]))
            hit = np.flatnonzero(centre == low)
            first = hit[np.r_[True, rows[hit[1:]] != rows[hit[:-1]]]]
            test(rows[first], faces[first])
            lower = np.maximum(centre - self._radius[faces] - self._margin, 0.0)
            later = lower * lower < need2(rows)
            later[first] = False
            test(rows[later], faces[later])

        # 1. Every triangle listed in the query's cell. The list holds every
        # triangle whose box comes within the grid's margin of the cell, so
        # it holds the answer whenever the answer is nearer than the margin.
        sift(*self._grid.pairs(P))
        # Queries far from the surface (an empty cell) get a first answer from
        # the nearest centroids, which bounds their search below.
        far = np.flatnonzero(~np.isfinite(raw_d2))
        if len(far):
            _, near = self._centroid_tree.query(P[far], k=min(2, len(self.F)))
            near = near.reshape(len(far), -1)
            test(np.repeat(far, near.shape[1]), near.ravel())
        # 2. The rest (answer farther than the margin, or none yet): every
        # triangle whose box is nearer than the bound, from the box tree. A
        # query with no compatible answer yet and no limit searches a ball
        # doubling from twice its plain distance until one is found in it
        # (then it is the nearest) or the ball holds the whole surface.
        rest = np.flatnonzero(need2(np.arange(q)) > self._grid.margin ** 2)
        radius2 = np.where(np.isfinite(need2(rest)), np.inf,
                           np.maximum(4.0 * raw_d2[rest], self._grid.margin ** 2))
        while len(rest):
            bound2 = np.minimum(need2(rest), radius2)
            rows, faces = self._boxes.within(P[rest], bound2)
            sift(rest[rows], faces)
            unresolved = need2(rest) > bound2
            whole = bound2 >= np.square(np.sqrt(raw_d2[rest]) + self._extent)
            rest, radius2 = rest[unresolved & ~whole], 4.0 * radius2[unresolved & ~whole]

        if filtered and reach is not None:
            limit2 = np.minimum(limit2, np.square(np.sqrt(raw_d2) + reach))  # the true reach
        ok = np.isfinite(best_d2) & (best_d2 <= limit2)
        points = np.where(ok[:, None], best_X, P)
        faces = np.where(ok, best_face, -1)
        distances = np.where(ok, np.sqrt(np.where(ok, best_d2, 0.0)), np.inf)
        if not unfiltered:
            return points, faces, distances
        return points, faces, distances, np.sqrt(raw_d2)

    def distances(self, P):
        """Unsigned distance (q,) of each point to the surface, no normal test."""
        return self.query(P)[2]


class _CellLists:
    """A uniform grid whose every cell lists the triangles that come within
    ``margin`` of it.

    A point's own cell then lists every triangle nearer to it than the
    margin. Cells are half a median edge wide with 0.3 of that as margin: a
    cell lists about ten triangles, and most queries of a fit nearing the
    surface are answered from their cell.

    A triangle is listed in the cells its box, widened by the margin, meets,
    less those too far off its plane; one wider than ``big`` cells is
    listed from points of a barycentric grid on it instead, each listing the
    cells within the margin plus its grid's cover (``2 L / (3 s)``, see
    :func:`_grid_points`), so a big or slanted triangle is not listed in
    every cell of its box.
    """

    def __init__(self, lo, hi, corners, normals, scale=None, cell=0.5, margin=0.5, big=64):
        edges = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)
        size = cell * max(float(np.median(edges)), 0.0 if scale is None else float(scale))
        extent = float(np.max(hi.max(axis=0) - lo.min(axis=0)))
        # Keys must fit one int64: at most 2^20 cells along an axis.
        size = max(size, extent / (1 << 20), 1e-300)
        self.size, self.margin = size, margin * size
        self.origin = lo.min(axis=0) - 2 * size
        self.shape = np.floor((hi.max(axis=0) + 2 * size - self.origin) / size).astype(np.int64) + 1
        first = self._cell(lo - self.margin)
        span = self._cell(hi + self.margin) - first + 1
        count = span.prod(axis=1)
        small = np.flatnonzero(count <= big)
        face, cell = _boxes_cells(first[small], span[small], small)
        # Off-plane cells: the centre farther from the plane than the margin
        # and half the cell's diagonal.
        centre = self.origin + (cell + 0.5) * size
        off_plane = np.abs(np.einsum("ij,ij->i", centre - corners[face, 0], normals[face]))
        near = off_plane <= self.margin + 0.5 * np.sqrt(3.0) * size
        keys, faces = [self._key(cell[near])], [face[near]]
        large = np.flatnonzero(count > big)
        if len(large):
            face, cell = self._plane_cells(large, first[large], span[large], corners[large],
                                           _plane_normals(corners[large], normals[large]))
            keys.append(self._key(cell))
            faces.append(face)
        keys, faces = np.concatenate(keys), np.concatenate(faces)
        # Each (cell, triangle) comes once (a box's cells, a column's
        # cells along the plane): grouping by cell is one sort.
        order = np.argsort(keys)
        keys, self.faces = keys[order], faces[order]
        starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        self.keys = keys[starts]
        self.ptr = np.r_[starts, len(keys)].astype(np.int64)

    def _plane_cells(self, which, first, span, corners, normals):
        """(triangle, cell) rows of big triangles: per column of cells along
        the axis their normal is closest to, only the cells within the
        margin of the plane over that column."""
        axis = np.argmax(np.abs(normals), axis=1)
        across = np.stack([(axis + 1) % 3, (axis + 2) % 3], axis=1)
        pick = np.arange(len(which))[:, None]
        owner, column = _boxes_cells(np.column_stack([first[pick, across], np.zeros((len(which), 1), np.int64)]),
                                     np.column_stack([span[pick, across], np.ones((len(which), 1), np.int64)]),
                                     np.arange(len(which)))
        b, c = across[owner, 0], across[owner, 1]
        a = axis[owner]
        rows = np.arange(len(owner))
        n, A = normals[owner], corners[owner, 0]
        na, nb, nc = n[rows, a], n[rows, b], n[rows, c]
        # The plane's height along the axis over the column's four corners,
        # widened by the margin (square to the plane, so 1/|n_a| along it).
        lo_b = self.origin[b] + column[:, 0] * self.size
        lo_c = self.origin[c] + column[:, 1] * self.size
        height = np.stack([A[rows, a] - (nb * (x - A[rows, b]) + nc * (y - A[rows, c])) / na
                           for x in (lo_b, lo_b + self.size) for y in (lo_c, lo_c + self.size)],
                          axis=1)
        widen = self.margin / np.abs(n[rows, a])
        low = np.floor((height.min(axis=1) - widen - self.origin[a]) / self.size).astype(np.int64)
        high = np.floor((height.max(axis=1) + widen - self.origin[a]) / self.size).astype(np.int64)
        low = np.maximum(low, first[owner, a])
        high = np.minimum(high, first[owner, a] + span[owner, a] - 1)
        count = np.maximum(high - low + 1, 0)
        at = np.repeat(rows, count)
        level = low[at] + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        cell = np.zeros((len(at), 3), dtype=np.int64)
        cell[np.arange(len(at)), a[at]] = level
        cell[np.arange(len(at)), b[at]] = column[at, 0]
        cell[np.arange(len(at)), c[at]] = column[at, 1]
        return which[owner[at]], cell

    def _cell(self, X):
        return np.floor((X - self.origin) / self.size).astype(np.int64)

    def _key(self, cell):
        return (cell[:, 0] * self.shape[1] + cell[:, 1]) * self.shape[2] + cell[:, 2]

    def pairs(self, P):
        """(query, triangle) pairs of every triangle in each query's cell,
        grouped by query in query order."""
        cell = self._cell(P)
        inside = np.all((cell >= 0) & (cell < self.shape), axis=1)
        key = self._key(np.where(inside[:, None], cell, 0))
        where = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        rows = np.flatnonzero(inside & (self.keys[where] == key))
        start, stop = self.ptr[where[rows]], self.ptr[where[rows] + 1]
        counts = stop - start
        at = np.repeat(start - (np.cumsum(counts) - counts), counts) + np.arange(counts.sum())
        return np.repeat(rows, counts), self.faces[at]


def _plane_normals(corners, normals):
    """Unit normals of planes holding each triangle: its own, or for a
    degenerate one (a segment, a point) one square to its longest edge."""
    flat = ~(np.linalg.norm(normals, axis=1) > 0.5)
    if not flat.any():
        return normals
    out = normals.copy()
    c = corners[flat]
    edges = np.stack([c[:, 1] - c[:, 0], c[:, 2] - c[:, 1], c[:, 0] - c[:, 2]], axis=1)
    d = edges[np.arange(len(c)), np.argmax(np.linalg.norm(edges, axis=2), axis=1)]
    # Across d: crossed with the axis it leans on least.
    axis = np.eye(3)[np.argmin(np.abs(d), axis=1)]
    across = np.cross(d, axis)
    length = np.linalg.norm(across, axis=1, keepdims=True)
    out[flat] = np.where(length > 0, across / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])
    return out


def _boxes_cells(first, span, owner):
    """Every cell of boxes of cells (``first`` corner, ``span`` cells per
    axis, (k, 3) each) with the box's ``owner``: (owner, cell) rows."""
    count = span.prod(axis=1)
    box = np.repeat(np.arange(len(first)), count)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    sy, sz = span[box, 1], span[box, 2]
    cell = first[box] + np.column_stack([local // (sy * sz), (local // sz) % sy, local % sz])
    return owner[box], cell


def _grid_points(corners, steps):
    """Points ``A + (i AB + j AC) / s``, ``i + j <= s``, of each triangle.

    Every point of a triangle is within ``2 L / (3 s)`` of one of them (L its
    longest edge): a point of a grid cell, a copy of the triangle shrunk s
    times, ``αA' + βB' + γC'`` with α the largest weight, is within
    ``(β + γ) L / s`` of ``A'``.

    Returns
    -------
    points : (p, 3) float64 array
    owner : (p,) int64 array
        Index into ``corners`` of each point's triangle.
    """
    points, owner = [], []
    for s in np.unique(steps):
        which = np.flatnonzero(steps == s)
        i, j = (g.ravel() for g in np.meshgrid(np.arange(s + 1), np.arange(s + 1), indexing="ij"))
        keep = i + j <= s
        u, v = i[keep] / s, j[keep] / s
        A = corners[which, 0]
        AB, AC = corners[which, 1] - A, corners[which, 2] - A
        points.append((A[:, None] + AB[:, None] * u[None, :, None]
                       + AC[:, None] * v[None, :, None]).reshape(-1, 3))
        owner.append(np.repeat(which, len(u)))
    return np.concatenate(points), np.concatenate(owner)


class _BoxTree:
    """Axis-aligned boxes of triangles in a tree, for "which triangles could
    be nearer than d to this point" over many points at once.

    Triangles are ordered by halving their set again and again at the
    median of their centroids along its longest side, and taken ``leaf`` at a
    time; each node's box holds its ``fan`` children's. A query walks down
    level by level, all queries together, keeping only the nodes whose box
    is nearer than its bound.
    """

    def __init__(self, lo, hi, centroids, leaf=8, fan=4):
        m = len(lo)
        self.leaf, self.fan = leaf, fan
        order = _median_order(centroids, leaf)
        real = order < m
        # Padding (order >= m) has empty boxes (+inf lower corner): never near.
        self.faces = np.where(real, order, -1)
        self.tri_lo = np.where(real[:, None], lo[np.minimum(order, m - 1)], np.inf)
        self.tri_hi = np.where(real[:, None], hi[np.minimum(order, m - 1)], -np.inf)
        levels_lo = [self.tri_lo.reshape(-1, leaf, 3).min(axis=1)]
        levels_hi = [self.tri_hi.reshape(-1, leaf, 3).max(axis=1)]
        while len(levels_lo[-1]) > 1:
            pad = -len(levels_lo[-1]) % fan
            below_lo = np.vstack([levels_lo[-1], np.full((pad, 3), np.inf)])
            below_hi = np.vstack([levels_hi[-1], np.full((pad, 3), -np.inf)])
            levels_lo[-1], levels_hi[-1] = below_lo, below_hi
            levels_lo.append(below_lo.reshape(-1, fan, 3).min(axis=1))
            levels_hi.append(below_hi.reshape(-1, fan, 3).max(axis=1))
        self.lo, self.hi = levels_lo[::-1], levels_hi[::-1]  # root first

    @staticmethod
    def _gap2(P, lo, hi):
        """Squared distance from each point to its box, (k,)."""
        gap = np.maximum(np.maximum(lo - P, P - hi), 0.0)
        return np.einsum("ij,ij->i", gap, gap)

    def within(self, P, bound2):
        """Pairs (query, triangle) whose triangle's box is nearer to the query
        than ``sqrt(bound2[query])``.

        Parameters
        ----------
        P : (q, 3) float array
        bound2 : (q,) float array
            Squared bounds (inf: every triangle).

        Returns
        -------
        query, face : (p,) int64 arrays
        """
        query = np.flatnonzero(bound2 > 0)
        node = np.zeros(len(query), dtype=np.int64)
        keep = self._gap2(P[query], self.lo[0][node], self.hi[0][node]) < bound2[query]
        query, node = query[keep], node[keep]
        for lo, hi in zip(self.lo[1:], self.hi[1:]):
            query = np.repeat(query, self.fan)
            node = (node[:, None] * self.fan + np.arange(self.fan)).ravel()
            keep = self._gap2(P[query], lo[node], hi[node]) < bound2[query]
            query, node = query[keep], node[keep]
        query = np.repeat(query, self.leaf)
        slot = (node[:, None] * self.leaf + np.arange(self.leaf)).ravel()
        keep = self._gap2(P[query], self.tri_lo[slot], self.tri_hi[slot]) < bound2[query]
        return query[keep], self.faces[slot[keep]]


def _median_order(points, leaf):
    """An order of ``points`` (m, 3) in which every block of ``leaf``, and of
    ``2 leaf``, ``4 leaf``... from the start is one half of the block above,
    cut at the median along its longest side: compact boxes all the way up.

    Returns
    -------
    (leaf 2^L,) int64 array
        Indices of the points, padded with indices >= m to a power of two
        times ``leaf``.
    """
    m = len(points)
    levels = int(np.ceil(np.log2(max(m / leaf, 1.0))))
    total = leaf << levels
    P = np.vstack([points, np.full((total - m, 3), np.nan)])
    order = np.arange(total)
    size = total
    while size > leaf:
        segment = np.arange(total) // size
        Q = P[order]
        real = ~np.isnan(Q[:, 0])
        starts = np.arange(0, total, size)
        low = np.minimum.reduceat(np.where(real[:, None], Q, np.inf), starts)
        high = np.maximum.reduceat(np.where(real[:, None], Q, -np.inf), starts)
        span = np.nan_to_num(high - low, nan=0.0, neginf=0.0, posinf=0.0)
        axis = np.argmax(span, axis=1)
        # One sort key: the segment, plus the coordinate along its longest
        # side scaled into [0, 0.5] (padding at 0.75, last).
        side = np.arange(len(starts))
        scale = np.where(span[side, axis] > 0, 0.5 / np.where(span[side, axis] > 0,
                                                             span[side, axis], 1.0), 0.0)
        along = (Q[np.arange(total), axis[segment]] - low[segment, axis[segment]]) * scale[segment]
        order = order[np.argsort(segment + np.where(real, along, 0.75))]
        size //= 2
    return order
