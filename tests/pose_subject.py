# SPDX-License-Identifier: GPL-3.0-or-later
"""The subject of the posing tests (core.pose, Replace in Image): a simple
17-bone humanoid whose shoulders and thighs are offset from their parents'
joints, and one closed capsule per bone (rigid weights for binding).

A test fixture, not the product's made humanoid (core.humanoid, which the
depth driving uses): the posing tests' figures and joint names are measured
on this one."""

import numpy as np

from deformation_morph.core.rotation import rotation_between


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
