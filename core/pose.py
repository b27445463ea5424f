# SPDX-License-Identifier: GPL-3.0-or-later
"""Pose from 2D joints under scaled orthographic projection (Taylor 2000).

A bone tree gives *joints* (the points a user marks on a photograph) and
*segments* of known length between them. Under scaled orthographic
projection a segment of 3D length ``l`` whose end points are ``d`` apart in
the image has relative depth ``dz = ±sqrt(l² - d²/s²)``, where ``s`` is the
image-per-model scale; ``s`` must satisfy ``s >= d/l`` for every segment,
and Taylor takes the smallest such ``s`` (the pose is then as flat as the
lengths allow, at least one segment lies in the image plane). Walking the
tree from the root and adding ``((p_end - p_start)/s, dz)`` gives the 3D
joints up to the root's depth, which orthographic projection cannot see.
The sign of each ``dz`` is the one choice the image does not make; it is
an input (the user flips it per bone).

Noisy marks: Taylor's closed form passes through every mark, so a mark's
error goes wholly into the depth of its segment, worst near the image
plane where ``sqrt(l² - d²/s²)`` is steepest, and the smallest feasible
scale is set by whichever short segment the noise stretched most. So by
default :func:`reconstruct` takes Taylor's solution only as the start:
with a mark tolerance it first picks :func:`likeliest_scale` (the
marginal likelihood of all image lengths, each bone's direction
integrated out), then :func:`refine` fits the whole rigid skeleton (bone
rotations, root position; lengths exact, head offsets moving with their
parent bone, depth signs kept by a hinge) to all marks by nonlinear least
squares. Measured on the made humanoid with 2D noise of 1% of the height
(tests/core/test_pose.py): mean joint error 3.8% of the height against
4.4% for Taylor alone. Depth near the image plane stays ill-conditioned
whatever the estimator (a segment of length ``l`` whose image is off by
``e`` has a depth uncertain by about ``sqrt(2 l e)``).

The joints of a bone tree: every bone has a tail joint; a bone's head is
its parent's tail (or head) joint when it sits there in the rest pose,
otherwise it is a joint of its own, tied to the nearer of the parent's
joints by an *offset* segment of the rest distance (hips to thighs, chest
to shoulders). That covers any armature with one root bone.

Frames: 2D points are in image units with x to the right and y up; 3D
results are in model units with x, y along the image axes and z toward the
viewer.

Recovered joints become per-bone rotations through
:func:`core.skeleton.pose_rotations` (the skeleton kit the skinning and the
bridge share).

No Blender here: arrays in, arrays out.

Length: one estimator in three steps (Taylor's closed form, the likeliest
scale, the least-squares refinement), all on the joint tree defined here.
"""

from dataclasses import dataclass

import numpy as np
from scipy.special import i0e

from .errors import InputError
from .rotation import exp_and_left_jacobian, skew
from .skeleton import Skeleton, pose_rotations

__all__ = [
    "PoseError",
    "MissingJointsError",
    "JointTree",
    "joint_tree",
    "gather_points",
    "missing_joints",
    "smallest_scale",
    "Reconstruction",
    "reconstruct",
    "refine",
    "likeliest_scale",
    "depth_signs",
    "bone_joint_positions",
]


class PoseError(InputError):
    """The skeleton or the marks cannot give a pose; the message says which bone or joint."""


class MissingJointsError(PoseError):
    """Some joints have no mark; ``missing`` lists their names."""

    def __init__(self, missing):
        self.missing = list(missing)
        shown = ", ".join(self.missing[:8]) + (" ..." if len(self.missing) > 8 else "")
        super().__init__(f"{len(self.missing)} joint(s) not marked: {shown}")


