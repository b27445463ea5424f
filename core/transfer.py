# SPDX-License-Identifier: GPL-3.0-or-later
"""Deformation transfer between meshes of different topology (Sumner & Popović 2004, §3-5).

A source in its rest shape ``S0`` and in poses ``S1 .. Sk`` (shape keys, an
animation's frames), a target ``T0`` with other vertices and triangles. Each
pose is carried onto the target as a *deformation*, not a displacement:

1. **Triangle correspondence** (§5, :func:`triangle_correspondence`): the
   source is wrapped onto the target with :func:`core.correspond.correspond`
   (the markers' similarity, then the marker-guided non-rigid ICP), and
   triangles are paired by centroid proximity with compatible normals, both
   ways: every target triangle takes its nearest compatible wrapped-source
   triangle, every source triangle its nearest compatible target triangle.
   So every target triangle has at least one source triangle, and every
   source triangle is used. A target triangle with no compatible partner
   within reach (a wrap fold, a piece inside another) still takes its
   nearest source triangle, so the solve stays defined, and is reported.
2. **Transfer** (§3-4, :class:`TransferSetup`): for every source triangle
   the deformation gradient ``Q_i = S̃_i S̃0_i⁻¹`` of each pose (frames
   completed by Sumner's normal vertex, :mod:`core.deformation`); the
   target's vertices ``x`` minimise ``Σ_j Σ_{i∈M_j} ||T_j(x) - Q_i||²_F``
   with ``T_j = T̃_j T̃0_j⁻¹`` linear in the target's vertices and normal
   vertices.

The matrix depends on the target and the pairs only, so it is built once
and factored once, and every pose is a right-hand side of one batched solve.
Each normal vertex appears in its own triangle's term alone, so it is
eliminated per triangle in closed form before anything is assembled: with
``k`` the normal vertex's row of ``T̃0_j⁻¹`` and ``P_j = I - k̂k̂ᵀ``, the term
of triangle j on its three corners is ``w_j K_j P_j K_jᵀ`` (``K_j`` the
corners' rows) and its right-hand side ``w_j K_j P_j Q̄_jᵀ``. The system is
then over the target's vertices only (21,887 unknowns on the camel, not
65,701), and the part of a gradient along the normal-vertex direction,
which the free normal vertex absorbs exactly, never enters it. The sum over
``M_j`` is ``|M_j| ||T_j - Q̄_j||²`` plus a constant, ``Q̄_j`` the mean of the
partners' gradients; so the source gradients pass through one sparse map to
the right-hand side, built once as well.

The gradients fix everything but one translation per connected piece of the
target. Each piece is placed where the pose's own movement takes it: its
centroid moves by the mean, over its vertices, of the displacement of their
nearest wrapped-source vertex carried through the wrap's similarity (the
same displacement :meth:`TransferSetup.displacement_copy` copies vertex by
vertex). A piece of the target (eyes, teeth) thus follows the part of the
source it lies on, and its shape follows the gradients of the source
triangles nearest to it. Triangles of zero area carry no gradient and are
left out; a vertex in no other triangle (or in none) moves with the
displacement copy. Non-manifold edges and duplicated triangles need nothing
special: each triangle is a term of its own.

Frames: gradients are taken in world coordinates, as Sumner does for his
horse, camel, cat and lion, which stand in one frame (same up and forward).
For a source and target posed in different frames, ``frame="markers"``
conjugates every gradient by the rotation of the markers' similarity.

Everything here is numpy and scipy. A :class:`TransferSetup` pickles
without its factor, which is rebuilt when first needed (a worker that
receives it pays one factorisation, no correspondence).

Length: the pairing, the set-up and the two per-pose answers (the transfer
and the displacement copy it is measured against) share the pairs, the
reduced terms and the pieces; kept together so one set-up carries them.
"""

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .correspond import correspond, default_schedule
from .deformation import invert_frames, normal_frames
from .errors import InputError
from .mesh import (MeshError, bounding_box_diagonal, face_adjacency, face_normals,
                   vertex_components)
from .solve import default_backend, factorize

__all__ = [
    "TransferError",
    "check_poses",
    "TriangleCorrespondence",
    "transfer_wrap_options",
    "pair_triangles",
    "triangle_correspondence",
    "TransferSetup",
    "transfer",
    "displacement_copy",
]


class TransferError(InputError):
    """A source, target or pose the transfer cannot use; the message names it."""


