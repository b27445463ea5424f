# SPDX-License-Identifier: GPL-3.0-or-later
"""core.plausibility: the depth points of the made humanoid measure its own size,
and depths off by a factor (as sRGB-encoded values read as metres are) measure
that factor's size, outside the plausible range."""

import numpy as np
import pytest

import drive_sequence
from deformation_morph.core import humanoid, plausibility


@pytest.fixture(scope="module")
def posed():
    model = humanoid.humanoid(0.6)
    pose = humanoid.walk_animation(model.skeleton, 4)[2]
    view = drive_sequence.view()
    V = model.posed(pose)
    return model, view, V, view.render(V, model.F)


def _ratio(model, view, V, depth):
    points = view.frame(depth, near=0.1, far=20.0)["points"]
    # The model moved onto the points, as the first frame's alignment does.
    seen = view.visibility(model.F)(V)
    V = V + points.mean(0) - V[seen].mean(0)
    return plausibility.extent_ratio(points, V, view.visibility(model.F)(V))


def test_the_model_s_own_depth_measures_its_size(posed):
    model, view, V, depth = posed
    assert _ratio(model, view, V, depth) == pytest.approx(1.0, abs=0.05)


def test_a_wall_left_in_the_cut_measures_larger(posed):
    model, view, V, depth = posed
    walled = np.where(depth > 0, depth, 4.5)
    assert _ratio(model, view, V, walled) > plausibility.SCALE_RANGE[1]


@pytest.mark.parametrize("factor", [0.52, 1.8])
def test_depths_off_by_a_factor_measure_it(posed, factor):
    model, view, V, depth = posed
    ratio = _ratio(model, view, V, depth * factor)
    lo, hi = plausibility.SCALE_RANGE
    assert not lo <= ratio <= hi
    assert ratio == pytest.approx(factor, rel=0.25)


def test_too_few_points_give_no_ratio_and_the_root_jump_is_in_heights(posed):
    model, view, V, depth = posed
    seen = np.ones(len(V), bool)
    assert plausibility.extent_ratio(V[:5], V, seen) is None
    assert plausibility.extent_ratio(V, V, np.zeros(len(V), bool)) is None
    assert plausibility.root_jump([0, 0, 0], [0.0, -1.2, 0.9], 1.5) == pytest.approx(1.0)
