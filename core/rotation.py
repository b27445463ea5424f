# SPDX-License-Identifier: GPL-3.0-or-later
"""Rotations, the one place the extension makes or takes them apart.

For the pose-aware blends: polar decomposition, quaternions, slerp,
Kabsch/Procrustes and sign-consistent quaternion fields. For the skeletons
(posing from marks, skinning, depth fitting, the made creatures): the
cross-product matrix, the exponential and logarithm maps between rotation
vectors and matrices (Rodrigues' formula; the logarithm goes through the
quaternion, so it stays right up to and at 180 degrees), the exponential's
left Jacobian, the smallest rotation between two directions, and Blender's
XYZ Euler angles.

Quaternions are ``(w, x, y, z)`` with ``w`` first, so the identity is
``[1, 0, 0, 0]`` as in the paper. Every function is batched over leading
axes and works on float64.
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

__all__ = [
    "polar",
    "matrix_to_quaternion",
    "quaternion_to_matrix",
    "quaternion_multiply",
    "quaternion_power",
    "slerp",
    "rotation_angle",
    "kabsch",
    "consistent_quaternions",
    "skew",
    "rotvec_to_matrix",
    "exp_and_left_jacobian",
    "matrix_to_rotvec",
    "axis_angle",
    "rotation_between",
    "euler_xyz_to_matrix",
    "matrix_to_euler_xyz",
]

IDENTITY_QUATERNION = np.array([1.0, 0.0, 0.0, 0.0])


def polar(Q):
    """Polar decomposition ``Q = R S`` with ``R`` a proper rotation.

    Through the SVD ``Q = U Σ Vᵀ``: ``R = U D Vᵀ`` and ``S = V D Σ Vᵀ`` with
    ``D = diag(1, 1, det(U Vᵀ))``. ``R`` is the rotation closest to ``Q``;
    ``S`` is symmetric, positive semi-definite when ``det Q >= 0`` and with
    one negative eigenvalue for a reflecting ``Q`` (det-corrected, so ``R``
    never reflects).

    Parameters
    ----------
    Q : (..., 3, 3) float array

    Returns
    -------
    R : (..., 3, 3) float64 array
        Orthonormal, ``det R = +1``.
    S : (..., 3, 3) float64 array
        Symmetric, ``R @ S == Q`` to round-off.
    """
    Q = np.asarray(Q, dtype=np.float64)
    U, sigma, Vt = np.linalg.svd(Q)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    sigma = sigma.copy()
    sigma[..., 2] *= d
    R = U @ Vt
    S = np.swapaxes(Vt, -1, -2) @ (sigma[..., :, None] * Vt)
    S = 0.5 * (S + np.swapaxes(S, -1, -2))
    return R, S


def matrix_to_quaternion(R):
    """Unit quaternions of rotation matrices, robust near every angle.

    Shepperd's method: of the four candidate formulas (from the trace and
    from each diagonal entry) each matrix uses the one with the largest
    square root, so no division by a small number happens even at 180°.
    The sign is chosen with ``w >= 0`` (the shortest arc from the identity).

    Parameters
    ----------
    R : (..., 3, 3) float array
        Rotation matrices (orthonormal, det +1).

    Returns
    -------
    q : (..., 4) float64 array
    """
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    # 4 * (component)^2 for w, x, y, z.
    cand = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                     1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=1)
    pick = np.argmax(cand, axis=1)
    big = 0.5 * np.sqrt(np.maximum(cand[np.arange(len(R)), pick], 1e-300))
    q = np.empty((len(R), 4))
    r21_12 = R[:, 2, 1] - R[:, 1, 2]
    r02_20 = R[:, 0, 2] - R[:, 2, 0]
    r10_01 = R[:, 1, 0] - R[:, 0, 1]
    r10p01 = R[:, 1, 0] + R[:, 0, 1]
    r02p20 = R[:, 0, 2] + R[:, 2, 0]
    r21p12 = R[:, 2, 1] + R[:, 1, 2]
    f = 0.25 / big
    rows = [
        np.stack([big, r21_12 * f, r02_20 * f, r10_01 * f], axis=1),
        np.stack([r21_12 * f, big, r10p01 * f, r02p20 * f], axis=1),
        np.stack([r02_20 * f, r10p01 * f, big, r21p12 * f], axis=1),
        np.stack([r10_01 * f, r02p20 * f, r21p12 * f, big], axis=1),
    ]
    for k in range(4):
        sel = pick == k
        q[sel] = rows[k][sel]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(shape + (4,))


def quaternion_to_matrix(q):
    """Rotation matrices of quaternions (normalised first).

    Parameters
    ----------
    q : (..., 4) float array, ``(w, x, y, z)``

    Returns
    -------
    R : (..., 3, 3) float64 array
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], axis=-1)
    return R.reshape(q.shape[:-1] + (3, 3))