def transfer_wrap_options(quality="accurate"):
    """The options of :func:`core.correspond.correspond` the transfer wraps with.

    Parameters
    ----------
    quality : {"accurate", "fast"}
        ``"accurate"``: the correspondence's defaults plus its rigidity term
        (``w_rotation=1``, eight iterations per level, as its documentation
        pairs them). Each source triangle is held near a rotation while it
        slides onto the target, so the source's parts keep their proportions
        between the markers and a joint lands where the markers around it put
        it, instead of wherever the closest points drag it. Measured on the
        development poses (horse-01 onto the camel, cat-01 onto the lion),
        mean distance to Sumner's own transfer as a share of the target's
        diagonal: camel 0.0149 -> 0.0137, lion 0.0079 -> 0.0063; and on the
        poses kept for checking (02) 0.0183 -> 0.0161 and 0.0065 -> 0.0060.
        ``"fast"``: one ICP iteration per level and no rigidity, four to five
        times less wrap time (``benchmarks/bench_transfer.py`` prints both).

    Returns
    -------
    dict
    """
    if quality == "accurate":
        return {"w_rotation": 1.0, "schedule": default_schedule(8)}
    if quality == "fast":
        return {"schedule": default_schedule(1)}
    raise ValueError(f"quality must be 'accurate' or 'fast', not {quality!r}")