@dataclass(frozen=True)
class JointTree:
    """Joints and known-length segments of a bone tree.

    Attributes
    ----------
    bone_names : tuple of str, (b,)
    parents : (b,) int64 array
        Parent bone index, -1 for the root.
    joint_names : tuple of tuple of str, (J,)
        Every name that may mark joint j: ``"<bone>.head"`` / ``"<bone>.tail"``;
        a head that sits on its parent's tail answers to both names, the
        parent's first.
    head_joint, tail_joint : (b,) int64 arrays
        The joint at each bone's head and tail.
    segment_start, segment_end : (k,) int64 arrays
        Segments in walking order: a segment's start is the root joint or
        the end of an earlier segment.
    segment_length : (k,) float64 array
        Rest length, > 0.
    segment_bone : (k,) int64 array
        The bone whose sign flips the segment's depth.
    segment_is_offset : (k,) bool array
        True for a head-offset segment (parent joint to a detached head),
        False for a bone's own head-to-tail segment.
    root_joint : int
    rest_joints : (J, 3) float64 array, optional
        Rest positions of the joints (what :func:`reconstruct` refines
        against: an offset segment moves rigidly with its parent bone).
        None for a tree made by hand, which is then not refined.
    """

    bone_names: tuple
    parents: np.ndarray
    joint_names: tuple
    head_joint: np.ndarray
    tail_joint: np.ndarray
    segment_start: np.ndarray
    segment_end: np.ndarray
    segment_length: np.ndarray
    segment_bone: np.ndarray
    segment_is_offset: np.ndarray
    root_joint: int
    rest_joints: np.ndarray = None

    @property
    def n_joints(self):
        return len(self.joint_names)

    def segment_names(self):
        """A readable name per segment: ``"<bone>"`` or ``"<bone> (head offset)"``."""
        return [self.bone_names[b] + (" (head offset)" if off else "")
                for b, off in zip(self.segment_bone, self.segment_is_offset)]


def _topological_order(parents, names):
    b = len(parents)
    children = [[] for _ in range(b)]
    roots = []
    for i, p in enumerate(parents):
        if p < 0:
            roots.append(i)
        elif p >= b:
            raise PoseError(f"bone '{names[i]}' has parent index {p}, outside 0..{b - 1}")
        else:
            children[p].append(i)
    if len(roots) != 1:
        raise PoseError(f"the skeleton needs exactly one root bone for a root-relative pose, "
                        f"found {len(roots)}: {[names[r] for r in roots]}")
    order, stack = [], [roots[0]]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children[i]))
    if len(order) != b:
        raise PoseError("the bone parents form a cycle")
    return order


def joint_tree(names, parents, heads, tails, tolerance=None):
    """Joints and segments of a bone tree in its rest pose.

    Parameters
    ----------
    names : sequence of str, (b,)
    parents : (b,) int array
        -1 for the one root bone.
    heads, tails : (b, 3) float arrays
        Rest positions, one frame for all bones.
    tolerance : float, optional
        Two points closer than this are one joint; default 1e-5 of the
        skeleton's size.

    Returns
    -------
    JointTree

    Raises
    ------
    PoseError
        For a bone of zero length, not exactly one root, or a parent cycle.
    """
    names = tuple(str(n) for n in names)
    parents = np.asarray(parents, dtype=np.int64).ravel()
    heads = np.asarray(heads, dtype=np.float64).reshape(-1, 3)
    tails = np.asarray(tails, dtype=np.float64).reshape(-1, 3)
    b = len(names)
    if not (len(parents) == len(heads) == len(tails) == b) or b == 0:
        raise PoseError(f"names, parents, heads and tails must have one row per bone, got "
                        f"{b}, {len(parents)}, {len(heads)}, {len(tails)}")
    size = float(np.ptp(np.vstack([heads, tails]), axis=0).max())
    tol = 1e-5 * max(size, 1e-12) if tolerance is None else float(tolerance)
    lengths = np.linalg.norm(tails - heads, axis=1)
    short = [names[i] for i in np.flatnonzero(lengths <= tol)]
    if short:
        raise PoseError(f"bone(s) of zero length cannot be posed from their joints: {short}")
    order = _topological_order(parents, names)

    joint_names, joint_pos = [], []
    head_joint = np.full(b, -1, dtype=np.int64)
    tail_joint = np.full(b, -1, dtype=np.int64)
    seg = []  # (start joint, end joint, length, bone, is_offset)

    def new_joint(name, p):
        joint_names.append([name])
        joint_pos.append(p)
        return len(joint_names) - 1

    root_joint = None
    for i in order:
        p = parents[i]
        if p < 0:
            head_joint[i] = new_joint(f"{names[i]}.head", heads[i])
            root_joint = int(head_joint[i])
        else:
            anchors = (tail_joint[p], head_joint[p])
            gaps = [np.linalg.norm(heads[i] - joint_pos[a]) for a in anchors]
            k = int(np.argmin(gaps))
            if gaps[k] <= tol:
                head_joint[i] = anchors[k]
                joint_names[anchors[k]].append(f"{names[i]}.head")
            else:
                head_joint[i] = new_joint(f"{names[i]}.head", heads[i])
                seg.append((anchors[k], head_joint[i], gaps[k], i, True))
        tail_joint[i] = new_joint(f"{names[i]}.tail", tails[i])
        seg.append((head_joint[i], tail_joint[i], lengths[i], i, False))

    start, end, length, bone, offset = (np.array(c) for c in zip(*seg))
    return JointTree(
        bone_names=names, parents=parents,
        joint_names=tuple(tuple(n) for n in joint_names),
        head_joint=head_joint, tail_joint=tail_joint,
        segment_start=start.astype(np.int64), segment_end=end.astype(np.int64),
        segment_length=length.astype(np.float64), segment_bone=bone.astype(np.int64),
        segment_is_offset=offset.astype(bool), root_joint=int(root_joint),
        rest_joints=np.array(joint_pos, dtype=np.float64).reshape(-1, 3))


