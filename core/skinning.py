# SPDX-License-Identifier: GPL-3.0-or-later
"""Linear-blend skinning and articulated fitting to depth points (a character
driven by a depth camera).

Skeletons, poses and forward kinematics are :mod:`core.skeleton`'s (Blender's
armature conventions); the skinned vertex is
``v = sum_k w_k G[k] inv(rest[k]) v_rest`` with ``G`` the posed bone matrices.

:func:`fit_pose` is articulated ICP solved by Levenberg-Marquardt: at every
iteration the correspondences are re-found by nearest neighbours (cKDTree)
in both directions — each depth point to the nearest posed model vertex,
each model vertex the camera sees to the nearest depth point — and the
point-to-plane distances are linearised in the bone rotations (a small
rotation ``ω`` of bone ``b`` about its head moves every vertex by
``ω × Σ_{k ⊆ subtree(b)} w_k (x_k - head_b)``) and the root translation.
Joint limits, an Euler-XYZ box per bone as Blender's Limit Rotation
constraint gives them, are kept by projection after every step (axes locked
to one value are removed from the solve). :func:`fit_sequence` runs frame
after frame, each starting from the pose of the one before, with progress
and cancel between frames; the first frame, whose start is the rig's own
pose, is fitted to convergence (:func:`settle_pose`).
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .errors import InputError
from .mesh import vertex_normals
from .rotation import (euler_xyz_to_matrix, matrix_to_euler_xyz, matrix_to_rotvec, polar,
                       rotvec_to_matrix)
from .skeleton import Pose, forward_kinematics

__all__ = [
    "SkinningError",
    "FitCancelled",
    "SkinnedModel",
    "FitReport",
    "skinning_matrices",
    "skin",
    "joint_angle_errors",
    "fit_pose",
    "settle_pose",
    "fit_sequence",
    "iter_fit_sequence",
]


class SkinningError(InputError):
    """A skeleton, weights or pose that cannot be used; the message says which and why."""


class FitCancelled(Exception):
    """Raised by :func:`fit_sequence` when its ``cancel`` callback returns True.

    ``poses`` holds the frames finished before the cancel."""

    def __init__(self, poses):
        super().__init__(f"depth fitting cancelled after {len(poses)} frames")
        self.poses = poses


# ---------------------------------------------------------------------------
# Skinning


def skinning_matrices(skeleton, G):
    """(b, 4, 4): ``G[k] @ inv(rest[k])``, rest armature space -> posed armature space."""
    return G @ np.linalg.inv(skeleton.rest)


def _bone_points(V_rest, S):
    """(n, b, 3): every rest vertex moved by every bone's skinning matrix (one GEMM)."""
    b = len(S)
    R = np.transpose(S[:, :3, :3], (2, 0, 1)).reshape(3, 3 * b)  # column block k: R_k^T
    return (V_rest @ R).reshape(len(V_rest), b, 3) + S[None, :, :3, 3]


def skin(V_rest, weights, S):
    """Linear-blend skinning.

    Parameters
    ----------
    V_rest : (n, 3) float array
    weights : (n, b) float array
        Rows sum to 1.
    S : (b, 4, 4) float array
        Skinning matrices (:func:`skinning_matrices`).

    Returns
    -------
    V : (n, 3) float64 array
    """
    V_rest = np.asarray(V_rest, dtype=np.float64)
    M = (weights @ S[:, :3, :].reshape(len(S), 12)).reshape(-1, 3, 4)  # blended 3x4 per vertex
    return np.einsum("nij,nj->ni", M[:, :, :3], V_rest) + M[:, :, 3]


