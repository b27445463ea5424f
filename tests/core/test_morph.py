# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import blend, morph
from deformation_morph.core.checks import OptionError
from deformation_morph.core.errors import InputError
from dmtest import bumpy, uv_sphere


def test_model_at_full_weight_is_reproduced_exactly():
    V, F = uv_sphere()
    W = bumpy(V)
    assert np.abs(morph.morph(V, F, W[None], [1.0]) - W).max() < 1e-10
    assert np.abs(morph.morph(V, F, W[None], [0.0]) - V).max() < 1e-10


def test_model_at_full_weight_is_reproduced_far_from_the_origin():
    """Solved about the template's centre: at 1e6 the factorisation's
    rounding was 1e-8 of the diagonal."""
    V, F = uv_sphere()
    V, W = V + 1e6, bumpy(V) + [1e6, -1e6, 3e5]
    diagonal = np.linalg.norm(np.ptp(W, axis=0))
    assert np.abs(morph.morph(V, F, W[None], [1.0]) - W).max() < 1e-12 * diagonal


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


# Issue 12, item 11: loose vertices (in no triangle) are carried, not left behind.

def _with_loose(V, F, models):
    """The sphere with three loose vertices (a pivot, two helpers) appended."""
    extra = np.array([[0.0, 0.0, 3.0], [2.5, 0.0, 0.0], [0.0, -0.1, 0.05]])
    return np.vstack([V, extra]), [np.vstack([M, extra * [1.5, -1, 2] + [0.3, 0.2, 0.1]])
                                  for M in models]


def test_model_at_full_weight_includes_its_loose_vertices():
    V, F = uv_sphere()
    Vl, (A, B) = _with_loose(V, F, [bumpy(V, seed=1), bumpy(V, seed=2)])
    assert np.abs(morph.morph(Vl, F, A[None], [1.0]) - A).max() < 1e-10
    assert np.abs(morph.morph(Vl, F, np.stack([A, B]), [0.0, 1.0]) - B).max() < 1e-10
    assert np.abs(morph.morph(Vl, F, A[None], [0.0]) - Vl).max() < 1e-10
    half = morph.morph(Vl, F, np.stack([A, B]), [0.25, 0.5])
    loose = slice(len(V), None)
    assert np.allclose(half[loose], 0.25 * Vl[loose] + 0.25 * A[loose] + 0.5 * B[loose])


def test_loose_vertices_take_the_field_of_the_nearest_vertex_in_a_triangle():
    V, F = uv_sphere()
    Vl, (A,) = _with_loose(V, F, [bumpy(V, seed=3)])
    field = blend.omega_axis_ramp(V, F, "Z", 0.2, 0.8)
    X = morph.morph(Vl, F, A[None], field[None])
    w = morph.vertex_weights_from_faces(F, len(Vl), field[None], Vl)[0]
    nearest = np.argmin(np.linalg.norm(V[None] - Vl[len(V):, None], axis=2), axis=1)
    assert np.array_equal(w[len(V):], w[nearest])
    assert w[len(V)] > 0.9 and 0.0 < w[len(V) + 1] < 1.0     # above the pole; by the equator
    loose = slice(len(V), None)
    assert np.allclose(X[loose], Vl[loose] + w[loose, None] * (A[loose] - Vl[loose]))
    # Without the vertices, loose ones keep the old weight 0.
    assert np.all(morph.vertex_weights_from_faces(F, len(Vl), field[None])[0, loose] == 0)


def test_slider_deltas_carry_loose_vertices():
    V, F = uv_sphere()
    Vl, (A, B) = _with_loose(V, F, [bumpy(V, seed=1), bumpy(V, seed=2)])
    fields = np.stack([np.ones(len(F)), blend.omega_axis_ramp(Vl, F, "Z", 0.3, 0.7)])
    D = morph.slider_deltas(Vl, F, np.stack([A, B]), fields)
    assert np.abs(Vl + D[0] - A).max() < 1e-10                   # the rig at ω = 1: the model
    for w in ([0.5, 0.0], [0.2, 0.9], [1.4, -0.3]):
        direct = morph.morph(Vl, F, np.stack([A, B]), np.array(w)[:, None] * fields)
        assert np.abs(Vl + np.tensordot(w, D, 1) - direct).max() < 1e-10


