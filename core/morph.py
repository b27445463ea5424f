# SPDX-License-Identifier: GPL-3.0-or-later
"""The whole linear morph: matrices (eq. 1), blend (eq. 2), vertices (eq. 3).

Two forms of one computation:

* :func:`morph` gives the blended mesh for given weights.
* :func:`slider_deltas` gives, for each slider (a model with its fixed ω
  field), the vertex offset ``Δx_s`` with ``x(ω) = x_template + sum_s ω_s Δx_s``.
  That identity is exact because blend and solve are both linear, and it is
  what lets one shape key per slider play the least-squares morph (``services.rig``).

Vertices in no triangle (loose vertices) have no matrices: they are carried
by their model positions, blended with the weights of the nearest vertex
that is in a triangle, so a model at weight one comes out as that model,
loose vertices included.

The user's numbers (weights, the smoothness w_s) are checked on the way in
(:func:`core.checks.require_finite`), and a result that overflowed to NaN or
infinity is refused rather than returned.
"""

import numpy as np
from scipy.spatial import cKDTree

from .blend import blend_matrices, normalization
from .checks import OptionError, require_finite
from .deformation import edge_matrices, matrices_to_models
from .reconstruct import deformed_edges, edge_weights, reconstructor_for

__all__ = ["vertex_weights_from_faces", "checked_method_options", "morph", "slider_deltas"]

METHODS = ("normal", "smooth")


def vertex_weights_from_faces(F, n_vertices, W, V=None):
    """Mean weight of the triangles around each vertex.

    Parameters
    ----------
    F : (m, 3) int array
    n_vertices : int
    W : (s, m) float array
    V : (n, 3) float array, optional
        The vertices, to give loose vertices (in no triangle) the weights of
        the nearest vertex in a triangle.

    Returns
    -------
    (s, n) float64 array
        At loose vertices: the nearest used vertex's weights with ``V``, else 0.
    """
    F = np.asarray(F)
    W = np.atleast_2d(np.asarray(W, dtype=np.float64))
    counts = np.bincount(F.ravel(), minlength=n_vertices).astype(np.float64)
    out = np.zeros((W.shape[0], n_vertices))
    for s in range(W.shape[0]):
        out[s] = np.bincount(F.ravel(), weights=np.repeat(W[s], 3), minlength=n_vertices)
    out = np.divide(out, counts, out=np.zeros_like(out), where=counts > 0)
    if V is not None and len(F):
        loose = np.flatnonzero(counts == 0)
        if len(loose):
            used = np.flatnonzero(counts > 0)
            _, nearest = cKDTree(np.asarray(V, dtype=np.float64)[used]).query(
                np.asarray(V, dtype=np.float64)[loose])
            out[:, loose] = out[:, used[nearest]]
    return out


def checked_method_options(method, options):
    """The deformation method and its options, the user's numbers checked.

    Parameters
    ----------
    method : str
        ``"normal"`` or ``"smooth"``.
    options : dict
        Keyword options of :func:`core.deformation.deformation_matrices`;
        ``w_s`` (smoothness) must be finite and > 0, ``anchor_weight``
        finite and >= 0.

    Returns
    -------
    dict
        The options with their numbers as floats.

    Raises
    ------
    OptionError
    """
    if method not in METHODS:
        raise OptionError(f"method {method!r}: not one of {', '.join(METHODS)}")
    options = dict(options)
    if "w_s" in options:
        options["w_s"] = require_finite(options["w_s"], "smoothness w_s", low=0, low_open=True)
    if "anchor_weight" in options:
        options["anchor_weight"] = require_finite(options["anchor_weight"], "anchor_weight",
                                                  low=0)
    return options


def _face_weights(weights, n_models, m):
    W = require_finite(weights, "weights")
    W = np.atleast_1d(W)
    if W.ndim == 1:
        if len(W) != n_models:
            raise OptionError(f"weights: {len(W)} weights for {n_models} models")
        W = np.repeat(W[:, None], m, axis=1)
    if W.shape != (n_models, m):
        raise OptionError(f"weights of shape {W.shape}, expected ({n_models},) or "
                          f"({n_models}, {m})")
    return W


