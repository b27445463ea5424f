# SPDX-License-Identifier: GPL-3.0-or-later
"""Bone trees and their kinematics, in Blender's armature conventions.

One skeleton serves every feature that moves bones: posing a character from
marks on a photograph (:mod:`core.pose`), skinning and depth fitting
(:mod:`core.skinning`), the made humanoid (:mod:`core.humanoid`), and the
armatures the bridge reads (``bridge.armature.read_skeleton``).

Conventions (Blender's, so the bridge moves poses across unchanged):

- ``rest_rotations[b]`` is the rotation of the bone's rest matrix in
  armature space (``Bone.matrix_local``): columns x, y, z, with y running
  from the head to the tail. The rest matrix's origin is the head.
- A pose is one local rotation per bone (3x3, the rotation of
  ``PoseBone.matrix_basis``: relative to the rest frame, in the bone's own
  frame) and a translation of the root in armature space.
- Posed matrices chain as Blender's do:
  ``G[b] = G[parent] @ inv(rest[parent]) @ rest[b] @ basis[b]``; the bone's
  motion in armature space is ``G[b] @ inv(rest[b])``, so a child's head
  moves rigidly with its parent (an offset bone, a thigh on the hips, keeps
  its offset).
- Parents come before their children.
"""

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .rotation import axis_angle, rotation_between

__all__ = ["SkeletonError", "Skeleton", "Pose", "bone_matrix", "forward_kinematics",
           "posed_joints", "pose_rotations"]


class SkeletonError(InputError):
    """A bone tree that cannot be used; the message names the bone."""


def bone_matrix(head, tail, roll=0.0):
    """Rest matrix (4, 4) of a bone as Blender makes it (Y along the bone, roll about it).

    The rotation is the smallest one taking +Y onto the bone's direction
    (Blender's ``vec_roll_to_mat3`` away from its -Y special case), then the roll.
    """
    head, tail = np.asarray(head, float), np.asarray(tail, float)
    y = tail - head
    y = y / np.linalg.norm(y)
    up = np.array([0.0, 1.0, 0.0])
    if np.linalg.norm(np.cross(up, y)) < 1e-9:
        R = np.eye(3) if up @ y > 0 else np.diag([-1.0, -1.0, 1.0])
    else:
        R = rotation_between(up, y)
    if roll:
        cr, sr = np.cos(roll), np.sin(roll)
        R = R @ np.array([[cr, 0, sr], [0, 1, 0], [-sr, 0, cr]])
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, head
    return M


@dataclass
class Skeleton:
    """A bone tree in armature space.

    Attributes
    ----------
    names : tuple of str, (b,)
    parents : (b,) int64 array
        Parent index of each bone, -1 for a root; parents come before children.
    heads, tails : (b, 3) float64 arrays
        Rest joints, armature space.
    rest_rotations : (b, 3, 3) float64 array
        Rotation of each bone's rest matrix (``Bone.matrix_local``).
    limits : (b, 3, 2) float64 array or None
        Euler-XYZ [min, max] of each bone's local rotation in radians; NaN
        where an axis is free (Blender's Limit Rotation constraint).
    """

    names: tuple
    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    rest_rotations: np.ndarray
    limits: np.ndarray = None

    def __post_init__(self):
        self.names = tuple(self.names)
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.heads = np.asarray(self.heads, dtype=np.float64).reshape(-1, 3)
        self.tails = np.asarray(self.tails, dtype=np.float64).reshape(-1, 3)
        self.rest_rotations = np.asarray(self.rest_rotations, dtype=np.float64).reshape(-1, 3, 3)
        b = len(self.names)
        shapes = (self.parents.shape, self.heads.shape, self.tails.shape,
                  self.rest_rotations.shape)
        if shapes != ((b,), (b, 3), (b, 3), (b, 3, 3)):
            raise SkeletonError(f"skeleton of {b} bones has parents, heads, tails and rest "
                                f"rotations of shapes {shapes}")
        for i, p in enumerate(self.parents):
            if p >= i:
                raise SkeletonError(f"bone {self.names[i]!r}: its parent {p} must come before it")
        if self.limits is not None:
            self.limits = np.asarray(self.limits, dtype=np.float64)
            if self.limits.shape != (b, 3, 2):
                raise SkeletonError(f"joint limits need shape ({b}, 3, 2), got "
                                    f"{self.limits.shape}")
            bad = np.nonzero(self.limits[..., 0] > self.limits[..., 1])
            if len(bad[0]):
                i = bad[0][0]
                raise SkeletonError(f"bone {self.names[i]!r}: joint limit min > max on axis "
                                    f"{'XYZ'[bad[1][0]]}")

    @classmethod
    def from_rest(cls, names, parents, rest, lengths, limits=None):
        """A skeleton from rest matrices (b, 4, 4) and bone lengths (b,)."""
        rest = np.asarray(rest, dtype=np.float64)
        lengths = np.asarray(lengths, dtype=np.float64)
        b = len(names)
        if rest.shape != (b, 4, 4) or lengths.shape != (b,):
            raise SkeletonError(f"skeleton of {b} bones has rest {rest.shape}, lengths "
                                f"{lengths.shape}")
        heads = rest[:, :3, 3]
        return cls(names, parents, heads, heads + rest[:, :3, 1] * lengths[:, None],
                   rest[:, :3, :3], limits)

    @property
    def count(self):
        return len(self.names)

    @property
    def lengths(self):
        """(b,) head-to-tail lengths."""
        return np.linalg.norm(self.tails - self.heads, axis=1)

    @property
    def rest(self):
        """(b, 4, 4) rest matrices (``Bone.matrix_local``)."""
        M = np.tile(np.eye(4), (self.count, 1, 1))
        M[:, :3, :3] = self.rest_rotations
        M[:, :3, 3] = self.heads
        return M

    def index(self, name):
        try:
            return self.names.index(name)
        except ValueError:
            raise SkeletonError(f"skeleton has no bone {name!r}") from None

    def subtree(self):
        """(b, b) bool: ``D[a, k]`` is True when bone ``k`` is ``a`` or below it."""
        b = self.count
        D = np.eye(b, dtype=bool)
        for k in range(b):  # parents come first, so one pass fills every ancestor row
            p = self.parents[k]
            if p >= 0:
                D[:, k] |= D[:, p]
        return D

    def relative_rest(self):
        """(b, 4, 4): ``inv(rest[parent]) @ rest[b]`` (``rest[b]`` for roots)."""
        rest = self.rest
        rel = rest.copy()
        has = self.parents >= 0
        rel[has] = np.linalg.inv(rest[self.parents[has]]) @ rest[has]
        return rel


