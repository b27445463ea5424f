# SPDX-License-Identifier: GPL-3.0-or-later
"""Parts, conjunction regions, geodesic distance and ramps (the paper's shape merging).

A user paints parts as vertex weights (``part.head``, ``part.body``) and a
conjunction region (``blend.neck``) where one part fades into another.
This module turns that paint into what the blends need:

* :func:`faces_to_parts`: each triangle to one part, by the majority of its
  corners' weights;
* :func:`region_boundary`: the region's rim, split by the part lying beyond
  it (and :func:`part_seam_vertices`, where faces of two parts meet);
* :func:`geodesic_distance`: distance inside the region to a boundary, by
  Dijkstra on the edge graph (the paper) or the heat method (smoother,
  Crane et al. 2013);
* :func:`ramp_weights` / :func:`conjunction_weights`: a linear ramp in
  distance per part, a partition of unity per vertex and per face.
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from .mesh import edges
from .solve import factorize

__all__ = [
    "part_weight_matrix",
    "faces_to_parts",
    "vertex_parts",
    "edge_graph",
    "region_boundary",
    "part_seam_vertices",
    "cotangent_laplacian",
    "mass_matrix",
    "geodesic_distance",
    "linear_ramp",
    "ramp_weights",
    "face_weights_from_vertex",
    "conjunction_weights",
]


def part_weight_matrix(weights, n_vertices=None):
    """Part weights as one array.

    Parameters
    ----------
    weights : dict name -> (n,) float array, or (p, n) float array
        Vertex weights of each part (a ``part.*`` vertex group read as an
        array, 0 where a vertex is not in the group).
    n_vertices : int, optional
        Checked against the arrays when given.

    Returns
    -------
    names : list of str
        Part names (``"0"``, ``"1"``… for an array input).
    W : (p, n) float64 array
    """
    if isinstance(weights, dict):
        names = list(weights)
        if not names:
            raise ValueError("no parts given")
        W = np.stack([np.asarray(weights[k], dtype=np.float64).ravel() for k in names])
    else:
        W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        names = [str(i) for i in range(len(W))]
    if n_vertices is not None and W.shape[1] != n_vertices:
        raise ValueError(f"part weights cover {W.shape[1]} vertices, the mesh has {n_vertices}")
    if not np.isfinite(W).all():
        raise ValueError("part weights contain NaN or infinite values")
    return names, W


def faces_to_parts(F, weights):
    """Each triangle to the part with the largest summed corner weight.

    Parameters
    ----------
    F : (m, 3) int array
    weights : dict name -> (n,) array or (p, n) array
        See :func:`part_weight_matrix`.

    Returns
    -------
    labels : (m,) int64 array
        Index into ``names``; -1 for a triangle none of whose corners has
        weight in any part. Ties go to the first part.
    names : list of str
    """
    names, W = part_weight_matrix(weights)
    F = np.asarray(F, dtype=np.int64)
    score = W[:, F].sum(axis=2)  # (p, m)
    labels = np.argmax(score, axis=0).astype(np.int64)
    labels[score.max(axis=0) <= 0] = -1
    return labels, names


def vertex_parts(weights):
    """Each vertex to its heaviest part, (n,) int64; -1 where it has none."""
    _, W = part_weight_matrix(weights)
    labels = np.argmax(W, axis=0).astype(np.int64)
    labels[W.max(axis=0) <= 0] = -1
    return labels


def edge_graph(V, F, mask=None):
    """The mesh's edges as a symmetric sparse graph weighted by length.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    mask : (n,) bool array, optional
        Keep only edges with both ends in the mask.

    Returns
    -------
    G : (n, n) scipy csr_matrix
    """
    V = np.asarray(V, dtype=np.float64)
    E = edges(F)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        E = E[mask[E[:, 0]] & mask[E[:, 1]]]
    length = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    # A zero-length edge would vanish from a sparse matrix; keep it tiny instead.
    length = np.maximum(length, 1e-300)
    n = len(V)
    G = sp.coo_matrix((np.r_[length, length], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                      shape=(n, n))
    return G.tocsr()


def _as_region(region, n):
    region = np.asarray(region)
    if region.dtype == bool:
        mask = region
    else:
        mask = region.astype(np.float64) > 0
    if mask.shape != (n,):
        raise ValueError(f"region covers {mask.shape} vertices, the mesh has {n}")
    return mask


def region_boundary(F, region, n_vertices, vertex_labels=None, n_labels=None):
    """The rim of a painted region: its vertices with an edge leaving it.

    Parameters
    ----------
    F : (m, 3) int array
    region : (n,) bool or float array
        The conjunction (a ``blend.*`` vertex group; weight > 0 is inside).
    n_vertices : int
    vertex_labels : (n,) int array, optional
        Part of every vertex (e.g. :func:`vertex_parts`). When given, the
        rim is split by the part of the outside vertex across the edge, so a
        neck has one boundary towards the head and one towards the body.
    n_labels : int, optional
        Number of parts (default ``vertex_labels.max() + 1``).

    Returns
    -------
    (n,) bool array
        Without labels: region vertices next to the outside.
    (p, n) bool array
        With labels: row p marks region vertices next to an outside vertex
        of part p.
    """
    mask = _as_region(region, n_vertices)
    E = edges(F)
    a_in, b_in = mask[E[:, 0]], mask[E[:, 1]]
    cross = a_in != b_in
    inner = np.where(a_in[cross], E[cross, 0], E[cross, 1])
    outer = np.where(a_in[cross], E[cross, 1], E[cross, 0])
    if vertex_labels is None:
        out = np.zeros(n_vertices, dtype=bool)
        out[inner] = True
        return out
    vertex_labels = np.asarray(vertex_labels, dtype=np.int64)
    p = int(vertex_labels.max()) + 1 if n_labels is None else int(n_labels)
    out = np.zeros((p, n_vertices), dtype=bool)
    lab = vertex_labels[outer]
    ok = lab >= 0
    out[lab[ok], inner[ok]] = True
    return out


def part_seam_vertices(F, face_labels, n_vertices):
    """Vertices shared by triangles of two different parts (the paper's
    "facets shared by two different parts"), (n,) bool."""
    F = np.asarray(F, dtype=np.int64)
    face_labels = np.asarray(face_labels)
    lo = np.full(n_vertices, np.iinfo(np.int64).max)
    hi = np.full(n_vertices, np.iinfo(np.int64).min)
    lab = np.repeat(face_labels, 3)
    np.minimum.at(lo, F.ravel(), lab)
    np.maximum.at(hi, F.ravel(), lab)
    return (hi > lo) & (hi != np.iinfo(np.int64).min)


def _cotangents(V, F):
    """(m, 3) cotangent of the angle at each corner, and (m,) areas."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cross = np.cross(b - a, c - a)
    double_area = np.maximum(np.linalg.norm(cross, axis=1), 1e-300)
    cot = np.stack([np.einsum("ij,ij->i", b - a, c - a),
                    np.einsum("ij,ij->i", c - b, a - b),
                    np.einsum("ij,ij->i", a - c, b - c)], axis=1) / double_area[:, None]
    return cot, 0.5 * double_area


