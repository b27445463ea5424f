# SPDX-License-Identifier: GPL-3.0-or-later
"""Vertices from target edge vectors: the paper's eq. 3.

Given target edges ``Ê_k`` for every triangle, find vertices ``x`` with
``min sum_k sum_{i=2,3} ||(x_{k,i} - x_{k,1}) - Ê_{k,i}||²``. With ``D`` the
(2m, n) edge-difference operator this is ``DᵀD x = Dᵀ e``. ``DᵀD`` depends
on the triangles only and is singular by one translation per connected
component, so one vertex per component is pinned, the rest factored once
and reused for any number of right-hand sides. The pinned solution is then
shifted per component so its centroid (or its anchor vertex) sits where a
reference shape puts it: the shift is exact, since the solutions differ only
by that translation.

Triangles may be weighted (``face_weights``); a weight of zero leaves a
triangle's edges out, which is what thin template triangles need (no
matrix maps their edges onto a model's: :mod:`core.deformation`). A vertex
left in no weighted triangle is copied from the reference, as a loose one.
"""

import hashlib
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp

from .deformation import thin_triangles
from .mesh import vertex_components, used_vertices
from .solve import factorize

__all__ = ["edge_operator", "deformed_edges", "Reconstructor", "reconstructor_for", "clear_cache",
           "edge_weights", "reconstruct"]


def edge_operator(F, n_vertices):
    """The sparse operator taking vertices to stacked triangle edges.

    Parameters
    ----------
    F : (m, 3) int array
    n_vertices : int

    Returns
    -------
    D : (2m, n) scipy csr_matrix
        Row ``2k`` gives ``x[F[k,1]] - x[F[k,0]]``, row ``2k+1`` gives
        ``x[F[k,2]] - x[F[k,0]]``.
    """
    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    rows = np.repeat(np.arange(2 * m), 2)
    cols = np.stack([F[:, [1, 0]], F[:, [2, 0]]], axis=1).reshape(-1)
    vals = np.tile([1.0, -1.0], 2 * m)
    return sp.csr_matrix((vals, (rows, cols)), shape=(2 * m, n_vertices))


def deformed_edges(Q, E):
    """Target edges ``Q @ E``, laid out in memory as the reconstruction reads them.

    The same numbers as ``Q @ E``, as a view whose memory is (..., m, 2, 3)
    (each edge's three coordinates together), which :meth:`Reconstructor.solve`
    reads in place for one shape; ``Q @ E`` itself would be copied into that
    layout on every solve. The product costs the same either way.

    Parameters
    ----------
    Q : (..., m, 3, 3) float array
        Per-triangle matrices.
    E : (..., m, 3, 2) float array
        Edge matrices (:func:`core.deformation.edge_matrices`).

    Returns
    -------
    (..., m, 3, 2) float64 array
    """
    Q = np.asarray(Q, dtype=np.float64)
    E = np.asarray(E, dtype=np.float64)
    rows = np.empty(np.broadcast_shapes(Q.shape[:-2], E.shape[:-2]) + (2, 3))
    np.matmul(Q, E, out=rows.swapaxes(-1, -2))
    return rows.swapaxes(-1, -2)


