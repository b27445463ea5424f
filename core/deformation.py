# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-triangle 3x3 deformation matrices between meshes in correspondence.

For triangle k with corners v1, v2, v3 the edge matrix is
``E_k = [v2 - v1, v3 - v1]`` (3x2). A deformation matrix ``Q_k`` maps the
template's edges onto the model's: ``Q_k E_k ~= Ê_k`` (the paper's eq. 1).
Six equations fix six of its nine entries; the rest come either from

* Sumner & Popović's fourth vertex along the scaled normal, which makes
  ``Q_k = Ê⁺_k (E⁺_k)⁻¹`` exact and closed-form (:func:`normal_frame_matrices`), or
* the paper's smoothness regularisation over adjacent triangles, a sparse
  least-squares problem solved for the whole mesh or per part
  (:func:`smooth_matrices`).

Thin template triangles (zero area, a T-junction's fill, a needle: see
:func:`thin_triangles`) have no frame that can be inverted to any use: the
inverse of a frame of height h grows like 1/h, so a needle that a model
opens into a proper triangle gets a matrix of size edge/h (1e7 for a 1e-7
needle), which swamps a smooth solve, a blend or an analysis. Their
matrices are the mean of their neighbours' instead (the matrix of the
surface around them), and the reconstruction does not read their edges
(:func:`core.reconstruct.Reconstructor`, ``face_weights``), so a model at
weight one still comes back exactly.
"""

import numpy as np
import scipy.sparse as sp

from .mesh import face_adjacency
from .solve import factorize

__all__ = [
    "edge_matrices",
    "thin_triangles",
    "cluster_neighbours",
    "neighbour_mean",
    "normal_frames",
    "invert_frames",
    "normal_frame_matrices",
    "smooth_matrices",
    "deformation_matrices",
    "matrices_to_models",
]


def edge_matrices(V, F):
    """Edge matrices ``[v2 - v1, v3 - v1]`` as columns.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    E : (m, 3, 2) float64 array
    """
    V = np.asarray(V, dtype=np.float64)
    v1 = V[F[:, 0]]
    return np.stack([V[F[:, 1]] - v1, V[F[:, 2]] - v1], axis=2)


def thin_triangles(V, F, ratio=1e-4):
    """Triangles too thin for a frame of their own.

    A triangle is thin when the smaller singular value of its edge matrix is
    below ``ratio`` times the larger: its height is below about ``ratio``
    times its longest edge (zero area with distinct corners, a needle, a
    sliver) or two corners coincide. The measure does not change with the
    mesh's size.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    ratio : float
        The default 1e-4 is far below what real meshes have (the smallest
        among SCAPE, TOSCA and Sumner's horse and camel, decimated or not, is
        3e-3) and far above where a frame starts to spoil a fit (1e-5,
        measured on a made T-junction in the correspondence).

    Returns
    -------
    (m,) bool array
    """
    E = edge_matrices(V, F)
    gram = np.einsum("mki,mkj->mij", E, E)
    a, b, c = gram[:, 0, 0], gram[:, 0, 1], gram[:, 1, 1]
    largest = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)
    # sigma_min / sigma_max = |e1 x e2| / sigma_max^2, computed without the
    # cancellation of sigma_min^2 = (a + c) / 2 - sqrt(...).
    cross = np.linalg.norm(np.cross(E[:, :, 0], E[:, :, 1]), axis=1)
    return ~(cross > ratio * largest)


def neighbour_mean(values, F, which, pairs=None):
    """Replace ``values`` of the triangles ``which`` by the mean over the
    nearest other triangles across edges.

    Each connected cluster of ``which`` triangles (across edges) takes the
    mean of the triangles around it; a cluster with none around it (a piece
    made only of such triangles) keeps its values.

    Parameters
    ----------
    values : (m, ...) float array
    F : (m, 3) int array
    which : (m,) bool array
    pairs : (p, 2) int array, optional
        :func:`core.mesh.face_adjacency` of ``F``.

    Returns
    -------
    (m, ...) float64 array
        A copy.
    """
    out = np.array(values, dtype=np.float64)
    if not np.any(which):
        return out
    cluster, donor = cluster_neighbours(F, which, pairs)
    count = np.bincount(donor[:, 0], minlength=cluster.max() + 1)
    flat = out.reshape(len(out), -1)
    sums = np.zeros((len(count), flat.shape[1]))
    np.add.at(sums, donor[:, 0], flat[donor[:, 1]])
    mine = np.flatnonzero(which)
    has = count[cluster[mine]] > 0
    flat[mine[has]] = sums[cluster[mine[has]]] / count[cluster[mine[has]], None]
    return out


def cluster_neighbours(F, which, pairs=None):
    """Clusters of the ``which`` triangles and the other triangles around each.

    The parameters are :func:`neighbour_mean`'s.

    Returns
    -------
    cluster : (m,) int array
        Cluster of each ``which`` triangle (-1 for the others).
    donor : (d, 2) int array
        Rows (cluster, triangle): each triangle that is not in ``which`` and
        shares an edge with the cluster, once.
    """
    from scipy.sparse.csgraph import connected_components

    if pairs is None:
        pairs = face_adjacency(F)
    m = len(F)
    inside = which[pairs[:, 0]] & which[pairs[:, 1]]
    graph = sp.coo_matrix((np.ones(inside.sum()), (pairs[inside, 0], pairs[inside, 1])),
                          shape=(m, m))
    _, label = connected_components(graph, directed=False)
    cluster = np.full(m, -1)
    mine = np.flatnonzero(which)
    _, cluster[mine] = np.unique(label[mine], return_inverse=True)
    edge = which[pairs[:, 0]] ^ which[pairs[:, 1]]
    inner = np.where(which[pairs[edge, 0]], pairs[edge, 0], pairs[edge, 1])
    outer = np.where(which[pairs[edge, 0]], pairs[edge, 1], pairs[edge, 0])
    donor = np.unique(np.column_stack([cluster[inner], outer]), axis=0)
    return cluster, donor.reshape(-1, 2)


def normal_frames(V, F):
    """Edge matrices completed by Sumner's scaled normal.

    The third column is ``c / sqrt(|c|)`` with ``c = (v2-v1) x (v3-v1)``: a
    normal whose length grows like an edge length, so a uniform scale of the
    triangle scales it too.

    Returns
    -------
    X : (m, 3, 3) float64 array
    """
    E = edge_matrices(V, F)
    c = np.cross(E[:, :, 0], E[:, :, 1])
    length = np.sqrt(np.linalg.norm(c, axis=1, keepdims=True))
    n = np.divide(c, length, out=np.zeros_like(c), where=length > 0)
    return np.concatenate([E, n[:, :, None]], axis=2)


def invert_frames(X, rcond=1e-10):
    """Inverse of each 3x3 frame; the pseudo-inverse where one is singular.

    Inverses come in closed form (rows are cross products of the columns over
    the determinant), twenty times faster than a batched SVD. A degenerate
    triangle (zero area, or two corners equal) has a singular frame; its
    pseudo-inverse still maps what edges it has, so matrices built from it
    stay finite instead of turning into NaN or 1e16.

    Parameters
    ----------
    X : (m, 3, 3) float array
    rcond : float
        A frame is singular when ``|det|`` is below ``rcond`` times the
        product of its column lengths (the determinant of a frame with
        those lengths and orthogonal columns).

    Returns
    -------
    Xinv : (m, 3, 3) float64 array
    """
    X = np.asarray(X, dtype=np.float64)
    a, b, c = X[:, :, 0], X[:, :, 1], X[:, :, 2]
    adjugate = np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=1)
    det = np.einsum("ij,ij->i", a, adjugate[:, 0])
    scale = np.prod(np.linalg.norm(X, axis=1), axis=1)
    singular = ~(np.abs(det) > rcond * scale)
    Xinv = adjugate / np.where(singular, 1.0, det)[:, None, None]
    if singular.any():
        Xinv[singular] = np.linalg.pinv(X[singular], rcond=rcond)
    return Xinv


def normal_frame_matrices(V_source, V_target, F):
    """Sumner & Popović's closed-form deformation matrices.

    Parameters
    ----------
    V_source, V_target : (n, 3) float arrays
        Two meshes in correspondence (same vertex order).
    F : (m, 3) int array
        Their shared triangles.

    Returns
    -------
    Q : (m, 3, 3) float64 array
        ``Q[k] @ edge_matrices(V_source, F)[k] == edge_matrices(V_target, F)[k]``
        exactly for source triangles that are not thin (:func:`thin_triangles`);
        a thin one gets the mean of its neighbours' (module notes).
    """
    Q = normal_frames(V_target, F) @ invert_frames(normal_frames(V_source, F))
    return neighbour_mean(Q, F, thin_triangles(V_source, F))


def _face_laplacian(pairs, m, weights=None):
    """Graph Laplacian (m, m) of the face-adjacency pairs."""
    if weights is None:
        weights = np.ones(len(pairs))
    i, j = pairs[:, 0], pairs[:, 1]
    W = sp.coo_matrix((np.r_[weights, weights], (np.r_[i, j], np.r_[j, i])), shape=(m, m))
    degree = np.asarray(W.sum(axis=1)).ravel()
    return (sp.diags(degree) - W).tocsr()


def smooth_matrices(V_source, V_target, F, w_s=1.0, face_parts=None, pairs=None,
                    anchor_weight=1e-6, backend=None):
    """The paper's eq. 1: matrices that fit the edges and vary smoothly.

    Minimises ``sum_k ||Q_k E_k - Ê_k||² / s² + w_s sum_{k~j} ||Q_k - Q_j||²``
    where ``s²`` is the mean squared edge length of the source (so ``w_s``
    means the same at any scale) and ``k~j`` runs over triangles sharing an
    edge, within one part when ``face_parts`` is given. A faint pull of weight
    ``anchor_weight`` towards :func:`normal_frame_matrices` fixes the one
    direction the edges leave free on a flat patch.

    The three rows of Q are independent problems with one matrix, so this is
    a single factorisation of a (3m, 3m) SPD matrix and one 3-column solve.

    Parameters
    ----------
    V_source, V_target : (n, 3) float arrays
    F : (m, 3) int array
    w_s : float
        Smoothness weight (> 0).
    face_parts : (m,) int array, optional
        Part label per triangle; smoothness then does not cross parts, which
        is the paper's "separately for each rigid part".
    pairs : (p, 2) int array, optional
        Precomputed :func:`face_adjacency` of F.
    anchor_weight : float
    backend : str, optional
        Solver back-end, see :mod:`core.solve`.

    Returns
    -------
    Q : (m, 3, 3) float64 array
    """
    if w_s <= 0:
        raise ValueError("smoothness weight w_s must be positive; use normal_frame_matrices "
                         "for the unregularised closed form")
    F = np.asarray(F)
    m = len(F)
    E = edge_matrices(V_source, F)
    Et = edge_matrices(V_target, F)
    scale2 = max(float(np.mean(np.sum(E ** 2, axis=1))), 1e-300)
    if pairs is None:
        pairs = face_adjacency(F)
    if face_parts is not None:
        face_parts = np.asarray(face_parts)
        pairs = pairs[face_parts[pairs[:, 0]] == face_parts[pairs[:, 1]]]
    # Unknown layout: q[3k + c] is column c of row r of Q_k, one RHS column per r.
    M = E @ E.transpose(0, 2, 1) / scale2  # (m, 3, 3) data-term blocks
    rows = (3 * np.arange(m)[:, None, None] + np.arange(3)[None, :, None]).repeat(3, axis=2)
    cols = rows.transpose(0, 2, 1)
    blocks = sp.coo_matrix((M.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * m, 3 * m))
    A = blocks + w_s * sp.kron(_face_laplacian(pairs, m), sp.identity(3)) \
        + anchor_weight * sp.identity(3 * m)
    # The anchor is bounded on thin triangles too: there it is their
    # neighbours' closed form (module notes).
    Q0 = normal_frame_matrices(V_source, V_target, F)
    # RHS for row r at block k: E_k Ê_k[r, :]^T / s² + anchor * Q0_k[r, :]^T.
    rhs = np.einsum("kcj,krj->kcr", E, Et) / scale2 + anchor_weight * Q0.transpose(0, 2, 1)
    X = factorize(A.tocsc(), backend).solve(rhs.reshape(3 * m, 3))
    return X.reshape(m, 3, 3).transpose(0, 2, 1)


def deformation_matrices(V_source, V_target, F, method="normal", **kwargs):
    """Deformation matrices from ``V_source`` to ``V_target``.

    Parameters
    ----------
    V_source, V_target : (n, 3) float arrays
    F : (m, 3) int array
    method : {"normal", "smooth"}
        ``"normal"``: :func:`normal_frame_matrices`, exact on the edges, so a
        model is reproduced exactly at full weight. ``"smooth"``:
        :func:`smooth_matrices` (eq. 1), keyword arguments passed on.

    Returns
    -------
    Q : (m, 3, 3) float64 array
    """
    if np.shape(V_source) != np.shape(V_target):
        raise ValueError(f"meshes are not in correspondence: {np.shape(V_source)} vertices "
                         f"against {np.shape(V_target)}")
    if method == "normal":
        return normal_frame_matrices(V_source, V_target, F)
    if method == "smooth":
        return smooth_matrices(V_source, V_target, F, **kwargs)
    raise ValueError(f"unknown deformation method {method!r}")


def matrices_to_models(V_source, models, F, method="normal", **kwargs):
    """Deformation matrices from one template to each of many models.

    The work shared by all models is done once: the template's normal frames
    are inverted once (most of the cost for many models), and a model given
    several times (one model in several parts) is computed once.

    Parameters
    ----------
    V_source : (n, 3) float array
    models : (s, n, 3) float array
    F : (m, 3) int array
    method, **kwargs
        As for :func:`deformation_matrices`.

    Returns
    -------
    Q : (s, m, 3, 3) float64 array
    """
    models = np.asarray(models, dtype=np.float64)
    if models.ndim != 3 or models.shape[1:] != np.shape(V_source):
        raise ValueError(f"models of shape {models.shape} are not in correspondence with "
                         f"a template of shape {np.shape(V_source)}")
    seen = {}
    which = np.array([seen.setdefault(M.tobytes(), len(seen)) for M in models])
    unique = models[np.unique(which, return_index=True)[1]]
    if method == "normal":
        source_inverse = invert_frames(normal_frames(V_source, F))
        thin = thin_triangles(V_source, F)
        Q = np.stack([neighbour_mean(normal_frames(M, F) @ source_inverse, F, thin)
                      for M in unique])
    else:
        Q = np.stack([deformation_matrices(V_source, M, F, method, **kwargs) for M in unique])
    return Q[which]