def test_sampled_slider_carries_loose_vertices_in_its_field():
    """The rig's non-linear sliders (core.parts.Morpher) place loose vertices
    the same way."""
    from deformation_morph.core.parts import Morpher

    V, F = uv_sphere()
    Vl, (A,) = _with_loose(V, F, [bumpy(V, seed=4)])
    field = blend.omega_axis_ramp(V, F, "Z", 0.2, 0.8)
    X = Morpher(Vl, F, A).blend_function("linear", field)(1.0)
    w = morph.vertex_weights_from_faces(F, len(Vl), field[None], Vl)[0]
    loose = slice(len(V), None)
    assert w[len(V)] > 0.9
    assert np.allclose(X[loose], Vl[loose] + w[loose, None] * (A[loose] - Vl[loose]))


# Issue 12, item 6: the user's numbers are checked, an overflow is refused.

@pytest.mark.parametrize("weights, message", [
    ([np.nan], "weights: entry 0 is nan: must be a finite number"),
    ([np.inf], "weights: entry 0 is inf: must be a finite number"),
    ([1e308], "the weights (up to 1e+308 in size) are too large for floating point"),
    (["half"], "not a list of numbers"),
    ([0.5, 0.5], "2 weights for 1 models"),
])
def test_weights_are_checked(weights, message):
    V, F = uv_sphere()
    W = bumpy(V)
    with pytest.raises(OptionError) as info:
        morph.morph(V, F, W[None], weights)
    assert message in str(info.value)
    assert isinstance(info.value, InputError)


def test_two_huge_weights_do_not_give_a_nan_mesh():
    V, F = uv_sphere()
    models = np.stack([bumpy(V, seed=1), bumpy(V, seed=2)])
    with pytest.raises(OptionError, match="vertices came out NaN or infinite|matrices came out"):
        morph.morph(V, F, models, [1e308, 1e308])
    with pytest.raises(OptionError, match="too large for floating point"):
        morph.slider_deltas(V, F, models, np.full((2, len(F)), 1e308))


@pytest.mark.parametrize("w_s, message", [
    (np.nan, "smoothness w_s nan: must be a finite number"),
    (np.inf, "smoothness w_s inf: must be a finite number"),
    (0.0, "smoothness w_s 0.0: must be > 0"),
    (-1.0, "smoothness w_s -1.0: must be > 0"),
    ("1", "smoothness w_s '1': not a number"),
])
def test_smoothness_is_checked(w_s, message):
    V, F = uv_sphere()
    W = bumpy(V)
    with pytest.raises(OptionError) as info:
        morph.morph(V, F, W[None], [1.0], method="smooth", w_s=w_s)
    assert message in str(info.value)
    with pytest.raises(OptionError, match="smoothness w_s"):
        morph.slider_deltas(V, F, W[None], np.ones((1, len(F))), method="smooth", w_s=w_s)
    with pytest.raises(OptionError, match="method 'smoth'"):
        morph.morph(V, F, W[None], [1.0], method="smoth")


@pytest.mark.parametrize("kind", ["t-junction", "sliver", "needle", "zero-edge"])
def test_a_thin_template_triangle_does_not_spoil_the_morph(kind):
    """A model at weight one is still reproduced exactly when the template
    has a thin triangle the model does not share (the T-junction's middle
    vertex moved along the edge, the needle opened): measured before, 1.7e-3
    of the diagonal off for the T-junction and 1.6e7 (!) for the needle with
    the smooth method."""
    from dmtest import thin_defect

    V, F = uv_sphere()
    V2, F2 = thin_defect(V, F, kind)
    W = bumpy(V2)
    diag = np.linalg.norm(np.ptp(W, 0))
    assert np.abs(morph.morph(V2, F2, W[None], [1.0]) - W).max() < 1e-9 * diag
    clean = np.abs(morph.morph(V, F, bumpy(V)[None], [1.0], method="smooth", w_s=0.1)
                   - bumpy(V)).max()
    X = morph.morph(V2, F2, W[None], [1.0], method="smooth", w_s=0.1)
    assert np.abs(X - W).max() < 2 * clean + 1e-9 * diag
    D = morph.slider_deltas(V2, F2, W[None], np.ones((1, len(F2))))
    assert np.abs(V2 + D[0] - W).max() < 1e-9 * diag
