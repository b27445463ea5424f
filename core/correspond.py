# SPDX-License-Identifier: GPL-3.0-or-later
"""Marker-guided non-rigid ICP: wrap a template onto a target (eq. 9).

The paper (Peng et al., §"Consensus Correspondence") and Sumner & Popović
(2004, §5) find deformed template vertices ``x̂`` minimising

    w_S E_S + w_I E_I + w_C E_C + w_M E_M

over per-triangle affine maps ``T_k``, each made linear in the unknowns by
Sumner's fourth vertex: triangle k gets an extra vertex along its scaled
normal, so ``T_k = Ṽ_k V_k⁻¹`` with ``V_k = [v2-v1, v3-v1, v4-v1]`` of the
template and ``Ṽ_k`` the same of the unknowns. The terms are

* ``E_S = sum_k sum_{j~k} ||T_k - T_j||²``  neighbouring maps agree,
* ``E_I = sum_k ||T_k - I||²``              maps stay near the identity,
* ``E_C = sum_i ||x̂_i - c_i||²``           vertices reach their closest valid
  target points (valid: normals within ``max_angle``; the paper's 90°),
  plus a pull from target vertices the template does not reach yet on their
  nearest compatible template vertex (see ``reverse``),
* ``E_M = sum_k ||x̂_{s_k} - m_k||²``        markers reach their partners
  (a marker vertex has no closest-point term: it knows where it goes),
* optionally (``w_rotation``, not in the paper) ``E_R = sum_k ||T_k - R_k||²``
  with ``R_k`` the rotation nearest to ``T_k`` of the last iteration: an
  as-rigid-as-possible pull for targets that are poses of the same body.

Every coordinate is a separate least-squares problem with one matrix
``A = G^T (w_S K + w_I I) G + diag(w_C c + w_M m)`` over the ``n + m``
unknowns (vertices and normal vertices): only its diagonal changes between
steps. So ``G^T K G`` and ``G^T G`` are built once. The pattern never
changes, so with cvxopt's CHOLMOD the ordering and symbolic analysis are
done once and every later factorisation redoes the numbers only (SCAPE:
0.11 s for the first, 0.035-0.05 s for each later one, against 0.44 s per
factorisation with cholespy), and every solve of a cold wrap is exact on
its own factor (``refactor_iterations``): measured in one process, that is
5-25 % quicker than the few conjugate-gradient sweeps on each level's
factor it replaced, at the same errors. With a back-end that analyses
every matrix afresh (cholespy, SuperLU: where cvxopt has no wheel) the
matrix is factored only where its diagonal jumps, at the markers-only
first solve and the first closest-point level (``refactor_ratio``), and
the other solves take at most a few conjugate-gradient sweeps
preconditioned with the last factor, warm-started from the current fit;
those inexact solves are steps of an outer iteration that finds closest
points afresh anyway. A warm start (the live wrap) solves that way too, on
the factor the last wrap left.

Folds: what the solve leaves facing away from the target is mostly pleats,
single vertices pushed across their neighbours along the surface (on SCAPE
the folded triangles' centroids lie within 0.03 edge lengths of the target,
in clusters of one or two). A last step, no solve, smooths those out: around
each triangle facing away, vertices go to their neighbours' mean and back
onto the target, and each region keeps the move only if it mends folds
(``untangle``). Measured on the benchmark's decimated and cross-shape cases,
triangles facing away: SCAPE 0 -> decimated 3 103 -> 27 of 25,000, TOSCA
dog 0 -> decimated 1 1402 -> 713 of 50,528, cat 1777 -> 1526 of 55,712,
horse -> camel 407 -> 353 of 16,843; true error and distance to the target
unchanged or slightly lower. What stays are parts on the wrong sheet of the
target (a cat's unmarked tail lying on its back), which smoothing does not
mend. The same step smooths out pleats that still face the target's way
but fold against their neighbours (``untangle_pleats``, a crease in a
render); a region that projecting back would pleat again (vertices pressed
into a crease of the target) may stay where the smoothing put it, a hair
off the surface. What pleats are left after that are re-solved locally for
the wrap's smoothness alone, the rest of the fit held (``_mend_pleats``),
and set back towards the target only as far as they stay unpleated. New
pleats with only the folds untangled -> with both pleat steps: horse ->
camel 26 -> 1, TOSCA dog 0 -> decimated 1 121 -> 2 (trimesh 1 and 24), the
mean distance to the target 0.047 -> 0.050 and 0.016 -> 0.017 % of the
diagonal.

Frames and units: the template is first brought onto the target by the
similarity that best maps its markers onto theirs, then lengths are measured
in the aligned template's mean edge length. In that unit ``w_C = 1`` pulls a
vertex to the surface about as hard as ``w_S = 1`` holds it to its
neighbours, whatever the model's size or resolution, so one schedule serves
a 400-vertex and a 30,000-vertex template alike. Results are given back in
the target's frame; figures in the report are in target units or shares of
the target's bounding-box diagonal (of the pieces that hold markers, the
vertices in triangles).

Nothing here knows Blender. Long runs report progress through a callback
and can be cancelled through another; a cancelled run raises
:class:`CorrespondenceCancelled` and returns nothing half-made.

Length: one solver, and its parts are one loop's (the operator, the
preconditioned solves, the closest points and the reverse pull, the fold
repair after the last level); split, each piece would need the others'
state passed back and forth.
"""

import functools
import re
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from .closest import SurfaceQuery
from .closest_tracking import ClosestTracker
from .deformation import cluster_neighbours, invert_frames, normal_frames, thin_triangles
from .mesh import (MeshError, bounding_box_diagonal, face_adjacency, face_normals,
                   used_vertices, vertex_components, vertex_normals)
from .solve import default_backend, factorize

__all__ = [
    "Phase",
    "paper_schedule",
    "default_schedule",
    "CorrespondenceCancelled",
    "Correspondence",
    "similarity_from_markers",
    "apply_similarity",
    "check_markers",
    "read_markers",
    "pleated_triangles",
    "WrapState",
    "correspond",
]


@dataclass(frozen=True)
class Phase:
    """One weight level of the schedule.

    Attributes
    ----------
    w_smooth, w_identity, w_closest, w_marker : float
        ``w_S, w_I, w_C, w_M`` of eq. 9; lengths are measured in the unit
        that :func:`correspond` is given (the template's mean edge length by
        default).
    iterations : int
        Most ICP iterations (closest points found afresh, then one solve) at
        this level; it stops earlier once vertices move less than the
        correspondence's ``tolerance``. A level with ``w_closest == 0`` needs
        no closest points and is solved once.
    """

    w_smooth: float = 1.0
    w_identity: float = 0.001
    w_closest: float = 0.0
    w_marker: float = 10.0
    iterations: int = 1


def paper_schedule(w_identity=0.001, closest=(1.0, 50.0), steps=4, iterations=3,
                   marker_first=10.0, marker_after=1.0):
    """The paper's weight schedule.

    First ``w_S = 1, w_C = 0, w_M = 10`` (markers lead), then ``w_C`` rising
    from 1 to 50 in four steps with ``w_S = 1, w_M = 1``, closest points found
    afresh after each solve. The paper does not give ``w_I``; 0.001 is
    Sumner & Popović's. Nor does it say in which length unit its weights
    are; here they are in the unit :func:`correspond` is given (the
    template's mean edge length by default). The steps of ``w_C`` are geometric (1, 3.7, 13.6, 50):
    the weight spans more than an order of magnitude and each step should
    tighten the fit by a similar factor.

    Returns
    -------
    tuple of Phase
    """
    levels = np.geomspace(closest[0], closest[1], steps) if steps > 1 else [closest[1]]
    return (Phase(1.0, w_identity, 0.0, marker_first, 1),) + tuple(
        Phase(1.0, w_identity, float(w), marker_after, iterations) for w in levels)


def default_schedule(iterations=4):
    """The schedule :func:`correspond` uses when given none.

    The paper's shape (markers first, then ``w_C`` rising with closest points
    found afresh) with weights measured on the shared data and on made
    creatures with known dense correspondence, in the edge-length units of
    :func:`correspond`: ``w_C`` from 0.1 to 10 in three levels of up to four
    iterations, and markers held at ``w_M = 100`` throughout (close to Sumner
    & Popović's hard marker constraints; the paper's ``w_M = 1`` in the later
    levels lets markers slide off their partners). With the other defaults
    of :func:`correspond` (pairs valid within 60°, the reverse pull) and
    against the paper as written, measured by ``benchmarks/bench_correspond.py``
    (true error = mean distance of every vertex to where it belongs, share of
    the diagonal): SCAPE pose to pose 0.0065 against 0.0083 with 0.6% of
    triangles folded against 5.6%; FAUST person to person 0.0051 against
    0.0063; made cat onto dog 0.0023 against 0.0041; markers kept within
    0.0001 against 0.001, in about the same time (both reuse factors as
    :func:`correspond` does: two factorisations a run). Folded shares here
    are from before the fold repair :func:`correspond` now runs after the
    last solve (module notes), which lowers them further.

    Parameters
    ----------
    iterations : int
        ICP iterations per level: time against accuracy. On SCAPE, 3, 4 and
        6 measured 2.8, 3.2 and 4.4 s for a true error of 0.0067, 0.0065 and
        0.0062 of the diagonal (folded triangles 0.7%, 0.4%, 0.35%).

    Returns
    -------
    tuple of Phase
    """
    return paper_schedule(closest=(0.1, 10.0), steps=3, iterations=iterations,
                          marker_first=100.0, marker_after=100.0)


class CorrespondenceCancelled(Exception):
    """The run was cancelled through its ``cancel`` callback; nothing was made."""