def missing_joints(tree, marked_names):
    """Primary names of the joints none of whose names is in ``marked_names``."""
    marked = set(marked_names)
    return [aliases[0] for aliases in tree.joint_names if not marked.intersection(aliases)]


def gather_points(tree, marks):
    """The marks of a tree's joints as one array.

    Parameters
    ----------
    tree : JointTree
    marks : mapping of str to (2,) float
        Joint name (any of its aliases) to its image position.

    Returns
    -------
    (J, 2) float64 array

    Raises
    ------
    MissingJointsError
    """
    missing = missing_joints(tree, marks.keys())
    if missing:
        raise MissingJointsError(missing)
    points = np.empty((tree.n_joints, 2))
    for j, aliases in enumerate(tree.joint_names):
        name = next(a for a in aliases if a in marks)
        points[j] = np.asarray(marks[name], dtype=np.float64).reshape(2)
    return points


def _image_lengths(tree, points):
    return np.linalg.norm(points[tree.segment_end] - points[tree.segment_start], axis=1)


def smallest_scale(tree, points, tolerance=0.0):
    """Taylor's scale: the smallest ``s`` with ``s >= d_i / l_i`` for every segment.

    Parameters
    ----------
    tree : JointTree
    points : (J, 2) float array
    tolerance : float
        How far (image units) a segment's image may be longer than it can
        be because of marking error: ``s >= (d_i - tolerance) / l_i``. With
        noisy marks the short segments otherwise set the scale and flatten
        everything else.

    Returns
    -------
    float
    """
    d = _image_lengths(tree, np.asarray(points, dtype=np.float64))
    s = float(((d - float(tolerance)) / tree.segment_length).max())
    if not s > 0:
        raise PoseError("all marks coincide (within the tolerance): no scale can be read "
                        "from the image")
    return s


@dataclass
class Reconstruction:
    """3D joints recovered from 2D ones.

    Attributes
    ----------
    joints : (J, 3) float64 array
        Model units, root joint at the origin, x/y along the image axes, z
        toward the viewer.
    scale : float
        Image units per model unit.
    depths : (k,) float64 array
        Relative depth of each segment, end minus start.
    signs : (k,) float64 array
        The ±1 used per segment.
    slack : (k,) float64 array
        ``1 - (d / (s l))²`` per segment: 0 for a segment in the image plane,
        1 for one seen end-on. Near-zero slack with noisy marks means the
        sign there hardly matters.
    root_point : (2,) float64 array
        Where the root joint projects in the image: its mark for Taylor's
        reconstruction, fitted with the rest by the refinement.
    reprojection : (J,) float64 array
        Image distance from each joint's projection to its mark (0 for
        Taylor's reconstruction, which passes through every mark).
    refined : bool
        True when :func:`refine` produced it.
    """

    joints: np.ndarray
    scale: float
    depths: np.ndarray
    signs: np.ndarray
    slack: np.ndarray
    root_point: np.ndarray = None
    reprojection: np.ndarray = None
    refined: bool = False