def _check_mesh(V, F, name):
    """Vertices (n, 3) float64 and triangles (m, 3) int64, or a TransferError."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
        raise TransferError(f"{name}: vertices must be a non-empty (n, 3) array, "
                            f"got shape {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise TransferError(f"{name}: has no triangles")
    if not np.issubdtype(F.dtype, np.integer):
        raise TransferError(f"{name}: triangle indices must be integers, got {F.dtype}")
    F = F.astype(np.int64)
    if F.min() < 0 or F.max() >= len(V):
        raise TransferError(f"{name}: triangles use vertex indices outside 0..{len(V) - 1}")
    bad = np.flatnonzero(~np.isfinite(V).all(axis=1))
    if len(bad):
        raise TransferError(f"{name}: {len(bad)} vertices have NaN or infinite coordinates "
                            f"(first: {bad[:5].tolist()})")
    return V, F


def _regular_triangles(V, F, rcond=1e-10):
    """Triangles whose normal frame is invertible, (m,) bool: not of zero
    area, not with a repeated corner (the test of :func:`invert_frames`)."""
    X = normal_frames(V, F)
    det = np.abs(np.linalg.det(X))
    return det > rcond * np.prod(np.linalg.norm(X, axis=1), axis=1)


def _nearest_compatible(query_points, query_normals, points, normals, cos_min, reach, candidates):
    """For each query, the nearest of ``points`` (among the ``candidates``
    nearest) whose normal is within the angle and which lies within
    ``reach``; -1 where none is. Returns (q,) int64.

    Most queries find theirs among the first few, so the search asks for
    four and goes to ``candidates`` only for the rest (3x faster on the
    camel than asking every query for 16)."""
    tree = cKDTree(points)
    found = np.full(len(query_points), -1, dtype=np.int64)
    todo = np.arange(len(query_points))
    for k in sorted({min(4, candidates, len(points)), min(candidates, len(points))}):
        dist, idx = tree.query(query_points[todo], k=k, distance_upper_bound=reach)
        idx = idx.reshape(len(todo), k)
        hit = idx < len(points)
        safe = np.where(hit, idx, 0)
        ok = hit & (np.einsum("qkd,qd->qk", normals[safe], query_normals[todo]) > cos_min)
        first = np.argmax(ok, axis=1)
        rows = np.arange(len(todo))
        good = ok[rows, first]
        found[todo[good]] = safe[rows, first][good]
        # Only queries whose k nearest all lay within reach can have more.
        todo = todo[~good & hit[:, -1]]
        if len(todo) == 0:
            break
    return found


def pair_triangles(X_source, F_source, V_target, F_target, max_angle=90.0, reach=0.02,
                   candidates=16, source_mask=None, target_mask=None):
    """Sumner's triangle correspondence between a wrapped source and a target.

    Parameters
    ----------
    X_source : (n_s, 3) float array
        The source wrapped onto the target (in the target's frame).
    F_source : (m_s, 3) int array
    V_target : (n_t, 3) float array
    F_target : (m_t, 3) int array
    max_angle : float
        Two triangles are compatible when their normals differ by less than
        this (degrees; Sumner's 90).
    reach : float
        ... and their centroids are nearer than this share of the target's
        bounding-box diagonal.
    candidates : int
        Nearest centroids searched for a compatible one.
    source_mask, target_mask : (m,) bool arrays, optional
        Triangles that may be paired (regular ones); the others get no pairs.

    Returns
    -------
    pairs : (p, 2) int64 array
        ``(source triangle, target triangle)``, unique, sorted. Each source
        triangle's nearest compatible target triangle and each target
        triangle's nearest compatible source triangle; a target triangle with
        none takes its nearest source triangle whatever its normal or
        distance.
    unpaired : (u,) int64 array
        Those target triangles with no compatible partner.
    """
    X_source = np.asarray(X_source, dtype=np.float64)
    V_target = np.asarray(V_target, dtype=np.float64)
    ms, mt = len(F_source), len(F_target)
    s_ids = np.arange(ms) if source_mask is None else np.flatnonzero(source_mask)
    t_ids = np.arange(mt) if target_mask is None else np.flatnonzero(target_mask)
    if len(s_ids) == 0 or len(t_ids) == 0:
        return np.zeros((0, 2), dtype=np.int64), t_ids
    Cs, Ns = X_source[F_source[s_ids]].mean(axis=1), face_normals(X_source, F_source[s_ids])
    Ct, Nt = V_target[F_target[t_ids]].mean(axis=1), face_normals(V_target, F_target[t_ids])
    cos_min = np.cos(np.radians(max_angle))
    distance = reach * bounding_box_diagonal(V_target)
    to_target = _nearest_compatible(Cs, Ns, Ct, Nt, cos_min, distance, candidates)
    to_source = _nearest_compatible(Ct, Nt, Cs, Ns, cos_min, distance, candidates)
    found_s, found_t = to_target >= 0, to_source >= 0
    lonely = np.flatnonzero(~found_t)
    _, fallback = cKDTree(Cs).query(Ct[lonely])
    pairs = np.concatenate([
        np.column_stack([s_ids[found_s], t_ids[to_target[found_s]]]),
        np.column_stack([s_ids[to_source[found_t]], t_ids[found_t]]),
        np.column_stack([s_ids[np.asarray(fallback, dtype=np.int64).reshape(-1)], t_ids[lonely]]),
    ]).astype(np.int64)
    key = np.unique(pairs[:, 0] * mt + pairs[:, 1])  # one int64 per pair: a fast unique
    return np.column_stack([key // mt, key % mt]), t_ids[lonely]


def _clusters(F, faces, V, limit=5):
    """The largest edge-connected clusters among ``faces`` of (V, F): size,
    centroid and first triangle of each, for a report."""
    if len(faces) == 0:
        return []
    sub = F[faces]
    adjacency = face_adjacency(sub)
    graph = sp.coo_matrix((np.ones(len(adjacency)), (adjacency[:, 0], adjacency[:, 1])),
                          shape=(len(faces), len(faces)))
    count, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels, minlength=count)
    out = []
    for c in np.argsort(-sizes)[:limit]:
        members = faces[labels == c]
        out.append({"triangles": int(sizes[c]), "first": int(members[0]),
                    "centroid": V[F[members]].mean(axis=(0, 1)).tolist()})
    return out


@dataclass
class TriangleCorrespondence:
    """Source and target triangles paired through a wrap; reusable for every pose.

    Attributes
    ----------
    pairs : (p, 2) int64 array
        ``(source triangle, target triangle)``.
    unpaired : (u,) int64 array
        Target triangles with no compatible source triangle (they took the
        nearest one; see :func:`pair_triangles`).
    wrapped : (n_s, 3) float64 array
        The source wrapped onto the target, source vertex order, target frame.
    similarity : (float, (3, 3) array, (3,) array)
        ``(s, R, t)`` taking the source's frame to the target's (markers).
    nearest_vertex : (n_t,) int64 array
        Each target vertex's nearest wrapped-source vertex.
    n_source, n_target : int
        Vertex counts it was made for.
    report : dict
        The wrap's report (see :func:`core.correspond.correspond`) under
        ``"wrap"``, and ``pairs``, ``unpaired``, ``unpaired_share``,
        ``unpaired_clusters`` (the largest connected groups of unpaired
        target triangles: size, first triangle, centroid), ``seconds``.
    """

    pairs: np.ndarray
    unpaired: np.ndarray
    wrapped: np.ndarray
    similarity: tuple
    nearest_vertex: np.ndarray
    n_source: int
    n_target: int
    report: dict = field(default_factory=dict)


def triangle_correspondence(V_source, F_source, V_target, F_target, markers, *,
                            max_angle=90.0, reach=0.02, wrap_options=None, progress=None,
                            cancel=None, backend=None, source_name="source",
                            target_name="target"):
    """Wrap the source onto the target and pair their triangles (Sumner §5).

    Parameters
    ----------
    V_source : (n_s, 3) float array
        The source's rest shape.
    F_source : (m_s, 3) int array
    V_target : (n_t, 3) float array
    F_target : (m_t, 3) int array
    markers : (k, 2) int array
        ``(source vertex, target vertex)`` pairs, 0-based, as for
        :func:`core.correspond.correspond`.
    max_angle, reach : float
        Pair compatibility, see :func:`pair_triangles`.
    wrap_options : dict, optional
        Options of :func:`core.correspond.correspond`; default
        :func:`transfer_wrap_options`.
    progress, cancel : callable, optional
        Passed to the wrap (which is nearly all the time).
    backend : str, optional
        Solver back-end of the wrap.
    source_name, target_name : str
        Used in messages and the report.

    Returns
    -------
    TriangleCorrespondence
    """
    t0 = time.perf_counter()
    V_source, F_source = _check_mesh(V_source, F_source, source_name)
    V_target, F_target = _check_mesh(V_target, F_target, target_name)
    options = dict(transfer_wrap_options() if wrap_options is None else wrap_options)
    # Triangles are paired where the wrapped surface lies on the target: the
    # wrap's pleat repair, which may leave a region a hair off it, would
    # cost pairs (4 of the made dog's triangles lost theirs) and mends
    # nothing the transfer shows.
    options.setdefault("untangle_pleats", False)
    try:
        wrap = correspond(V_source, F_source, V_target, F_target, markers, progress=progress,
                          cancel=cancel, backend=backend, name=source_name,
                          target_name=target_name, **options)
    except MeshError as exc:  # bad markers: the caller catches one error type
        raise TransferError(str(exc)) from exc
    X = wrap.vertices
    pairs, unpaired = pair_triangles(X, F_source, V_target, F_target, max_angle, reach,
                                     source_mask=_regular_triangles(V_source, F_source),
                                     target_mask=_regular_triangles(V_target, F_target))
    _, nearest = cKDTree(X).query(V_target)
    report = {
        "wrap": wrap.report, "source": source_name, "target": target_name,
        "pairs": int(len(pairs)), "unpaired": int(len(unpaired)),
        "unpaired_share": float(len(unpaired) / len(F_target)),
        "unpaired_clusters": _clusters(F_target, unpaired, V_target),
        "seconds": time.perf_counter() - t0,
    }
    return TriangleCorrespondence(pairs, unpaired, X, wrap.similarity,
                                  np.asarray(nearest, dtype=np.int64), len(V_source),
                                  len(V_target), report)


def _scaled_normals(P, F):
    """Sumner's normal column ``c / sqrt(|c|)`` of every triangle in every pose,
    ``c = (v2 - v1) x (v3 - v1)``, zero on degenerate triangles.

    Parameters
    ----------
    P : (k, n, 3) float array
    F : (m, 3) int array

    Returns
    -------
    (m, 3 k) float64 array
        Columns (pose, coordinate), the layout of the right-hand sides.
    """
    # One coordinate at a time on contiguous (k, n) arrays, gathered with
    # np.take: several times faster than (k, m, 3) corner arrays and np.cross.
    x, y, z = np.ascontiguousarray(np.moveaxis(P, 2, 0))
    corners = [np.ascontiguousarray(F[:, i]) for i in range(3)]
    (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) = ([np.take(c, i, axis=1) for i in corners]
                                                  for c in (x, y, z))
    ax, ay, az = x1 - x0, y1 - y0, z1 - z0
    bx, by, bz = x2 - x0, y2 - y0, z2 - z0
    c = np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=2)  # (k, m, 3)
    length = np.sqrt(np.sqrt(np.einsum("kmi,kmi->km", c, c)))[:, :, None]
    c = np.divide(c, length, out=np.zeros_like(c), where=length > 0)
    return c.transpose(1, 0, 2).reshape(len(F), -1)


def check_poses(poses, n, source_name, names):
    """Poses as a (k, n, 3) float64 array, or a TransferError naming the bad one."""
    try:
        P = np.asarray(poses, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TransferError(f"{source_name}: poses cannot be read as coordinates: {exc}") from None
    if P.ndim == 2:
        P = P[None]

    def label(i):
        return f"pose '{names[i]}'" if names is not None and i < len(names) else f"pose {i}"

    if P.ndim != 3 or P.shape[2] != 3:
        raise TransferError(f"{source_name}: poses must be (k, {n}, 3) coordinates, "
                            f"got shape {P.shape}")
    if P.shape[1] != n:
        raise TransferError(f"{source_name}: {label(0)} has {P.shape[1]} vertices, "
                            f"the source has {n}")
    bad = np.flatnonzero(~np.isfinite(P).all(axis=(1, 2)))
    if len(bad):
        i = int(bad[0])
        rows = np.flatnonzero(~np.isfinite(P[i]).all(axis=1))
        raise TransferError(f"{source_name}: {label(i)} has NaN or infinite coordinates at "
                            f"{len(rows)} vertices (first: {rows[:5].tolist()})")
    # A pose of zeros (an export or a key that lost its vertices) has every
    # gradient zero: it was carried, at exit 0, as the target shrunk to a point.
    collapsed = np.flatnonzero(np.ptp(P, axis=1).max(axis=1) == 0) if n else []
    if len(collapsed):
        raise TransferError(f"{source_name}: {label(int(collapsed[0]))} has all its {n} vertices "
                            f"at one point {P[collapsed[0], 0].tolist()}: a collapsed pose has no "
                            "shape to carry")
    return P


def _slots(m):
    """(m, 3, 3) indices ``3 i + c`` (c along the middle axis): row ``[3 i + c]``
    of a per-triangle layout, broadcast along the last axis."""
    return np.broadcast_to(3 * np.arange(m)[:, None, None] + np.arange(3)[None, :, None],
                           (m, 3, 3))


def _reduced_terms(V, F, weight):
    """Each target triangle's term with its normal vertex eliminated.

    With ``W = T̃0⁻¹`` the triangle's inverse rest frame, ``K`` (3 corners x 3)
    the corners' coefficients in ``T = T̃ W`` (``-Σ W rows``, ``W[0]``,
    ``W[1]``), ``k̂`` the normal vertex's row ``W[2]`` normalised and
    ``P = I - k̂k̂ᵀ``: minimising ``w ||T - Q||²`` over the normal vertex
    leaves ``w K P Kᵀ`` on the corners and ``w K P Qᵀ`` on the right.

    Returns
    -------
    block : (m, 3, 3) float64 array
        ``w K P Kᵀ``, corner by corner.
    rhs_block : (m, 3, 3) float64 array
        ``w K P``, corner by column of Q.
    """
    W = invert_frames(normal_frames(V, F))
    K = np.concatenate([-W.sum(axis=1)[:, None, :], W[:, :2, :]], axis=1)
    k4 = W[:, 2, :]
    norm2 = np.einsum("ij,ij->i", k4, k4)
    k_hat = k4 / np.sqrt(np.where(norm2 > 0, norm2, 1.0))[:, None]
    P = np.eye(3) - k_hat[:, :, None] * k_hat[:, None, :]
    rhs_block = weight[:, None, None] * (K @ P)
    return rhs_block @ K.transpose(0, 2, 1), rhs_block


def _pieces(F, n):
    """Connected pieces of the triangles ``F`` over ``n`` vertices.

    Returns
    -------
    component : (n,) int64 array
        Piece of every vertex, -1 for vertices in none of ``F``.
    anchors : (c,) int64 array
        Lowest vertex of each piece.
    used : (n,) bool array
    """
    used = np.zeros(n, dtype=bool)
    used[F.ravel()] = True
    _, labels = vertex_components(F, n)
    uniq, first = np.unique(labels[used], return_index=True)
    remap = np.full(labels.max() + 1, -1)
    remap[uniq] = np.arange(len(uniq))
    return np.where(used, remap[labels], -1), np.flatnonzero(used)[first], used


def _gradient_maps(V_rest, F):
    """The source gradients as sparse maps of a pose's vertices and normals.

    A gradient ``Q_i = S̃_i S̃0_i⁻¹`` is linear in the pose's vertices but
    for its normal column: ``Q_i[r, c] = Σ_v a_icv p_v[r] + S̃0_i⁻¹[2, c] ñ_i[r]``
    with ``ñ`` the scaled normal (:func:`_scaled_normals`).

    Returns
    -------
    edges : (3 m, n) csr_matrix
    normals : (3 m, m) csr_matrix
        Row ``3 i + c`` of ``edges @ p[:, r] + normals @ ñ[:, r]`` is ``Q_i[r, c]``.
    """
    m = len(F)
    Si = invert_frames(normal_frames(V_rest, F))
    coef = np.stack([-(Si[:, 0] + Si[:, 1]), Si[:, 0], Si[:, 1]], axis=2)  # (m, c, corner)
    edges = sp.csr_matrix((coef.ravel(), (_slots(m).ravel(),
                                          np.broadcast_to(F[:, None, :], (m, 3, 3)).ravel())),
                          shape=(3 * m, len(V_rest)))
    normals = sp.csr_matrix((Si[:, 2].ravel(), (_slots(m)[:, :, 0].ravel(),
                                                np.repeat(np.arange(m), 3))), shape=(3 * m, m))
    return edges, normals


class TransferSetup:
    """Everything a transfer needs that does not depend on the pose.

    The sparse maps from a source pose (its vertices and its triangles'
    scaled normals) to the right-hand side, the target's matrix and its
    factor, and how each target piece is placed. Build it once per (source, target, markers);
    :meth:`transfer` then costs a few sparse products and one batched
    back-substitution per pose.

    Parameters
    ----------
    V_source : (n_s, 3) float array
        The source's rest shape (the one the correspondence was made from).
    F_source : (m_s, 3) int array
    V_target : (n_t, 3) float array
        The target's rest shape; the transfer keeps its vertex order.
    F_target : (m_t, 3) int array
    correspondence : TriangleCorrespondence
    frame : {"world", "markers"}
        ``"world"``: gradients as they are (source and target stand in one
        frame, as Sumner's meshes do). ``"markers"``: each gradient ``Q`` is
        taken as ``R Q Rᵀ`` with ``R`` the markers' similarity rotation, for
        meshes posed in different frames.
    backend : str, optional
        Solver back-end, see :mod:`core.solve`.
    source_name, target_name : str

    Attributes
    ----------
    unpaired : (u,) int64 array
        Target triangles with no compatible source triangle (see
        :func:`pair_triangles`), to show the user where.
    report : dict
        The correspondence's report plus ``components`` (target pieces),
        ``loose`` (target vertices moved by the displacement copy: in no
        triangle of non-zero area), ``frame_rotation_degrees`` (angle of the
        markers' similarity rotation), ``warnings`` and ``factor_seconds``.
    """

    def __init__(self, V_source, F_source, V_target, F_target, correspondence, frame="world",
                 backend=None, source_name="source", target_name="target"):
        t0 = time.perf_counter()
        V_source, F_source = _check_mesh(V_source, F_source, source_name)
        V_target, F_target = _check_mesh(V_target, F_target, target_name)
        c = correspondence
        if (c.n_source, c.n_target) != (len(V_source), len(V_target)):
            raise TransferError(
                f"{source_name} -> {target_name}: the correspondence was made for meshes of "
                f"{c.n_source} and {c.n_target} vertices, these have {len(V_source)} and "
                f"{len(V_target)}")
        if frame not in ("world", "markers"):
            raise ValueError(f"frame must be 'world' or 'markers', not {frame!r}")
        self.source_name, self.target_name = source_name, target_name
        self.V_source, self.F_source = V_source, F_source
        self.V_target, self.F_target = V_target, F_target
        self.backend = backend or default_backend()
        self.similarity = c.similarity
        self.nearest_vertex = c.nearest_vertex
        self.unpaired = c.unpaired
        s, R, _ = c.similarity
        self.rotation = R if frame == "markers" else None
        # R Q Rᵀ is the gradient of the source turned by R: turn rest and poses.
        rest = V_source if self.rotation is None else V_source @ R.T

        n, mt, ms = len(V_target), len(F_target), len(F_source)
        pairs = c.pairs
        counts = np.bincount(pairs[:, 1], minlength=mt).astype(np.float64)
        regular = _regular_triangles(V_target, F_target) & (counts > 0)
        # The mean of each target triangle's partners' gradients, (mt, ms);
        # the term then weighs |M_j| (module notes).
        pairs = pairs[regular[pairs[:, 1]]]
        mean = sp.csr_matrix((1.0 / counts[pairs[:, 1]], (pairs[:, 1], pairs[:, 0])),
                             shape=(mt, ms))
        block, rhs_block = _reduced_terms(V_target, F_target, np.where(regular, counts, 0.0))
        self.component, anchors, used = _pieces(F_target[regular], n)
        self.n_components = len(anchors)
        pinned = ~used
        pinned[anchors] = True
        free = (~pinned).astype(np.float64)

        corner_a = np.repeat(F_target, 3, axis=1).ravel()  # [j, 3a + b] -> F[j, a]
        corner_b = np.tile(F_target, (1, 3)).ravel()       # [j, 3a + b] -> F[j, b]
        A = sp.csr_matrix((block.ravel(), (corner_a, corner_b)), shape=(n, n))
        # Pinned vertices (an anchor per piece, vertices in no regular
        # triangle) keep a unit row and a zero right-hand side: the system
        # stays n x n and the solve gives the whole mesh.
        keep = sp.diags(free)
        self.matrix = (keep @ A @ keep + sp.diags(1.0 - free)).tocsc()
        # Right-hand side per coordinate r: Σ_j rhs_block_j Q̄_j[r, :] with
        # Q̄ = mean @ Q, laid out [3 j + c] = Q̄_j[r, c].
        H = sp.csr_matrix((rhs_block.ravel(), (corner_a, _slots(mt).transpose(0, 2, 1).ravel())),
                          shape=(n, 3 * mt))
        to_rhs = keep @ H @ sp.kron(mean, sp.identity(3), format="csr")  # (n, 3 ms)
        edges, normals = _gradient_maps(rest, F_source)
        self.vertex_operator = (to_rhs @ edges).tocsr()    # (n, n_s)
        self.normal_operator = (to_rhs @ normals).tocsr()  # (n, m_s)

        counts_c = np.bincount(self.component[used], minlength=self.n_components)
        self.piece_mean = sp.csr_matrix(
            (1.0 / counts_c[self.component[used]], (self.component[used], np.flatnonzero(used))),
            shape=(self.n_components, n))
        self.piece_rest = self.piece_mean @ V_target                 # (c, 3)
        nearest = sp.csr_matrix((np.ones(n), (np.arange(n), self.nearest_vertex)),
                                shape=(n, len(V_source)))
        self.piece_nearest = (self.piece_mean @ nearest).tocsr()     # (c, n_s)
        self.loose = np.flatnonzero(~used)
        self._factor = None
        self._factor_seconds = 0.0
        self._factor_now()

        angle = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
        warnings = list(c.report.get("warnings", ()))
        if frame == "world" and angle > 30:
            warnings.append(f"the markers turn {source_name} by {angle:.0f} degrees onto "
                            f"{target_name}: if the two do not stand in one frame, "
                            "use the markers' frame (--frame markers; frame='markers' in "
                            "Python)")
        if c.report.get("unpaired", 0):
            warnings.append(f"{c.report['unpaired']} triangles of {target_name} have no source "
                            "triangle facing their way nearby; they follow the nearest one")
        self.report = dict(c.report, components=int(self.n_components),
                           loose=int(len(self.loose)), frame=frame,
                           frame_rotation_degrees=angle, warnings=warnings,
                           setup_seconds=time.perf_counter() - t0,
                           factor_seconds=self._factor_seconds)

    @classmethod
    def build(cls, V_source, F_source, V_target, F_target, markers, *, frame="world",
              max_angle=90.0, reach=0.02, wrap_options=None, progress=None, cancel=None,
              backend=None, source_name="source", target_name="target"):
        """Correspondence and set-up in one call (see :func:`triangle_correspondence`)."""
        c = triangle_correspondence(V_source, F_source, V_target, F_target, markers,
                                    max_angle=max_angle, reach=reach, wrap_options=wrap_options,
                                    progress=progress, cancel=cancel, backend=backend,
                                    source_name=source_name, target_name=target_name)
        return cls(V_source, F_source, V_target, F_target, c, frame=frame, backend=backend,
                   source_name=source_name, target_name=target_name)

    def _factor_now(self):
        t0 = time.perf_counter()
        self._factor = factorize(self.matrix, self.backend)
        self._factor_seconds = time.perf_counter() - t0

    def __getstate__(self):
        # The factor is a compiled object: send the matrix, refactor on arrival.
        state = self.__dict__.copy()
        state["_factor"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    @property
    def n_source(self):
        return len(self.V_source)

    @property
    def n_target(self):
        return len(self.V_target)

    def displacement(self, poses, vertices=None):
        """Each target vertex's share of the pose's movement: the displacement
        of its nearest wrapped-source vertex, through the similarity.

        Parameters
        ----------
        poses : (k, n_s, 3) float array
        vertices : (v,) int array, optional
            Only these target vertices.

        Returns
        -------
        (k, n_t, 3) or (k, v, 3) float64 array
        """
        s, R, _ = self.similarity
        j = self.nearest_vertex if vertices is None else self.nearest_vertex[vertices]
        return s * (poses[:, j] - self.V_source[j]) @ R.T

    def displacement_copy(self, poses, names=None):
        """The nearest-point displacement copy: the reference a transfer must beat.

        Each target vertex moves by the displacement of its nearest vertex on
        the wrapped source, carried through the wrap's similarity.

        Parameters
        ----------
        poses : (k, n_s, 3) or (n_s, 3) float array
        names : sequence of str, optional
            Pose names, for messages.

        Returns
        -------
        (k, n_t, 3) float64 array (or (n_t, 3) for one pose given as (n_s, 3))
        """
        P = check_poses(poses, self.n_source, self.source_name, names)
        out = self.V_target + self.displacement(P)
        return out[0] if np.ndim(poses) == 2 else out

    def transfer(self, poses, names=None, chunk=16):
        """The target in each pose of the source.

        Parameters
        ----------
        poses : (k, n_s, 3) or (n_s, 3) float array
            Source poses, source vertex order.
        names : sequence of str, optional
            Pose names, for messages.
        chunk : int
            Poses solved together (one back-substitution of ``3 chunk``
            columns); bounds the memory of the gradients.

        Returns
        -------
        (k, n_t, 3) float64 array (or (n_t, 3) for one pose given as (n_s, 3))
            Target vertices in the target's own order.

        Raises
        ------
        TransferError
            A pose with another vertex count than the source, or NaNs.
        """
        P = check_poses(poses, self.n_source, self.source_name, names)
        out = np.empty((len(P), self.n_target, 3))
        for where, block in self._blocks(P, chunk):
            out[where] = block
        return out[0] if np.ndim(poses) == 2 else out

    def iter_transfer(self, poses, names=None, chunk=16):
        """:meth:`transfer` a block of poses at a time, for progress and cancel.

        Every pose is checked before the first block is solved, so a bad one
        stops the run before anything is given out.

        Yields
        ------
        where : slice
            The poses of this block.
        block : (len, n_t, 3) float64 array
        """
        P = check_poses(poses, self.n_source, self.source_name, names)
        yield from self._blocks(P, chunk)

    def _blocks(self, P, chunk):
        if self._factor is None:
            self._factor_now()
        step = max(1, int(chunk))
        for start in range(0, len(P), step):
            yield slice(start, min(start + step, len(P))), self._solve(P[start:start + step])

    def _solve(self, P):
        k, n, ns = len(P), self.n_target, self.n_source
        turned = P if self.rotation is None else P @ self.rotation.T
        # Columns are (pose, coordinate) throughout.
        vertices = turned.transpose(1, 0, 2).reshape(ns, 3 * k)
        normals = _scaled_normals(turned, self.F_source)
        X = self._factor.solve(self.vertex_operator @ vertices
                               + self.normal_operator @ normals)          # (n, 3k)
        # Each piece: its centroid where the pose's movement takes it.
        s, R, _ = self.similarity
        moved = s * (self.piece_nearest @ (P - self.V_source).transpose(1, 0, 2).reshape(ns, 3 * k))
        moved = (moved.reshape(-1, k, 3) @ R.T + self.piece_rest[:, None, :]).reshape(-1, 3 * k)
        shift = moved - self.piece_mean @ X
        on = self.component >= 0
        X[on] += shift[self.component[on]]
        if len(self.loose):
            loose = self.V_target[self.loose] + self.displacement(P, self.loose)
            X[self.loose] = loose.transpose(1, 0, 2).reshape(len(self.loose), 3 * k)
        return X.reshape(n, k, 3).transpose(1, 0, 2)


def transfer(setup, poses, names=None):
    """The target in each source pose: :meth:`TransferSetup.transfer`.

    Returns
    -------
    (k, n_t, 3) float64 array
    """
    return setup.transfer(poses, names=names)


def displacement_copy(setup, poses, names=None):
    """The reference: :meth:`TransferSetup.displacement_copy`."""
    return setup.displacement_copy(poses, names=names)