@dataclass
class Correspondence:
    """The template wrapped onto a target: a unified model and its report.

    Attributes
    ----------
    vertices : (n, 3) float64 array
        The deformed template, template vertex order, in the target's frame.
    closest_points : (n, 3) float64 array
        Each vertex's closest valid point on the target (the vertex itself
        where it has none): the exact closest point whose normal is within
        ``max_angle`` of the vertex's, within ``match_tolerance`` (and
        ``max_distance``, when given).
    closest_faces : (n,) int64 array
        The target triangle of that point, -1 where none is valid.
    distances : (n,) float64 array
        Distance of each vertex to the target surface (no normal test).
    similarity : (float, (3, 3) array, (3,) array)
        ``(s, R, t)`` with ``s R v + t`` taking the template's frame to the
        target's, as found from the markers before the non-rigid fit.
    report : dict
        Figures for a user, see :func:`correspond`.
    log : list of dict
        One entry per solve: phase, iteration, weights, seconds, movement.
    state : WrapState
        What a warm start (``correspond(..., start=this)``) reuses.
    """

    vertices: np.ndarray
    closest_points: np.ndarray
    closest_faces: np.ndarray
    distances: np.ndarray
    similarity: tuple
    report: dict
    log: list = field(default_factory=list)
    state: object = None

    def in_template_frame(self):
        """The deformed template mapped back by the inverse similarity, (n, 3)."""
        s, R, t = self.similarity
        return ((self.vertices - t) @ R) / s


# Marker points whose second spread (singular value) is below this share of
# their first lie on one line as far as the similarity can tell: the turn
# about that line is left to rounding.
_COLLINEAR = 1e-6


def similarity_from_markers(source, target, allow_reflection=False, name="markers",
                            sides=("the template", "the target")):
    """Least-squares similarity ``target ≈ s R source + t`` (Umeyama 1991).

    Parameters
    ----------
    source, target : (k, 3) float arrays
        Matching points, k >= 3, on either side not all at one point nor on
        one line.
    name : str
        What messages call the markers (their file).
    sides : (str, str)
        What messages call the two sides' meshes.

    Returns
    -------
    s : float
    R : (3, 3) float64 array
        A rotation (det +1) unless ``allow_reflection``.
    t : (3,) float64 array

    Raises
    ------
    MeshError
        Fewer than 3 points, or one side's points all at one point (the
        scale would be 0: the template shrank to a point, and the wrap
        blamed its edges) or on one line (the turn about it is free: the
        wrap then failed, matching 72%).
    """
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    a, b = source - mu_s, target - mu_t
    if len(a) < 3:
        raise MeshError(f"{name}: {len(a)} markers; aligning {sides[0]} with {sides[1]} needs "
                        "at least 3")
    for side, points, place in zip(sides, (a, b), (source, target)):
        spread = np.linalg.svd(points, compute_uv=False)
        # The mean of equal points can miss them by a rounding: 1e-12 of their size.
        if spread[0] <= 1e-12 * np.sqrt(len(a)) * np.abs(place).max():
            raise MeshError(f"{name}: the markers' {len(a)} vertices of {side} are all at one "
                            f"point: they cannot align {sides[0]} with {sides[1]}")
        if spread[1] <= _COLLINEAR * spread[0]:
            raise MeshError(f"{name}: the markers' {len(a)} vertices of {side} all lie on one "
                            "line, so they leave the turn about it free: add a marker off "
                            "that line")
    var_s = np.sum(a ** 2) / len(a)
    U, S, Vt = np.linalg.svd(b.T @ a / len(a))
    d = np.ones(3)
    if not allow_reflection and np.linalg.det(U) * np.linalg.det(Vt) < 0:
        d[2] = -1.0
    R = U @ np.diag(d) @ Vt
    s = float(np.sum(S * d) / var_s)
    t = mu_t - s * R @ mu_s
    return s, R, t


def apply_similarity(V, similarity):
    """``s R v + t`` for every row of ``V`` (n, 3)."""
    s, R, t = similarity
    return s * np.asarray(V, dtype=np.float64) @ R.T + t


def check_markers(markers, n_template, n_target, name="markers"):
    """Validate marker pairs and return them as an (k, 2) int64 array.

    Parameters
    ----------
    markers : (k, 2) int array-like
        ``(template vertex, target vertex)`` per pair, 0-based.
    n_template, n_target : int
        Vertex counts, for the range check.
    name : str
        Where the markers came from, for messages.

    Raises
    ------
    MeshError
        Wrong shape, an index out of range, or a template vertex used twice
        with different partners.
    """
    M = np.asarray(markers)
    if M.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if M.ndim != 2 or M.shape[1] != 2:
        raise MeshError(f"{name}: marker pairs must be an (k, 2) array, got shape {M.shape}")
    if not np.issubdtype(M.dtype, np.integer):
        if not np.all(np.equal(np.mod(M, 1), 0)):
            raise MeshError(f"{name}: marker indices must be whole numbers")
        M = M.astype(np.int64)
    M = M.astype(np.int64)
    for col, count, what in ((0, n_template, "template"), (1, n_target, "target")):
        bad = np.flatnonzero((M[:, col] < 0) | (M[:, col] >= count))
        if len(bad):
            raise MeshError(f"{name}: pair {int(bad[0])} uses {what} vertex {int(M[bad[0], col])}, "
                            f"outside 0..{count - 1} ({len(bad)} such pairs)")
    M = np.unique(M, axis=0)
    tmpl, counts = np.unique(M[:, 0], return_counts=True)
    if np.any(counts > 1):
        v = int(tmpl[counts > 1][0])
        raise MeshError(f"{name}: template vertex {v} is paired with several target vertices "
                        f"{M[M[:, 0] == v, 1].tolist()}")
    return M


# A warm start carries the last repair over to vertices whose solve moved
# less than this many mean edge lengths since the last one (SCAPE, one
# marker changed: half the vertices move under 0.002, 99 % under 0.03).
_REPLAY_REACH = 0.05
# A warm start's report and fold test track their closest points
# (core.closest_tracking) with neighbourhoods this many mean edges beyond
# each answer; the coverage, whose surface (the fit) moves, with wider ones
# and a new snapshot when a tenth of the fit moved half that since the last
# (SCAPE: 0.3 and 0.1 measured 0.26 s an update, 0.1 and 0.02 0.37 s).
_TRACK_MARGIN = 0.1
_COVERAGE_MARGIN = 0.3
_COVERAGE_RENEW = 0.1

_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
_INDEX = re.compile(r"[-+]?\d+")


def _marker_line(text):
    """The marker text of a line without comment, YAML dash and quotes; None
    for a line of another kind (a YAML key, a path, a header word)."""
    item = text
    if re.match(r"-\s", item):  # a YAML list item ('-41 5' is a negative index instead)
        item = item[1:].strip()
    if len(item) >= 2 and item[0] in "\"'" and item[-1] == item[0]:
        item = item[1:-1].strip()
    first = re.split(r"[\s,:]+", item.lstrip("\"'"), maxsplit=1)[0]
    return item if _NUMBER.fullmatch(first) else None


def read_markers(path):
    """Read marker pairs from a text file.

    Understands the formats of the shared data and of Sumner's code: one
    ``a b``, ``a, b`` or ``a:b`` pair per line (YAML list items ``- "a:b"``
    too), ``#`` comments, and a first line holding only the pair count
    (``.cons``, ``.corr``), which is then checked. Lines that hold no
    numbers (YAML keys, paths) are skipped; a line that starts with a number
    must be a pair of non-negative whole numbers. Indices are 0-based,
    template first.

    Returns
    -------
    (k, 2) int64 array

    Raises
    ------
    MeshError
        Naming the file and the line of a malformed pair (a negative or
        fractional index, one number or three, a word), or a count that
        does not match.
    """
    pairs, lines = [], []
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError as exc:
        raise MeshError(f"{path}: cannot read marker file: {exc.strerror or exc}") from exc
    declared = None
    for number, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        item = _marker_line(text) if text else None
        if item is None:
            continue
        if declared is None and not pairs and _INDEX.fullmatch(item):
            declared = int(item)
            continue
        words = [w for w in re.split(r"[\s,:]+", item) if w]

        def refuse(problem):
            return MeshError(f"{path}: line {number}: {text!r}: {problem} (a marker is a pair "
                             "of 0-based vertex indices, template first, like '12 345')")

        if len(words) != 2:
            raise refuse(f"{len(words)} {'number' if len(words) == 1 else 'values'}, "
                         "not a pair")
        for word in words:
            if not _INDEX.fullmatch(word):
                raise refuse(f"{word!r} is not a whole number")
            if int(word) < 0:
                raise refuse(f"negative vertex index {word}")
        pairs.append((int(words[0]), int(words[1])))
    if not pairs:
        raise MeshError(f"{path}: no marker pairs found (expected lines like '12 345')")
    if declared is not None and declared != len(pairs):
        raise MeshError(f"{path}: the first line says {declared} pairs, the file has {len(pairs)}")
    return np.array(pairs, dtype=np.int64)


def _transform_operator(F, n, Vinv):
    """The sparse map from unknowns to per-triangle affine maps.

    Parameters
    ----------
    F : (m, 3) int array
    n : int
        Template vertex count; normal vertex k is unknown ``n + k``.
    Vinv : (m, 3, 3) float array
        Inverse template frames.

    Returns
    -------
    G : (3m, n + m) csr_matrix
        ``(G @ y)[3k + c] = T_k[r, c]`` when ``y`` is coordinate r of the
        unknowns.
    """
    m = len(F)
    cols = np.column_stack([F, n + np.arange(m)])  # (m, 4): v1, v2, v3, v4
    # T[r, c] = sum_j (y[v_{j+1}] - y[v1]) Vinv[j, c].
    coef = np.concatenate([-Vinv.sum(axis=1)[:, None, :], Vinv], axis=1)  # (m, 4, 3)
    rows = 3 * np.arange(m)[:, None, None] + np.arange(3)[None, None, :]
    rows = np.broadcast_to(rows, (m, 4, 3))
    cols = np.broadcast_to(cols[:, :, None], (m, 4, 3))
    return sp.csr_matrix((coef.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * m, n + m))


def _face_laplacian(pairs, m):
    i, j = pairs[:, 0], pairs[:, 1]
    W = sp.coo_matrix((np.ones(2 * len(pairs)), (np.r_[i, j], np.r_[j, i])), shape=(m, m)).tocsr()
    return sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W


