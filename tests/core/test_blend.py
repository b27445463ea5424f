# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import blend
from dmtest import uv_sphere


def test_normalization_fits_unit_cube_and_inverts():
    V, F = uv_sphere()
    V = V * [3, 1, 2] + [10, -4, 2]
    for up in ("X", "Y", "Z"):
        frame = blend.normalization(V, up)
        N = frame.apply(V)
        assert np.ptp(N, axis=0).max() == pytest.approx(1.0)
        assert np.allclose((N.max(0) + N.min(0)) / 2, 0)
        assert np.allclose(frame.invert(N), V)
        assert np.isclose(np.linalg.det(frame.rotation), 1)
    # the model's up axis ends on z: here y (extent 1*2) -> z extent 2/6
    N = blend.normalization(V, "Y").apply(V)
    assert np.ptp(N[:, 2]) == pytest.approx(2 / 6)


def test_normalization_refuses_a_point():
    with pytest.raises(ValueError, match="bounding box"):
        blend.normalization(np.zeros((4, 3)))


def test_omega_fields():
    V, F = uv_sphere()
    assert np.all(blend.omega_global(len(F), 0.3) == 0.3)
    w = (V[:, 2] > 0).astype(float)
    om = blend.omega_from_vertex_weights(F, w)
    assert set(np.unique(om)) <= {0.0, 1 / 3, 2 / 3, 1.0}
    ramp = blend.omega_axis_ramp(V, F, "Z", 0.25, 0.75)
    h = (V[F, 2].mean(1) + 1) / 2
    assert np.all(ramp[h <= 0.25] == 0) and np.all(ramp[h >= 0.75] == 1)
    mid = (h > 0.3) & (h < 0.7)
    assert np.allclose(ramp[mid], (h[mid] - 0.25) / 0.5)
    falling = blend.omega_axis_ramp(V, F, "Z", 0.75, 0.25)
    assert np.allclose(falling, 1 - ramp)


def test_blend_is_eq2_between_two_models():
    rng = np.random.default_rng(0)
    Qm, Qn = rng.normal(size=(2, 10, 3, 3))
    out = blend.blend_matrices(np.stack([Qm, Qn]), [0.3, 0.7])
    assert np.allclose(out, 0.3 * Qm + 0.7 * Qn)
    W = rng.random((2, 10))
    out = blend.blend_matrices(np.stack([Qm, Qn]), W)
    assert np.allclose(out, W[0, :, None, None] * Qm + W[1, :, None, None] * Qn)
    rel = blend.blend_relative(Qm[None], [0.25])
    assert np.allclose(rel, 0.25 * Qm + 0.75 * np.eye(3))
    with pytest.raises(ValueError, match="weights"):
        blend.blend_matrices(np.stack([Qm, Qn]), np.ones((3, 10)))
