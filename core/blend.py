# SPDX-License-Identifier: GPL-3.0-or-later
"""Normalisation, ω fields and the blending of deformation matrices (eq. 2).

An ω field gives every triangle a weight for one model: a constant
(global), the mean of a vertex weight over the triangle's corners (per
part), or a ramp along an axis (the paper's "function of the distance to a
plane"). Blending many models is then ``Q = sum_s W_s Q_s`` per triangle, or,
relative to the template whose matrices are the identity,
``Q = I + sum_s ω_s (Q_s - I)``.
"""

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Normalization",
    "normalization",
    "AXES",
    "omega_global",
    "omega_from_vertex_weights",
    "omega_axis_ramp",
    "blend_matrices",
    "blend_relative",
]

AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True)
class Normalization:
    """A similarity ``x ↦ scale * R (x - center)`` into the unit cube.

    Attributes
    ----------
    center : (3,) float array
        Centre of the bounding box, in the original frame.
    scale : float
        1 / the longest side of the bounding box.
    rotation : (3, 3) float array
        Turns the chosen up axis onto +z (identity for ``up="Z"``).
    """

    center: np.ndarray
    scale: float
    rotation: np.ndarray

    def apply(self, V):
        """(n, 3) original coordinates -> normalised coordinates."""
        return self.scale * (np.asarray(V, dtype=np.float64) - self.center) @ self.rotation.T

    def invert(self, V):
        """(n, 3) normalised coordinates -> original coordinates."""
        return np.asarray(V, dtype=np.float64) @ self.rotation / self.scale + self.center


_UP_ROTATIONS = {
    "Z": np.eye(3),
    # Cyclic permutations keep the frame right-handed.
    "Y": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "X": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
}


def normalization(V, up="Z"):
    """The paper's normalisation of a mesh: centred, scaled to the unit cube,
    up axis along z.

    Parameters
    ----------
    V : (n, 3) float array
    up : {"X", "Y", "Z"}
        The model's up axis.

    Returns
    -------
    Normalization
    """
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    side = float(np.max(hi - lo))
    if not np.isfinite(side) or side <= 0:
        raise ValueError("cannot normalise a mesh whose bounding box is empty or not finite")
    return Normalization(center=(lo + hi) / 2, scale=1.0 / side, rotation=_UP_ROTATIONS[up])


def omega_global(n_faces, value):
    """A constant ω field, (m,)."""
    return np.full(n_faces, float(value))


def omega_from_vertex_weights(F, weights):
    """Per-triangle ω as the mean of its corners' vertex weights.

    Parameters
    ----------
    F : (m, 3) int array
    weights : (n,) float array
        A painted part (vertex group), 0 outside, 1 inside.

    Returns
    -------
    (m,) float64 array
    """
    weights = np.asarray(weights, dtype=np.float64)
    return weights[F].mean(axis=1)


def omega_axis_ramp(V, F, axis="Z", low=0.0, high=1.0):
    """ω rising linearly with height along an axis.

    Height is the triangle centroid's position along ``axis`` as a share of
    the mesh's extent on that axis (0 at the bottom, 1 at the top), so the
    field means the same at any size. ω is 0 below ``low``, 1 above ``high``
    and linear between; ``low > high`` makes it fall instead.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    axis : {"X", "Y", "Z"}
    low, high : float
        Levels in [0, 1] where the ramp starts and ends.

    Returns
    -------
    (m,) float64 array
    """
    a = AXES[axis]
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V[:, a].min(), V[:, a].max()
    height = (V[F, a].mean(axis=1) - lo) / max(hi - lo, 1e-300)
    if low == high:
        return (height >= low).astype(np.float64)
    return np.clip((height - low) / (high - low), 0.0, 1.0)


def blend_matrices(Q, W):
    """Weighted sum of matrix fields: eq. 2 for any number of models.

    Parameters
    ----------
    Q : (s, m, 3, 3) float array
        Matrices of s models.
    W : (s, m) or (s,) float array
        Weight of each model, per triangle or global. Eq. 2 has weights that
        sum to one; other sums extrapolate.

    Returns
    -------
    (m, 3, 3) float64 array
    """
    Q = np.asarray(Q, dtype=np.float64)
    W = np.asarray(W, dtype=np.float64)
    if W.ndim == 1:
        W = np.repeat(W[:, None], Q.shape[1], axis=1)
    if W.shape != Q.shape[:2]:
        raise ValueError(f"weights of shape {W.shape} for {Q.shape[0]} models of "
                         f"{Q.shape[1]} triangles")
    return np.einsum("sm,smij->mij", W, Q)


def blend_relative(Q, W):
    """Blend relative to the template: ``I + sum_s W_s (Q_s - I)``.

    Parameters
    ----------
    Q : (s, m, 3, 3) float array
    W : (s, m) or (s,) float array

    Returns
    -------
    (m, 3, 3) float64 array
    """
    Q = np.asarray(Q, dtype=np.float64)
    return np.eye(3) + blend_matrices(Q - np.eye(3), W)