def quaternion_multiply(a, b):
    """Hamilton product ``a b`` (rotation b, then a), batched, (..., 4)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quaternion_power(q, t):
    """``q^t``: the rotation of ``q`` followed a share ``t`` of the way from
    the identity, along the arc ``q`` itself encodes (no sign flip).

    With ``w >= 0`` this is the shortest arc; a quaternion with ``w < 0``
    (set by :func:`consistent_quaternions`) goes the long way round, more
    than 180°, on purpose.

    Parameters
    ----------
    q : (..., 4) float array
    t : float or array broadcasting against ``q[..., 0]``

    Returns
    -------
    (..., 4) float64 array
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    t = np.asarray(t, dtype=np.float64)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    half = np.arctan2(s, q[..., 0])  # in [0, pi]
    axis = np.divide(v, s[..., None], out=np.zeros_like(v), where=s[..., None] > 1e-300)
    th = t * half
    w = np.cos(th)
    xyz = np.sin(th)[..., None] * axis
    return np.concatenate([w[..., None], xyz], axis=-1)


def slerp(q0, q1, t, shortest=True):
    """Spherical linear interpolation ``q0 → q1``.

    Parameters
    ----------
    q0, q1 : (..., 4) float arrays
    t : float or array broadcasting against the batch shape
    shortest : bool
        Flip ``q1`` where ``q0·q1 < 0`` so the arc is the shorter one
        (``q`` and ``-q`` are the same rotation).

    Returns
    -------
    (..., 4) float64 array
        ``q0`` at ``t = 0``, ``±q1`` at ``t = 1``; unit length.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    if shortest:
        q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    # q0⁻¹ q1 is the relative rotation; q0 (q0⁻¹ q1)^t is the slerp and is
    # stable at tiny angles, where the textbook sin-ratio form divides by ~0.
    q0_conj = q0 * np.array([1.0, -1.0, -1.0, -1.0])
    rel = quaternion_multiply(q0_conj, q1)
    return quaternion_multiply(q0, quaternion_power(rel, t))


def rotation_angle(R):
    """Angle in radians of rotation matrices, (...,), in [0, pi]."""
    R = np.asarray(R, dtype=np.float64)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1) / 2
    s = 0.5 * np.linalg.norm(np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                                       R[..., 1, 0] - R[..., 0, 1]], axis=-1), axis=-1)
    return np.arctan2(s, c)


def kabsch(P, Q, weights=None):
    """Rigid motion best mapping point set ``P`` onto ``Q`` (Kabsch/Procrustes).

    Minimises ``sum_i w_i ||R p_i + t - q_i||²`` over rotations ``R`` (no
    reflection) and translations ``t``.

    Parameters
    ----------
    P, Q : (k, 3) float arrays
        Corresponding points (row i of one matches row i of the other).
    weights : (k,) float array, optional
        Non-negative; uniform when omitted.

    Returns
    -------
    R : (3, 3) float64 array
    t : (3,) float64 array
    """
    P = np.asarray(P, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    if P.shape != Q.shape or P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"kabsch needs two (k, 3) point sets of one shape, got {P.shape} "
                         f"and {Q.shape}")
    w = np.ones(len(P)) if weights is None else np.asarray(weights, dtype=np.float64)
    total = w.sum()
    if len(P) == 0 or total <= 0:
        raise ValueError("kabsch needs at least one point with positive weight")
    cp = (w @ P) / total
    cq = (w @ Q) / total
    H = (P - cp).T @ (w[:, None] * (Q - cq))  # sum w p qᵀ
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cq - R @ cp


def consistent_quaternions(q, pairs, weights=None):
    """Choose each quaternion's sign so neighbours agree.

    ``q`` and ``-q`` are one rotation, but ``q^t`` differs: near 180° two
    neighbouring triangles can pick opposite arcs and tear apart when
    interpolated. A breadth-first walk of a spanning tree of the adjacency
    (the tree of most similar neighbours) flips every node to agree
    (``q_i·q_parent >= 0``) with its parent; each connected piece
    then takes the overall sign under which most of it (by ``weights``) has
    ``w >= 0``, so a part turning by less than 180° keeps the short arc.

    The signs along the tree come from pointer jumping (log(depth) numpy
    steps), not a per-node Python loop.

    Parameters
    ----------
    q : (m, 4) float array
    pairs : (p, 2) int array
        Neighbouring items, e.g. :func:`core.mesh.face_adjacency`.
    weights : (m,) float array, optional
        Importance for the per-piece sign vote (e.g. triangle areas).

    Returns
    -------
    (m, 4) float64 array
        ``q`` with some rows negated.
    """
    q = np.asarray(q, dtype=np.float64)
    m = len(q)
    if m == 0:
        return q.copy()
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    # Tree edges through the most similar neighbours first (a minimum spanning
    # tree on 1 - |q_i·q_j|): a noisy item (a sliver triangle's rotation) then
    # ends up as a leaf instead of passing a wrong sign on to a whole subtree.
    cost = 1.0 - np.abs(np.sum(q[pairs[:, 0]] * q[pairs[:, 1]], axis=1)) + 1e-12
    G = sp.coo_matrix((cost, (pairs[:, 0], pairs[:, 1])), shape=(m, m)).tocsr()
    G = minimum_spanning_tree(G + G.T)
    G = G + G.T
    n_comp, labels = connected_components(G, directed=False)
    parent = np.arange(m)
    _, roots = np.unique(labels, return_index=True)
    for root in roots:
        order, pred = breadth_first_order(G, int(root), directed=False, return_predecessors=True)
        parent[order[1:]] = pred[order[1:]]
    # Relative sign of each node to its parent, then the product along the
    # path to the root by pointer jumping.
    rel = np.where(np.sum(q * q[parent], axis=1) < 0, -1.0, 1.0)
    acc, ptr = rel.copy(), parent.copy()
    # Invariant: acc[i] is the product of rel over the path i -> ptr[i]
    # (ptr[i] excluded); only roots point at themselves, and their rel is 1.
    while np.any(ptr != ptr[ptr]):
        acc, ptr = acc * acc[ptr], ptr[ptr]
    sign = acc
    out = q * sign[:, None]
    w = np.ones(m) if weights is None else np.asarray(weights, dtype=np.float64)
    vote = np.bincount(labels, weights=w * np.sign(out[:, 0]), minlength=n_comp)
    out *= np.where(vote < 0, -1.0, 1.0)[labels][:, None]
    return out


# ---------------------------------------------------------------------------
# Rotation vectors, directions and Euler angles


def skew(v):
    """Cross-product matrices ``[v]x`` (..., 3, 3) of vectors (..., 3): ``[v]x u = v × u``."""
    v = np.asarray(v, dtype=np.float64)
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return K


# Below this angle the coefficients of Rodrigues' formula come from their
# series: (1 - cos t) / t² and (t - sin t) / t³ lose every digit to
# cancellation long before t reaches zero.
_SERIES_BELOW = 1e-3


def _exp_coefficients(theta):
    """``sin t / t``, ``(1 - cos t) / t²`` and ``(t - sin t) / t³`` of angles (...)."""
    small = theta < _SERIES_BELOW
    t = np.where(small, 1.0, theta)
    t2 = theta ** 2
    a = np.where(small, 1.0 - t2 / 6 + t2 ** 2 / 120, np.sin(t) / t)
    b = np.where(small, 0.5 - t2 / 24 + t2 ** 2 / 720, (1.0 - np.cos(t)) / t ** 2)
    c = np.where(small, 1.0 / 6 - t2 / 120 + t2 ** 2 / 5040, (t - np.sin(t)) / t ** 3)
    return a, b, c


def rotvec_to_matrix(rotvec):
    """The exponential map (Rodrigues' formula): rotation vectors (..., 3), axis
    times angle in radians, to rotation matrices (..., 3, 3)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    K = skew(rotvec)
    a, b, _ = _exp_coefficients(np.linalg.norm(rotvec, axis=-1))
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def exp_and_left_jacobian(omega):
    """Rotations ``exp([ω]x)`` (..., 3, 3) of rotation vectors ``ω`` (..., 3)
    and the left Jacobians of the map (..., 3, 3): a small change ``δ`` of
    ``ω`` turns the rotation by ``J δ`` on the left, ``exp([ω + δ]x) ≈
    exp([J δ]x) exp([ω]x)``."""
    omega = np.asarray(omega, dtype=np.float64)
    K = skew(omega)
    K2 = K @ K
    a, b, c = (x[..., None, None] for x in _exp_coefficients(np.linalg.norm(omega, axis=-1)))
    eye = np.eye(3)
    return eye + a * K + b * K2, eye + b * K + c * K2


def matrix_to_rotvec(R):
    """The logarithm map: rotation matrices (..., 3, 3) to rotation vectors
    (..., 3) with angles in [0, π].

    Through the quaternion (:func:`matrix_to_quaternion`, Shepperd's
    method), so a half turn keeps its axis, where the formula from the
    antisymmetric part of ``R`` divides zero by zero.
    """
    q = matrix_to_quaternion(R)
    w, v = q[..., 0], q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    # angle / s tends to 2 / w as the rotation vanishes (w >= 0 here).
    scale = np.where(s < 1e-12, 2.0 / np.maximum(w, 1e-300), angle / np.where(s < 1e-12, 1.0, s))
    return v * scale[..., None]


def axis_angle(axis, angle):
    """The rotation (3, 3) by ``angle`` radians about ``axis`` (normalised here)."""
    axis = np.asarray(axis, dtype=np.float64)
    return rotvec_to_matrix(axis / np.linalg.norm(axis) * float(angle))


def rotation_between(u, v):
    """Smallest rotation (3, 3) turning direction ``u`` onto direction ``v``.

    Opposite directions: a half turn about an axis perpendicular to ``u``.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = u / np.linalg.norm(u)
    v = v / np.linalg.norm(v)
    axis = np.cross(u, v)
    s, c = float(np.linalg.norm(axis)), float(np.dot(u, v))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        p = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(p) < 1e-6:
            p = np.cross(u, [0.0, 1.0, 0.0])
        p /= np.linalg.norm(p)
        return 2.0 * np.outer(p, p) - np.eye(3)
    return axis_angle(axis, np.arctan2(s, c))


def euler_xyz_to_matrix(euler):
    """Blender's 'XYZ' Euler order (X applied first): (..., 3) -> (..., 3, 3) = Rz Ry Rx."""
    euler = np.asarray(euler, dtype=np.float64)
    cx, cy, cz = np.cos(euler[..., 0]), np.cos(euler[..., 1]), np.cos(euler[..., 2])
    sx, sy, sz = np.sin(euler[..., 0]), np.sin(euler[..., 1]), np.sin(euler[..., 2])
    R = np.empty(euler.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cz
    R[..., 0, 1] = sx * sy * cz - cx * sz
    R[..., 0, 2] = cx * sy * cz + sx * sz
    R[..., 1, 0] = cy * sz
    R[..., 1, 1] = sx * sy * sz + cx * cz
    R[..., 1, 2] = cx * sy * sz - sx * cz
    R[..., 2, 0] = -sy
    R[..., 2, 1] = sx * cy
    R[..., 2, 2] = cx * cy
    return R


def matrix_to_euler_xyz(R):
    """Inverse of :func:`euler_xyz_to_matrix`: (..., 3, 3) -> (..., 3), Y in [-π/2, π/2]."""
    R = np.asarray(R, dtype=np.float64)
    sy = np.clip(-R[..., 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    cy = np.sqrt(R[..., 0, 0] ** 2 + R[..., 1, 0] ** 2)
    regular = cy > 1e-9
    x = np.where(regular, np.arctan2(R[..., 2, 1], R[..., 2, 2]),
                 np.arctan2(-R[..., 1, 2], R[..., 1, 1]))
    z = np.where(regular, np.arctan2(R[..., 1, 0], R[..., 0, 0]), 0.0)
    return np.stack([x, y, z], axis=-1)
