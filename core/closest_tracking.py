# SPDX-License-Identifier: GPL-3.0-or-later
"""Exact closest points of points that move a little between queries, on a
surface that may move a little too.

A live wrap asks the same questions again and again, after each marker
change, with everything moved by a few thousandths of an edge length
(SCAPE: half the template's vertices under 0.002 mean edges per update, 99 %
under 0.03): the closest target point of every template vertex (its
report) and of every template triangle's centroid (its fold test), and the
distance of every target vertex to the wrapped template (its coverage),
where the surface is the one that moves.

A :class:`ClosestTracker` keeps, for each point, its *neighbourhood*: every
triangle within ``radius`` of where the point was when the neighbourhood
was taken, on the surface as it was then (the snapshot), the radius being
the point's answer then plus a ``margin``. A triangle outside it is farther
than ``radius`` from that place, so now, with the point moved by ``δ`` and
the triangle's corners by at most ``s``, it is farther than
``radius - δ - s``. When the point's best inside its neighbourhood (tested
where the triangles are now) is within that, it is the exact answer: the
proof of :class:`core.closest.SurfaceQuery`, with the neighbourhood for the
nearest centroids. Triangles that moved more than half the margin since
the snapshot are few (around the marker that moved) and are searched
apart, with a small query of their own, so they do not spoil the bound of
the rest; when they are more than a few percent of the surface, the
snapshot is taken again. A point whose proof fails (it moved too far, its
compatible triangles turned away) gets a new neighbourhood, wide enough to
hold its answer now.

The answers are those of ``SurfaceQuery.query(..., exact=True)`` on the
surface where it is: distances equal to the last bit (where two triangles
are equally near, either may be named). ``tests/core/test_closest_tracking.py``
checks them against the exact query over random walks.
"""

import numpy as np

from .closest import SurfaceQuery, packed_triangles

__all__ = ["ClosestTracker"]