class Reconstructor:
    """Prefactored least-squares reconstruction for one topology.

    Parameters
    ----------
    F : (m, 3) int array
    n_vertices : int
        Vertex count, which may include loose vertices (in no triangle).
    backend : str, optional
        Solver back-end, see :mod:`core.solve`.
    face_weights : (m,) float array, optional
        Weight (>= 0) of each triangle's two edge equations; 1 by default, 0
        leaves a triangle out (see :func:`edge_weights`).

    Attributes
    ----------
    component : (n,) int array
        Connected component of every vertex (-1 for loose vertices).
    anchors : (c,) int array
        The pinned vertex of each component (its lowest index).
    """

    def __init__(self, F, n_vertices, backend=None, face_weights=None):
        F = np.asarray(F, dtype=np.int64)
        self.F = F
        self.n = int(n_vertices)
        m = len(F)
        w = np.ones(m) if face_weights is None else np.asarray(face_weights, dtype=np.float64)
        if w.shape != (m,) or not np.all(np.isfinite(w) & (w >= 0)):
            raise ValueError(f"face weights must be {m} finite numbers of 0 or more")
        self.face_weights = w
        self.D = edge_operator(F, self.n)
        # Components and loose vertices of the weighted triangles: a vertex
        # only in left-out triangles is loose.
        weighted = F[w > 0]
        used = used_vertices(weighted, self.n)
        _, labels = vertex_components(weighted, self.n)
        # Renumber components of used vertices 0..c-1; loose vertices get -1.
        uniq, first = np.unique(labels[used], return_index=True)
        remap = np.full(labels.max() + 1, -1)
        remap[uniq] = np.arange(len(uniq))
        self.component = np.where(used, remap[labels], -1)
        self.anchors = np.flatnonzero(used)[first]
        self.n_components = len(uniq)
        pinned = ~used
        pinned[self.anchors] = True
        self.free = np.flatnonzero(~pinned)
        self.used = used
        # Pinned vertices (anchors, loose vertices) keep their rows with a unit
        # diagonal and zero right-hand side instead of being cut out: the system
        # stays n x n, so its solution is the whole mesh with no gather/scatter.
        keep = (~pinned).astype(np.float64)
        DtD = (self.D.T @ sp.diags(np.repeat(w, 2)) @ self.D).tocsc()
        self.L = (sp.diags(keep) @ DtD @ sp.diags(keep) + sp.diags(pinned.astype(np.float64))).tocsc()
        self.factor = factorize(self.L, backend)
        self._rhs_operator = self._rhs_operator_for(keep, w)
        counts = np.bincount(self.component[used], minlength=self.n_components)
        # (c, n) averaging matrix: row j takes the mean of component j's vertices.
        self._mean = sp.csr_matrix(
            (1.0 / counts[self.component[used]], (self.component[used], np.flatnonzero(used))),
            shape=(self.n_components, self.n))
        # Placing each piece is folded into the right-hand side, so one solve
        # gives the final vertices. Moving piece j by δ_j changes the system's
        # right-hand side by S[:, j] δ_j (the anchor's row takes δ_j, its free
        # neighbours lose its column of DᵀWD); and the pinned solution's
        # centroids are Pᵀ B with P = L⁻¹ Meanᵀ, known before solving.
        E_anchor = sp.csc_matrix((np.ones(self.n_components), (self.anchors,
                                  np.arange(self.n_components))),
                                 shape=(self.n, self.n_components))
        self._shift = (E_anchor - sp.diags(keep) @ DtD @ E_anchor).tocsr()
        self._pinned_means = self.factor.solve(self._mean.T.toarray()).T.copy()  # (c, n)
        # One piece holding every vertex (most meshes): the means and the
        # shift as dense vector products, a few rows of the right-hand side.
        self._whole = self.n_components == 1 and bool(used.all())
        if self._whole:
            self._mean_row = np.full(self.n, 1.0 / self.n)
            column = self._shift.tocsc()
            self._shift_rows, self._shift_values = column.indices, column.data
        self._loose = np.flatnonzero(~used)

    def _rhs_operator_for(self, keep, w):
        """``Dᵀ W`` without the pinned rows: (n, 2m) CSC, read with 3 columns.

        The product reads the edges as (2m, 3) rows, edge ``2k+i`` of triangle
        k holding its three coordinates, and writes (n, 3) vertex rows: each
        stored entry then moves three contiguous numbers, a third of the
        entries (and of the index and value traffic) of an operator reading
        the (m, 3, 2) layout element by element. CSC walks the edges in
        memory order and scatters into the (n, 3) result, which stays in
        cache; CSR would gather edges from all over the array. On the
        199k-vertex creature of ``benchmarks/bench_morph.py`` (best of 40, the
        products alone): 7.9 ms, against 13.9 ms for the element-wise (3n, 6m)
        CSR operator it replaces and 9.8 ms for that one as CSC.
        """
        Dt = (sp.diags(keep) @ self.D.T @ sp.diags(np.repeat(w, 2))).tocsc()  # (n, 2m)
        Dt.eliminate_zeros()  # pinned rows and left-out triangles
        Dt.sort_indices()
        return Dt

    def _rhs(self, target_edges):
        """``Dᵀ W e`` for (k, m, 3, 2) edges: (n, 3k), columns (coordinate, shape).

        Edges whose memory is (m, 2, 3) (as :func:`deformed_edges` makes them)
        are read in place; any other layout is copied into it first.
        """
        k, m = target_edges.shape[:2]
        if k == 1:
            rows = np.ascontiguousarray(target_edges[0].transpose(0, 2, 1)).reshape(2 * m, 3)
        else:  # columns (coordinate, shape)
            rows = np.ascontiguousarray(target_edges.transpose(1, 3, 2, 0)).reshape(2 * m, 3 * k)
        return self._rhs_operator @ rows

    def solve(self, target_edges, reference, hold="centroid"):
        """Vertices whose triangle edges best match ``target_edges``.

        Parameters
        ----------
        target_edges : (m, 3, 2) or (k, m, 3, 2) float array
            Wanted edge matrices, one per triangle (for k shapes at once).
            One shape made by :func:`deformed_edges` is read in place; other
            layouts cost a copy.
        reference : (n, 3) or (k, n, 3) float array
            Fixes what the edges leave free: each component's centroid (or
            anchor vertex) is placed where ``reference`` has it, and loose
            vertices are copied from it.
        hold : {"centroid", "anchor"}

        Returns
        -------
        X : (n, 3) or (k, n, 3) float64 array
        """
        target_edges = np.asarray(target_edges, dtype=np.float64)
        single = target_edges.ndim == 3
        if single:
            target_edges = target_edges[None]
        k = target_edges.shape[0]
        if target_edges.shape[1:] != (len(self.F), 3, 2):
            raise ValueError(f"edges of shape {target_edges.shape[1:]} for a mesh of "
                             f"{len(self.F)} triangles, expected ({len(self.F)}, 3, 2)")
        reference = np.asarray(reference, dtype=np.float64)
        if reference.shape not in ((self.n, 3), (k, self.n, 3)):
            raise ValueError(f"reference has shape {reference.shape}, expected {(k, self.n, 3)}")
        if hold not in ("centroid", "anchor"):
            raise ValueError(f"hold must be 'centroid' or 'anchor', not {hold!r}")
        n = self.n
        if k == 1:  # the live-morph path: no stacking or transposes
            ref = reference if reference.ndim == 2 else reference[0]
        else:  # columns (coordinate, shape), as the right-hand side's
            ref = np.broadcast_to(reference, (k, n, 3)).transpose(1, 2, 0).reshape(n, 3 * k)
        B = self._rhs(target_edges)
        if self._whole and k == 1:
            delta = (self._mean_row @ ref - self._pinned_means[0] @ B) if hold == "centroid" \
                else ref[self.anchors[0]]
            B[self._shift_rows] += self._shift_values[:, None] * delta
        else:
            delta = (self._mean @ ref - self._pinned_means @ B) if hold == "centroid" \
                else ref[self.anchors]
            B += self._shift @ delta
        if len(self._loose):
            B[self._loose] = ref[self._loose]
        X = self.factor.solve(B)
        if k == 1:
            return X if single else X[None]
        return np.ascontiguousarray(X.reshape(n, 3, k).transpose(2, 0, 1))


