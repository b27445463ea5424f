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

The joints of a bone tree: every bone has a tail joint; a bone's head is
its parent's tail (or head) joint when it sits there in the rest pose,
otherwise it is a joint of its own, tied to the nearer of the parent's
joints by an *offset* segment of the rest distance (hips to thighs, chest
to shoulders). That covers any armature with one root bone.

Frames: 2D points are in image units with x to the right and y up; 3D
results are in model units with x, y along the image axes and z toward the
viewer.

Then :func:`pose_rotations` turns recovered joints into per-bone rotations
in Blender's convention (pose-bone ``matrix_basis``: relative to the rest
frame, in the bone's own frame), each the smallest swing that carries the
bone from where its parent's motion put it onto its recovered direction,
plus the twist about the bone that best places the heads of children that
are offset from it; :func:`forward_kinematics` is the inverse. A made
humanoid (:func:`humanoid_skeleton`) and a capsule body for it
(:func:`capsule_body`) serve the tests and the README figure.

No Blender here: arrays in, arrays out.
"""

from dataclasses import dataclass

import numpy as np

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
    "depth_signs",
    "bone_joint_positions",
    "pose_rotations",
    "forward_kinematics",
    "rotation_between",
    "humanoid_skeleton",
    "capsule_body",
]


class PoseError(ValueError):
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
        segment_is_offset=offset.astype(bool), root_joint=int(root_joint))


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
    """

    joints: np.ndarray
    scale: float
    depths: np.ndarray
    signs: np.ndarray
    slack: np.ndarray


def reconstruct(tree, points, signs=None, scale=None, tolerance=0.0):
    """3D joints from 2D marks and the segments' lengths (Taylor 2000).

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
        ``tolerance``).
    tolerance : float
        Marking error allowed, image units: a segment whose image is longer
        than ``s l`` by at most this much lies in the image plane (depth 0)
        instead of being refused. 0 is Taylor's method exactly.

    Returns
    -------
    Reconstruction

    Raises
    ------
    PoseError
        When a given scale is too small for some segment (its image is
        longer than the segment could appear), naming the segments.
    """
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
    return Reconstruction(joints=joints, scale=s, depths=dz, signs=signs, slack=slack)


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


# ---------------------------------------------------------------------------
# Rotations


def _axis_angle(axis, angle):
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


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
    return _axis_angle(axis / s, np.arctan2(s, c))


def _children(parents):
    out = [[] for _ in parents]
    for i, p in enumerate(parents):
        if p >= 0:
            out[p].append(i)
    return out


def _order(parents):
    names = [str(i) for i in range(len(parents))]
    return _topological_order(np.asarray(parents), names)


def pose_rotations(parents, rest_matrices, rest_heads, rest_tails, posed_heads, posed_tails,
                   tolerance=None):
    """Per-bone local rotations that bring a rest skeleton onto posed joints.

    Each bone first moves with its parent; then it turns by the smallest
    swing that takes that carried direction onto its posed head-to-tail
    direction, then twists about its own axis by the angle that best
    places the heads of its children that are offset from it (a hip bone's
    thighs, a chest's shoulders), least squares over those heads. A bone
    with no offset children keeps the twist its parent gave it, so roll
    stays as in the rest frame.

    Parameters
    ----------
    parents : (b,) int array
        -1 for the root.
    rest_matrices : (b, 3, 3) float array
        Each bone's rest frame in armature space (columns x, y, z; y along
        the bone: Blender's ``bone.matrix_local`` rotation).
    rest_heads, rest_tails : (b, 3) float arrays
        Rest joints, armature space.
    posed_heads, posed_tails : (b, 3) float arrays
        Target joints, armature space.
    tolerance : float, optional
        A child head closer than this to the bone's tail counts as attached.

    Returns
    -------
    local : (b, 3, 3) float64 array
        Rotation of each bone relative to its rest frame, in its rest frame
        (Blender's pose-bone ``matrix_basis`` rotation).
    world : (b, 3, 3) float64 array
        Each bone's motion ``Q`` in armature space (posed frame = Q @ rest frame).
    """
    parents = np.asarray(parents, dtype=np.int64)
    R_rest = np.asarray(rest_matrices, dtype=np.float64).reshape(-1, 3, 3)
    h0 = np.asarray(rest_heads, dtype=np.float64)
    t0 = np.asarray(rest_tails, dtype=np.float64)
    h1 = np.asarray(posed_heads, dtype=np.float64)
    t1 = np.asarray(posed_tails, dtype=np.float64)
    size = float(np.ptp(np.vstack([h0, t0]), axis=0).max())
    tol = 1e-5 * max(size, 1e-12) if tolerance is None else float(tolerance)
    children = _children(parents)
    b = len(parents)
    Q = np.zeros((b, 3, 3))
    local = np.zeros((b, 3, 3))
    for i in _order(parents):
        p = parents[i]
        Qp = np.eye(3) if p < 0 else Q[p]
        v = t1[i] - h1[i]
        v = v / np.linalg.norm(v)
        Qi = rotation_between(Qp @ (t0[i] - h0[i]), v) @ Qp
        # Twist about v that best places detached child heads (rigid with this bone).
        num = den = 0.0
        for c in children[i]:
            if np.linalg.norm(h0[c] - t0[i]) <= tol:
                continue
            a = Qi @ (h0[c] - h0[i])
            t = h1[c] - h1[i]
            a = a - v * (a @ v)
            t = t - v * (t @ v)
            num += float(v @ np.cross(a, t))
            den += float(a @ t)
        if num != 0.0 or den < 0.0:
            Qi = _axis_angle(v, np.arctan2(num, den)) @ Qi
        Q[i] = Qi
        # Blender: posed frame P = P_parent Rest_parent^T Rest Basis, with
        # P = Q Rest, so Basis = Rest^T Q_parent^T Q Rest.
        local[i] = R_rest[i].T @ Qp.T @ Qi @ R_rest[i]
    return local, Q