class ClosestTracker:
    """Exact closest points of a fixed number of moving points on a surface.

    Parameters
    ----------
    surface : core.closest.SurfaceQuery
        The surface as it is now (the first snapshot). For a surface that
        does not move, its own exact query answers the points that need a
        new neighbourhood.
    margin : float
        How far beyond its answer a point's neighbourhood reaches, in the
        surface's units: a point is answered from it until it (and the
        triangles around it) have moved about this far. Larger margins hold
        longer and cost more triangles per point.
    most : int
        A point whose neighbourhood would hold more triangles than this (a
        point far from the surface, or with no compatible triangle near)
        is not tracked: the surface's exact query answers it every time.
    renew_share : float
        A moving surface's snapshot is taken again when more than this share
        of its triangles moved more than half the margin since the last.

    Attributes
    ----------
    fresh : int
        Points the last query gave a new neighbourhood (or answered
        untracked).
    """

    def __init__(self, surface, margin, most=64, renew_share=0.02):
        if not margin > 0:
            raise ValueError(f"margin must be > 0, got {margin!r}")
        self.surface = surface
        self.margin = float(margin)
        self.most = int(most)
        self.renew_share = float(renew_share)
        self._reset(0)
        self.fresh = 0

    def _reset(self, q):
        self._P = np.zeros((q, 3))     # where each neighbourhood was taken
        self._radius = np.full(q, -np.inf)   # how far it reaches; -inf: none
        self._ptr = np.zeros(q + 1, dtype=np.int64)   # CSR rows into _faces
        self._faces = np.zeros(0, dtype=np.int64)

    def query(self, P, normals=None, max_angle=90.0, unfiltered=False, max_distance=None,
              V=None):
        """As :meth:`core.closest.SurfaceQuery.query` with ``exact=True``.

        Parameters
        ----------
        P : (q, 3) float array
            The same points as the last call (the same q, row for row),
            moved; a different q starts afresh.
        normals : (q, 3) float array, optional
        max_angle : float
        unfiltered : bool
        max_distance : float, optional
        V : (n, 3) float array, optional
            Where the surface's vertices are now (its triangles unchanged);
            None: where the snapshot has them.

        Returns
        -------
        points : (q, 3) float64 array
        faces : (q,) int64 array
        distances : (q,) float64 array
        surface_distances : (q,) float64 array
            Only with ``unfiltered``.
        """
        P = np.ascontiguousarray(P, dtype=np.float64)
        q = len(P)
        if normals is not None:
            normals = np.ascontiguousarray(normals, dtype=np.float64)
        if len(self._P) != q:
            self._reset(q)
        snap = self.surface
        slow, fast, packed = 0.0, None, None
        if V is not None:
            V = np.ascontiguousarray(V, dtype=np.float64)
            shift = np.linalg.norm(V - snap.V, axis=1)[snap.F].max(axis=1)
            moved = shift > 0.5 * self.margin
            # No neighbourhoods yet, or too many triangles moved far: a new
            # snapshot, where the surface is now.
            if moved.mean() > self.renew_share or not np.isfinite(self._radius).any():
                self.surface = snap = SurfaceQuery(V, snap.F, snap.neighbours)
                self._reset(q)
            elif shift.any():
                slow = float(shift[~moved].max()) if (~moved).any() else 0.0
                fast = np.flatnonzero(moved)
                packed = packed_triangles(V, snap.F)
        # From here V is None where the snapshot is where the surface is.
        V = None if packed is None else V
        found = _Answers(P, normals, np.cos(np.radians(max_angle)), max_distance, snap, packed)
        self._from_neighbourhoods(found)
        if fast is not None and len(fast):
            found.fast(V, fast, max_angle)
        # No triangle outside a neighbourhood is nearer than its radius less
        # the way the point and the (slow) triangles moved since: an answer
        # inside that is exact, and "none within the limit" too when the
        # limit is inside it.
        proven = found.need() + snap._slack <= self._radius - np.linalg.norm(P - self._P, axis=1) \
            - slow
        fresh = np.flatnonzero(~proven)
        self.fresh = len(fresh)
        if len(fresh):
            self._answer_fresh(found, fresh, slow, V, max_angle)
        ok = found.face >= 0
        distances = np.where(ok, np.sqrt(np.where(ok, found.d2, 0.0)), np.inf)
        out = (np.where(ok[:, None], found.X, P), found.face, distances)
        return out + (np.sqrt(found.raw),) if unfiltered else out

    def _from_neighbourhoods(self, found):
        """Test every point's neighbourhood where its triangles are now."""
        counts = np.diff(self._ptr)
        rows = np.repeat(np.arange(len(counts)), counts)
        found.test(rows, self._faces)

    def _answer_fresh(self, found, fresh, slow, V, max_angle):
        """Answer the points ``fresh`` (r,) exactly and give them new
        neighbourhoods.

        What a point has found so far is a real distance, so its answer is
        no farther; every triangle that could be nearer lies within that
        plus the slow triangles' shift on the snapshot (the fast ones were
        searched), so a neighbourhood that wide holds it. A point with
        nothing found yet takes the surface's first guess as that bound.
        """
        snap = self.surface
        blind = fresh[~np.isfinite(found.need()[fresh])]
        if len(blind) and V is None:
            normals = None if found.N is None else found.N[blind]
            found.take(blind, snap.query(found.P[blind], normals, max_angle, unfiltered=True,
                                         max_distance=found.max_distance, exact=False))
        rows, faces, radius, tracked = self._neighbourhoods(found.P[fresh],
                                                            found.need()[fresh] + slow)
        found.test(fresh[rows], faces)
        lost = fresh[~tracked]
        if len(lost):
            # Too far from everything to track: the surface where it is now.
            now = snap if V is None else SurfaceQuery(V, snap.F, snap.neighbours)
            got = now.query(found.P[lost], None if found.N is None else found.N[lost], max_angle,
                            unfiltered=True, max_distance=found.max_distance, exact=True)
            found.X[lost], found.face[lost] = got[0], got[1]
            found.d2[lost], found.raw[lost] = got[2] ** 2, got[3] ** 2
        self._splice(fresh, rows, faces, radius, found.P[fresh])

    def _neighbourhoods(self, P, reach):
        """Every snapshot triangle within ``reach`` (r,) plus the margin of
        each point ``P`` (r, 3): CSR-ordered pairs ``rows``, ``faces``, the
        radius of each (r,) and whether it is tracked (r,) bool (finite and
        at most ``most`` triangles)."""
        snap = self.surface
        radius = reach + self.margin
        # A neighbourhood wider than this many circumradii holds more than
        # ``most`` triangles anyway: not looked for.
        widest = np.sqrt(self.most) * float(np.median(snap._radius))
        finite = np.flatnonzero(radius <= widest)
        over = np.zeros(len(P), dtype=bool)
        pair_row, pair_face = [], []
        for ids, group_radius, tree in snap._groups:
            # Every triangle within the radius has its centroid within the
            # radius plus its own circumradius: bounded k-nearest queries,
            # in bands of radii within a factor of two (one bound a call),
            # k growing fourfold for the points that fill k, up to four
            # times ``most`` (centroids in reach, not all of whose triangles are).
            who = finite
            bound = radius + group_radius + snap._slack
            k = min(16, tree.n)
            while len(who):
                band = np.floor(np.log2(np.maximum(bound[who], 1e-300))).astype(np.int64)
                dist = np.empty((len(who), k))
                near = np.empty((len(who), k), dtype=np.int64)
                for b in np.unique(band):
                    sel = np.flatnonzero(band == b)
                    d, i = tree.query(P[who[sel]], k=k,
                                      distance_upper_bound=float(bound[who[sel]].max()))
                    dist[sel], near[sel] = d.reshape(len(sel), k), i.reshape(len(sel), k)
                inside = dist <= bound[who, None]
                full = inside[:, -1] & (k < tree.n)
                if k >= 4 * self.most or k == tree.n:
                    over[who[full]] = True
                    full[:] = False
                done = ~full
                rows, column = np.nonzero(inside[done])
                pair_row.append(who[done][rows])
                pair_face.append(ids[near[done][rows, column]])
                who, k = who[full], min(4 * k, 4 * self.most, tree.n)
        pair_row, pair_face = np.concatenate(pair_row or [[]]).astype(np.int64), \
            np.concatenate(pair_face or [[]]).astype(np.int64)
        if len(pair_row):
            _, _, pair_raw = snap._candidates(P[pair_row], None, 0.0, pair_face)
            keep = pair_raw <= (radius[pair_row] + snap._slack) ** 2
            order = np.argsort(pair_row[keep], kind="stable")
            pair_row, pair_face = pair_row[keep][order], pair_face[keep][order]
        else:
            pair_row = pair_face = np.zeros(0, dtype=np.int64)
        counts = np.bincount(pair_row, minlength=len(P))
        tracked = (radius <= widest) & ~over & (counts <= self.most)
        keep = tracked[pair_row]
        return pair_row[keep], pair_face[keep], np.where(tracked, radius, -np.inf), tracked

    def _splice(self, fresh, rows, faces, radius, P):
        """Put the new neighbourhoods of ``fresh`` in the CSR."""
        counts = np.diff(self._ptr)
        old_rows = np.repeat(np.arange(len(counts)), counts)
        kept = np.ones(len(counts), dtype=bool)
        kept[fresh] = False
        kept = kept[old_rows]
        all_rows = np.concatenate([old_rows[kept], fresh[rows]])
        order = np.argsort(all_rows, kind="stable")
        self._faces = np.concatenate([self._faces[kept], faces])[order]
        counts[fresh] = np.bincount(rows, minlength=len(fresh))
        self._ptr = np.concatenate([[0], np.cumsum(counts)])
        self._P[fresh] = P
        self._radius[fresh] = radius