_CACHE = OrderedDict()
_CACHE_SIZE = 8


def _topology_key(F, n_vertices, backend, face_weights=None):
    F = np.ascontiguousarray(F, dtype=np.int64)
    h = hashlib.blake2b(F.tobytes(), digest_size=16)
    if face_weights is not None:
        h.update(b"|" + np.ascontiguousarray(face_weights, dtype=np.float64).tobytes())
    return (h.hexdigest(), F.shape[0], int(n_vertices), backend)


def reconstructor_for(F, n_vertices, backend=None, face_weights=None):
    """A cached :class:`Reconstructor`: the factorisation is made once per
    topology (triangles, vertex count, face weights) and back-end, then
    reused."""
    if face_weights is not None and np.all(np.asarray(face_weights) == 1.0):
        face_weights = None  # the same system as no weights: one cache entry
    key = _topology_key(F, n_vertices, backend, face_weights)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    rec = Reconstructor(F, n_vertices, backend, face_weights)
    _CACHE[key] = rec
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return rec


def clear_cache():
    """Forget every cached factorisation."""
    _CACHE.clear()


def edge_weights(V, F):
    """Face weights for a template's reconstruction: 0 for thin triangles
    (:func:`core.deformation.thin_triangles`), whose edges no matrix maps
    onto a model's, 1 elsewhere; (m,) float64."""
    return (~thin_triangles(V, F)).astype(np.float64)


