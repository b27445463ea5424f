# SPDX-License-Identifier: GPL-3.0-or-later
"""A made humanoid for the depth-driving tests, benchmark and picture.

A 16-bone skeleton (pelvis, spine, neck, head, arms, hands, legs, feet) in
Blender's armature conventions (Z up, facing -Y, T-pose), a mesh of one
capsule per bone with elliptical cross-sections (so that a limb's twist is
visible to a depth camera, unlike a round cylinder's) and distance-based
skinning weights that blend across the joints. Elbows and knees are hinges
with joint limits. :func:`walk_animation` is a known, smooth motion to
recover.

Where two capsules overlap, the vertices of one lie inside the other: the
mesh is a union of closed shells, not one manifold. That is harmless for
skinning and depth (the z-buffer keeps the outer surface, and the fitter
pulls only vertices the camera sees).
"""

import numpy as np

from .rotation import euler_xyz_to_matrix
from .skeleton import Pose, Skeleton, bone_matrix
from .skinning import SkinnedModel

__all__ = ["BONES", "humanoid_skeleton", "bone_distance_weights", "humanoid",
           "walk_animation"]

# name, parent, head, tail, (radius along bone X, radius along bone Z)
BONES = (
    ("pelvis", None, (0.0, 0.0, 0.90), (0.0, 0.0, 1.05), (0.16, 0.11)),
    ("spine", "pelvis", (0.0, 0.0, 1.05), (0.0, 0.0, 1.42), (0.17, 0.11)),
    ("neck", "spine", (0.0, 0.0, 1.42), (0.0, 0.0, 1.52), (0.05, 0.05)),
    ("head", "neck", (0.0, 0.0, 1.52), (0.0, 0.0, 1.71), (0.08, 0.10)),
    ("upper_arm.L", "spine", (0.20, 0.0, 1.38), (0.46, 0.0, 1.38), (0.05, 0.04)),
    ("forearm.L", "upper_arm.L", (0.46, 0.0, 1.38), (0.70, 0.0, 1.38), (0.04, 0.032)),
    ("hand.L", "forearm.L", (0.70, 0.0, 1.38), (0.85, 0.0, 1.38), (0.02, 0.045)),
    ("upper_arm.R", "spine", (-0.20, 0.0, 1.38), (-0.46, 0.0, 1.38), (0.05, 0.04)),
    ("forearm.R", "upper_arm.R", (-0.46, 0.0, 1.38), (-0.70, 0.0, 1.38), (0.04, 0.032)),
    ("hand.R", "forearm.R", (-0.70, 0.0, 1.38), (-0.85, 0.0, 1.38), (0.02, 0.045)),
    ("thigh.L", "pelvis", (0.10, 0.0, 0.90), (0.11, 0.0, 0.50), (0.075, 0.065)),
    ("shin.L", "thigh.L", (0.11, 0.0, 0.50), (0.11, 0.0, 0.10), (0.055, 0.048)),
    ("foot.L", "shin.L", (0.11, 0.0, 0.10), (0.11, -0.16, 0.04), (0.045, 0.028)),
    ("thigh.R", "pelvis", (-0.10, 0.0, 0.90), (-0.11, 0.0, 0.50), (0.075, 0.065)),
    ("shin.R", "thigh.R", (-0.11, 0.0, 0.50), (-0.11, 0.0, 0.10), (0.055, 0.048)),
    ("foot.R", "shin.R", (-0.11, 0.0, 0.10), (-0.11, -0.16, 0.04), (0.045, 0.028)),
)

# Hinges: elbows bend about their local Z (the arm's frame has Z = world up), knees about X.
_DEG = np.pi / 180.0
HINGES = {
    "forearm.L": (2, (-150 * _DEG, 0.0)),
    "forearm.R": (2, (0.0, 150 * _DEG)),
    "shin.L": (0, (0.0, 150 * _DEG)),
    "shin.R": (0, (0.0, 150 * _DEG)),
}


def humanoid_skeleton(limits=True):
    """The 16-bone skeleton of :data:`BONES` (hinge limits on elbows and knees)."""
    names = [b[0] for b in BONES]
    parents = [names.index(b[1]) if b[1] else -1 for b in BONES]
    rotations = np.stack([bone_matrix(b[2], b[3])[:3, :3] for b in BONES])
    lim = None
    if limits:
        lim = np.full((len(BONES), 3, 2), np.nan)
        for name, (axis, (lo, hi)) in HINGES.items():
            k = names.index(name)
            lim[k] = 0.0
            lim[k, axis] = (lo, hi)
    return Skeleton(names, parents, [b[2] for b in BONES], [b[3] for b in BONES], rotations, lim)