@dataclass
class SkinnedModel:
    """A mesh bound to a skeleton: rest vertices (n, 3), triangles (m, 3), weights (n, b)."""

    V_rest: np.ndarray
    F: np.ndarray
    weights: np.ndarray
    skeleton: object  # core.skeleton.Skeleton

    def __post_init__(self):
        self.V_rest = np.asarray(self.V_rest, dtype=np.float64)
        self.F = np.asarray(self.F, dtype=np.int64)
        W = np.asarray(self.weights, dtype=np.float64)
        n, b = len(self.V_rest), self.skeleton.count
        if W.shape != (n, b):
            raise SkinningError(f"weights have shape {W.shape}, the mesh has {n} vertices and the "
                                f"skeleton {b} bones")
        total = W.sum(axis=1)
        if np.any(total <= 0):
            raise SkinningError(f"{int(np.sum(total <= 0))} vertices have no bone weight; every "
                                "vertex must be bound to some bone")
        self.weights = W / total[:, None]

    def posed(self, pose):
        """Posed vertices (n, 3) in armature space."""
        G, _ = forward_kinematics(self.skeleton, pose)
        return skin(self.V_rest, self.weights, skinning_matrices(self.skeleton, G))

    @property
    def height(self):
        """Extent of the rest mesh along its largest axis: the scale tolerances are read in."""
        return float(np.max(np.ptp(self.V_rest, axis=0)))