def _solve_about_centre(reconstructor, edges, reference, hold):
    """The reconstruction with the reference's mean taken out and put back.

    Edges do not see a translation, but the solve's rounding is relative to
    the size of its right-hand side: a mesh 1e6 from the origin came back
    1e-8 of its diagonal off. Solved about its centre it comes back exact to
    the last digits of its coordinates.
    """
    centre = reference.mean(axis=-2, keepdims=True)
    return reconstructor.solve(edges, reference - centre, hold) + centre


def _require_finite_result(X, W, what, items="vertices"):
    """Refuse a result that overflowed, naming the weights that did it."""
    bad = ~np.isfinite(X).all(axis=-1)
    if bad.any():
        largest = float(np.abs(W).max(initial=0.0))
        cause = (f"the weights (up to {largest:g} in size) are too large for floating point"
                 if largest > 1e6 else "check the meshes for NaN, infinite or huge coordinates")
        raise OptionError(f"{what}: {int(bad.sum())} {items} came out NaN or infinite: {cause}")
    return X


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
        Compare shapes in the unit-cube frame, so a model's size and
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
        With ``method="normal"`` a model at weight one is reproduced exactly,
        loose vertices included.

    Raises
    ------
    OptionError
        Weights or ``w_s`` not finite or out of range, or a result that
        overflowed to NaN or infinity.
    """
    V_template = np.asarray(V_template, dtype=np.float64)
    models = np.asarray(models, dtype=np.float64)
    if models.ndim == 2:
        models = models[None]
    n, m, s = len(V_template), len(F), len(models)
    if models.shape[1:] != (n, 3):
        raise ValueError(f"models have {models.shape[1]} vertices, the template has {n}")
    W = _face_weights(weights, s, m)
    method_options = checked_method_options(method, method_options)
    frame = normalization(V_template, up) if normalize else None
    T = frame.apply(V_template) if normalize else V_template
    Ms = np.stack([normalization(M, up).apply(M) for M in models]) if normalize else models
    Q = matrices_to_models(T, Ms, F, method, **method_options)
    # The template's own matrices are the identity; it takes what the models leave.
    with np.errstate(over="ignore", invalid="ignore"):
        Q_blend = blend_matrices(Q, W) + (1.0 - W.sum(axis=0))[:, None, None] * np.eye(3)
        Wv = vertex_weights_from_faces(F, n, W, T)
        reference = T + np.einsum("sn,sni->ni", Wv, Ms - T)
        # Overflow is refused before the solve: NaN has no place in a factorisation.
        _require_finite_result(Q_blend.reshape(m, 9), W, "morph", "blended matrices")
        _require_finite_result(reference, W, "morph")
        X = _solve_about_centre(reconstructor_for(F, n, backend, edge_weights(T, F)),
                                deformed_edges(Q_blend, edge_matrices(T, F)), reference, hold)
    _require_finite_result(X, W, "morph")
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
    W = np.atleast_2d(require_finite(face_omegas, "slider fields"))
    method_options = checked_method_options(method, method_options)
    if Q is None:
        Q = matrices_to_models(V_template, models, F, method, **method_options)
    E = edge_matrices(V_template, F)
    with np.errstate(over="ignore", invalid="ignore"):
        edges = W[:, :, None, None] * ((Q - np.eye(3)) @ E)
        Wv = vertex_weights_from_faces(F, n, W, V_template)
        reference = Wv[:, :, None] * (models - V_template)
        _require_finite_result(edges.reshape(-1, 6), W, "slider offsets", "target triangles")
        _require_finite_result(reference, W, "slider offsets")
        deltas = _solve_about_centre(
            reconstructor_for(F, n, backend, edge_weights(V_template, F)), edges, reference, hold)
    return _require_finite_result(deltas, W, "slider offsets")
