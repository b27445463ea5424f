# SPDX-License-Identifier: GPL-3.0-or-later
"""Interpenetration refinement (the paper's eq. 4–7, after DRAPE).

After a morph, vertices of one part E (an ear) may end inside another part
H (the head). With ``v̂`` the vertices before refinement and ``v = v̂ + d``:

* penalty (eq. 4): for each ear vertex found inside, ``n_j·(v_i - v_j) = ε``
  with ``v_j`` its nearest head vertex and ``n_j`` that vertex's normal. The
  paper writes ``||ε + n_j·(v_i - v_j)||²``; with outward normals that would
  pull vertices *in*, so the sign is taken as ``n_j·(v_i - v_j) - ε``;
* smooth warping (eq. 5): the offsets ``d`` vary smoothly, ``||d_i - mean_{j∈N_i} d_j||²``
  (the Laplacian of the offsets, our reading of the paper's term; neighbours outside
  E have offset 0, which keeps the ear attached where it joins the head);
* damping (eq. 6): ``||d_i||²``.

``min p + w_s s + w_d d`` (eq. 7) is a sparse least-squares problem in the 3|E|
offsets, solved by one factorisation per iteration; the inside set is
re-found after each solve, and vertices that stay inside get a doubled
penalty weight, until none is inside or the iteration bound is reached.

:func:`winding_number` is an independent, exact inside test for closed
meshes (generalised winding number), used to check the result.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .mesh import edges, vertex_normals
from .solve import factorize

__all__ = [
    "winding_number",
    "inside_closed_mesh",
    "inside_by_nearest",
    "RefineResult",
    "refine_interpenetration",
    "refine_shapes",
]


def winding_number(points, V, F, chunk_elements=250_000):
    """Generalised winding number of a triangle mesh at query points.

    Sum over triangles of the signed solid angle (van Oosterom & Strackee)
    over 4π: 1 inside a closed, outward-oriented mesh, 0 outside, and a
    graceful in-between for meshes with holes.

    Parameters
    ----------
    points : (k, 3) float array
    V : (n, 3) float array
    F : (m, 3) int array
    chunk_elements : int
        Point-triangle pairs evaluated at once (memory ~ 150 bytes each;
        small chunks stay in cache and run faster than one big block).

    Returns
    -------
    (k,) float64 array
    """
    P = np.atleast_2d(np.asarray(points, dtype=np.float64))
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    corners = [V[F[:, c]].T for c in range(3)]  # 3 x (3, m): coordinates as rows
    out = np.empty(len(P))
    step = max(1, int(chunk_elements) // max(len(F), 1))
    for s in range(0, len(P), step):
        p = P[s:s + step]
        # Corner vectors relative to the points, one (k, m) array per coordinate.
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = (
            [X[i][None, :] - p[:, i, None] for i in range(3)] for X in corners)
        la = np.sqrt(ax * ax + ay * ay + az * az)
        lb = np.sqrt(bx * bx + by * by + bz * bz)
        lc = np.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
        den = (la * lb * lc + (ax * bx + ay * by + az * bz) * lc
               + (bx * cx + by * cy + bz * cz) * la + (cx * ax + cy * ay + cz * az) * lb)
        out[s:s + step] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out


def inside_closed_mesh(points, V, F, **kwargs):
    """Points inside a closed mesh (winding number > 1/2), (k,) bool."""
    return winding_number(points, V, F, **kwargs) > 0.5


def inside_by_nearest(points, V_obstacle, normals, tree=None):
    """The paper's inside test: behind the normal of the nearest vertex.

    Parameters
    ----------
    points : (k, 3) float array
    V_obstacle : (h, 3) float array
        The obstacle part's vertices.
    normals : (h, 3) float array
        Their outward unit normals.
    tree : scipy.spatial.cKDTree, optional
        Built on ``V_obstacle``, to reuse.

    Returns
    -------
    inside : (k,) bool array
        ``n_j·(p - v_j) < 0``.
    nearest : (k,) int array
        Index into ``V_obstacle``.
    depth : (k,) float array
        ``n_j·(p - v_j)`` (negative inside).
    """
    tree = cKDTree(V_obstacle) if tree is None else tree
    _, j = tree.query(np.asarray(points, dtype=np.float64))
    depth = np.einsum("ki,ki->k", normals[j], points - V_obstacle[j])
    return depth < 0, j, depth


@dataclass
class RefineResult:
    """Outcome of :func:`refine_interpenetration`.

    Attributes
    ----------
    V : (n, 3) float array
        Refined vertices (only the moving part changed).
    iterations : int
        Least-squares solves done.
    inside_counts : list of int
        Moving vertices found inside before each solve, and after the last.
    max_displacement : float
    converged : bool
        No moving vertex inside at the end.
    """

    V: np.ndarray
    iterations: int
    inside_counts: list
    max_displacement: float
    converged: bool


def _neighbour_mean_operator(F, n, moving):
    """``d_i - mean_{j∈N_i} d_j`` for i in ``moving``, over the moving
    offsets only (others are 0): (|E|, |E|) csr."""
    E = edges(F)
    A = sp.coo_matrix((np.ones(2 * len(E)), (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])),
                      shape=(n, n)).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    Am = A[moving][:, moving]
    inv_deg = 1.0 / np.maximum(deg[moving], 1)
    return (sp.identity(len(moving)) - sp.diags(inv_deg) @ Am).tocsr()


def refine_interpenetration(V, F, moving, obstacle, epsilon, w_s=1.0, w_d=0.1,
                            max_iterations=20, obstacle_faces=None, penalty_growth=2.0):
    """Push the vertices of part E out of part H (eq. 4–7).

    Parameters
    ----------
    V : (n, 3) float array
        The morphed mesh (``v̂``).
    F : (m, 3) int array
    moving : (n,) bool array or (e,) int array
        The part that is moved (E, the ear).
    obstacle : (n,) bool array or (h,) int array
        The part it must not enter (H, the head).
    epsilon : float
        How far outside (along the head normal) an offending vertex is put,
        in the mesh's length units.
    w_s, w_d : float
        Smooth-warping and damping weights (the penalty has weight 1).
    max_iterations : int
    obstacle_faces : (m,) bool array, optional
        Triangles whose normals make the head's vertex normals; by default
        those with all corners in the obstacle (so the ear's own faces do
        not tilt the head's normals where the two meet).
    penalty_growth : float
        Factor on the penalty weight of a vertex each time it is still found
        inside, so a stiff neighbourhood cannot hold it in for ever.

    Returns
    -------
    RefineResult
    """
    V0 = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V0)

    def as_index(x):
        x = np.asarray(x)
        return np.flatnonzero(x) if x.dtype == bool else x.astype(np.int64)

    moving, obstacle = as_index(moving), as_index(obstacle)
    if len(moving) == 0 or len(obstacle) == 0:
        raise ValueError("interpenetration refinement needs a non-empty moving part and obstacle")
    if np.intersect1d(moving, obstacle).size:
        raise ValueError("the moving part and the obstacle share vertices")
    if epsilon < 0 or w_s < 0 or w_d <= 0:
        raise ValueError("need epsilon >= 0, w_s >= 0 and w_d > 0 (damping keeps the "
                         "problem well-posed)")
    if obstacle_faces is None:
        in_h = np.zeros(n, dtype=bool)
        in_h[obstacle] = True
        obstacle_faces = in_h[F].all(axis=1)
    Nv = vertex_normals(V0, F[obstacle_faces]) if np.any(obstacle_faces) else vertex_normals(V0, F)
    Nh = Nv[obstacle]
    missing = np.linalg.norm(Nh, axis=1) == 0
    if missing.any():
        Nh[missing] = vertex_normals(V0, F)[obstacle[missing]]
    H = V0[obstacle]
    tree = cKDTree(H)
    e = len(moving)
    L = _neighbour_mean_operator(F, n, moving)
    base = sp.kron((w_s * (L.T @ L) + w_d * sp.identity(e)).tocsr(), sp.identity(3)).tocsr()

    d = np.zeros((e, 3))
    weight = np.zeros(e)  # penalty weight per moving vertex; 0 = not constrained
    counts = []
    iterations = 0
    while True:
        X = V0[moving] + d
        inside, j, _ = inside_by_nearest(X, H, Nh, tree)
        counts.append(int(inside.sum()))
        if not inside.any() or iterations >= max_iterations:
            break
        weight = np.where(inside, np.where(weight > 0, weight * penalty_growth, 1.0), weight)
        c = np.flatnonzero(weight > 0)
        nrm = Nh[j[c]]  # normals of the current nearest head vertices
        # Block k of the penalty: weight n nᵀ; its right-hand side weight n (ε - n·(v̂ - v_j)).
        blocks = weight[c, None, None] * nrm[:, :, None] * nrm[:, None, :]
        rows = (3 * c[:, None, None] + np.arange(3)[None, :, None]).repeat(3, axis=2)
        cols = np.swapaxes(rows, 1, 2)
        P = sp.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * e, 3 * e))
        target = epsilon - np.einsum("ki,ki->k", nrm, V0[moving[c]] - H[j[c]])
        rhs = np.zeros((e, 3))
        rhs[c] = weight[c, None] * nrm * target[:, None]
        d = factorize((base + P).tocsc()).solve(rhs.ravel()).reshape(e, 3)
        iterations += 1
    out = V0.copy()
    out[moving] = V0[moving] + d
    return RefineResult(out, iterations, counts, float(np.linalg.norm(d, axis=1).max()),
                        counts[-1] == 0)


def refine_shapes(shapes, F, moving, obstacle, epsilon, **options):
    """:func:`refine_interpenetration` on each of several shapes (a sampled
    slider's in-betweens), so a rig can store refined samples.

    Parameters
    ----------
    shapes : (k, n, 3) float array
    F : (m, 3) int array
    moving, obstacle, epsilon, **options
        As for :func:`refine_interpenetration`.

    Returns
    -------
    X : (k, n, 3) float64 array
    results : list of RefineResult
    """
    results = [refine_interpenetration(S, F, moving, obstacle, epsilon, **options)
               for S in np.asarray(shapes, dtype=np.float64)]
    return np.stack([r.V for r in results]), results