def reconstruct(tree, points, signs=None, scale=None, tolerance=0.0, refine=True,
                sign_weight=1.0, fit_root=True):
    """3D joints from 2D marks and the segments' lengths (Taylor 2000), refined.

    Taylor's closed form passes through every mark, so with noisy marks
    the errors of the short segments and of those near the image plane
    (where ``sqrt(l² - d²/s²)`` is steepest) go straight into depth. With
    ``refine`` (the default) it is only the start of :func:`refine`, a
    least-squares fit of the whole skeleton to all the marks at once.

    Parameters
    ----------
    tree : JointTree
    points : (J, 2) float array
        Image position of every joint (see :func:`gather_points`).
    signs : (k,) array of ±1, optional
        Per segment: +1 puts the segment's end nearer the viewer than its
        start. Default all +1.
    scale : float, optional
        Image units per model unit; default :func:`smallest_scale` (with
        ``tolerance``), or when refining with a tolerance > 0,
        :func:`likeliest_scale` with the marks' noise taken as half the
        tolerance. A given scale is kept.
    tolerance : float
        Marking error allowed, image units: a segment whose image is longer
        than ``s l`` by at most this much lies in the image plane (depth 0)
        instead of being refused. 0 is Taylor's method exactly (then
        refined, which keeps exact marks exact). About twice the marks'
        RMS error is right.
    refine : bool
        Refine Taylor's solution with :func:`refine` (needs the tree's
        ``rest_joints``, which :func:`joint_tree` gives; a tree without
        them is not refined).
    sign_weight, fit_root
        Passed to :func:`refine`.

    Returns
    -------
    Reconstruction

    Raises
    ------
    PoseError
        When a given scale is too small for some segment (its image is
        longer than the segment could appear), naming the segments.
    """
    start = _taylor(tree, points, signs, scale, tolerance)
    if not refine or tree.rest_joints is None:
        return start
    if scale is None and tolerance > 0:
        # Noisy marks: the scale that best explains the image lengths, every
        # bone's direction unknown, rather than the one the worst mark sets.
        s = likeliest_scale(tree, points, noise=0.5 * float(tolerance), around=start.scale)
        start = _taylor(tree, points, start.signs, s, np.inf)
    return _refine(tree, points, start, fit_scale=False, sign_weight=sign_weight,
                   fit_root=fit_root)


def _segment_log_likelihood(d, R, noise, theta):
    """log p(d) per segment, (k,): a segment of image length R at most, its
    direction uniform on the half sphere the sign picks, seen through 2D
    Gaussian noise of ``noise`` per axis (the difference of two marks)."""
    step = theta[1] - theta[0]
    t = R[:, None] * np.sin(theta)[None]
    r = d[:, None]
    # Projected, a uniform direction puts t = R sin(theta) with density
    # sin(theta) dtheta; the Gaussian's angular integral is 2 pi I0(r t / noise²).
    f = (np.exp(-(r - t) ** 2 / (2 * noise ** 2)) * i0e(r * t / noise ** 2)
         * np.sin(theta)).sum(axis=1) * step / (2 * np.pi * noise ** 2)
    return np.log(f + 1e-300)


def likeliest_scale(tree, points, noise, around=None, spread=0.4):
    """The scale of greatest marginal likelihood of the marks' segment lengths.

    Each segment's direction is unknown (uniform over the half sphere its
    depth sign picks), its image is ``s l`` long at most, and the marks
    are off by Gaussian noise; the likelihood of every image length is
    integrated over the direction, so a larger scale is not free (as it is
    for a least-squares fit, where any segment may tilt to absorb it): the
    noise-inflated short segments no longer set the scale. With no noise
    it is Taylor's smallest scale.

    Parameters
    ----------
    tree : JointTree
    points : (J, 2) float array
    noise : float
        Standard deviation per axis of a segment's image vector (image
        units): about the marks' RMS error.
    around : float, optional
        Where to look (default Taylor's smallest scale); the search spans
        a factor ``exp(±spread)``.

    Returns
    -------
    float
    """
    from scipy.optimize import minimize_scalar

    points = np.asarray(points, dtype=np.float64)
    noise = float(noise)
    if not noise > 0:
        return smallest_scale(tree, points)
    d = _image_lengths(tree, points)
    l = tree.segment_length
    theta = np.linspace(0.0, 0.5 * np.pi, 257)[1:]
    s0 = smallest_scale(tree, points, 2.0 * noise) if around is None else float(around)

    def cost(u):
        return -_segment_log_likelihood(d, s0 * np.exp(u) * l, noise, theta).sum()

    grid = np.linspace(-spread, spread, 81)
    i = int(np.argmin([cost(u) for u in grid]))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    best = minimize_scalar(cost, bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-6})
    return float(s0 * np.exp(best.x))