def _diagonal_positions(A):
    """Index into ``A.data`` of every diagonal entry of a CSC matrix, or None
    when some are not stored (a loose vertex, in no triangle, has none)."""
    n = A.shape[0]
    col = np.repeat(np.arange(n), np.diff(A.indptr))
    where = np.flatnonzero(A.indices == col)
    return where if len(where) == n else None


def _pcg(A, B, X0, precondition, tol, max_sweeps):
    """Independent preconditioned conjugate-gradient solves ``A X = B``, one
    per column, all advanced together.

    Returns
    -------
    X : array like B
    sweeps : int
    converged : bool
        Every column reached ``|r| <= tol |b|`` within ``max_sweeps``.
    """
    X = X0.copy()
    R = B - A @ X
    limit = tol * np.maximum(np.linalg.norm(B, axis=0), 1e-300)
    if np.all(np.linalg.norm(R, axis=0) <= limit):
        return X, 0, True
    Z = precondition(R)
    P = Z.copy()
    rz = np.sum(R * Z, axis=0)
    work = np.empty_like(P)  # scratch for the products of each sweep
    for sweep in range(1, max_sweeps + 1):
        AP = A @ P
        pap = np.sum(np.multiply(P, AP, out=work), axis=0)
        alpha = rz / np.where(pap > 0, pap, 1.0)
        X += np.multiply(P, alpha, out=work)
        R -= np.multiply(AP, alpha, out=AP)
        if np.all(np.linalg.norm(R, axis=0) <= limit):
            return X, sweep, True
        if sweep == max_sweeps:
            break  # the next direction would go unused: no back-substitution for it
        Z = precondition(R)
        rz_new = np.sum(np.multiply(R, Z, out=work), axis=0)
        # In place, the same sums as Z + P * beta (a + b is b + a exactly).
        P *= rz_new / np.where(rz > 0, rz, 1.0)
        P += Z
        rz = rz_new
    return X, max_sweeps, False


def pleated_triangles(V, F, pairs=None):
    """Triangles folded against their neighbours: pleats.

    A triangle is pleated when its normal points against the mean of the
    unit normals of the triangles that share an edge with it (their dot
    product is negative). It needs no target: a fit is compared with its
    template, triangle for triangle (``pleated(fit) & ~pleated(template)``
    are the pleats the fit made).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    pairs : (p, 2) int array, optional
        :func:`core.mesh.face_adjacency` of ``F``.

    Returns
    -------
    (m,) bool array
        Triangles with no edge neighbour, or zero area, are never pleated.
    """
    if pairs is None:
        pairs = face_adjacency(F)
    N = face_normals(V, F)
    m = len(F)
    around = np.zeros((m, 3))
    for c in range(3):
        around[:, c] = np.bincount(pairs[:, 0], N[pairs[:, 1], c], m) \
            + np.bincount(pairs[:, 1], N[pairs[:, 0], c], m)
    return np.einsum("ij,ij->i", N, around) < 0


def _facing_away(X, F, surface, tracker=None):
    """Triangles of ``(X, F)`` whose normal points more than 90° away from
    ``surface``'s normal at the closest point to their centroid, (m,) bool;
    the closest points from ``tracker`` (a :class:`ClosestTracker` of
    ``surface``, exact) when given."""
    _, faces, _ = (surface if tracker is None else tracker).query(X[F].mean(axis=1))
    return np.einsum("ij,ij->i", face_normals(X, F), surface.face_normals[faces]) < 0


def _vertex_graph(F, n):
    """Edge adjacency of the vertices, (n, n) float csr with ones, and each
    vertex's neighbour count (n,) (at least 1)."""
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    W = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n)).tocsr()
    W = ((W + W.T) > 0).astype(np.float64)
    return W, np.maximum(np.asarray(W.sum(axis=1)).ravel(), 1.0)


def _corners(F, faces, n):
    """The vertices (n,) bool of the triangles ``faces`` (m,) bool."""
    vertices = np.zeros(n, dtype=bool)
    vertices[F[faces].ravel()] = True
    return vertices


def _grow(W, vertices, rings):
    """``vertices`` (n,) bool and ``rings`` rings of edge neighbours around."""
    for _ in range(rings):
        vertices = vertices | ((W @ vertices.astype(np.float64)) > 0)
    return vertices


def _worth_trying(W, moving, settled):
    """The ``moving`` vertices (n,) bool whose connected region has a vertex
    that is not ``settled`` (n,) bool: a region tried before in vain, with
    nothing moved near it since, would come out the same."""
    from scipy.sparse.csgraph import connected_components

    _, region = connected_components(W[moving][:, moving], directed=False)
    open_region = np.bincount(region, weights=~settled[moving]) > 0
    out = np.zeros_like(moving)
    out[moving] = open_region[region]
    return out


def _settle(W, settled, regions, chosen, reach=3):
    """After a round, in place: the vertices of regions that gained nothing
    are settled, and nothing within ``reach`` rings of a vertex that moved
    is (a region's trials read the fit about two rings around it)."""
    inside = regions.vertex >= 0
    gained = chosen[np.maximum(regions.vertex, 0)] >= 0
    settled |= inside & ~gained
    settled &= ~_grow(W, inside & gained, reach)


class _Regions:
    """The connected regions of a set of moving vertices, and the triangles
    each region answers for: those touching its vertices (their shape
    changes) and, when ``pairs`` is given, their edge neighbours (whose
    pleat test reads them).

    Attributes
    ----------
    vertex : (n,) int array
        Region of each vertex, -1 where it does not move.
    changed : (c,) int array
        Triangles touching a moving vertex.
    touched : (t,) int array
        Triangles some region answers for; ``where`` (t,) gives the region.
    count : int
    """

    def __init__(self, W, F, moving, pairs=None):
        from scipy.sparse.csgraph import connected_components

        _, region = connected_components(W[moving][:, moving], directed=False)
        self.vertex = np.full(len(moving), -1)
        self.vertex[moving] = region
        face = self.vertex[F].max(axis=1)
        self.changed = np.flatnonzero(face >= 0)
        self._faces = None
        if pairs is not None:
            for a, b in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
                lone = (face[a] >= 0) & (face[b] < 0)
                face[b[lone]] = face[a[lone]]
            # The pairs a touched triangle's pleat test reads, in their order
            # (so its sums come out as pleated_triangles' do), renumbered
            # over the triangles they name.
            near = face >= 0
            read = pairs[near[pairs[:, 0]] | near[pairs[:, 1]]]
            self._faces = np.unique(read)
            self._pairs = np.searchsorted(self._faces, read)
            self._at = np.searchsorted(self._faces, np.flatnonzero(near))
        self.touched = np.flatnonzero(face >= 0)
        self.where = face[self.touched]
        self.count = region.max() + 1

    def tally(self, flags):
        """How many of each region's triangles ``flags`` (m,) bool marks, (count,)."""
        return np.bincount(self.where, weights=flags[self.touched], minlength=self.count)

    def pleated(self, X, F):
        """:func:`pleated_triangles` of ``(X, F)`` on the touched triangles
        (the same answer, from their neighbourhood only), False elsewhere;
        needs the ``pairs``."""
        out = np.zeros(len(F), dtype=bool)
        if len(self._faces):
            out[self.touched] = pleated_triangles(X, F[self._faces], self._pairs)[self._at]
        return out


def _smoothed(X, W, degree, moving, steps):
    """``X`` (n, 3) with the ``moving`` vertices (n,) bool taken to the mean
    of their neighbours ``steps`` times (the others held)."""
    out = X.copy()
    rows, share = W[moving], degree[moving, None]
    for _ in range(steps):
        out[moving] = (rows @ out) / share
    return out


def _untangle(X, F, surface, fixed, rounds, rings, smooth, ignore=None, template_pleats=None,
              pairs=None, tried=None, tracker=None, graph=None):
    """Smooth out folds and pleats, keeping only the moves that mend them.

    Most folds the solve leaves are pleats on the surface: a vertex pushed
    across its neighbours along the target. Around every triangle facing
    away from the target, and (with ``template_pleats``) every pleat the fit
    made (:func:`pleated_triangles` of the fit and not of the template),
    vertices (``rings`` rings wide, markers excepted) go to the mean of
    their neighbours ``smooth`` times, then onto the target's closest
    point; with ``template_pleats``, a region that gains nothing so may keep
    the smoothed positions instead, a hair off the surface: projected back,
    vertices pressed into a crease of the target pleat again. Each connected
    region of moved vertices keeps its move only if fewer of the triangles
    it touches (and their edge neighbours, whose pleat test reads them) are
    folded or pleated after it; repeated ``rounds`` times or until no region
    gains. Parts on the wrong sheet of the target (a tail lying on the back)
    are not mended this way: their regions gain nothing and stay as the
    solve left them. Triangles in ``ignore`` (thin ones, whose direction is
    noise) are never counted. ``pairs`` is :func:`core.mesh.face_adjacency`
    of ``F`` (worked out here when not given). A region that gained nothing
    is tried again only once something within three rings of it moved
    (until then its trials would come out the same). Measured on horse ->
    camel: 16 new pleats as the solve leaves them, 26 with only the folds
    mended, 9 with this. The pleats it leaves, :func:`_mend_pleats` takes on.
    ``tried`` (m,) bool marks triangles an earlier repair left as they are
    (a warm start's): their regions count as tried in vain from the start.
    ``tracker`` (a :class:`ClosestTracker` of ``surface``) answers the first
    fold test of all triangles; ``graph`` is :func:`_vertex_graph` of ``F``
    when the caller has it.

    Returns
    -------
    X : (n, 3) float64 array
    folded : (m,) bool array
        Triangles of the returned ``X`` still facing away.
    """
    n, m = len(X), len(F)
    W, degree = _vertex_graph(F, n) if graph is None else graph
    X = X.copy()
    counted = np.ones(m, dtype=bool) if ignore is None else ~ignore
    if template_pleats is not None and pairs is None:
        pairs = face_adjacency(F)
    no_pleats = np.zeros(m, dtype=bool)

    def pleats_of(Y, regions=None):
        if template_pleats is None:
            return no_pleats
        found = pleated_triangles(Y, F, pairs) if regions is None else regions.pleated(Y, F)
        return found & ~template_pleats & counted

    away = _facing_away(X, F, surface, tracker) & counted
    pleat = pleats_of(X)
    settled = np.zeros(n, dtype=bool) if tried is None else \
        _grow(W, _corners(F, tried, n), rings) & ~fixed
    for _ in range(rounds):
        moving = _grow(W, _corners(F, away | pleat, n), rings) & ~fixed
        moving = _worth_trying(W, moving, settled)
        if not moving.any():
            break
        smoothed = _smoothed(X, W, degree, moving, smooth)
        projected = smoothed.copy()
        projected[moving] = surface.query(smoothed[moving])[0]
        regions = _Regions(W, F, moving, pairs)
        changed = regions.changed
        before = regions.tally(away | pleat)
        # Each region keeps the first trial that lowers the count of folded
        # and pleated triangles around it: back onto the target, or (for
        # pleats) left where the smoothing put it.
        trials = [projected] + ([smoothed] if template_pleats is not None else [])
        chosen = np.full(regions.count, -1)
        outcomes = []
        for k, trial in enumerate(trials):
            trial_away = away.copy()
            trial_away[changed] = _facing_away(trial, F[changed], surface) & counted[changed]
            after = regions.tally(trial_away | pleats_of(trial, regions))
            chosen[(chosen < 0) & (after < before)] = k
            outcomes.append(trial_away)
        if not (chosen >= 0).any():
            break
        _take(X, away, regions, chosen, trials, outcomes)
        _settle(W, settled, regions, chosen)
        # Regions next to each other read each other's normals: the pleats
        # of the new X are counted afresh.
        pleat = pleats_of(X)
    return X, away