class _Answers:
    """One query's points and the best answers found for them so far,
    improved in place."""

    def __init__(self, P, normals, cos_min, max_distance, snap, packed):
        q = len(P)
        self.P, self.N, self.cos_min = P, normals, cos_min
        self.max_distance = max_distance
        self.limit = np.inf if max_distance is None else float(max_distance)
        self.snap, self.packed = snap, packed
        self.X = P.copy()
        self.face = np.full(q, -1, dtype=np.int64)
        self.d2 = np.full(q, np.inf)    # best compatible, within the limit
        self.raw = np.full(q, np.inf)   # best of all, no normal test

    def test(self, rows, faces):
        """Test the pairs (rows, faces), grouped by row in row order."""
        if len(rows) == 0:
            return
        X, d2, raw = self.snap._candidates(self.P[rows], None if self.N is None else self.N[rows],
                                           self.cos_min, faces, self.packed)
        if self.N is None:
            d2 = raw
        d2 = np.where(d2 <= self.limit ** 2, d2, np.inf)
        self.snap._keep_nearer(rows, faces, X, d2, self.X, self.d2, self.face)
        start = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
        owner = rows[start]
        self.raw[owner] = np.minimum(self.raw[owner], np.minimum.reduceat(raw, start))

    def fast(self, V, fast, max_angle):
        """Search the triangles ``fast`` (f,) where they are now (``V``) for
        the points they could bring an answer nearer to."""
        F = self.snap.F[fast]
        sub = SurfaceQuery(V, F, self.snap.neighbours)
        # A triangle's circumball bounds it: no point of the fast triangles
        # is nearer than the nearest centroid less the largest radius.
        d, _ = sub._centroid_tree.query(self.P)
        who = np.flatnonzero(d - sub._radius_max - sub._slack < self.need())
        if not len(who):
            return
        self.take(who, sub.query(self.P[who], None if self.N is None else self.N[who], max_angle,
                                 unfiltered=True, max_distance=self.max_distance, exact=True),
                  fast)

    def take(self, rows, got, faces=None):
        """Take a query's answers ``got`` (points, faces, distances, plain
        distances) for ``rows`` where nearer; ``faces`` (f,) renumbers its
        triangles (a query of a part of the surface)."""
        better = got[2] ** 2 < self.d2[rows]
        who = rows[better]
        face = got[1][better]
        self.X[who], self.d2[who] = got[0][better], got[2][better] ** 2
        self.face[who] = face if faces is None else faces[face]
        self.raw[rows] = np.minimum(self.raw[rows], got[3] ** 2)

    def need(self):
        """How far each point's answer may lie (q,): its best compatible
        (or the limit, when that is nearer or none is found) and its best
        of all, whichever is farther."""
        return np.maximum(np.minimum(np.sqrt(self.d2), self.limit), np.sqrt(self.raw))