def forward_kinematics(parents, rest_matrices, rest_heads, rest_tails, local,
                       root_translation=None):
    """Posed heads and tails from local rotations (the inverse of :func:`pose_rotations`).

    Parameters
    ----------
    parents, rest_matrices, rest_heads, rest_tails
        As for :func:`pose_rotations`.
    local : (b, 3, 3) float array
        Pose-bone rotations relative to rest, in each bone's rest frame.
    root_translation : (3,) float array, optional
        Armature-space offset of the root head.

    Returns
    -------
    heads, tails : (b, 3) float64 arrays
    world : (b, 3, 3) float64 array
        Each bone's motion in armature space.
    """
    parents = np.asarray(parents, dtype=np.int64)
    R_rest = np.asarray(rest_matrices, dtype=np.float64).reshape(-1, 3, 3)
    h0 = np.asarray(rest_heads, dtype=np.float64)
    t0 = np.asarray(rest_tails, dtype=np.float64)
    local = np.asarray(local, dtype=np.float64)
    b = len(parents)
    Q = np.zeros((b, 3, 3))
    heads = np.zeros((b, 3))
    tails = np.zeros((b, 3))
    shift = np.zeros(3) if root_translation is None else np.asarray(root_translation, float)
    for i in _order(parents):
        p = parents[i]
        Qp = np.eye(3) if p < 0 else Q[p]
        Q[i] = Qp @ R_rest[i] @ local[i] @ R_rest[i].T
        if p < 0:
            heads[i] = h0[i] + shift
        else:
            # The head moves rigidly with the parent (Blender: bone offsets).
            heads[i] = heads[p] + Qp @ (h0[i] - h0[p])
        tails[i] = heads[i] + Q[i] @ (t0[i] - h0[i])
    return heads, tails, Q


# ---------------------------------------------------------------------------
# A made humanoid for tests and figures