def _capsule(length, rx, rz, n_around, n_along, n_cap):
    """Capsule along +Y from 0 to length with elliptic section (rx, rz): V (n,3), F (m,3)."""
    r = min(rx, rz)
    # Profile: (y, scale of the ellipse) from the head pole to the tail pole.
    a = np.linspace(-np.pi / 2, 0, n_cap + 1)[1:]
    head = np.stack([r * np.sin(a), np.cos(a)], 1)
    mid = np.stack([np.linspace(0, length, n_along + 2)[1:-1], np.ones(n_along)], 1)
    tail = np.stack([length + r * np.sin(-a[::-1]), np.cos(a[::-1])], 1)
    profile = np.concatenate([head, mid, tail])
    phi = 2 * np.pi * np.arange(n_around) / n_around
    ring = np.stack([np.cos(phi) * rx, np.sin(phi) * rz], 1)
    rings = np.empty((len(profile), n_around, 3))
    rings[..., 0] = profile[:, 1:2] * ring[:, 0]
    rings[..., 1] = profile[:, 0:1]
    rings[..., 2] = profile[:, 1:2] * ring[:, 1]
    V = np.concatenate([[[0, -r, 0]], rings.reshape(-1, 3), [[0, length + r, 0]]])
    south, north = 0, len(V) - 1
    j = np.arange(n_around)
    idx = lambda i, jj: 1 + i * n_around + (jj % n_around)  # noqa: E731
    faces = [np.stack([np.full(n_around, south), idx(0, j), idx(0, j + 1)], 1)]
    for i in range(len(profile) - 1):
        a0, b0, c0, d0 = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
        faces += [np.stack([a0, d0, c0], 1), np.stack([a0, c0, b0], 1)]
    last = len(profile) - 1
    faces.append(np.stack([idx(last, j), np.full(n_around, north), idx(last, j + 1)], 1))
    return V, np.concatenate(faces).astype(np.int64)


def _segment_distances(P, heads, tails):
    """(n, b) distances of points to the bone segments."""
    d = tails - heads
    t = np.einsum("nbi,bi->nb", P[:, None, :] - heads[None], d) / np.einsum("bi,bi->b", d, d)
    t = np.clip(t, 0, 1)
    closest = heads[None] + t[..., None] * d[None]
    return np.linalg.norm(P[:, None, :] - closest, axis=2)


def bone_distance_weights(V, heads, tails, blend=0.02):
    """Skinning weights from the distances to the bone segments (simple automatic weights).

    A vertex belongs to its nearest bone, and to the others as far as they
    are nearly as near: ``w_k ∝ exp(-((d_k - d_min) / blend)² / 2)``, cut at
    ``3 blend``. So weights blend over about ``blend`` metres across a joint.

    Parameters
    ----------
    V : (n, 3) float array
    heads, tails : (b, 3) float arrays
    blend : float

    Returns
    -------
    weights : (n, b) float64 array
        Rows sum to 1.
    """
    dist = _segment_distances(np.asarray(V, dtype=np.float64), heads, tails)
    excess = dist - dist.min(axis=1, keepdims=True)
    weights = np.exp(-0.5 * (excess / blend) ** 2)
    weights[excess > 3 * blend] = 0.0
    return weights / weights.sum(axis=1, keepdims=True)


def humanoid(resolution=1.0, limits=True, blend=0.02):
    """The made humanoid as a :class:`SkinnedModel` (1.8 m tall, metres).

    Parameters
    ----------
    resolution : float
        Scales the vertex density: 1 gives about 3,000 vertices, 2 about
        12,000 (the count grows with its square).
    limits : bool
        Put hinge limits on the elbows and knees.
    blend : float
        Width (m) of the weight blend across joints.

    Returns
    -------
    model : SkinnedModel
    """
    skeleton = humanoid_skeleton(limits)
    Vs, Fs, offset = [], [], 0
    for (_name, _parent, head, tail, (rx, rz)), M in zip(BONES, skeleton.rest):
        length = float(np.linalg.norm(np.subtract(tail, head)))
        n_around = max(8, int(round(resolution * 20 * np.sqrt(max(rx, rz) / 0.1))))
        n_along = max(2, int(round(resolution * length / 0.03)))
        n_cap = max(3, int(round(resolution * 4)))
        V, F = _capsule(length, rx, rz, n_around, n_along, n_cap)
        Vs.append(V @ M[:3, :3].T + M[:3, 3])
        Fs.append(F + offset)
        offset += len(V)
    V, F = np.concatenate(Vs), np.concatenate(Fs)
    heads = np.array([b[2] for b in BONES], float)
    tails = np.array([b[3] for b in BONES], float)
    return SkinnedModel(V, F, bone_distance_weights(V, heads, tails, blend), skeleton)


def walk_animation(skeleton, frames, amount=1.0):
    """A known smooth motion: arms lower and swing, a knee and an elbow bend, the body turns.

    Returns
    -------
    poses : list of Pose
        ``frames`` poses, the first at rest; angles change by at most about
        ``6° * amount * 12 / frames`` between frames.
    """
    names = skeleton.names
    # Per bone: Euler XYZ amplitude (degrees) reached at the end of the motion.
    target = {
        "pelvis": (0, 0, 0), "spine": (10, 12, 0), "neck": (0, 0, 8), "head": (-10, 15, 0),
        "upper_arm.L": (20, 0, -45), "forearm.L": (0, 0, -60), "hand.L": (0, 20, 15),
        "upper_arm.R": (-15, 25, 35), "forearm.R": (0, 0, 40),
        "thigh.L": (-30, 0, 5), "shin.L": (50, 0, 0), "foot.L": (10, 0, 0),
        "thigh.R": (15, 0, -5), "shin.R": (10, 0, 0),
    }
    poses = []
    for f in range(frames):
        s = 0.5 - 0.5 * np.cos(np.pi * f / max(frames - 1, 1))  # ease in/out, 0 -> 1
        euler = np.zeros((len(names), 3))
        for name, angles in target.items():
            euler[names.index(name)] = np.multiply(angles, amount * s) * _DEG
        euler[names.index("pelvis")] = (0.0, 25.0 * amount * s * _DEG, 0.0)  # turn about up
        rotations = euler_xyz_to_matrix(euler)
        translation = np.array([0.15 * s, -0.1 * s, -0.03 * np.sin(np.pi * s)]) * amount
        poses.append(Pose(rotations, translation))
    return poses