def cotangent_laplacian(V, F):
    """Cotangent stiffness matrix ``K`` (positive semi-definite).

    ``K_ij = -(cot α_ij + cot β_ij) / 2`` on edges, rows summing to zero;
    ``-K`` is the usual integrated Laplace–Beltrami operator.

    Returns
    -------
    K : (n, n) scipy csr_matrix
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    cot, _ = _cotangents(V, F)
    # The angle at corner c faces the edge between the other two corners.
    i = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    j = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
    w = 0.5 * np.concatenate([cot[:, 0], cot[:, 1], cot[:, 2]])
    off = sp.coo_matrix((-w, (i, j)), shape=(n, n))
    off = off + off.T
    diag = -np.asarray(off.sum(axis=1)).ravel()
    return (off + sp.diags(diag)).tocsr()


def mass_matrix(V, F):
    """Lumped (barycentric) mass matrix: a third of each adjacent triangle's
    area per vertex, (n, n) diagonal csr."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    _, area = _cotangents(V, F)
    mass = np.bincount(F.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(V))
    return sp.diags(mass).tocsr()


def _heat_distance(V, F, sources, time_factor):
    """Heat method on the triangles F (every vertex used), distances (n,)."""
    n = len(V)
    F = np.asarray(F, dtype=np.int64)
    K = cotangent_laplacian(V, F)
    M = mass_matrix(V, F)
    E = edges(F)
    h = float(np.mean(np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)))
    t = time_factor * h * h
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    # Vertices in no triangle would make the system singular: keep them out.
    idx = np.flatnonzero(used)
    u0 = np.zeros(n)
    u0[sources] = 1.0
    A = (M + t * K)[idx][:, idx]
    u = np.zeros(n)
    u[idx] = factorize(A.tocsc()).solve((M @ u0)[idx])
    # Normalised gradient per face, pointing away from the sources.
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cross = np.cross(b - a, c - a)
    double_area = np.maximum(np.linalg.norm(cross, axis=1), 1e-300)
    N = cross / double_area[:, None]
    opp = [c - b, a - c, b - a]  # edge opposite each corner, counter-clockwise
    grad = sum(u[F[:, k]][:, None] * np.cross(N, opp[k]) for k in range(3)) / double_area[:, None]
    norm = np.linalg.norm(grad, axis=1, keepdims=True)
    X = -np.divide(grad, norm, out=np.zeros_like(grad), where=norm > 1e-300)
    # Integrated divergence at each corner i with others j, k:
    # 1/2 (cot_k (v_j - v_i)·X + cot_j (v_k - v_i)·X).
    cot, _ = _cotangents(V, F)
    P = [a, b, c]
    div = np.zeros(n)
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        val = 0.5 * (cot[:, k] * np.einsum("ij,ij->i", P[j] - P[i], X)
                     + cot[:, j] * np.einsum("ij,ij->i", P[k] - P[i], X))
        div += np.bincount(F[:, i], weights=val, minlength=n)
    # K phi = -div; K is singular by a constant per component: pin one vertex
    # of each component, then shift so the sources sit at 0.
    count, labels = connected_components(K[idx][:, idx], directed=False)
    _, first = np.unique(labels, return_index=True)
    pinned = np.zeros(len(idx), dtype=bool)
    pinned[first] = True
    free = idx[~pinned]
    phi = np.zeros(n)
    if len(free):
        phi[free] = factorize(K[free][:, free].tocsc()).solve(-div[free])
    dist = np.full(n, np.inf)
    lab_full = np.full(n, -1)
    lab_full[idx] = labels
    src_lab = np.unique(lab_full[sources])
    for c_ in src_lab[src_lab >= 0]:
        comp = lab_full == c_
        src = sources[lab_full[sources] == c_]
        dist[comp] = phi[comp] - phi[src].mean()
    return np.maximum(dist, 0.0)


