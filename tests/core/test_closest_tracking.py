# SPDX-License-Identifier: GPL-3.0-or-later
"""Tracked closest points equal the exact query's, step after step."""

import numpy as np
import pytest

from deformation_morph.core.closest import SurfaceQuery
from deformation_morph.core.closest_tracking import ClosestTracker
from deformation_morph.core.mesh import edges
from deformation_morph.core.primitives import CAT, creature


@pytest.fixture(scope="module")
def cat():
    V, F = creature(CAT, resolution=2)
    E = edges(F)
    return V, F, float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


def unit(rows):
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


def assert_same(got, want):
    """Distances to the last bit; the points at them (where two triangles are
    equally near the tracker may name the other)."""
    assert np.array_equal(got[2], want[2])
    assert np.array_equal(got[3], want[3])
    assert np.array_equal(got[1] >= 0, want[1] >= 0)
    assert np.allclose(got[0], want[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("with_normals", [False, True])
def test_points_walking_over_a_fixed_surface(cat, with_normals):
    """3,000 points take small steps (a hundredth of an edge), one in a
    hundred jumps half an edge: every step's answers equal the exact query,
    and after the first step most points are answered from their
    neighbourhoods (``fresh`` counts the others)."""
    V, F, edge = cat
    rng = np.random.default_rng(5)
    surface = SurfaceQuery(V, F, exact=False)
    tracker = ClosestTracker(surface, 0.1 * edge)
    P = V[rng.integers(0, len(V), 3000)] + rng.normal(scale=0.2 * edge, size=(3000, 3))
    # Normals near the surface's, one in twenty anywhere.
    N = surface.face_normals[surface.query(P)[1]] + 0.3 * rng.normal(size=P.shape)
    N[rng.random(len(P)) < 0.05] = rng.normal(size=(3,))
    N = unit(N) if with_normals else None
    kw = {"max_angle": 60.0, "max_distance": 2 * edge} if with_normals else {}
    for step in range(6):
        jump = rng.random((len(P), 1)) < 0.01
        P = P + rng.normal(scale=0.01 * edge, size=P.shape) + jump * rng.normal(
            scale=0.5 * edge, size=P.shape)
        got = tracker.query(P, N, unfiltered=True, **kw)
        assert_same(got, surface.query(P, N, unfiltered=True, exact=True, **kw))
        if step:
            assert tracker.fresh < 0.3 * len(P), tracker.fresh
    # Asked again where they are, without ``unfiltered``: the same distances.
    again = tracker.query(P, N, **kw)
    assert len(again) == 3 and np.array_equal(again[2], got[2])


def test_a_moving_surface_under_fixed_and_moving_points(cat):
    """The surface slides a little and jitters everywhere and one region of
    it moves far each step; the answers equal an exact query of the surface
    where it is, through a new snapshot when too much of it moved."""
    V, F, edge = cat
    rng = np.random.default_rng(6)
    P = V[rng.integers(0, len(V), 3000)] + rng.normal(scale=0.05 * edge, size=(3000, 3))
    W = V.copy()
    tracker = ClosestTracker(SurfaceQuery(W, F), 0.2 * edge, renew_share=0.05)
    hot = np.linalg.norm(V - V[0], axis=1) < 4 * edge
    fresh = []
    for step in range(8):
        W = W + rng.normal(scale=0.005 * edge, size=W.shape) + [0.03 * edge, 0, 0]
        W[hot] += rng.normal(scale=0.5 * edge, size=(hot.sum(), 3))
        if step == 5:
            W = W + rng.normal(scale=0.2 * edge, size=W.shape)   # everything moves
        Q = P + rng.normal(scale=0.005 * edge, size=P.shape)
        got = tracker.query(Q, unfiltered=True, V=W)
        assert_same(got, SurfaceQuery(W, F).query(Q, unfiltered=True))
        fresh.append(tracker.fresh)
    # Every step either took a new snapshot (step 5 must: everything moved)
    # or answered nearly every point from its neighbourhood.
    assert fresh[5] == len(P)
    assert all(f == len(P) or f < 0.1 * len(P) for f in fresh), fresh
    assert sum(f < 0.1 * len(P) for f in fresh) >= 4, fresh


def test_points_far_from_the_surface_and_a_new_count(cat):
    """Points too far off for a neighbourhood are answered by the exact
    query every time; a call with another number of points starts afresh."""
    V, F, edge = cat
    rng = np.random.default_rng(7)
    surface = SurfaceQuery(V, F)
    tracker = ClosestTracker(surface, 0.1 * edge, most=16)
    P = V[rng.integers(0, len(V), 500)] + rng.normal(scale=3.0, size=(500, 3))
    for _ in range(2):
        P = P + rng.normal(scale=0.01 * edge, size=P.shape)
        assert_same(tracker.query(P, unfiltered=True), surface.query(P, unfiltered=True))
        assert tracker.fresh > 0.5 * len(P)
    assert_same(tracker.query(P[:100], unfiltered=True), surface.query(P[:100], unfiltered=True))
    assert tracker.fresh == 100
    with pytest.raises(ValueError, match="margin"):
        ClosestTracker(surface, 0.0)


def test_triangles_that_moved_are_allowed_for():
    """A point 1 above one triangle and 1.31 below another (outside its
    neighbourhood: margin 0.3); the point moves 0.05 up, both triangles
    0.14 down (under half the margin: no separate search). The upper one
    is nearer now (1.12 against 1.19), which only the bound for the
    triangles' own shift can tell."""
    square = np.array([[-1.0, -1, 0], [2.0, -1, 0], [-1.0, 2, 0]])
    V = np.vstack([square + [0, 0, -1.0], square + [0, 0, 1.31]])
    F = np.array([[0, 1, 2], [3, 5, 4]])
    tracker = ClosestTracker(SurfaceQuery(V, F), 0.3)
    P = np.zeros((1, 3))
    assert tracker.query(P)[1][0] == 0
    P_now, V_now = P + [0, 0, 0.05], V + [0, 0, -0.14]
    faces, dist = tracker.query(P_now, V=V_now)[1:]
    assert faces[0] == 1 and np.isclose(dist[0], 1.12)
