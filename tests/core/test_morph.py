# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import blend, morph
from dmtest import bumpy, uv_sphere


def test_model_at_full_weight_is_reproduced_exactly():
    V, F = uv_sphere()
    W = bumpy(V)
    assert np.abs(morph.morph(V, F, W[None], [1.0]) - W).max() < 1e-10
    assert np.abs(morph.morph(V, F, W[None], [0.0]) - V).max() < 1e-10


def test_two_models_and_the_template_share_weights():
    V, F = uv_sphere()
    A, B = bumpy(V, seed=1), bumpy(V, seed=2)
    X = morph.morph(V, F, np.stack([A, B]), [0.0, 1.0])
    assert np.abs(X - B).max() < 1e-10


def test_slider_deltas_are_exactly_the_morph():
    V, F = uv_sphere()
    A, B = bumpy(V, seed=1), bumpy(V, seed=2)
    fields = np.stack([np.ones(len(F)), blend.omega_axis_ramp(V, F, "Z", 0.3, 0.7)])
    D = morph.slider_deltas(V, F, np.stack([A, B]), fields)
    for w in ([0.5, 0.0], [0.2, 0.9], [1.4, -0.3]):
        direct = morph.morph(V, F, np.stack([A, B]), np.array(w)[:, None] * fields)
        assert np.abs(V + np.tensordot(w, D, 1) - direct).max() < 1e-10


def test_global_linear_map_blends_like_the_vertices():
    # A matrix constant over the mesh is a linear map, so eq. 2-3 of it is the
    # vertex blend: the morph only departs from vertex blending where Q varies.
    V, F = uv_sphere()
    R = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    X = morph.morph(V, F, (V @ R.T)[None], [0.5])
    assert np.abs(X - (0.5 * V + 0.5 * V @ R.T)).max() < 1e-10


def test_normalize_ignores_size_and_position():
    V, F = uv_sphere()
    W = bumpy(V)
    X = morph.morph(V, F, (5 * W + 30)[None], [1.0], normalize=True)
    # the model's shape in the template's frame: normalised W, put back with V's frame
    frame = blend.normalization(V)
    expected = frame.invert(blend.normalization(W).apply(W))
    assert np.abs((X - X.mean(0)) - (expected - expected.mean(0))).max() < 1e-10


def test_smooth_method_is_close_for_a_smooth_deformation():
    V, F = uv_sphere()
    W = bumpy(V, amount=0.05)
    X = morph.morph(V, F, W[None], [1.0], method="smooth", w_s=1e-3)
    diag = np.linalg.norm(np.ptp(W, 0))
    assert np.abs(X - W).max() < 0.01 * diag


def test_model_count_mismatch():
    V, F = uv_sphere()
    with pytest.raises(ValueError, match="vertices"):
        morph.morph(V, F, V[None, :-1], [1.0])
    with pytest.raises(ValueError, match="weights"):
        morph.morph(V, F, V[None], [0.5, 0.5])