def geodesic_distance(V, F, sources, region=None, method="dijkstra", time_factor=1.0):
    """Distance along the surface from every vertex to the nearest source.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    sources : (n,) bool array or (k,) int array
        The boundary the distance is measured from.
    region : (n,) bool or float array, optional
        Measure only inside this region (paths do not leave it); vertices
        outside get ``inf``.
    method : {"dijkstra", "heat"}
        ``"dijkstra"``: shortest paths along edges (the paper's way; exact
        along edges, over-estimates across them by up to ~8% on a regular
        grid, with polygonal level sets). ``"heat"``: Crane et al.'s heat
        method on the region's triangles (one backward-Euler heat step of
        time ``time_factor * h²``, normalised gradient, one Poisson solve),
        smooth level sets, small bias near the sources.
    time_factor : float
        Heat-method time step in units of the squared mean edge length.

    Returns
    -------
    (n,) float64 array
        0 at the sources, ``inf`` where no source is reachable.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    sources = np.asarray(sources)
    if sources.dtype == bool:
        sources = np.flatnonzero(sources)
    sources = sources.astype(np.int64)
    if len(sources) == 0:
        raise ValueError("geodesic distance needs at least one source vertex")
    mask = np.ones(n, dtype=bool) if region is None else _as_region(region, n)
    mask = mask.copy()
    mask[sources] = True
    if method == "dijkstra":
        G = edge_graph(V, F, mask)
        d = dijkstra(G, directed=False, indices=sources, min_only=True)
    elif method == "heat":
        Fr = F[mask[F].all(axis=1)]
        if len(Fr) == 0:
            raise ValueError("the region holds no whole triangle for the heat method")
        d = _heat_distance(V, Fr, sources, time_factor)
        # The heat solution is smooth, so it is not exactly 0 on the sources;
        # they are the boundary by definition.
        d[sources] = 0.0
    else:
        raise ValueError(f"unknown geodesic method {method!r}: use 'dijkstra' or 'heat'")
    d = np.asarray(d, dtype=np.float64)
    d[~mask] = np.inf
    return d


def linear_ramp(distance, width):
    """0 at distance 0 rising linearly to 1 at ``width``, clipped; (n,)."""
    if width <= 0:
        raise ValueError("ramp width must be positive")
    d = np.asarray(distance, dtype=np.float64)
    return np.clip(np.where(np.isfinite(d), d / width, 1.0), 0.0, 1.0)


def ramp_weights(distances, fallback=None):
    """A partition of unity from each part's distance to its boundary.

    ``w_p = (1/d_p) / sum_q (1/d_q)``, which for two parts is the linear ramp
    ``w_A = d_B / (d_A + d_B)``: 1 on A's boundary, 0 on B's, linear in the
    share of the way across. Parts whose boundary is unreachable (``inf``)
    get 0.

    Parameters
    ----------
    distances : (s, n) float array
    fallback : (n,) int array, optional
        Part for vertices that reach no boundary at all; they are split
        evenly when not given.

    Returns
    -------
    (s, n) float64 array
        Non-negative, columns summing to 1.
    """
    D = np.asarray(distances, dtype=np.float64)
    s, n = D.shape
    W = np.zeros((s, n))
    zero = D <= 0
    on_boundary = zero.any(axis=0)
    W[:, on_boundary] = zero[:, on_boundary] / zero[:, on_boundary].sum(axis=0)
    rest = ~on_boundary
    with np.errstate(divide="ignore"):
        inv = np.where(np.isfinite(D[:, rest]), 1.0 / D[:, rest], 0.0)
    total = inv.sum(axis=0)
    ok = total > 0
    sub = np.zeros_like(inv)
    sub[:, ok] = inv[:, ok] / total[ok]
    lost = np.flatnonzero(rest)[~ok]
    W[:, rest] = sub
    if len(lost):
        if fallback is None:
            W[:, lost] = 1.0 / s
        else:
            fb = np.asarray(fallback)[lost]
            W[:, lost] = 0.0
            good = fb >= 0
            W[fb[good], lost[good]] = 1.0
            W[:, lost[~good]] = 1.0 / s
    return W


def face_weights_from_vertex(F, W):
    """Per-face weights as the mean of the corners', (s, m); a partition of
    unity stays one."""
    W = np.atleast_2d(np.asarray(W, dtype=np.float64))
    return W[:, np.asarray(F, dtype=np.int64)].mean(axis=2)


def conjunction_weights(V, F, part_weights, regions=(), method="dijkstra", time_factor=1.0):
    """Per-vertex and per-face weight of every part, with ramps across the
    painted conjunctions.

    Outside every conjunction a vertex belongs wholly to its heaviest part.
    Inside a conjunction each part's weight is the :func:`ramp_weights` of
    the geodesic distances (inside the region) to the part's stretch of the
    region's rim.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    part_weights : dict name -> (n,) or (p, n) array
        Painted parts; every vertex outside the conjunctions must have some
        weight in one.
    regions : sequence of (n,) bool or float arrays
        Conjunction regions (``blend.*``), weight > 0 inside.
    method : {"dijkstra", "heat"}
    time_factor : float
        Heat-method time step, see :func:`geodesic_distance`.

    Returns
    -------
    names : list of str
    vertex_weights : (p, n) float64 array
        Columns sum to 1.
    face_weights : (p, m) float64 array
        Columns sum to 1.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    names, P = part_weight_matrix(part_weights, n)
    p = len(names)
    labels = vertex_parts(P)
    in_any = np.zeros(n, dtype=bool)
    masks = [_as_region(r, n) for r in regions]
    for mask in masks:
        in_any |= mask
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    orphans = np.flatnonzero(used & ~in_any & (labels < 0))
    if len(orphans):
        raise ValueError(f"{len(orphans)} vertices (first: {orphans[:5].tolist()}) are in no "
                         "part and no conjunction region; paint them into a part")
    W = np.zeros((p, n))
    outside = ~in_any & (labels >= 0)
    W[labels[outside], np.flatnonzero(outside)] = 1.0
    for r, mask in enumerate(masks):
        # Vertices of another conjunction are no part's boundary for this one.
        rim = region_boundary(F, mask, n, np.where(in_any & ~mask, -1, labels), p)
        if not rim.any():
            raise ValueError(f"conjunction region {r} touches no part: it has no rim "
                             "next to a painted part")
        D = np.full((p, n), np.inf)
        for k in range(p):
            if rim[k].any():
                D[k] = geodesic_distance(V, F, rim[k], mask, method, time_factor)
        W[:, mask] = ramp_weights(D[:, mask], fallback=labels[mask])
    W[:, ~used] = 0.0
    lone = ~used
    W[np.maximum(labels[lone], 0), np.flatnonzero(lone)] = 1.0
    return names, W, face_weights_from_vertex(F, W)