def reconstruct(F, target_edges, reference, hold="centroid", backend=None, face_weights=None):
    """One-call form of :meth:`Reconstructor.solve` through the cache.

    Parameters
    ----------
    F : (m, 3) int array
    target_edges : (m, 3, 2) or (k, m, 3, 2) float array
    reference : (n, 3) or (k, n, 3) float array
    face_weights : (m,) float array, optional
        See :class:`Reconstructor` and :func:`edge_weights`.

    Returns
    -------
    X : (n, 3) or (k, n, 3) float64 array
    """
    n = np.shape(reference)[-2]
    return reconstructor_for(F, n, backend, face_weights).solve(target_edges, reference, hold)


# ---------------------------------------------------------------------------
# Eq. 3 with vertices held, beside the plain reconstruction

__all__ += ["PinnedReconstructor", "pinned_reconstructor_for"]


class PinnedReconstructor:
    """Eq. 3 with some vertices held exactly where they are (Dirichlet) and,
    optionally, some triangles' edges weighted more than others.

    :class:`core.reconstruct.Reconstructor` only fixes a translation, so the
    least-squares error of incompatible edges (a neck ramping from scale 1 to
    2, a horse head on a cat's neck) spreads over the whole mesh.

    * ``fixed``: a size slider means "the body stays": with the body's
      vertices fixed, ``L_ff x_f = (Dᵀ W e)_f - L_fc x_c`` puts all of that
      error where the edges change.
    * ``face_weights``: ``L = Dᵀ W D`` with a weight per triangle; stiff parts
      and a soft conjunction keep each part's shape and let the conjunction
      take the mismatch.

    A component with no fixed vertex is solved as usual (one vertex pinned as
    a gauge, then its centroid placed on the reference's).

    Parameters
    ----------
    F : (m, 3) int array
    n_vertices : int
    fixed : (n,) bool array, optional
        Vertices whose positions come from the reference.
    face_weights : (m,) float array, optional
        Positive weight of each triangle's two edge equations (1 by default).
    backend : str, optional
    """

    def __init__(self, F, n_vertices, fixed=None, face_weights=None, backend=None):
        self.F = np.asarray(F, dtype=np.int64)
        self.n = int(n_vertices)
        m = len(self.F)
        fixed = np.zeros(self.n, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
        if fixed.shape != (self.n,):
            raise ValueError(f"fixed mask covers {fixed.shape} vertices, the mesh has {self.n}")
        w = np.ones(m) if face_weights is None else np.asarray(face_weights, dtype=np.float64)
        if w.shape != (m,) or not np.all(w > 0):
            raise ValueError(f"face weights must be {m} positive numbers")
        self.row_weights = np.repeat(w, 2)
        self.D = edge_operator(self.F, self.n)
        used = used_vertices(self.F, self.n)
        _, labels = vertex_components(self.F, self.n)
        pinned = fixed & used
        # Components with nothing fixed get their first vertex pinned (a gauge).
        free_comps = np.setdiff1d(np.unique(labels[used]), np.unique(labels[pinned]))
        order = np.flatnonzero(used)
        _, first = np.unique(labels[order], return_index=True)
        first_of = dict(zip(np.unique(labels[order]).tolist(), order[first].tolist()))
        self.gauge = np.array([first_of[c] for c in free_comps.tolist()], dtype=np.int64)
        self.gauge_labels = labels
        self.gauge_components = free_comps
        held = pinned.copy()
        held[self.gauge] = True
        self.fixed = pinned
        self.used = used
        self.free = np.flatnonzero(used & ~held)
        self.held_idx = np.flatnonzero(held)
        self.DtW = (self.D.T @ sp.diags(self.row_weights)).tocsr()
        L = (self.DtW @ self.D).tocsr()
        self.L_fh = L[self.free][:, self.held_idx]
        self.factor = factorize(L[self.free][:, self.free].tocsc(), backend)

    def solve(self, target_edges, reference):
        """Vertices matching ``target_edges`` with the fixed ones at ``reference``.

        Parameters
        ----------
        target_edges : (m, 3, 2) or (k, m, 3, 2) float array
        reference : (n, 3) or (k, n, 3) float array
            Positions of the fixed vertices; centroids of the pieces with
            none fixed; positions of loose vertices.

        Returns
        -------
        (n, 3) or (k, n, 3) float64 array
        """
        E = np.asarray(target_edges, dtype=np.float64)
        single = E.ndim == 3
        E = E[None] if single else E
        k, m = E.shape[:2]
        ref = np.asarray(reference, dtype=np.float64)
        ref = np.broadcast_to(ref, (k, self.n, 3)) if ref.ndim == 2 else ref
        e = E.transpose(1, 3, 2, 0).reshape(2 * m, 3 * k)
        B = self.DtW @ e  # (n, 3k)
        Xh = np.where(self.fixed[self.held_idx, None, None],
                      ref[:, self.held_idx].transpose(1, 2, 0), 0.0).reshape(-1, 3 * k)
        X = np.zeros((self.n, 3 * k))
        X[self.held_idx] = Xh
        X[self.free] = self.factor.solve(B[self.free] - self.L_fh @ Xh)
        X = X.reshape(self.n, 3, k).transpose(2, 0, 1).copy()
        for c in self.gauge_components:
            comp = self.used & (self.gauge_labels == c)
            X[:, comp] += (ref[:, comp].mean(axis=1) - X[:, comp].mean(axis=1))[:, None, :]
        X[:, ~self.used] = ref[:, ~self.used]
        return X[0] if single else X


_PINNED_CACHE = OrderedDict()


def pinned_reconstructor_for(F, n_vertices, fixed=None, face_weights=None, backend=None):
    """A cached :class:`PinnedReconstructor` (one factorisation per topology,
    fixed set and face weights)."""
    F = np.ascontiguousarray(F, dtype=np.int64)
    fixed_b = b"" if fixed is None else np.ascontiguousarray(fixed, dtype=bool).tobytes()
    w_b = b"" if face_weights is None else \
        np.ascontiguousarray(face_weights, dtype=np.float64).tobytes()
    key = (hashlib.blake2b(F.tobytes() + b"|" + fixed_b + b"|" + w_b, digest_size=16).hexdigest(),
           int(n_vertices), backend)
    if key in _PINNED_CACHE:
        _PINNED_CACHE.move_to_end(key)
        return _PINNED_CACHE[key]
    rec = PinnedReconstructor(F, n_vertices, fixed, face_weights, backend)
    _PINNED_CACHE[key] = rec
    while len(_PINNED_CACHE) > _CACHE_SIZE:
        _PINNED_CACHE.popitem(last=False)
    return rec