def _take(X, away, regions, chosen, trials, outcomes):
    """Give each region the trial ``chosen`` for it (-1: none), in place:
    its vertices' positions and its triangles' facing-away flags."""
    region_of = chosen[np.maximum(regions.vertex, 0)]
    picked = chosen[regions.where]
    for k, (trial, trial_away) in enumerate(zip(trials, outcomes)):
        take = (regions.vertex >= 0) & (region_of == k)
        X[take] = trial[take]
        accepted = regions.touched[picked == k]
        away[accepted] = trial_away[accepted]


def _mend_pleats(X, F, surface, fixed, template_pleats, pairs, smoothest, ignore=None,
                 folded=None, rings=(1, 2, 3), rounds=5, smooth=3,
                 blends=(1.0, 0.75, 0.5, 0.25, 0.0), tried=None, graph=None):
    """Mend the pleats :func:`_untangle` leaves, lifting as little off the
    target as it can.

    What the untangle leaves are pleats that neither smoothing nor going
    back onto the target mends: where the fit is pressed into a crease of
    the target, or where the template itself is nearly folded (a triangle
    at 90-120° to a neighbour tips over with little). Around them a
    different shape is tried: the one the wrap's own smoothness gives.
    Every connected region of pleats made by the fit (``template_pleats`` as
    in :func:`_untangle`: their corners and ``rings[0]`` rings around,
    markers excepted) tries three shapes: its vertices smoothed (``smooth``
    neighbour-mean steps); the pleats' corners re-solved for the smoothest
    deformation with every other vertex held (``smoothest(X, free)``, the
    wrap's smoothness and identity terms, which gives them back the
    template's local shape); the whole region re-solved so; each at every
    share in ``blends`` of the way back onto the target (1: on it, 0: where
    the shape put it). A region takes the trial that leaves it the fewest
    pleats, of equal ones the one lifting its vertices least off the
    target, if it has fewer pleats than before and no more pleats and folds
    together (a triangle both pleated and facing away counts twice): a
    pleat may become a triangle facing away, never two. Repeated ``rounds``
    times or until no region gains, then with regions ``rings[1]`` and
    ``rings[2]`` rings wide for what is still pleated; a region that gained
    nothing is tried again only when something near it moved.

    Measured (``benchmarks/bench_correspond.py``'s pleat count, new against
    the template), as the solve leaves them -> after the untangle -> after
    this: horse -> camel 16 -> 9 -> 1 (trimesh's nricp_sumner 1), SCAPE 0 ->
    decimated 3 14 -> 0 -> 0 (trimesh 4), TOSCA dog 0 -> decimated 1
    90 -> 67 -> 2 (trimesh 24); with one iteration a level 15 -> 13 -> 1,
    50 -> 7 -> 0, 158 -> 83 -> 9. The mean distance to the target went
    0.048 -> 0.050 % of the diagonal on horse -> camel and moved by less
    than 2 % elsewhere, the true and held-out errors and the folded share
    did not move; the untangle and this together take less time than the
    untangle alone did before (regions tried in vain are not retried).

    Parameters
    ----------
    X : (n, 3) float array
    F : (m, 3) int array
    surface : SurfaceQuery
        The target.
    fixed : (n,) bool array
        Vertices that never move (markers).
    template_pleats : (m,) bool array
    pairs : (p, 2) int array
        :func:`core.mesh.face_adjacency` of ``F``.
    smoothest : callable(X, free) -> (n, 3) array
    ignore : (m,) bool array, optional
        Triangles never counted (thin ones).
    folded : (m,) bool array, optional
        The counted triangles of ``X`` facing away from the target, as
        :func:`_untangle` returns them (worked out here when not given).
    tried : (m,) bool array, optional
        Triangles an earlier repair left pleated (a warm start's): their
        regions count as tried in vain from the start, at every width.
    graph : tuple, optional
        :func:`_vertex_graph` of ``F``, when the caller has it.

    Returns
    -------
    X : (n, 3) float64 array
    folded : (m,) bool array
        Triangles of the returned ``X`` facing away from the target.
    """
    n, m = len(X), len(F)
    W, degree = _vertex_graph(F, n) if graph is None else graph
    X = X.copy()
    counted = np.ones(m, dtype=bool) if ignore is None else ~ignore
    away = _facing_away(X, F, surface) & counted if folded is None else folded.copy()
    new_pleats = ~template_pleats & counted
    pleat = pleated_triangles(X, F, pairs) & new_pleats
    for width in rings:
        settled = np.zeros(n, dtype=bool) if tried is None else \
            _grow(W, _corners(F, tried, n), width) & ~fixed
        for _ in range(rounds):
            if not pleat.any():
                return X, away
            moving = _worth_trying(W, _grow(W, _corners(F, pleat, n), width) & ~fixed, settled)
            corners = _corners(F, pleat, n) & moving
            if not moving.any():
                break
            regions = _Regions(W, F, moving, pairs)
            changed, vertex_region = regions.changed, np.maximum(regions.vertex, 0)
            trials, lifts = [], []
            for shape, free in ((_smoothed(X, W, degree, moving, smooth), moving),
                                (smoothest(X, corners), corners),
                                (smoothest(X, moving), moving)):
                if not free.any():
                    continue
                on_target = shape.copy()
                on_target[free] = surface.query(shape[free])[0]
                lift = np.linalg.norm(shape[moving] - on_target[moving], axis=1)
                for t in blends:
                    trials.append(shape + t * (on_target - shape))
                    lifts.append(np.bincount(vertex_region[moving], weights=(1.0 - t) * lift,
                                             minlength=regions.count))
            pleats_before = regions.tally(pleat)
            both_before = pleats_before + regions.tally(away)
            chosen = np.full(regions.count, -1)
            fewest, least = pleats_before.copy(), np.full(regions.count, np.inf)
            outcomes = []
            for k, (trial, lift) in enumerate(zip(trials, lifts)):
                trial_away = away.copy()
                trial_away[changed] = _facing_away(trial, F[changed], surface) & counted[changed]
                trial_pleat = regions.pleated(trial, F) & new_pleats
                pleats = regions.tally(trial_pleat)
                both = pleats + regions.tally(trial_away)
                better = (pleats < pleats_before) & (both <= both_before) & (
                    (pleats < fewest) | ((pleats == fewest) & (lift < least)))
                chosen[better], fewest[better], least[better] = k, pleats[better], lift[better]
                outcomes.append(trial_away)
            if not (chosen >= 0).any():
                break
            _take(X, away, regions, chosen, trials, outcomes)
            _settle(W, settled, regions, chosen)
            pleat = pleated_triangles(X, F, pairs) & new_pleats
    return X, away


