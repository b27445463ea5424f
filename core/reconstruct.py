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
"""

import hashlib
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp

from .mesh import vertex_components, used_vertices
from .solve import factorize

__all__ = ["edge_operator", "Reconstructor", "reconstructor_for", "clear_cache", "reconstruct"]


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


class Reconstructor:
    """Prefactored least-squares reconstruction for one topology.

    Parameters
    ----------
    F : (m, 3) int array
    n_vertices : int
        Vertex count, which may include loose vertices (in no triangle).
    backend : str, optional
        Solver back-end, see :mod:`core.solve`.

    Attributes
    ----------
    component : (n,) int array
        Connected component of every vertex (-1 for loose vertices).
    anchors : (c,) int array
        The pinned vertex of each component (its lowest index).
    """

    def __init__(self, F, n_vertices, backend=None):
        F = np.asarray(F, dtype=np.int64)
        self.F = F
        self.n = int(n_vertices)
        self.D = edge_operator(F, self.n)
        used = used_vertices(F, self.n)
        _, labels = vertex_components(F, self.n)
        # Renumber components of used vertices 0..c-1; loose vertices get -1.
        uniq, first = np.unique(labels[used], return_index=True)
        remap = np.full(labels.max() + 1, -1)
        remap[uniq] = np.arange(len(uniq))
        self.component = np.where(used, remap[labels], -1)
        self.anchors = np.flatnonzero(used)[first]
        self.n_components = len(uniq)
        free = used.copy()
        free[self.anchors] = False
        self.free = np.flatnonzero(free)
        self.used = used
        L = (self.D.T @ self.D).tocsc()
        self.L_free = L[self.free][:, self.free]
        self.factor = factorize(self.L_free, backend)
        self._counts = np.bincount(self.component[used], minlength=self.n_components)

    def _rhs(self, target_edges):
        """(k, m, 3, 2) edges -> (n, 3k) right-hand sides ``Dᵀ e``."""
        k, m = target_edges.shape[:2]
        # e[2t + i, :] is edge i of triangle t; batch shapes go to columns.
        e = target_edges.transpose(1, 3, 2, 0).reshape(2 * m, 3 * k)
        return self.D.T @ e

    def solve(self, target_edges, reference, hold="centroid"):
        """Vertices whose triangle edges best match ``target_edges``.

        Parameters
        ----------
        target_edges : (m, 3, 2) or (k, m, 3, 2) float array
            Wanted edge matrices, one per triangle (for k shapes at once).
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
        reference = np.asarray(reference, dtype=np.float64)
        if reference.ndim == 2 and reference.shape == (self.n, 3):
            reference = np.broadcast_to(reference, (k, self.n, 3))
        if target_edges.shape[1] != len(self.F):
            raise ValueError(f"{target_edges.shape[1]} triangles of edges for a mesh of "
                             f"{len(self.F)} triangles")
        if reference.shape != (k, self.n, 3):
            raise ValueError(f"reference has shape {reference.shape}, expected {(k, self.n, 3)}")
        B = self._rhs(target_edges)
        X = np.zeros((self.n, 3 * k))
        # Anchors are pinned at 0, so their columns of L drop out of the RHS.
        X[self.free] = self.factor.solve(B[self.free])
        X = X.reshape(self.n, 3, k).transpose(2, 0, 1)  # (k, n, 3)
        X = X + self._shift(X, reference, hold)
        X[:, ~self.used] = reference[:, ~self.used]
        return X[0] if single else X

    def _shift(self, X, reference, hold):
        """Per-vertex translation (k, n, 3) putting each component in place."""
        c = self.component
        used = self.used
        if hold == "anchor":
            delta = reference[:, self.anchors] - X[:, self.anchors]  # (k, c, 3)
        elif hold == "centroid":
            delta = self._centroids(reference) - self._centroids(X)
        else:
            raise ValueError(f"hold must be 'centroid' or 'anchor', not {hold!r}")
        shift = np.zeros_like(X)
        shift[:, used] = delta[:, c[used]]
        return shift

    def _centroids(self, X):
        """(k, c, 3) mean position of each component's vertices."""
        k = X.shape[0]
        sums = np.zeros((k, self.n_components, 3))
        idx = self.component[self.used]
        for b in range(k):
            for axis in range(3):
                sums[b, :, axis] = np.bincount(idx, weights=X[b, self.used, axis],
                                               minlength=self.n_components)
        return sums / self._counts[None, :, None]


_CACHE = OrderedDict()
_CACHE_SIZE = 8


def _topology_key(F, n_vertices, backend):
    F = np.ascontiguousarray(F, dtype=np.int64)
    digest = hashlib.blake2b(F.tobytes(), digest_size=16).hexdigest()
    return (digest, F.shape[0], int(n_vertices), backend)


def reconstructor_for(F, n_vertices, backend=None):
    """A cached :class:`Reconstructor`: the factorisation is made once per
    topology (triangles and vertex count) and back-end, then reused."""
    key = _topology_key(F, n_vertices, backend)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    rec = Reconstructor(F, n_vertices, backend)
    _CACHE[key] = rec
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return rec


def clear_cache():
    """Forget every cached factorisation."""
    _CACHE.clear()


def reconstruct(F, target_edges, reference, hold="centroid", backend=None):
    """One-call form of :meth:`Reconstructor.solve` through the cache.

    Parameters
    ----------
    F : (m, 3) int array
    target_edges : (m, 3, 2) or (k, m, 3, 2) float array
    reference : (n, 3) or (k, n, 3) float array

    Returns
    -------
    X : (n, 3) or (k, n, 3) float64 array
    """
    n = np.shape(reference)[-2]
    return reconstructor_for(F, n, backend).solve(target_edges, reference, hold)
