# SPDX-License-Identifier: GPL-3.0-or-later
"""Splitting a shape into two halves across a plane, with a smooth seam.

A symmetric shape key (both brows raised, a smile) is often wanted as two
keys, one per side (``.L`` and ``.R``), that sum to the whole. The split is
a weight per vertex, 1 on one side of a plane and 0 on the other, rising
smoothly across a seam of a given width so neither half has a step at the
middle; the halves are the displacement times the weight and times one
minus it, so together they give the shape back exactly. The weights may
come from a painted vertex group instead of a plane.

Blender's convention (a character facing -Y) puts its left side at +X, so
with the default plane (x = 0, normal +X) the positive side is ``.L``.
"""

import numpy as np

from .errors import InputError

__all__ = ["side_weights", "split_displacement"]


def side_weights(V, origin=(0.0, 0.0, 0.0), normal=(1.0, 0.0, 0.0), seam=0.0):
    """How much each vertex belongs to the positive side of a plane.

    Parameters
    ----------
    V : (n, 3) float array
        Rest positions.
    origin, normal : (3,) float arrays
        A point of the plane and its normal (any length, not zero), which
        points to the side whose weight is 1.
    seam : float
        Width of the blend, in the units of ``V``, centred on the plane; the
        weight follows a smoothstep across it (continuous slope at both
        edges). 0 gives a step, with 0.5 on the plane itself.

    Returns
    -------
    w : (n,) float64 array in [0, 1]
    """
    V = np.asarray(V, dtype=np.float64)
    normal = np.asarray(normal, dtype=np.float64)
    length = float(np.linalg.norm(normal))
    if not length > 0:
        raise InputError("mirror plane: the normal has zero length")
    if seam < 0:
        raise InputError(f"mirror plane: the seam width must be 0 or more, not {seam}")
    d = (V - np.asarray(origin, dtype=np.float64)) @ (normal / length)
    if seam == 0:
        return np.where(d > 0, 1.0, np.where(d < 0, 0.0, 0.5))
    t = np.clip(d / seam + 0.5, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def split_displacement(V_rest, V_pose, weights, name="shape"):
    """Two halves of a shape that add up to it.

    Parameters
    ----------
    V_rest : (n, 3) float array
    V_pose : (n, 3) or (k, n, 3) float array
        The shape (or shapes) to split.
    weights : (n,) float array
        Share of each vertex's displacement that goes to the first half
        (:func:`side_weights`, or a vertex group), in [0, 1].
    name : str
        Used in messages.

    Returns
    -------
    first, second : float64 arrays shaped like ``V_pose``
        ``V_rest + w d`` and ``V_rest + (1 - w) d`` with ``d = V_pose -
        V_rest``; ``first + second - V_rest == V_pose``.
    """
    V_rest = np.asarray(V_rest, dtype=np.float64)
    V_pose = np.asarray(V_pose, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if V_pose.shape[-2:] != V_rest.shape:
        raise InputError(f"{name}: {V_pose.shape[-2]} vertices, the rest shape has {len(V_rest)}")
    if w.shape != (len(V_rest),):
        raise InputError(f"{name}: {w.size} split weights for {len(V_rest)} vertices")
    if not (np.isfinite(w).all() and w.min() >= 0 and w.max() <= 1):
        raise InputError(f"{name}: split weights must lie in [0, 1]")
    d = V_pose - V_rest
    return V_rest + w[:, None] * d, V_rest + (1.0 - w)[:, None] * d