class _Problem:
    """The parts of one template-onto-target wrap that no marker changes.

    The alignment, units and the target's extent (set by the cold wrap's
    markers; warm starts after a marker change keep them), the target's
    connected pieces, the target's closest-point search, and the
    system's fixed matrices: ``G`` (unknowns to per-triangle maps), the
    smoothness ``GᵀKG``, the identity ``GᵀG``, the ties of thin triangles
    ``HᵀH``, each level's matrix without its diagonal. A warm start
    (:func:`correspond` with ``start``) reuses all of it, and the last
    factorisation.

    Thin template triangles (:func:`core.deformation.thin_triangles`: zero
    area with distinct corners, needles, zero-length edges) have no frame to
    invert: their map would be noise (zero area) or so stiff it swamps the
    system (1/height). They carry no map of their own: smoothness runs
    between the triangles around them as if they were not there, and each of
    their edges follows the mean map of those triangles (``HᵀH``); their
    normal vertices are held where they are.
    """

    def __init__(self, V_template, F_template, V_target, F_target, similarity, units,
                 backend, name, target_name, neighbours=6, marked=()):
        self.V_template, self.F_template = V_template, F_template
        self.V_target, self.F_target = V_target, F_target
        self.name, self.target_name = name, target_name
        self.similarity, self.units, self.backend = similarity, units, backend
        aligned = apply_similarity(V_template, similarity)
        count, piece_of = vertex_components(F_target, len(V_target))
        self.target_pieces = (count, piece_of)  # (count, the piece of every target vertex)
        self.target_used = used_vertices(F_target, len(V_target))  # (p,) bool: in a triangle
        surface = V_target[self._extent(aligned, marked)]
        diag = bounding_box_diagonal(surface)
        if diag <= 0:
            raise MeshError(f"{target_name}: all vertices are at one point")
        centre = 0.5 * (surface.min(axis=0) + surface.max(axis=0))
        edges = np.linalg.norm(aligned[F_template] - aligned[np.roll(F_template, 1, axis=1)],
                               axis=2)
        mean_edge = float(edges.mean())
        if mean_edge <= 0:
            raise MeshError(f"{name}: all triangle edges have zero length")
        if units == "edge":
            unit = mean_edge
        elif units == "diagonal":
            unit = diag
        else:
            raise ValueError(f"units must be 'edge' or 'diagonal', not {units!r}")
        self.diag, self.centre, self.unit, self.mean_edge = diag, centre, unit, mean_edge
        self.rel = unit / diag  # internal lengths -> shares of the target's diagonal
        F = F_template
        self.X0 = X0 = (aligned - centre) / unit
        self.T = (V_target - centre) / unit
        n, m = len(X0), len(F)
        self.n, self.m = n, m
        self.neighbours = neighbours
        # The iterations keep the candidates' first guess (see core.closest:
        # exact points there cost 1.3-2.3x the wrap and fit no better); the
        # report's distances ask for exact ones.
        self.surface = SurfaceQuery(self.T, F_target, neighbours, exact=False)
        self.target_normals = vertex_normals(self.T, F_target)
        # Vertex normals of the fit: area-weighted sums of face normals, as
        # one product with the vertex-face incidence.
        self._incidence = sp.csr_matrix((np.ones(3 * m), (F.ravel(), np.repeat(np.arange(m), 3))),
                                        shape=(n, m))

        frames = normal_frames(X0, F)
        self.thin = thin_triangles(X0, F)
        self.G = G = _transform_operator(F, n, invert_frames(frames))
        pairs = face_adjacency(F)
        self.pairs = pairs
        solid = ~self.thin
        tie_rows, tie_target = None, None
        if self.thin.any():
            cluster, around = cluster_neighbours(F, self.thin, pairs)
            # Smoothness between the triangles around each thin cluster,
            # as if it were not there.
            a, b = np.meshgrid(np.arange(len(around)), np.arange(len(around)), indexing="ij")
            same = (around[a, 0] == around[b, 0]) & (a < b)
            bridges = np.column_stack([around[a[same], 1], around[b[same], 1]])
            keep = solid[pairs[:, 0]] & solid[pairs[:, 1]]
            pairs = np.vstack([pairs[keep], bridges])
            tie_rows, tie_target = self._ties(X0, F, cluster, around)
        K = sp.kron(_face_laplacian(pairs, m), sp.identity(3), format="csr")
        self.GtKG = (G.T @ K @ G).tocsr()
        Gs = sp.diags(np.repeat(solid.astype(np.float64), 3)) @ G if self.thin.any() else G
        self.GtG = (Gs.T @ Gs).tocsr()
        self.solid_G = Gs
        # G^T e_r per coordinate: the identity term's right-hand side.
        self.identity_rhs = Gs.T @ np.tile(np.eye(3), (m, 1))
        if tie_rows is not None:
            self.HtH = (tie_rows.T @ tie_rows).tocsr()
            self.tie_rhs = tie_rows.T @ tie_target
        else:
            self.HtH, self.tie_rhs = None, None
        # Normal vertices of thin triangles appear in no term: held.
        self.held = n + np.flatnonzero(self.thin)
        # A faint pull to the current solution keeps A positive definite where a
        # piece has neither marker nor closest points (translation is then free).
        self.damping = 1e-9 * max(float(self.GtKG.diagonal().mean() + self.GtG.diagonal().mean()),
                                  1e-12)
        self.Y0 = np.vstack([X0, X0[F[:, 0]] + frames[:, :, 2]])  # (n+m, 3)
        self.bases = {}
        # The factorisation in use and what it was made for, kept between runs.
        self.factor = self.factor_diag = None
        self.factor_closest = 0.0

    def _extent(self, aligned, marked):
        """Mask (p,) of the target vertices whose box is the target's extent.

        The surface the template is placed on: vertices in triangles, of the
        pieces that hold a marker or that the template, placed by the
        markers (``aligned`` (n, 3)), overlaps. A stray vertex in no
        triangle (an OBJ's leftover) or a piece away from the template (a
        second character, a floor below) widened the diagonal every
        tolerance and figure is a share of, and so loosened the wrap (a
        floor under the dog: a failed wrap's "matched" 0.47 -> 0.75).
        """
        count, piece_of = self.target_pieces
        used = self.target_used
        if count == 1 or not used.any():
            return used
        low = np.full((count, 3), np.inf)
        high = np.full((count, 3), -np.inf)
        np.minimum.at(low, piece_of[used], self.V_target[used])
        np.maximum.at(high, piece_of[used], self.V_target[used])
        margin = 0.02 * bounding_box_diagonal(aligned)
        near = np.all((low <= aligned.max(axis=0) + margin)
                      & (high >= aligned.min(axis=0) - margin), axis=1)
        near[piece_of[np.asarray(marked, dtype=np.int64)]] = True
        extent = used & near[piece_of]
        return extent if extent.any() else used

    def _ties(self, X0, F, cluster, around):
        """Rows tying each thin triangle's edges to the mean map around it.

        Edge ``v_b - v_a`` of a thin triangle should be ``T̄ (x_b - x_a)``
        with ``T̄`` the mean of the maps of the triangles around its cluster
        (linear in the unknowns, through ``G``); one with none around keeps
        its rest edge. Returns the rows (2t, n + m) and their targets (2t, 3).
        """
        n, m = self.n, self.m
        thin = np.flatnonzero(self.thin)
        t = len(thin)
        count = np.bincount(around[:, 0], minlength=cluster.max() + 1)
        rest = np.concatenate([X0[F[thin, 1]] - X0[F[thin, 0]],
                               X0[F[thin, 2]] - X0[F[thin, 0]]])  # (2t, 3)
        head, tail = np.r_[F[thin, 1], F[thin, 2]], np.r_[F[thin, 0], F[thin, 0]]
        rows = np.arange(2 * t)
        D = sp.csr_matrix((np.r_[np.ones(2 * t), -np.ones(2 * t)],
                           (np.r_[rows, rows], np.r_[head, tail])), shape=(2 * t, n + m))
        # Donors of each row: the triangles around its triangle's cluster.
        row_cluster = np.r_[cluster[thin], cluster[thin]]
        order = np.argsort(around[:, 0], kind="stable")
        starts = np.searchsorted(around[order, 0], row_cluster)
        per = count[row_cluster]
        pair_row = np.repeat(rows, per)
        donor = around[order, 1][np.repeat(starts, per) + np.arange(per.sum())
                                 - np.repeat(np.cumsum(per) - per, per)]
        weight = rest[pair_row] / per[pair_row, None]  # (d, 3): e[c] / |donors|
        S = sp.csr_matrix((weight.ravel(), (np.repeat(pair_row, 3),
                                            (3 * donor[:, None] + np.arange(3)).ravel())),
                          shape=(2 * t, 3 * m))
        H = (D - S @ self.G).tocsr()
        target = np.where((per == 0)[:, None], rest, 0.0)
        return H, target

    def vertex_normals(self, X):
        """Area-weighted unit vertex normals of the fit ``X`` (n, 3)."""
        F = self.F_template
        N = self._incidence @ np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
        norm = np.linalg.norm(N, axis=1, keepdims=True)
        return np.divide(N, norm, out=np.zeros_like(N), where=norm > 0)

    def base(self, w_smooth, w_identity):
        """The level's matrix without its diagonal terms, canonical CSC, and
        the positions of its diagonal in ``data`` (None if some are missing)."""
        key = (w_smooth, w_identity)
        if key not in self.bases:  # levels of one schedule mostly share them
            A = w_smooth * self.GtKG + w_identity * self.GtG
            if self.HtH is not None:
                A = A + w_smooth * self.HtH
            A = A.tocsc()
            A.sum_duplicates()  # canonical: sorted, one entry per place
            # Only the diagonal changes between solves: it is added in place on
            # a copy of the level's matrix (the same sums as base + diag,
            # without a sparse addition and a conversion per solve).
            self.bases[key] = A, _diagonal_positions(A)
        return self.bases[key]

    def smoothest(self, X, free, w_smooth=1.0, w_identity=0.001):
        """The fit ``X`` (n, 3) with its ``free`` vertices (n,) bool re-solved
        for the smoothest deformation: ``w_S E_S + w_I E_I`` (thin triangles'
        ties included) least with every other vertex where ``X`` has it, no
        closest points, no markers.

        Normal vertices are rebuilt from ``X`` (the untangle moves vertices
        without them); those of triangles touching a free vertex are
        unknowns too. A free piece with no held vertex keeps its place
        through the faint damping pull of the solve.
        """
        n, F = self.n, self.F_template
        unknown = np.zeros(n + self.m, dtype=bool)
        unknown[:n] = free
        unknown[n + np.flatnonzero(free[F].any(axis=1) & ~self.thin)] = True
        idx = np.flatnonzero(unknown)
        A, _ = self.base(w_smooth, w_identity)
        columns = A[:, idx]  # symmetric: the rows of the unknowns, transposed
        # The held unknowns these rows read: vertices, and normal vertices
        # rebuilt as normal_frames does (v1 + c / sqrt|c|).
        read = np.unique(columns.indices)  # CSC: row indices
        held = np.zeros(n + self.m, dtype=bool)
        held[read[~unknown[read]]] = True
        Y = np.zeros((n + self.m, 3))
        Y[:n] = X
        faces = np.flatnonzero((held | unknown)[n:])
        c = np.cross(X[F[faces, 1]] - X[F[faces, 0]], X[F[faces, 2]] - X[F[faces, 0]])
        length = np.sqrt(np.linalg.norm(c, axis=1, keepdims=True))
        Y[n + faces] = X[F[faces, 0]] + np.divide(c, length, out=np.zeros_like(c),
                                                  where=length > 0)
        rhs = w_identity * self.identity_rhs[idx] - columns.T @ (Y * held[:, None]) \
            + self.damping * Y[idx]
        if self.tie_rhs is not None:
            rhs += w_smooth * self.tie_rhs[idx]
        inner = columns.tocsr()[idx] + self.damping * sp.identity(len(idx), format="csr")
        out = X.copy()
        out[free] = splu(inner.tocsc()).solve(rhs)[:np.count_nonzero(free)]
        return out

    @functools.cached_property
    def face_pairs(self):
        """(p, 2) int: the template's triangles that share an edge
        (:func:`core.mesh.face_adjacency`), once for this wrap and every
        warm start from it."""
        return face_adjacency(self.F_template)

    @functools.cached_property
    def vertex_graph(self):
        """The template's :func:`_vertex_graph`, once for this wrap and
        every warm start from it."""
        return _vertex_graph(self.F_template, self.n)

    @functools.cached_property
    def template_pleats(self):
        """(m,) bool: the template's own pleats (:func:`pleated_triangles`)."""
        return pleated_triangles(self.V_template, self.F_template, self.face_pairs)

    def same_inputs(self, V_template, F_template, V_target, F_target):
        return all(a.shape == b.shape and np.array_equal(a, b) for a, b in (
            (V_template, self.V_template), (F_template, self.F_template),
            (V_target, self.V_target), (F_target, self.F_target)))