def _taylor(tree, points, signs, scale, tolerance):
    points = np.asarray(points, dtype=np.float64)
    if points.shape != (tree.n_joints, 2):
        raise PoseError(f"need one 2D point per joint, shape ({tree.n_joints}, 2), "
                        f"got {points.shape}")
    k = len(tree.segment_length)
    signs = np.ones(k) if signs is None else np.where(np.asarray(signs).ravel() < 0, -1.0, 1.0)
    if len(signs) != k:
        raise PoseError(f"need one sign per segment ({k}), got {len(signs)}")
    d = _image_lengths(tree, points)
    l = tree.segment_length
    tolerance = float(tolerance)
    if tolerance < 0:
        raise PoseError(f"the tolerance must be >= 0, got {tolerance}")
    if scale is None:
        s = smallest_scale(tree, points, tolerance)
    else:
        s = float(scale)
        if not s > 0:
            raise PoseError(f"the scale must be positive, got {s}")
        too_long = np.flatnonzero(d > s * l * (1 + 1e-9) + tolerance)
        if len(too_long):
            seg = tree.segment_names()
            worst = [f"{seg[i]} (needs s >= {(d[i] - tolerance) / l[i]:.6g})"
                     for i in too_long[:5]]
            raise PoseError(f"scale {s:.6g} is infeasible: {len(too_long)} segment(s) look longer "
                            f"in the image than they are: {', '.join(worst)}")
    slack = np.clip(1.0 - (d / (s * l)) ** 2, 0.0, 1.0)
    dz = signs * l * np.sqrt(slack)
    joints = np.zeros((tree.n_joints, 3))
    # Segments are in walking order, so each start is already placed.
    for i in range(k):
        a, e = tree.segment_start[i], tree.segment_end[i]
        joints[e, :2] = joints[a, :2] + (points[e] - points[a]) / s
        joints[e, 2] = joints[a, 2] + dz[i]
    fitted = s * joints[:, :2] + points[tree.root_joint]
    return Reconstruction(joints=joints, scale=s, depths=dz, signs=signs, slack=slack,
                          root_point=points[tree.root_joint].copy(),
                          reprojection=np.linalg.norm(fitted - points, axis=1))