def humanoid_skeleton(height=1.8):
    """A simple humanoid bone tree standing along +z, facing -y (Blender's front).

    Bones: hips (root, pointing up), spine, chest, neck, head; shoulder,
    upper arm, forearm per side (shoulders offset from the chest tail);
    thigh, shin, foot per side (thighs offset from the hips' head).

    Returns
    -------
    names : tuple of str, (b,)
    parents : (b,) int64 array
    heads, tails : (b, 3) float64 arrays
    radii : (b,) float64 array
        A capsule radius per bone for :func:`capsule_body`.
    """
    h = float(height) / 1.8
    rows = [
        # name, parent, head, tail, radius (metres at height 1.8)
        ("hips", None, (0, 0, 0.95), (0, 0, 1.05), 0.13),
        ("spine", "hips", (0, 0, 1.05), (0, 0, 1.25), 0.12),
        ("chest", "spine", (0, 0, 1.25), (0, 0, 1.45), 0.13),
        ("neck", "chest", (0, 0, 1.45), (0, 0, 1.55), 0.05),
        ("head", "neck", (0, 0, 1.55), (0, 0, 1.80), 0.10),
    ]
    for side, x in (("L", 1.0), ("R", -1.0)):
        rows += [
            (f"shoulder.{side}", "chest", (0.04 * x, 0, 1.42), (0.18 * x, 0, 1.42), 0.05),
            (f"upper_arm.{side}", f"shoulder.{side}", (0.18 * x, 0, 1.42), (0.46 * x, 0, 1.42),
             0.045),
            (f"forearm.{side}", f"upper_arm.{side}", (0.46 * x, 0, 1.42), (0.72 * x, 0, 1.42),
             0.04),
            (f"thigh.{side}", "hips", (0.10 * x, 0, 0.92), (0.10 * x, 0, 0.50), 0.07),
            (f"shin.{side}", f"thigh.{side}", (0.10 * x, 0, 0.50), (0.10 * x, 0, 0.08), 0.055),
            (f"foot.{side}", f"shin.{side}", (0.10 * x, 0, 0.08), (0.10 * x, -0.16, 0.03), 0.04),
        ]
    names = tuple(r[0] for r in rows)
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([-1 if r[1] is None else index[r[1]] for r in rows], dtype=np.int64)
    heads = np.array([r[2] for r in rows], dtype=np.float64) * h
    tails = np.array([r[3] for r in rows], dtype=np.float64) * h
    radii = np.array([r[4] for r in rows], dtype=np.float64) * h
    return names, parents, heads, tails, radii


def capsule_body(heads, tails, radii, segments=12, rings=4):
    """One closed capsule (cylinder with hemispherical caps) per bone.

    Parameters
    ----------
    heads, tails : (b, 3) float arrays
    radii : (b,) float array
    segments : int
        Vertices around each capsule.
    rings : int
        Rings per hemispherical cap.

    Returns
    -------
    V : (n, 3) float64 array
    F : (m, 3) int64 array
        Outward-facing triangles.
    bone_of_vertex : (n,) int64 array
        The bone each vertex was made for (rigid weights for tests).
    """
    heads = np.asarray(heads, dtype=np.float64)
    tails = np.asarray(tails, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    # Profile along the local axis z from 0 (head) to L (tail): south pole,
    # the head cap's rings, the tail cap's rings, north pole.
    phi = 2.0 * np.pi * np.arange(segments) / segments
    theta = np.linspace(0.0, 0.5 * np.pi, rings + 1)[1:]  # from the pole toward the equator
    Vs, Fs, owner = [], [], []
    base = 0
    for i, (h, t, r) in enumerate(zip(heads, tails, radii)):
        axis = t - h
        L = np.linalg.norm(axis)
        Rm = rotation_between([0.0, 0.0, 1.0], axis)
        ring_z = np.concatenate([-r * np.cos(theta), L + r * np.cos(theta[::-1])])
        ring_r = np.concatenate([r * np.sin(theta), r * np.sin(theta[::-1])])
        ring_pts = np.stack([ring_r[:, None] * np.cos(phi), ring_r[:, None] * np.sin(phi),
                             np.repeat(ring_z[:, None], segments, axis=1)], axis=2).reshape(-1, 3)
        local = np.vstack([[0.0, 0.0, -r], ring_pts, [0.0, 0.0, L + r]])
        Vs.append(local @ Rm.T + h)
        n_ring = len(ring_z)
        south, north = 0, 1 + n_ring * segments
        j = np.arange(segments)
        ring = lambda q, jj: 1 + q * segments + (jj % segments)  # noqa: E731
        faces = [np.stack([np.full(segments, south), ring(0, j + 1), ring(0, j)], axis=1)]
        for q in range(n_ring - 1):
            a, bb = ring(q, j), ring(q, j + 1)
            c, d = ring(q + 1, j + 1), ring(q + 1, j)
            faces += [np.stack([a, bb, c], axis=1), np.stack([a, c, d], axis=1)]
        faces.append(np.stack([ring(n_ring - 1, j), ring(n_ring - 1, j + 1),
                               np.full(segments, north)], axis=1))
        Fs.append(np.concatenate(faces) + base)
        owner.append(np.full(len(local), i))
        base += len(local)
    return np.vstack(Vs), np.vstack(Fs).astype(np.int64), np.concatenate(owner).astype(np.int64)