@dataclass
class WrapState:
    """What a later :func:`correspond` can start from (``start=``).

    Held by a :class:`Correspondence` as ``state``; a service keeps the last
    result of a template-target pair and passes it back when a marker moves,
    appears or goes.

    Attributes
    ----------
    problem : _Problem
        The fixed parts: alignment, target search, matrices, the factor.
    unknowns : (n + m, 3) float64 array
        The fit's vertices and normal vertices, internal frame.
    markers : (k, 2) int64 array
        The markers it was fitted with.
    cold_seconds : float
        Seconds of the cold run the chain of warm starts began with.
    solved : (n + m, 3) float64 array
        The unknowns as the last solve left them, before the fold repair:
        where a warm start's iterations begin, since the solve pulls a
        repaired region back towards its own fit (from ``unknowns`` one
        iteration is not enough, from these it is).
    unmended : (m,) bool array
        Triangles the repair left folded or pleated: tried in vain, a warm
        start does not try them again until something near them moves.
    trackers : dict of str -> ClosestTracker
        The closest-point trackers of the chain (``"vertices"``: the
        report's, ``"centroids"``: the fold test's, ``"coverage"``: the
        target's vertices against the fit); shared by every warm start from
        here on (each proves its answers from its own last positions,
        whatever state asks).
    """

    problem: object
    unknowns: np.ndarray
    markers: np.ndarray
    cold_seconds: float
    solved: np.ndarray
    unmended: np.ndarray
    trackers: dict