def joint_angle_errors(a, b):
    """Per-bone angle (radians) between the local rotations of two poses, (b,)."""
    D = np.einsum("kji,kjl->kil", a.rotations, b.rotations)
    return np.arccos(np.clip((np.trace(D, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


# ---------------------------------------------------------------------------
# Fitting


@dataclass
class FitReport:
    """How one frame's fit went.

    iterations : LM iterations run.
    rms : root-mean-square point-to-plane residual of the last correspondences (m), at the
        pose the last iteration started from.
    mean_distance : mean distance of the depth points to the nearest posed vertex (m), at
        that same pose (an upper bound of the distance to the surface).
    points : depth points within reach of the start pose (twice ``max_distance``), the ones used.
    matched_model : model/point pairs of the last correspondences.
    """

    iterations: int
    rms: float
    mean_distance: float
    points: int
    matched_model: int


def _project_limits(rotations, limits, bones):
    if limits is None:
        return rotations
    sel = [k for k in bones if np.any(np.isfinite(limits[k]))]
    if not sel:
        return rotations
    euler = matrix_to_euler_xyz(rotations[sel])
    lo, hi = limits[sel, :, 0], limits[sel, :, 1]
    clipped = np.where(np.isfinite(lo), np.maximum(euler, lo), euler)
    clipped = np.where(np.isfinite(hi), np.minimum(clipped, hi), clipped)
    out = rotations.copy()
    out[sel] = euler_xyz_to_matrix(clipped)
    return out


def _free_columns(skeleton, fit_translation):
    """Columns of the solve: 3 per bone (locked axes left out) + 3 for the root translation."""
    cols = np.ones((skeleton.count, 3), dtype=bool)
    if skeleton.limits is not None:
        lo, hi = skeleton.limits[..., 0], skeleton.limits[..., 1]
        # An axis locked to one value: only when the bone's Euler box is about a single
        # axis does that map to a fixed local axis (exactly so for hinges, 2 locked axes).
        locked = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1e-9)
        hinge = locked.sum(axis=1) == 2
        cols[hinge] = ~locked[hinge]
        cols[locked.all(axis=1)] = False
    return np.concatenate([cols.ravel(), np.full(3, bool(fit_translation))])


def _correspondences(V, N, points, point_normals, tree_points, visible, max_distance, min_cos):
    """Pairs (vertex, point, normal) in both directions, filtered by distance and normals."""
    tree_model = cKDTree(V)
    d1, vi = tree_model.query(points)
    ok1 = d1 < max_distance
    if point_normals is not None:
        pn = point_normals
        good_n = np.isfinite(pn[:, 0])
        ok1 &= ~good_n | (np.einsum("ij,ij->i", N[vi], np.where(good_n[:, None], pn, 0)) > min_cos)
    pairs_v = [vi[ok1]]
    pairs_p = [points[ok1]]
    pairs_n = [N[vi[ok1]]]  # data -> model: the model's tangent plane
    if visible is not None and np.any(visible):
        mv = np.nonzero(visible)[0]
        d2, pj = tree_points.query(V[mv])
        ok2 = d2 < max_distance
        if point_normals is not None:
            pn = point_normals[pj]
            good_n = np.isfinite(pn[:, 0])
            agree = np.einsum("ij,ij->i", N[mv], np.where(good_n[:, None], pn, 0)) > min_cos
            ok2 &= good_n & agree
            normal2 = np.where(good_n[:, None], pn, N[mv])[ok2]  # model -> data: the data's plane
        else:
            normal2 = N[mv][ok2]
        pairs_v.append(mv[ok2])
        pairs_p.append(points[pj[ok2]])
        pairs_n.append(normal2)
    return (np.concatenate(pairs_v), np.concatenate(pairs_p), np.concatenate(pairs_n),
            float(np.mean(d1)) if len(d1) else np.inf)


def fit_pose(model, points, pose, *, point_normals=None, visibility=None, iterations=30,
             max_distance=None, min_cos=0.3, damping=1e-3, prior=0.1, fit_translation=True,
             tolerance=3e-4):
    """Pose the skinned model onto a point cloud (articulated ICP with LM).

    Parameters
    ----------
    model : SkinnedModel
    points : (k, 3) float array
        Depth points in armature space.
    pose : Pose
        Start pose (the previous frame's).
    point_normals : (k, 3) float array or None
        Unit normals of the points (NaN where unknown), e.g. from
        :func:`core.depth.depth_normals`; used to reject pairs whose
        normals disagree and as the plane of the model-to-data pairs.
    visibility : callable or None
        ``visibility(V) -> (n,) bool``: the posed model vertices the camera
        sees. When given, those vertices are also pulled to their nearest
        points; without it only points pull on the model.
    iterations : int
        Most LM iterations (each re-finds the correspondences).
    max_distance : float or None
        Pairs farther apart are outliers (default 10% of the model height).
    min_cos : float
        Pairs whose normals make a larger angle than ``arccos(min_cos)`` are dropped.
    damping : float
        Initial LM damping, relative to the diagonal of the normal equations.
    prior : float
        Weight of a pull of every bone towards its start rotation: a turn
        of one radian costs as much as ``prior`` times a bone's share of the
        points (pairs / bones) each being 1% of the height off. It keeps
        what the depth cannot see (the twist of a limb pointing at the
        camera, how a turn splits between neck and head) where the previous
        frame had it, and is weak against what the points do show.
    fit_translation : bool
        Also solve for the root translation.
    tolerance : float
        Stop when the largest update is below this (radians / metres per height); on the
        test sequences 3e-4 fits as well as 1e-5 in two thirds of the time.

    Returns
    -------
    pose : Pose
    report : FitReport
    """
    skeleton = model.skeleton
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 10:
        raise SkinningError(f"only {len(points)} depth points to fit; the frame is empty or the "
                            "near/far cut and foreground threshold leave nothing")
    height = model.height
    max_distance = 0.1 * height if max_distance is None else max_distance
    # Points out of reach of the start pose (a wall, a floor away from the feet, other
    # people) can never pair up: drop them once rather than query them every iteration.
    reach, _ = cKDTree(model.posed(pose)).query(points, distance_upper_bound=2 * max_distance)
    near = np.isfinite(reach)
    if not near.all():
        points = points[near]
        point_normals = None if point_normals is None else np.asarray(point_normals)[near]
    if len(points) < 10:
        raise SkinningError(f"only {len(points)} depth points lie within {2 * max_distance:.3f} of "
                            "the model's start pose; check the camera placement and the start pose")
    tree_points = cKDTree(points)
    D = skeleton.subtree().astype(np.float64)
    b = skeleton.count
    cols = _free_columns(skeleton, fit_translation)
    pose = pose.copy()
    pose.rotations = _project_limits(pose.rotations, skeleton.limits, range(b))
    start_rotations = pose.rotations.copy()
    lam = damping
    visible = None
    rms = np.inf
    mean_d = np.inf
    it = 0
    pairs = 0
    for it in range(1, iterations + 1):
        G, W = forward_kinematics(skeleton, pose)
        S = skinning_matrices(skeleton, G)
        X = _bone_points(model.V_rest, S)  # (n, b, 3)
        V = np.einsum("nk,nki->ni", model.weights, X, optimize=True)
        N = vertex_normals(V, model.F)
        if visibility is not None and (visible is None or it % 4 == 1):
            visible = visibility(V)
        # Distance gate: tight once converging so that wrong limbs stop pulling.
        gate = max_distance if it <= 3 else max(0.25 * max_distance, 3 * rms)
        vi, P, Nn, mean_d = _correspondences(V, N, points, point_normals, tree_points, visible,
                                             gate, min_cos)
        pairs = len(vi)
        if pairs < 10:
            raise SkinningError(f"only {pairs} model/point pairs within {gate:.3f}; the start pose "
                                "is too far from the points (check the camera placement)")
        r = np.einsum("ij,ij->i", Nn, V[vi] - P)
        # Robust (Geman-McClure-like) weights: far pairs count less.
        sigma = max(np.sqrt(np.mean(r ** 2)), 1e-4 * height)
        w = 1.0 / (1.0 + (r / (2 * sigma)) ** 2)
        # Jacobian: c_b(v) = sum_{k in subtree(b)} w_k (x_k - head_b); d r / d omega_b = c_b x n.
        uniq, inv = np.unique(vi, return_inverse=True)
        wx = model.weights[uniq, :, None] * X[uniq]  # (u, b, 3)
        A = np.matmul(D, wx)  # (u, b, 3): sum over each bone's subtree
        s = model.weights[uniq] @ D.T
        heads = G[:, :3, 3]
        c = A - s[:, :, None] * heads[None]
        Jw = np.cross(c[inv], Nn[:, None, :])  # (m, b, 3) world axes
        Jl = np.matmul(Jw.transpose(1, 0, 2), W).transpose(1, 0, 2)  # local axes: omega = W delta
        J = np.concatenate([Jl.reshape(len(vi), 3 * b), Nn], axis=1)[:, cols]
        Jt = J.T * w
        H = Jt @ J
        g = Jt @ r
        cost0 = float(np.sum(w * r ** 2))
        # Prior towards the start rotations: offset o_b = log(R_b R0_b^T), which the
        # left-multiplied update exp(delta) R_b moves by delta to first order.
        mu = prior * (len(vi) / b) * (0.01 * height) ** 2
        offset = matrix_to_rotvec(np.einsum("bij,bkj->bik", pose.rotations, start_rotations))
        prior_cols = np.concatenate([np.ones(3 * b, bool), np.zeros(3, bool)])[cols]
        H[prior_cols, prior_cols] += mu
        g[prior_cols] += mu * offset.ravel()[cols[:3 * b]]
        cost0 += mu * float(np.sum(offset ** 2))
        rms = float(np.sqrt(np.mean(r ** 2)))
        diag = np.diag(H).copy()
        diag[diag <= 0] = 1.0
        accepted = False
        for _ in range(6):
            try:
                step = -np.linalg.solve(H + lam * np.diag(diag) + 1e-12 * np.eye(len(H)), g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            full = np.zeros(3 * b + 3)
            full[cols] = step
            trial = pose.copy()
            trial.rotations, _ = polar(rotvec_to_matrix(full[:3 * b].reshape(b, 3))
                                       @ pose.rotations)
            trial.rotations = _project_limits(trial.rotations, skeleton.limits, range(b))
            trial.translation = pose.translation + full[3 * b:]
            Vt = model.posed(trial)
            rt = np.einsum("ij,ij->i", Nn, Vt[vi] - P)
            trial_offset = matrix_to_rotvec(np.einsum("bij,bkj->bik", trial.rotations,
                                                       start_rotations))
            cost = float(np.sum(w * rt ** 2)) + mu * float(np.sum(trial_offset ** 2))
            if cost < cost0:
                pose = trial
                lam = max(lam / 3, 1e-7)
                accepted = True
                break
            lam *= 10
        biggest = np.max(np.abs(full[:3 * b])) if accepted else 0.0
        moved = np.max(np.abs(full[3 * b:])) / height if accepted else 0.0
        if not accepted or max(biggest, moved) < tolerance:
            break
    return pose, FitReport(it, rms, mean_d, len(points), pairs)


def fit_sequence(model, frames, pose=None, *, progress=None, cancel=None, **options):
    """Fit every frame in turn, each starting from the previous frame's pose.

    Parameters
    ----------
    model : SkinnedModel
    frames : iterable
        Per frame, a dict with ``points`` and optionally ``point_normals``
        and ``visibility`` (as :func:`fit_pose` takes them); it may be a lazy
        generator, so frames are read as they are fitted.
    pose : Pose or None
        Start pose of the first frame (rest pose by default).
    progress : callable or None
        ``progress(done, report)`` after every frame.
    cancel : callable or None
        ``cancel() -> bool`` asked between frames; True raises
        :class:`FitCancelled` holding the poses done so far.
    **options
        Passed to :func:`fit_pose`.

    Returns
    -------
    poses : list of Pose
    reports : list of FitReport
    """
    poses, reports = [], []
    steps = iter_fit_sequence(model, frames, pose, **options)
    while True:
        # Asked before each frame is read and fitted, as the docstring says.
        if cancel is not None and cancel():
            raise FitCancelled(poses)
        try:
            pose, report = next(steps)
        except StopIteration:
            return poses, reports
        poses.append(pose)
        reports.append(report)
        if progress is not None:
            progress(len(poses), report)


def settle_pose(model, frame, pose, *, rounds=40, settled=1e-3, **options):
    """Fit one frame to convergence from a start pose that is no previous frame's.

    :func:`fit_pose` pulls every bone towards its start rotation (``prior``),
    which for the first frame of a sequence is the rig's rest pose, not a
    pose the subject had: one fit leaves the first frame part-way there
    (2 % of the height off, against 0.3 % on frames that start from the
    one before). Here the frame is fitted in rounds, each starting from and
    pulled towards the last round's pose (a proximal-point iteration: the
    pull only steadies each step, so the rounds end where the points put
    what they show, while what they cannot show, a foot's twist, moves only
    as far as each round lets it), until a round turns no bone by more than
    ``settled`` radians and moves the root by less than ``settled`` times
    the model's height. (A weaker pull settles in fewer rounds but lets
    the unseen turns run: a tenth of it turned the made humanoid's foot
    by 106°.)

    Parameters
    ----------
    model : SkinnedModel
    frame : dict
        ``points`` and optionally ``point_normals`` and ``visibility``.
    pose : Pose
    rounds : int
        Most rounds.
    settled : float
    **options
        Passed to :func:`fit_pose` (``prior`` among them: the pull of each round).

    Returns
    -------
    pose : Pose
    report : FitReport
        The last round's, with the iterations of all rounds.
    """
    iterations = 0
    for _ in range(max(int(rounds), 1)):
        fitted, report = fit_pose(model, frame["points"], pose,
                                  point_normals=frame.get("point_normals"),
                                  visibility=frame.get("visibility"), **options)
        iterations += report.iterations
        turned = float(np.max(joint_angle_errors(fitted, pose)))
        moved = float(np.max(np.abs(fitted.translation - pose.translation))) / model.height
        pose = fitted
        if max(turned, moved) < settled:
            break
    report.iterations = iterations
    return pose, report


def iter_fit_sequence(model, frames, pose=None, *, settle_first=True, **options):
    """:func:`fit_sequence` one frame at a time: a generator of ``(pose, report)``.

    A caller that must keep control between frames (a modal operator
    stepping on timer events) advances it with ``next``; nothing is read or
    fitted until it asks.

    Parameters
    ----------
    model, frames, pose, **options
        As for :func:`fit_sequence`.
    settle_first : bool
        Fit the first frame to convergence (:func:`settle_pose`): its start
        pose is the rig's, not the subject's previous one.

    Yields
    ------
    pose : Pose
    report : FitReport
    """
    pose = Pose.rest(model.skeleton) if pose is None else pose.copy()
    for k, frame in enumerate(frames):
        if k == 0 and settle_first:
            pose, report = settle_pose(model, frame, pose, **options)
        else:
            pose, report = fit_pose(model, frame["points"], pose,
                                    point_normals=frame.get("point_normals"),
                                    visibility=frame.get("visibility"), **options)
        yield pose, report
