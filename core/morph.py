# SPDX-License-Identifier: GPL-3.0-or-later
"""The whole linear morph: matrices (eq. 1), blend (eq. 2), vertices (eq. 3).

Two forms of one computation:

* :func:`morph` gives the blended mesh for given weights.
* :func:`slider_deltas` gives, for each slider (a model with its fixed ω
  field), the vertex offset ``Δx_s`` with ``x(ω) = x_template + sum_s ω_s Δx_s``.
  That identity is exact because blend and solve are both linear, and it is
  what lets one shape key per slider play the least-squares morph (DESIGN §3.4).
"""

import numpy as np

from .blend import blend_matrices, normalization
from .deformation import edge_matrices, matrices_to_models
from .reconstruct import reconstructor_for

__all__ = ["vertex_weights_from_faces", "morph", "slider_deltas"]


def vertex_weights_from_faces(F, n_vertices, W):
    """Mean weight of the triangles around each vertex.

    Parameters
    ----------
    F : (m, 3) int array
    n_vertices : int
    W : (s, m) float array

    Returns
    -------
    (s, n) float64 array
        0 at vertices in no triangle.
    """
    W = np.atleast_2d(np.asarray(W, dtype=np.float64))
    counts = np.bincount(F.ravel(), minlength=n_vertices).astype(np.float64)
    out = np.zeros((W.shape[0], n_vertices))
    for s in range(W.shape[0]):
        out[s] = np.bincount(F.ravel(), weights=np.repeat(W[s], 3), minlength=n_vertices)
    return np.divide(out, counts, out=np.zeros_like(out), where=counts > 0)


def _face_weights(weights, n_models, m):
    W = np.asarray(weights, dtype=np.float64)
    if W.ndim == 1:
        if len(W) != n_models:
            raise ValueError(f"{len(W)} weights for {n_models} models")
        W = np.repeat(W[:, None], m, axis=1)
    if W.shape != (n_models, m):
        raise ValueError(f"weights of shape {W.shape}, expected ({n_models},) or ({n_models}, {m})")
    return W


def morph(V_template, F, models, weights, method="normal", normalize=False, up="Z",
          hold="centroid", backend=None, **method_options):
    """Blend models in correspondence with a template and rebuild the mesh.

    Parameters
    ----------
    V_template : (n, 3) float array
        The template (reference mesh); its triangles are ``F``.
    F : (m, 3) int array
    models : (s, n, 3) float array
        Unified models: same vertex count and order as the template.
    weights : (s,) or (s, m) float array
        Weight of each model, global or per triangle (eq. 2). Weights summing
        to one interpolate; the template takes ``1 - sum`` where they do not.
    method : {"normal", "smooth"}
        How deformation matrices are computed, see :mod:`core.deformation`.
    normalize : bool
        Compare shapes in the §3.1 unit-cube frame, so a model's size and
        placement do not enter; the result is put back in the template's frame.
    up : {"X", "Y", "Z"}
        Up axis for ``normalize``.
    hold : {"centroid", "anchor"}
        What fixes the free translation of each connected piece.
    backend : str, optional
        Solver back-end.
    **method_options
        Passed to :func:`core.deformation.deformation_matrices`.

    Returns
    -------
    X : (n, 3) float64 array
        With ``method="normal"`` a model at weight one is reproduced exactly.
    """
    V_template = np.asarray(V_template, dtype=np.float64)
    models = np.asarray(models, dtype=np.float64)
    if models.ndim == 2:
        models = models[None]
    n, m, s = len(V_template), len(F), len(models)
    if models.shape[1:] != (n, 3):
        raise ValueError(f"models have {models.shape[1]} vertices, the template has {n}")
    W = _face_weights(weights, s, m)
    frame = normalization(V_template, up) if normalize else None
    T = frame.apply(V_template) if normalize else V_template
    Ms = np.stack([normalization(M, up).apply(M) for M in models]) if normalize else models
    Q = matrices_to_models(T, Ms, F, method, **method_options)
    # The template's own matrices are the identity; it takes what the models leave.
    Q_blend = blend_matrices(Q, W) + (1.0 - W.sum(axis=0))[:, None, None] * np.eye(3)
    Wv = vertex_weights_from_faces(F, n, W)
    reference = T + np.einsum("sn,sni->ni", Wv, Ms - T)
    X = reconstructor_for(F, n, backend).solve(Q_blend @ edge_matrices(T, F), reference, hold)
    return frame.invert(X) if normalize else X


def slider_deltas(V_template, F, models, face_omegas, method="normal", hold="centroid",
                  backend=None, Q=None, **method_options):
    """Offsets that make one shape key per slider play the exact morph.

    Slider s blends model s into the template with the per-triangle field
    ``face_omegas[s]`` scaled by its value ω_s. Because eq. 2 and eq. 3 are
    linear, ``morph`` at values ω equals ``V_template + sum_s ω_s Δ[s]``.
    All sliders are solved in one batched solve.

    Parameters
    ----------
    V_template : (n, 3) float array
    F : (m, 3) int array
    models : (s, n, 3) float array
        The model of each slider (repeats allowed: one model in several parts).
    face_omegas : (s, m) float array
        Each slider's spatial field at value 1 (1 everywhere for a global slider).
    Q : (s, m, 3, 3) float array, optional
        Precomputed matrices of the models, to skip eq. 1.

    Returns
    -------
    Δ : (s, n, 3) float64 array
    """
    V_template = np.asarray(V_template, dtype=np.float64)
    models = np.asarray(models, dtype=np.float64)
    n = len(V_template)
    W = np.asarray(face_omegas, dtype=np.float64)
    if Q is None:
        Q = matrices_to_models(V_template, models, F, method, **method_options)
    E = edge_matrices(V_template, F)
    edges = W[:, :, None, None] * ((Q - np.eye(3)) @ E)
    Wv = vertex_weights_from_faces(F, n, W)
    reference = Wv[:, :, None] * (models - V_template)
    return reconstructor_for(F, n, backend).solve(edges, reference, hold)