@dataclass
class Pose:
    """Local bone rotations (b, 3, 3) and the root translation (3,) in armature space."""

    rotations: np.ndarray
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def rest(cls, skeleton):
        return cls(np.tile(np.eye(3), (skeleton.count, 1, 1)), np.zeros(3))

    def copy(self):
        return Pose(self.rotations.copy(), np.array(self.translation, dtype=np.float64))


def forward_kinematics(skeleton, pose):
    """Posed bone matrices in armature space (Blender's ``PoseBone.matrix``).

    Returns
    -------
    G : (b, 4, 4) float64 array
    W : (b, 3, 3) float64 array
        Rotation of each bone's rest frame under its posed parent (``G``'s
        rotation without the bone's own local rotation): the frame in which
        its local rotation acts.
    """
    rel = skeleton.relative_rest()
    rotations = np.asarray(pose.rotations, dtype=np.float64)
    translation = np.asarray(pose.translation, dtype=np.float64)
    b = skeleton.count
    G = np.empty((b, 4, 4))
    W = np.empty((b, 3, 3))
    for k in range(b):
        basis = np.eye(4)
        basis[:3, :3] = rotations[k]
        p = skeleton.parents[k]
        if p < 0:
            # The root translation is in armature space: move the frame itself.
            frame = rel[k].copy()
            frame[:3, 3] += translation
        else:
            frame = G[p] @ rel[k]
        W[k] = frame[:3, :3]
        G[k] = frame @ basis
    return G, W


def posed_joints(skeleton, pose):
    """Posed heads and tails, and each bone's motion.

    Returns
    -------
    heads, tails : (b, 3) float64 arrays
        Armature space.
    motions : (b, 3, 3) float64 array
        Each bone's rotation in armature space (posed frame = motion @ rest frame).
    """
    G, _ = forward_kinematics(skeleton, pose)
    motions = G[:, :3, :3] @ np.swapaxes(skeleton.rest_rotations, 1, 2)
    heads = G[:, :3, 3].copy()
    tails = heads + np.einsum("bij,bj->bi", motions, skeleton.tails - skeleton.heads)
    return heads, tails, motions


def pose_rotations(skeleton, posed_heads, posed_tails, tolerance=None):
    """Per-bone local rotations that bring the rest skeleton onto posed joints
    (the inverse of :func:`posed_joints`).

    Each bone first moves with its parent; then it turns by the smallest
    swing that takes that carried direction onto its posed head-to-tail
    direction, then twists about its own axis by the angle that best
    places the heads of its children that are offset from it (a hip bone's
    thighs, a chest's shoulders), least squares over those heads. A bone
    with no offset children keeps the twist its parent gave it, so roll
    stays as in the rest frame.

    Parameters
    ----------
    skeleton : Skeleton
    posed_heads, posed_tails : (b, 3) float arrays
        Target joints, armature space.
    tolerance : float, optional
        A child head closer than this to the bone's tail counts as attached.

    Returns
    -------
    local : (b, 3, 3) float64 array
        Rotation of each bone relative to its rest frame, in its rest frame
        (Blender's pose-bone ``matrix_basis`` rotation).
    motions : (b, 3, 3) float64 array
        Each bone's motion ``Q`` in armature space (posed frame = Q @ rest frame).
    """
    parents = skeleton.parents
    R_rest = skeleton.rest_rotations
    h0, t0 = skeleton.heads, skeleton.tails
    h1 = np.asarray(posed_heads, dtype=np.float64)
    t1 = np.asarray(posed_tails, dtype=np.float64)
    size = float(np.ptp(np.vstack([h0, t0]), axis=0).max())
    tol = 1e-5 * max(size, 1e-12) if tolerance is None else float(tolerance)
    b = skeleton.count
    children = [np.flatnonzero(parents == i) for i in range(b)]
    Q = np.zeros((b, 3, 3))
    local = np.zeros((b, 3, 3))
    for i in range(b):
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
            Qi = axis_angle(v, np.arctan2(num, den)) @ Qi
        Q[i] = Qi
        # Blender: posed frame P = P_parent Rest_parent^T Rest Basis, with
        # P = Q Rest, so Basis = Rest^T Q_parent^T Q Rest.
        local[i] = R_rest[i].T @ Qp.T @ Qi @ R_rest[i]
    return local, Q