def refine(tree, points, start, fit_scale=False, sign_weight=1.0, fit_root=True,
           twist_weight=1e-4):
    """Fit the whole skeleton to all the marks at once, from a start (Taylor's).

    Nonlinear least squares over each bone's rotation, the scale and the
    root's image position: the joints are the rest skeleton's, every bone
    turned rigidly (so bone lengths hold exactly and a detached head, the
    thigh on the hips or the shoulder on the chest, moves with its parent
    bone as the armature will move it), projected by scaled orthographic
    projection onto the marks. The depth sign of each segment is honoured
    by a hinge that costs only where the segment points the other way.
    Where Taylor puts all of a mark's error into one segment's depth, the
    fit spreads it over the skeleton and keeps the skeleton one the
    armature can take.

    Parameters
    ----------
    tree : JointTree
        With ``rest_joints``.
    points : (J, 2) float array
        The marks, image units.
    start : Reconstruction
        Where to start: its joints give the bones' directions (each bone's
        rotation the one :func:`pose_rotations` finds), its scale and
        signs are used.
    fit_scale : bool
        Fit the scale too. Off by default: with noisy marks a least-squares
        scale drifts up (a larger scale costs nothing where a segment can
        tilt to absorb it, and helps where noise stretched one), measured
        +6% on the made humanoid at 1% noise; :func:`likeliest_scale`
        does not.
    sign_weight : float
        Weight of the sign hinge: a segment's depth on the wrong side
        costs like a mark off by ``sign_weight`` times that depth.
    fit_root : bool
        Fit the root's image position (False keeps it on its mark).
    twist_weight : float
        A pull of every rotation toward the start, per radian, as a
        fraction of the skeleton's size: it only settles the twist of
        bones that no mark sees (a forearm about itself), far too weak to
        move anything the marks decide.

    Returns
    -------
    Reconstruction
        ``refined`` True, ``root_point`` and ``reprojection`` fitted.
    """
    from scipy.optimize import least_squares

    points = np.asarray(points, dtype=np.float64)
    if tree.rest_joints is None:
        raise PoseError("the joint tree has no rest joints to refine against "
                        "(make it with joint_tree)")
    n_j, k, b = tree.n_joints, len(tree.segment_length), len(tree.bone_names)
    seg_start, seg_end = tree.segment_start, tree.segment_end
    # The bone that carries each segment: its own, or the parent for a head offset.
    owner = np.where(tree.segment_is_offset, tree.parents[tree.segment_bone], tree.segment_bone)
    rest = tree.rest_joints[seg_end] - tree.rest_joints[seg_start]
    # Path incidence: joint j = root + sum of the segment vectors on its path.
    A = np.zeros((n_j, k))
    for i in range(k):
        A[seg_end[i]] = A[seg_start[i]]
        A[seg_end[i], i] = 1.0
    owns = np.zeros((k, b))
    owns[np.arange(k), owner] = 1.0
    AO = A[:, :, None] * owns[None, :, :]          # (J, k, b)

    rest_heads = tree.rest_joints[tree.head_joint]
    rest_tails = tree.rest_joints[tree.tail_joint]
    bones = Skeleton(tree.bone_names, tree.parents, rest_heads, rest_tails,
                     np.tile(np.eye(3), (b, 1, 1)))
    _, Q0 = pose_rotations(bones, start.joints[tree.head_joint], start.joints[tree.tail_joint])
    s0 = float(start.scale)
    signs = np.asarray(start.signs, dtype=np.float64)
    size = float(np.ptp(tree.rest_joints, axis=0).max())
    pull = float(twist_weight) * size
    hinge_w = float(sign_weight)
    c_fixed = points[tree.root_joint].copy()
    n_w = 3 * b

    def unpack(x):
        omega = x[:n_w].reshape(b, 3)
        c = x[n_w:n_w + 2] if fit_root else c_fixed
        u = x[-1] if fit_scale else 0.0
        return omega, c, s0 * np.exp(u)

    def model(x):
        omega, c, s = unpack(x)
        E, Jl = exp_and_left_jacobian(omega)
        Q = E @ Q0
        W = np.einsum("kij,kj->ki", Q[owner], rest)
        return omega, c, s, W, Jl

    def residuals(x):
        omega, c, s, W, _ = model(x)
        P = A @ W
        rep = (s * P[:, :2] + c - points) / s0
        hinge = hinge_w * np.maximum(0.0, -signs * W[:, 2])
        return np.concatenate([rep.ravel(), hinge, pull * omega.ravel()])

    def jacobian(x):
        omega, c, s, W, Jl = model(x)
        P = A @ W
        D = -skew(W) @ Jl[owner]                   # dW_k / d omega_owner, (k, 3, 3)
        T = np.einsum("jkb,kxy->jxby", AO, D)       # dP_j / d omega_b, (J, 3, b, 3)
        n_x = len(x)
        Jac = np.zeros((2 * n_j + k + n_w, n_x))
        Jac[:2 * n_j, :n_w] = (s / s0) * T[:, :2].reshape(2 * n_j, n_w)
        col = n_w
        if fit_root:
            Jac[:2 * n_j, col:col + 2] = np.tile(np.eye(2), (n_j, 1)) / s0
            col += 2
        if fit_scale:
            Jac[:2 * n_j, col] = (s / s0) * P[:, :2].ravel()
        active = -signs * W[:, 2] > 0
        rows = 2 * n_j + np.flatnonzero(active)
        for r, i in zip(rows, np.flatnonzero(active)):
            Jac[r, 3 * owner[i]:3 * owner[i] + 3] = -hinge_w * signs[i] * D[i, 2]
        Jac[2 * n_j + k:, :n_w] = pull * np.eye(n_w)
        return Jac

    x0 = np.zeros(n_w + 2 * fit_root + fit_scale)
    if fit_root:
        x0[n_w:n_w + 2] = c_fixed
    fit = least_squares(residuals, x0, jac=jacobian, method="trf", x_scale="jac")
    omega, c, s, W, _ = model(fit.x)
    joints = A @ W
    fitted = s * joints[:, :2] + c
    l = tree.segment_length
    return Reconstruction(joints=joints, scale=float(s), depths=W[:, 2].copy(), signs=signs,
                          slack=np.clip((W[:, 2] / l) ** 2, 0.0, 1.0), root_point=np.array(c),
                          reprojection=np.linalg.norm(fitted - points, axis=1), refined=True)


# reconstruct() takes an argument named ``refine``, which hides the function there.
_refine = refine


def depth_signs(tree, joints3d):
    """The sign per segment that a known 3D pose has (z toward the viewer).

    For tests and for re-using a pose's signs: +1 where the segment's end is
    nearer the viewer (or level with its start).
    """
    joints3d = np.asarray(joints3d, dtype=np.float64)
    dz = joints3d[tree.segment_end, 2] - joints3d[tree.segment_start, 2]
    return np.where(dz < 0, -1.0, 1.0)


def bone_joint_positions(tree, joints):
    """Head and tail positions ((b, 3), (b, 3)) of every bone from joint positions (J, 3)."""
    joints = np.asarray(joints)
    return joints[tree.head_joint], joints[tree.tail_joint]