def correspond(V_template, F_template, V_target, F_target, markers, schedule=None,
               align="similarity", max_angle=60.0, max_distance=None, tolerance=1e-4,
               match_tolerance=0.01, neighbours=6, reverse=1.0, cg_tolerance=1e-6,
               cg_sweeps=5, refactor_ratio=None, refactor_iterations=None, reverse_reach=1.0,
               units="edge",
               progress=None, cancel=None, backend=None, name="template",
               target_name="target", untangle=20, untangle_rings=1, untangle_smooth=3,
               untangle_pleats=True,
               w_rotation=0.0, start=None, warm_levels=1, warm_iterations=1,
               warm_sweeps=2, track=False):
    """Wrap the template onto the target (eq. 9).

    Parameters
    ----------
    V_template : (n, 3) float array
    F_template : (m, 3) int array
    V_target : (p, 3) float array
    F_target : (q, 3) int array
    markers : (k, 2) int array
        ``(template vertex, target vertex)`` pairs, 0-based. Three or more are
        needed for ``align="similarity"``; every connected piece of the
        template needs one unless closest points can hold it.
    schedule : sequence of Phase, optional
        Defaults to :func:`default_schedule`; :func:`paper_schedule` gives the
        paper's own numbers.
    align : {"similarity", "none"}
        Bring the template onto the target first by the similarity of the
        markers (Umeyama), or use it where it is.
    max_angle : float
        A closest pair is valid only when the normals differ by less than
        this (degrees). The paper says 90; 60 measured better on every case
        of the benchmark (SCAPE: folded triangles 2.3% -> 0.6%, largest
        distance to the target 0.015 -> 0.004 of the diagonal, true error
        0.0071 -> 0.0065), because on thin parts (fingers, ears, tails) a
        point on the far side passes a 90° test.
    max_distance : float, optional
        Also reject closest pairs farther than this share of the target's
        bounding-box diagonal, both ways (the reverse pull's too).
    tolerance : float
        An ICP level stops when no vertex moved more than this share of the
        diagonal in its last iteration.
    match_tolerance : float
        A vertex counts as matched in the report when it lies within this
        share of the diagonal of the target surface.
    neighbours : int
        Candidate triangles per closest-point query, see :class:`SurfaceQuery`.
    cg_tolerance : float
        Relative residual at which the preconditioned conjugate gradients
        stop. Each solve is one step of an iteration that finds closest points
        afresh after it, so it need not be exact.
    cg_sweeps : int
        Most conjugate-gradient sweeps per solve that reuses a factor.
    refactor_ratio : float, optional
        A level is factored afresh when its ``w_C`` is more than this many
        times the factored level's (always after the markers-only solve);
        otherwise it reuses the last factor. 1 factors every level. Default:
        every level (1.5) with a back-end that keeps its symbolic analysis
        (``"cvxopt"``: a level's numeric factorisation costs about 8
        conjugate-gradient sweeps), else 1000 (two factorisations a run).
    refactor_iterations : bool, optional
        The later ICP iterations of a level factor their matrix afresh too
        (exact solves) instead of ``cg_sweeps`` sweeps on the level's
        factor. Default: with ``"cvxopt"``, which redoes only the numbers
        (measured in one process, alternating: SCAPE 0 -> decimated 3 3.33
        -> 2.76 s, TOSCA dog 10.2 -> 7.6 s, horse -> camel 3.59 -> 3.43 s,
        a 50k-vertex made cat 30.1 -> 27.3 s, at the same errors), not with
        a back-end that analyses every matrix afresh. Warm starts keep their
        sweeps.
    reverse : float
        Weight, relative to ``w_C``, of the pull of every target vertex on its
        nearest compatible template vertex (each target vertex weighing
        n/p). It brings extremities that the template-to-target closest
        points leave short (ears, toes, a hump) onto the target. 0 turns it off.
    reverse_reach : float
        Only target vertices farther than this (in template mean edge
        lengths) from their nearest template vertex pull: where the template
        already covers the target, a nearest-vertex pull would drag template
        vertices sideways towards clusters of a denser target's vertices.
        Nor do vertices of a target piece that holds no marker and that the
        fit reaches nowhere (``pieces_left`` in the report).
    w_rotation : float or sequence of float
        Weight of a term that holds every triangle's map to its nearest
        rotation (found from the last iteration; not in the paper, an
        as-rigid-as-possible pull with the matrix of ``E_I``), in the
        closest-point levels; a sequence gives one weight per such level.
        For targets that are poses of the template's own body it cuts the
        sliding along the surface: 0.3 measured true error SCAPE 0 ->
        decimated 3 0.0068 -> 0.0057 of the diagonal, TOSCA cat 0.0185 ->
        0.0168, dog 0.0133 -> 0.0117, horse -> camel held-out markers
        0.0343 -> 0.0337 (distance to the camel 0.00048 -> 0.00059); but a
        shape that is not a pose of the template (the made cat onto the made
        dog) fits worse (0.0029 -> 0.0038), so it is off by default. The
        rotations lag one iteration, so a stiffer term wants more of them:
        1.0 with ``default_schedule(8)`` measured SCAPE 0.0045 (folded 0.18%),
        TOSCA dog 0.0088, and with 12 iterations SCAPE 0.0041 (UI and
        command line: "Rigidity").
    untangle : int
        Most rounds of the fold repair after the last solve (see the module
        notes); 0 turns it off.
    untangle_rings : int
        How many rings of vertices around a folded triangle move with it.
    untangle_smooth : int
        Neighbour-mean steps per round before the moved vertices go back
        onto the target.
    untangle_pleats : bool
        Also smooth out the pleats the fit made (:func:`pleated_triangles`
        of the fit and not of the template), a region left where the
        smoothing puts it when going back onto the target would pleat it
        again, and then mend what is left by re-solving it for the wrap's
        smoothness alone (``_mend_pleats``): new pleats, off -> on, horse ->
        camel 26 -> 1, SCAPE 0 -> decimated 3 2 -> 0, TOSCA dog 0 ->
        decimated 1 121 -> 2 (trimesh's nricp_sumner 1, 4, 24); the mean
        distance to the target 0.047 -> 0.050, 0.014 -> 0.014,
        0.016 -> 0.017 % of the diagonal, fewer triangles facing away, the
        true and held-out errors unchanged (``benchmarks/bench_correspond.py``);
        the whole repair takes 0.2-0.5 s on horse -> camel and SCAPE, 1.3 s
        on the dog (whose solve leaves 1,300 triangles facing away), less
        than the untangle alone took before regions tried in vain were left
        alone.
    progress : callable(fraction, message), optional
        Told how far the run is, 0..1, after each solve.
    cancel : callable() -> bool, optional
        Asked before each solve; when it returns True the run stops with
        :class:`CorrespondenceCancelled`.
    units : {"edge", "diagonal"}
        The length unit of the weights: the aligned template's mean edge
        length (the default: ``w_C = 1`` then pulls a vertex to the surface
        as hard as smoothness holds it to its neighbours, at any mesh
        resolution) or the target's bounding-box diagonal.
    backend : str, optional
        Solver back-end, see :mod:`core.solve`.
    start : Correspondence, optional
        An earlier result for the same template and target (its ``state``):
        the warm start of a live wrap. Its alignment, the target's search,
        the system's matrices and the last factorisation are reused, and
        only the last ``warm_levels`` closest-point levels of the schedule are
        run (``warm_iterations`` each), from its last solve, with the markers
        given now (moved, added or removed ones); its fold repair is carried
        over where the solve barely moved, and what it could not mend is not
        tried again until something near it moves. The report's
        ``warm_start`` says what was reused and how many seconds it saved
        against the cold run the chain began with.
    warm_levels : int
        Closest-point levels a warm start runs (the schedule's last ones).
    track : bool
        Take, in this cold run, the closest-point neighbourhoods that warm
        starts from it track (:mod:`core.closest_tracking`), so that the
        first of them is as quick as the later ones (a live wrap's first
        wrap: SCAPE 2.7 -> 3.3 s here, its first warm start 0.87 -> 0.25 s).
        The answers are those of a run without. A warm start always tracks.
    warm_iterations, warm_sweeps : int
        ICP iterations per level and conjugate-gradient sweeps per solve of
        a warm start (a cold run's: the schedule's iterations, solved
        exactly with ``refactor_iterations``, else with ``cg_sweeps``).
        The solve it starts from has converged with the old markers: one
        iteration of two sweeps lands where the level's four exact ones do
        (``benchmarks/bench_live_wrap.py``: the same gap to the cold wrap
        and a true error at or below it, on SCAPE and the made cat). Started
        from the repaired fit instead, one iteration drifted the made cat's
        true error by 6 % when nothing changed (the solve pulls a repaired
        region back); from the solve it moves 9e-5 of the diagonal on average.
    name, target_name : str
        Used in messages.

    Returns
    -------
    Correspondence
        ``report`` holds ``mean_distance``, ``max_distance`` (target units),
        ``mean_distance_rel``, ``max_distance_rel`` (shares of the target's
        bounding-box diagonal), ``matched`` (share of template vertices within
        ``match_tolerance`` with a valid closest point), ``marker_mean``,
        ``marker_max`` (marker residuals, target units; ``marker_mean_rel``,
        ``marker_max_rel`` as shares of the diagonal), ``coverage_mean_rel``,
        ``coverage_max_rel`` (target vertices to the wrapped surface, shares of
        the diagonal; pieces left out, below, not counted), ``flipped``
        (share of triangles whose normal points more than 90° away from the
        target surface normal at the closest point to their centroid: folds;
        after ``untangle``; thin triangles left out), ``thin_triangles``
        (template triangles too thin for a frame,
        see :class:`_Problem`), ``seconds`` and ``solves``,
        ``pieces_left`` and ``pieces_left_vertices`` (pieces of the target
        with no marker that the fit reaches nowhere: they do not pull the
        template, and ``warnings`` says so); after a warm start also
        ``warm_start``. ``state`` holds what a warm start reuses.
    """
    t_start = time.perf_counter()
    V_template = np.asarray(V_template, dtype=np.float64)
    V_target = np.asarray(V_target, dtype=np.float64)
    F_template = np.asarray(F_template, dtype=np.int64)
    F_target = np.asarray(F_target, dtype=np.int64)
    for V, F, label in ((V_template, F_template, name), (V_target, F_target, target_name)):
        if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
            raise MeshError(f"{label}: vertices must be a non-empty (n, 3) array, got {V.shape}")
        if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
            raise MeshError(f"{label}: has no triangles")
        if F.min() < 0 or F.max() >= len(V):
            raise MeshError(f"{label}: triangles use vertex indices outside 0..{len(V) - 1}")
        if not np.isfinite(V).all():
            raise MeshError(f"{label}: has NaN or infinite vertex coordinates")
    M = check_markers(markers, len(V_template), len(V_target), f"markers {name}->{target_name}")
    if backend is None:
        backend = default_backend(refactoring=True)
    if refactor_ratio is None:
        refactor_ratio = 1.5 if backend == "cvxopt" else 1000.0
    if refactor_iterations is None:
        refactor_iterations = backend == "cvxopt"
    schedule = tuple(default_schedule() if schedule is None else schedule)
    if not schedule:
        raise ValueError("the schedule has no phases")

    warm = start is not None
    if warm:
        state = getattr(start, "state", start)
        if not isinstance(state, WrapState):
            raise ValueError("start must be a Correspondence (or its state) of an earlier run")
        problem = state.problem
        if not problem.same_inputs(V_template, F_template, V_target, F_target):
            raise ValueError(f"start is a wrap of other meshes than {name} -> {target_name}: "
                             "a warm start needs the same template and target")
        Y = state.solved.copy()
        closest_levels = [k for k, ph in enumerate(schedule) if ph.w_closest > 0]
        if not closest_levels:
            raise ValueError("a warm start needs a schedule with a closest-point level")
        run = closest_levels[-max(1, int(warm_levels)):]
        cold_seconds = state.cold_seconds
    else:
        # Frames: template -> target by the markers' similarity; lengths in the
        # aligned template's mean edge length (see the module notes).
        if align == "similarity":
            similarity = similarity_from_markers(V_template[M[:, 0]], V_target[M[:, 1]])
        elif align == "none":
            similarity = (1.0, np.eye(3), np.zeros(3))
        else:
            raise ValueError(f"align must be 'similarity' or 'none', not {align!r}")
        problem = _Problem(V_template, F_template, V_target, F_target, similarity, units,
                           backend, name, target_name, neighbours, marked=M[:, 1])
        Y = problem.Y0.copy()
        run = list(range(len(schedule)))
        cold_seconds = None
    n, m, F = problem.n, problem.m, F_template
    rel, unit, T = problem.rel, problem.unit, problem.T
    surface = problem.surface
    marker_positions = T[M[:, 1]]
    is_marker = np.zeros(n, dtype=bool)
    is_marker[M[:, 0]] = True
    limit = None if max_distance is None else max_distance / rel
    reach = reverse_reach * problem.mean_edge / unit
    reverse_share = n / len(T)
    target_normals = problem.target_normals
    piece_count, piece_of = problem.target_pieces
    marked_pieces = np.zeros(piece_count, dtype=bool)
    marked_pieces[piece_of[M[:, 1]]] = True

    def reverse_pull(X, normals):
        """Target vertices pulling their nearest compatible template vertex.

        Returns per-vertex spring weights (n,) and weighted target sums (n, 3),
        so the term stays on the diagonal of A. Each target vertex weighs
        n/p (p: the target vertices of the pieces taking part), so both
        directions weigh alike whatever the vertex counts.
        """
        tree = cKDTree(X)
        first, _ = tree.query(T)
        pulls = first > reach
        if piece_count > 1:
            # A piece of the target that holds no marker and that the fit
            # reaches nowhere is not the template's to cover (a prop, a
            # floor, a second character): pulled towards, it dragged the
            # template off its own target at exit 0 (a dog copy 2 m away:
            # 3.4 % of the diagonal off on average, 95 % at worst).
            reached = marked_pieces.copy()
            reached[piece_of[~pulls]] = True
            taking_part = reached[piece_of]
            pulls &= taking_part
            share = n / max(1, np.count_nonzero(taking_part))
        else:
            share = reverse_share
        far = np.flatnonzero(pulls)
        k = min(4, n)
        dist, near = tree.query(T[far], k=k)
        near, dist = near.reshape(len(far), k), dist.reshape(len(far), k)
        ok = np.einsum("ijk,ik->ij", normals[near], target_normals[far]) \
            > np.cos(np.radians(max_angle))
        pick = np.argmax(ok, axis=1)
        rows = np.arange(len(far))
        # Only target vertices the template does not reach yet pull: where the
        # template covers the target, this nearest-vertex pull would drag its
        # vertices sideways towards the target's vertex clusters.
        has = ok[rows, pick] & (dist[rows, pick] > reach)
        if limit is not None:
            # max_distance bounds both directions: a pair farther apart is no
            # match either way.
            has &= dist[rows, pick] <= limit
        j = near[rows, pick][has]
        pulling = far[has]
        weights = np.bincount(j, minlength=n) * share
        sums = np.stack([np.bincount(j, weights=T[pulling, a], minlength=n) for a in range(3)], 1)
        return weights, sums * share

    def find_closest(X, unfiltered=False, exact=None, reach=None, tracker=None):
        """Closest valid target points (n, 3), their faces (n,), validity (n,)
        and the template's vertex normals (n, 3); with ``unfiltered`` also
        the distances to the target without the normal test (n,). Valid:
        compatible, and within ``max_distance`` and ``reach`` if given."""
        normals = problem.vertex_normals(X)
        bound = limit if reach is None else reach if limit is None else min(limit, reach)
        # The query leaves points beyond the bound out (face -1) itself.
        if tracker is not None:
            pts, faces, dist, *surface_distance = tracker.query(
                X, normals, max_angle, unfiltered, max_distance=bound)
        else:
            pts, faces, dist, *surface_distance = surface.query(
                X, normals, max_angle, unfiltered, max_distance=bound, exact=exact)
        return (pts, faces, faces >= 0, normals) + tuple(surface_distance)

    def level_iterations(k):
        """ICP iterations level k runs: one for a marker-only level."""
        if schedule[k].w_closest == 0:
            return 1
        return min(max(1, int(schedule[k].iterations)),
                   max(1, int(warm_iterations)) if warm else np.inf)

    trackers = state.trackers if warm else {}
    edge = problem.mean_edge / unit
    for key in ("vertices", "centroids") if warm else ("vertices",) if track else ():
        if key not in trackers:
            trackers[key] = ClosestTracker(surface, _TRACK_MARGIN * edge)
    total_steps = sum(level_iterations(k) for k in run)
    log, step = [], 0
    valid = np.zeros(n, dtype=bool)
    for phase_index in run:
        phase = schedule[phase_index]
        iterations = level_iterations(phase_index)
        closest_levels = sum(ph.w_closest > 0 for ph in schedule[:phase_index])
        if phase.w_closest <= 0:
            w_rot = 0.0
        elif np.ndim(w_rotation):
            w_rot = float(w_rotation[min(closest_levels, len(w_rotation) - 1)])
        else:
            w_rot = float(w_rotation)
        base, base_diagonal = problem.base(phase.w_smooth, phase.w_identity + w_rot)
        for it in range(iterations):
            if cancel is not None and cancel():
                raise CorrespondenceCancelled(f"correspondence {name}->{target_name} cancelled")
            t0 = time.perf_counter()
            X = Y[:n]
            diag_w = np.full(n + m, problem.damping)
            rhs = phase.w_identity * problem.identity_rhs + problem.damping * Y
            if problem.tie_rhs is not None:
                rhs += phase.w_smooth * problem.tie_rhs
            # Held unknowns (thin triangles' normal vertices) stay put.
            diag_w[problem.held] += 1.0
            rhs[problem.held] += Y[problem.held]
            if w_rot > 0:
                # Each map held to its nearest rotation, lagged one iteration.
                TT = (problem.G @ Y).reshape(m, 3, 3)
                U, _, Vt = np.linalg.svd(TT)
                flip = np.linalg.det(U @ Vt) < 0
                U[flip, :, 2] *= -1
                rhs += w_rot * (problem.solid_G.T @ (U @ Vt).reshape(3 * m, 3))
            if phase.w_closest > 0:
                closest, cfaces, valid, template_normals = find_closest(X)
                # A marker vertex knows where it goes: no closest point for it.
                w = phase.w_closest * (valid & ~is_marker)
                diag_w[:n] += w
                rhs[:n] += w[:, None] * closest
                if reverse > 0:
                    rw, rsum = reverse_pull(X, template_normals)
                    rw = phase.w_closest * reverse * rw * ~is_marker
                    diag_w[:n] += rw
                    rhs[:n] += phase.w_closest * reverse * rsum * ~is_marker[:, None]
            if phase.w_marker > 0 and len(M):
                np.add.at(diag_w, M[:, 0], phase.w_marker)
                np.add.at(rhs, M[:, 0], phase.w_marker * marker_positions)
            if base_diagonal is None:
                A = (base + sp.diags(diag_w)).tocsc()
            else:
                A = base.copy()
                A.data[base_diagonal] += diag_w
            sweeps = 0
            factor = problem.factor
            if it == 0 and not warm and (
                    factor is None or phase.w_closest > refactor_ratio * problem.factor_closest
                    or (problem.factor_closest == 0 and phase.w_closest > 0)):
                # A level whose weights are far from the factored ones: factor
                # afresh. Closer levels are solved on the old factor (below).
                # Every level's matrix has the same pattern: a back-end that
                # keeps the symbolic analysis redoes only the numbers.
                factor = factorize(A, backend) if factor is None else factor.refactor(A)
                problem.factor, problem.factor_diag = factor, diag_w
                problem.factor_closest = phase.w_closest
                Y_new, how = factor.solve(rhs), "factor"
            elif np.array_equal(diag_w, problem.factor_diag):
                Y_new, how = factor.solve(rhs), "reuse"
            elif refactor_iterations and not warm:
                # Only the numbers again (the pattern's analysis is kept):
                # cheaper than the sweeps on the level's factor, and exact.
                factor.refactor(A)
                problem.factor_diag = diag_w
                Y_new, how = factor.solve(rhs), "refactor"
            else:
                # The matrix differs from the factored one on its diagonal
                # only: where closest pairs changed, and by the change of w_C
                # between levels. So the factor is a good preconditioner, and
                # since each solve is one step of an iteration that finds
                # closest points afresh after it, a few sweeps will do (the
                # outer iterations converge to the same fit as exact solves:
                # measured on the benchmark's cases).
                Y_new, sweeps, _ = _pcg(A, rhs, Y, factor.solve, cg_tolerance,
                                        warm_sweeps if warm else cg_sweeps)
                how = "pcg"
            moved = float(np.max(np.linalg.norm(Y_new[:n] - Y[:n], axis=1)))
            Y = Y_new
            step += 1
            log.append({"phase": phase_index, "iteration": it, "w_smooth": phase.w_smooth,
                        "w_identity": phase.w_identity, "w_closest": phase.w_closest,
                        "w_marker": phase.w_marker, "valid": float(valid.mean()),
                        "moved_rel": moved * rel, "solver": how, "cg_sweeps": sweeps,
                        "seconds": time.perf_counter() - t0})
            if progress is not None:
                progress(step / total_steps, f"phase {phase_index + 1}/{len(schedule)}, "
                         f"iteration {it + 1}: moved {moved * rel:.2e} of the diagonal")
            if phase.w_closest > 0 and moved * rel < tolerance:
                break
        step = sum(level_iterations(k) for k in run[:run.index(phase_index) + 1])

    X = Y[:n]
    tried = None
    if warm:
        # The last repair, carried over where this solve barely moved from the
        # last one: what it mended stays mended, and the untangle below finds
        # only what is new (SCAPE: 24 folds and 2 pleats to look at instead
        # of 116 and 15). What it tried in vain is not tried again.
        still = np.linalg.norm(X - state.solved[:n], axis=1) < _REPLAY_REACH * edge
        X = X + (state.unknowns[:n] - state.solved[:n]) * still[:, None]
        tried = state.unmended
    if untangle > 0:
        X, folded = _untangle(X, F, surface, is_marker, untangle, untangle_rings,
                              untangle_smooth, problem.thin,
                              problem.template_pleats if untangle_pleats else None,
                              problem.face_pairs if untangle_pleats else None, tried=tried,
                              tracker=trackers.get("centroids"), graph=problem.vertex_graph)
        if untangle_pleats:
            last = schedule[run[-1]]
            X, folded = _mend_pleats(
                X, F, surface, is_marker, problem.template_pleats, problem.face_pairs,
                functools.partial(problem.smoothest, w_smooth=last.w_smooth,
                                  w_identity=last.w_identity), problem.thin, folded, tried=tried,
                graph=problem.vertex_graph)
    else:
        folded = _facing_away(X, F, surface, trackers.get("centroids")) & ~problem.thin
    # Exact, and sought within the match tolerance only: a vertex whose
    # compatible points are all farther is unmatched whatever they are, and
    # an exact search without a bound would cross the whole surface for it
    # (a template whose normals face away from the target's: every vertex).
    closest, cfaces, valid, _, dist = find_closest(X, unfiltered=True, exact=True,
                                                   reach=match_tolerance / rel,
                                                   tracker=trackers.get("vertices"))
    # Figures over the vertices of the surface: a loose vertex (in no
    # triangle) only follows the alignment and says nothing about the fit.
    on_surface = used_vertices(F, n)
    d_used = dist[on_surface]
    target_mask = problem.target_used
    target_used = T[target_mask]
    if "coverage" in trackers:
        coverage = trackers["coverage"].query(target_used, V=X)[2]
    else:
        wrapped = SurfaceQuery(X, F, problem.neighbours)
        if warm or track:
            trackers["coverage"] = ClosestTracker(wrapped, _COVERAGE_MARGIN * edge,
                                                  renew_share=_COVERAGE_RENEW)
            coverage = trackers["coverage"].query(target_used)[2]
        else:
            coverage = wrapped.distances(target_used)
    # Target pieces left out of the pull (see reverse_pull), by where the fit
    # ended: no marker on them and no point of theirs within reach of it.
    left = np.zeros(piece_count, dtype=bool)
    if piece_count > 1:
        nearest = np.full(piece_count, np.inf)
        np.minimum.at(nearest, piece_of[target_mask], coverage)
        left = ~marked_pieces & (nearest > reach) & np.isfinite(nearest)
    left_out = left[piece_of[target_mask]]
    left_vertices = int(np.count_nonzero(left_out))
    # What the template covers is measured on what it was to cover.
    covered = coverage[~left_out]
    warnings = []
    if left.any():
        warnings.append(
            f"{target_name}: {int(left.sum())} of its {piece_count} pieces ({left_vertices} "
            f"vertices) hold no marker and lie away from the wrapped {name}: they were left out "
            "of the wrap (a prop, a floor, another character?); give such a piece a marker "
            "pair if the template should cover it")
    # Folded triangles: facing away from the target surface they lie on;
    # thin ones have no direction to face.
    solid = ~problem.thin
    flipped = float(np.mean(folded[solid])) if solid.any() else 0.0
    marker_err = np.linalg.norm(X[M[:, 0]] - marker_positions, axis=1) if len(M) else np.zeros(1)

    if track and not warm:
        # The fold test's neighbourhoods too, taken now (this run's own fold
        # test keeps the first guess: its answers are those of track=False).
        trackers["centroids"] = ClosestTracker(surface, _TRACK_MARGIN * edge)
        trackers["centroids"].query(X[F].mean(axis=1))
    out = X * unit + problem.centre
    seconds = time.perf_counter() - t_start
    report = {
        "template": name, "target": target_name,
        "vertices": n, "triangles": m, "target_vertices": len(V_target),
        "markers": int(len(M)),
        "mean_distance": float(d_used.mean() * unit), "max_distance": float(d_used.max() * unit),
        "mean_distance_rel": float(d_used.mean() * rel),
        "max_distance_rel": float(d_used.max() * rel),
        "matched": float(np.mean((valid & (dist * rel <= match_tolerance))[on_surface])),
        "marker_mean": float(marker_err.mean() * unit), "marker_max": float(marker_err.max() * unit),
        "marker_mean_rel": float(marker_err.mean() * rel),
        "marker_max_rel": float(marker_err.max() * rel),
        "coverage_mean_rel": float(covered.mean() * rel),
        "coverage_max_rel": float(covered.max() * rel),
        "flipped": flipped, "thin_triangles": int(problem.thin.sum()),
        "target_diagonal": problem.diag, "unit": unit,
        "seconds": seconds, "solves": len(log),
        "pieces_left": int(left.sum()), "pieces_left_vertices": left_vertices,
        "warnings": warnings,
    }
    if warm:
        report["warm_start"] = {
            "levels": len(run), "solves": len(log), "cold_seconds": cold_seconds,
            "saved_seconds": cold_seconds - seconds,
            "reused": ["alignment", "target search", "system matrices", "factorisation"]}
    # The repaired fit, the solve it came from (where a later warm start
    # begins, carrying the repair over) and what the repair left.
    unmended = folded | (pleated_triangles(X, F, problem.face_pairs) & ~problem.template_pleats
                         & ~problem.thin)
    state = WrapState(problem, np.vstack([X, Y[n:]]), M,
                      seconds if cold_seconds is None else cold_seconds, Y.copy(), unmended,
                      trackers)
    return Correspondence(out, closest * unit + problem.centre, cfaces, dist * unit,
                          problem.similarity, report, log, state)
